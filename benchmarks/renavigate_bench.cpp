// Re-navigating cost: one 128-frame (or W-frame) re-navigation with the given model against a
// reference the decoder can reach (the decoded motion of a seeded random z*), along a 4 m straight path,
// started from another seeded random z. Prints one JSON line; --setup FILE also writes the path, the
// reference's features and the start (format: nemf_tools.renavigate read_setup) for the PyTorch side.
//   renavigate_bench MODEL [--iters N] [--frames W] [--repeats R] [--setup FILE]
// benchmarks/renavigate_speed runs it beside the PyTorch reference doing the same iterations.
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "bench_common.hpp"
#include "nemf/nemf.hpp"
#include "nemf/renavigate.hpp"

int main(int argc, char** argv) {
    if (argc < 2) {
        std::fprintf(stderr, "usage: renavigate_bench MODEL [--iters N] [--frames W] [--repeats R] [--setup FILE]\n");
        return 2;
    }
    unsigned iters = 100, frames = 0, repeats = 5;
    const char* setup = nullptr;
    for (int i = 2; i + 1 < argc; i += 2) {
        const unsigned v = static_cast<unsigned>(std::strtoul(argv[i + 1], nullptr, 10));
        if (!std::strcmp(argv[i], "--iters")) iters = v;
        else if (!std::strcmp(argv[i], "--frames")) frames = v;
        else if (!std::strcmp(argv[i], "--repeats")) repeats = v ? v : 1;
        else if (!std::strcmp(argv[i], "--setup")) setup = argv[i + 1];
    }
    bench::loaded_model lm;
    if (!lm.load(argv[1])) return 1;
    const nemf::model& m = lm.m;
    const nemf::architecture& a = m.arch();
    const std::uint32_t F = frames ? frames : a.clip_length, J = a.num_joints;
    std::mt19937 rng(7);
    std::normal_distribution<float> nd(0.0f, 1.0f);
    std::vector<float> zl(a.z_l_size), zg(a.z_g_size), zl0(a.z_l_size), zg0(a.z_g_size);
    for (float& x : zl) x = nd(rng);
    for (float& x : zg) x = nd(rng);
    for (float& x : zl0) x = nd(rng);
    for (float& x : zg0) x = nd(rng);
    std::vector<float> lr(F * J * 9), ro(F * 9), tr(F * 3), pos(F * J * 3), canon(F * J * 3), cosines(F), path(F * 3, 0.0f);
    nemf::motion_span s{F, J, lr.data(), ro.data(), tr.data(), pos.data()};
    std::vector<unsigned char> dws(nemf::decode_window_size_bytes(m, F));
    const float anchor[3] = {0, 0, 0};
    if (!nemf::decode_window(m, zl.data(), zg.data(), 0, anchor, dws.data(), dws.size(), s)) return 1;
    if (!nemf::renavigate_features(m, nemf::as_view(s), canon.data(), cosines.data())) return 1;
    const std::uint32_t h = (m.skeleton().up_axis + 1) % 3;
    for (std::uint32_t f = 0; f < F; ++f) path[3 * f + h] = 4.0f * static_cast<float>(f) / static_cast<float>(F - 1);
    if (setup) {
        std::FILE* out = std::fopen(setup, "wb");
        const std::uint32_t head[5] = {F, F, J, a.z_l_size, a.z_g_size};
        bool ok = out && std::fwrite("NEMFRNAV", 1, 8, out) == 8 && std::fwrite(head, 4, 5, out) == 5;
        for (const std::vector<float>* v : {&path, &canon, &cosines, &zl0, &zg0})
            ok = ok && std::fwrite(v->data(), 4, v->size(), out) == v->size();
        if (out) ok = std::fclose(out) == 0 && ok;
        if (!ok) {
            std::fprintf(stderr, "renavigate_bench: cannot write %s\n", setup);
            return 1;
        }
    }
    const nemf::renavigate_reference ref{F, canon.data(), cosines.data()};
    nemf::renavigate_options opt;
    opt.max_iterations = iters;
    std::vector<unsigned char> ws(nemf::renavigate_workspace_size_bytes(m, F, F));
    std::vector<double> ms;
    nemf::solver_report rep;
    for (unsigned k = 0; k < repeats; ++k) {
        std::vector<float> z_l = zl0, z_g = zg0;
        const auto t0 = std::chrono::steady_clock::now();
        const nemf::result rs = nemf::renavigate(m, path.data(), F, ref, opt, z_l.data(), z_g.data(), ws.data(), ws.size(), rep);
        const auto t1 = std::chrono::steady_clock::now();
        if (!rs) {
            std::fprintf(stderr, "renavigate_bench: %s\n", rs.message);
            return 1;
        }
        ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
    }
    const bench::stats st = bench::summarize(ms);
    std::printf("{\"runtime\": \"nemf\", \"iterations\": %u, \"frames\": %u, \"repeats\": %u, \"solve_ms_median\": %.3f, "
                "\"solve_ms_min\": %.3f, \"solve_ms_max\": %.3f, \"ms_per_iteration\": %.4f, \"workspace_bytes\": %zu, "
                "\"first_energy\": %.6f, \"best_energy\": %.6f}\n",
                iters, F, repeats, st.median, st.min, st.max, st.median / (iters + 1), ws.size(),
                double(rep.initial_energy), double(rep.best_energy));
    return 0;
}
