// Shared helpers of the benchmark executables: file loading, timing, JSON lines.
// Benchmarks measure and print; nothing here asserts a time.
#pragma once

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "nemf/memory.hpp"
#include "nemf/nemf.hpp"

namespace bench {

using clock = std::chrono::steady_clock;

inline double ms_since(clock::time_point t0) {
    return std::chrono::duration<double, std::milli>(clock::now() - t0).count();
}

struct stats {
    double median = 0, min = 0, max = 0;
    int runs = 0;
};

inline stats summarize(std::vector<double> v) {
    stats s;
    if (v.empty()) return s;
    std::sort(v.begin(), v.end());
    s.median = v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
    s.min = v.front();
    s.max = v.back();
    s.runs = static_cast<int>(v.size());
    return s;
}

// The blob in 64-byte aligned memory.
struct loaded_model {
    std::vector<unsigned char> storage;
    nemf::model m;
    bool load(const char* path) {
        std::FILE* f = std::fopen(path, "rb");
        if (!f) return false;
        std::fseek(f, 0, SEEK_END);
        const long n = std::ftell(f);
        std::fseek(f, 0, SEEK_SET);
        if (n <= 0) {
            std::fclose(f);
            return false;
        }
        storage.resize(static_cast<std::size_t>(n) + nemf::cache_line_bytes);
        auto* p = static_cast<unsigned char*>(nemf::align_up(storage.data()));
        const std::size_t got = std::fread(p, 1, static_cast<std::size_t>(n), f);
        std::fclose(f);
        const nemf::result r = nemf::model::create(p, got, m);
        if (!r) std::fprintf(stderr, "invalid model %s: %s\n", path, r.message);
        return r.ok();
    }
};

// Work of one frame of the naive network (z concatenated every layer, what generic runtimes run, f32)
// and of nemf's z-folded one (the authors' src/nemf/neural_motion.py) in the blob's storage precision (element size of
// each weight matrix, plus 4 bytes per row scale for int8 / int16): weights read (bytes) and FLOPs
// (2 per MAC; f32 FMAs in every precision).
struct frame_work {
    double naive_bytes = 0, naive_flops = 0, folded_bytes = 0, folded_flops = 0;
};

inline frame_work work_of(const nemf::model& m, bool with_global) {
    const nemf::architecture& a = m.arch();
    frame_work w;
    const std::uint32_t last = with_global && a.has_global_head() ? a.num_layers - 1 : a.local_head_layer;
    double naive = 0, folded = 0, folded_bytes = 0;
    auto stored = [](const nemf::weight_view& v, double rows, double cols) {
        return rows * cols * double(nemf::dtype_size(v.type)) + (nemf::dtype_has_scales(v.type) ? 4.0 * rows : 0.0);
    };
    for (std::uint32_t i = 0; i <= last; ++i) {
        const nemf::layer_info& l = a.layers[i];
        naive += double(a.hidden) * l.in_features;
        double cols = 0;
        if (l.col_h != nemf::layer_info::no_column) cols += a.hidden;
        if (l.col_pe != nemf::layer_info::no_column) cols += a.pe_width();
        folded += double(a.hidden) * cols;
        folded_bytes += stored(l.weights, a.hidden, cols);
    }
    double heads = double(a.local_out) * a.hidden;
    folded_bytes += stored(m.local_head_weights(), a.local_out, a.hidden);
    if (with_global && a.has_global_head()) {
        heads += double(a.global_out) * a.hidden;
        folded_bytes += stored(m.global_head_weights(), a.global_out, a.hidden);
    }
    w.naive_bytes = 4 * (naive + heads);
    w.naive_flops = 2 * (naive + heads);
    w.folded_bytes = folded_bytes;
    w.folded_flops = 2 * (folded + heads);
    return w;
}

inline std::string json_record(const char* runtime, const char* model, const char* what, int batch, const stats& s,
                               double bytes_per_frame, double flops_per_frame, const std::string& extra = "",
                               const char* precision = "f32") {
#if defined(NEMF_BENCH_PORTABLE)
    // nemf_bench_portable (baseline x86-64 flags, the kernels chosen at run time): runtime "nemf-portable".
    if (std::strcmp(runtime, "nemf") == 0) runtime = "nemf-portable";
#endif
    char buf[1024];
    std::snprintf(buf, sizeof buf,
                  "{\"runtime\": \"%s\", \"model\": \"%s\", \"precision\": \"%s\", \"what\": \"%s\", \"batch\": %d, "
                  "\"threads\": 1, \"ms_per_frame_median\": %.6f, \"ms_per_frame_min\": %.6f, \"ms_per_frame_max\": %.6f, "
                  "\"runs\": %d, \"bytes_per_frame\": %.0f, \"flops_per_frame\": %.0f%s}",
                  runtime, model, precision, what, batch, s.median, s.min, s.max, s.runs, bytes_per_frame / batch, flops_per_frame,
                  extra.c_str());
    return buf;
}

inline const char* arg_value(int argc, char** argv, const char* name, const char* fallback) {
    for (int i = 1; i + 1 < argc; ++i)
        if (std::strcmp(argv[i], name) == 0) return argv[i + 1];
    return fallback;
}
inline bool has_flag(int argc, char** argv, const char* name) {
    for (int i = 1; i < argc; ++i)
        if (std::strcmp(argv[i], name) == 0) return true;
    return false;
}

}  // namespace bench
