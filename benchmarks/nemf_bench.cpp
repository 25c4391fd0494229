// nemf's side of benchmarks/run: machine limits probed in this run, then per-frame decode cost of a
// model at batch 1, 4, 16 and 128 (one thread, in the blob's weight precision), as JSON lines on stdout (text on stderr).
//   nemf_bench --probe [--smoke]
//   nemf_bench --model FILE --name NAME [--smoke] [--runs N]
//   nemf_bench --model FILE --sizes      (latent sizes and naive per-frame work, for the ORT driver)
// Batch 1 is one one-frame decode_job (heads only) per frame; batch 128 one decode_job over 128 t of one
// clip. "poses" records add the post-processing (decode_frame, and a decode_job with quaternions and
// positions); "characters" decodes 128 frames of 8 different bindings in one decode_job. Small jobs:
// batch 4 and 16 of one clip ("heads") and of one binding per frame ("heads_characters"), and
// "heads_characters_singles" (batch 4): the same 4 character frames as 4 one-frame jobs.
#include <cmath>
#include <cstdint>
#include <memory>

#include "bench_common.hpp"

namespace {

// Read bandwidth: sums a buffer of `bytes` with several independent vector accumulators; the best
// of `reps` passes (after one warm pass), in GB/s.
double probe_read_gbps(std::size_t bytes, int reps) {
    typedef float v16 __attribute__((vector_size(64)));
    const std::size_t n = bytes / sizeof(v16);
    std::unique_ptr<v16[]> buf(new v16[n]);
    for (std::size_t i = 0; i < n; ++i)
        for (int k = 0; k < 16; ++k) buf[i][k] = float((i + std::size_t(k)) & 7) * 0.125f;
    double best = 0;
    volatile float sink = 0;
    for (int r = 0; r <= reps; ++r) {
        v16 a0 = {}, a1 = {}, a2 = {}, a3 = {}, a4 = {}, a5 = {}, a6 = {}, a7 = {};
        const auto t0 = bench::clock::now();
        for (std::size_t i = 0; i + 8 <= n; i += 8) {
            a0 += buf[i], a1 += buf[i + 1], a2 += buf[i + 2], a3 += buf[i + 3];
            a4 += buf[i + 4], a5 += buf[i + 5], a6 += buf[i + 6], a7 += buf[i + 7];
        }
        const double ms = bench::ms_since(t0);
        const v16 s = ((a0 + a1) + (a2 + a3)) + ((a4 + a5) + (a6 + a7));
        sink = sink + s[0] + s[15];
        if (r > 0) best = std::max(best, double(n / 8 * 8) * sizeof(v16) / (ms * 1e6));
    }
    return best;
}

// FMA throughput: 12 independent chains of 16-float multiply-adds (contracted to FMA with
// -ffp-contract=fast), in GFLOP/s (2 per lane per FMA); the best of `reps`.
double probe_fma_gflops(long iters, int reps) {
    typedef float v16 __attribute__((vector_size(64)));
    double best = 0;
    volatile float sink = 0;
    for (int r = 0; r <= reps; ++r) {
        v16 acc[12];
        for (int k = 0; k < 12; ++k) acc[k] = v16{} + float(k) * 1e-3f;
        v16 m = v16{} + 0.999999f, c = v16{} + 1e-7f;
#if !defined(NEMF_BENCH_PORTABLE)  // baseline x86-64 has no 64-byte registers; benchmarks/run probes with nemf_bench
        __asm__ volatile("" : "+x"(m), "+x"(c));
#endif
        const auto t0 = bench::clock::now();
        for (long i = 0; i < iters; ++i) {
#pragma GCC unroll 12
            for (int k = 0; k < 12; ++k) acc[k] = acc[k] * m + c;
        }
        const double ms = bench::ms_since(t0);
        v16 s = {};
        for (int k = 0; k < 12; ++k) s += acc[k];
        sink = sink + s[0];
        if (r > 0) best = std::max(best, double(iters) * 12 * 16 * 2 / (ms * 1e6));
    }
    return best;
}

// Integer multiply-accumulate throughput of the instruction the integer-only decoder's products use
// (kernels::int_mac_probe: vpdpwssd with AVX-512 VNNI, else pmaddwd + add, NEON smlal), in G int16 x
// int16 MAC/s; the best of `reps`. 0 without an integer SIMD backend.
double probe_int16_gmacs(long iters, int reps) {
    namespace k = nemf::kernels;
    if (k::int_macs_per_step() == 0) return 0.0;
    double best = 0;
    volatile std::int64_t sink = 0;
    for (int r = 0; r <= reps; ++r) {
        const auto t0 = bench::clock::now();
        sink = sink + k::int_mac_probe(iters);
        const double ms = bench::ms_since(t0);
        if (r > 0) best = std::max(best, double(iters) * k::int_mac_chains * k::int_macs_per_step() / (ms * 1e6));
    }
    return best;
}

// The same for the dynamic_int8 products (kernels::u8_mac_probe: vpdpbusd with AVX-512 VNNI, else
// pmaddwd pairs): G u8 x int8 MAC/s. 0 where those products are plain loops.
double probe_u8_gmacs(long iters, int reps) {
    namespace k = nemf::kernels;
    if (k::u8_macs_per_step() == 0) return 0.0;
    double best = 0;
    volatile std::int64_t sink = 0;
    for (int r = 0; r <= reps; ++r) {
        const auto t0 = bench::clock::now();
        sink = sink + k::u8_mac_probe(iters);
        const double ms = bench::ms_since(t0);
        if (r > 0) best = std::max(best, double(iters) * k::u8_mac_chains * k::u8_macs_per_step() / (ms * 1e6));
    }
    return best;
}

template <class F>
bench::stats time_runs(int runs, int frames_per_run, F&& body) {
    body();  // warm-up (caches, page faults)
    std::vector<double> per_frame;
    for (int r = 0; r < runs; ++r) {
        const auto t0 = bench::clock::now();
        body();
        per_frame.push_back(bench::ms_since(t0) / frames_per_run);
    }
    return bench::summarize(per_frame);
}

}  // namespace

int main(int argc, char** argv) {
    const bool smoke = bench::has_flag(argc, argv, "--smoke");
    if (bench::has_flag(argc, argv, "--probe")) {
        const double dram = probe_read_gbps(smoke ? (64u << 20) : (512u << 20), smoke ? 2 : 5);
        const double ws = probe_read_gbps(44u << 20, smoke ? 2 : 8);  // about the paper model's per-frame weights
        // The per-frame weights of the paper model in int8 (10.8 MB) and of the shipped model in f32
        // (2.9 MB): what a batch-1 decode of those re-reads every frame, from the caches when they fit.
        const double ws11 = probe_read_gbps(11u << 20, smoke ? 2 : 20);
        const double ws3 = probe_read_gbps(3u << 20, smoke ? 2 : 50);
        const double fma = probe_fma_gflops(smoke ? 2000000 : 20000000, smoke ? 2 : 5);
        const double imac = probe_int16_gmacs(smoke ? 2000000 : 20000000, smoke ? 2 : 5);
        const double umac = probe_u8_gmacs(smoke ? 2000000 : 20000000, smoke ? 2 : 5);
        std::printf("{\"probe\": \"limits\", \"read_gbps\": %.2f, \"read_gbps_44mb\": %.2f, \"read_gbps_11mb\": %.2f, "
                    "\"read_gbps_3mb\": %.2f, \"fma_gflops\": %.2f, \"int16_gmacs\": %.2f, \"u8_gmacs\": %.2f, \"kernels\": \"%s\"}\n",
                    dram, ws, ws11, ws3, fma, imac, umac, nemf::kernels::active_backend());
        std::fprintf(stderr, "probes: read %.1f GB/s (512 MB), %.1f GB/s (44 MB), %.1f GB/s (11 MB), %.1f GB/s (3 MB), FMA %.1f GFLOP/s, "
                     "int16 MAC %.1f G/s, u8 x int8 MAC %.1f G/s, kernels %s\n", dram, ws, ws11, ws3, fma, imac, umac,
                     nemf::kernels::active_backend());
        return 0;
    }
    const char* path = bench::arg_value(argc, argv, "--model", nullptr);
    const char* name = bench::arg_value(argc, argv, "--name", "model");
    if (!path) {
        std::fprintf(stderr, "usage: nemf_bench --probe [--smoke] | --model FILE --name NAME [--smoke] [--runs N]\n");
        return 2;
    }
    bench::loaded_model lm;
    if (!lm.load(path)) return 1;
    const nemf::model& m = lm.m;
    const nemf::architecture& a = m.arch();
    const int runs = std::atoi(bench::arg_value(argc, argv, "--runs", smoke ? "3" : "15"));
    const int frames1 = smoke ? 4 : 32;
    const int batch = 128;
    const bool global = a.has_global_head();
    const bench::frame_work w = bench::work_of(m, global);
    // The storage precision of the weight matrices (weights_format.md §5.2), as the converter names it.
    // A blob whose latent weight columns sit inside the rows (format v1 / v2, or v3 written with
    // --latent-columns inline) gets "-inline" after every precision label, so both layouts can be
    // compared in one run; the default layout (apart, format v3) keeps the plain labels.
    bool inline_layout = false;
    for (std::uint32_t i = 0; i < a.num_layers; ++i) {
        const nemf::layer_info& l = a.layers[i];
        const bool latent = l.col_z_l != nemf::layer_info::no_column || l.col_z_g != nemf::layer_info::no_column;
        inline_layout |= latent && !l.latent_apart;
    }
    const std::string suffix = inline_layout ? "-inline" : "";
    // nemf_tools.convert --int16-head: int8 except the local head and the block it reads (int16).
    bool int16_head = m.mixed_weight_precision() && m.local_head_weights().type == nemf::dtype::i16;
    for (std::uint32_t i = 0; i < a.num_layers && int16_head; ++i)
        int16_head = a.layers[i].weights.type == (i == a.local_head_layer ? nemf::dtype::i16 : nemf::dtype::i8);
    if (a.has_global_head()) int16_head = int16_head && m.global_head_weights().type == nemf::dtype::i8;
    const std::string prec_label =
        std::string(int16_head ? "int8-int16head" : m.mixed_weight_precision() ? "mixed" : nemf::dtype_name(m.weight_precision())) + suffix;
    const char* prec = prec_label.c_str();
    if (bench::has_flag(argc, argv, "--sizes")) {  // for the ONNX Runtime driver: latents and naive work
        std::printf("--zl %u --zg %u --bytes %.0f --flops %.0f\n", a.z_l_size, a.z_g_size, w.naive_bytes, w.naive_flops);
        return 0;
    }

    std::vector<float> z_l(a.z_l_size), z_g(a.z_g_size);
    for (std::size_t i = 0; i < z_l.size(); ++i) z_l[i] = std::sin(float(i) * 0.37f);
    for (std::size_t i = 0; i < z_g.size(); ++i) z_g[i] = std::cos(float(i) * 0.21f);
    const int characters = 8;
    std::vector<std::vector<float>> mems(characters, std::vector<float>(nemf::binding_size_bytes(m) / 4));
    std::vector<nemf::latent_binding> bs(characters);
    const auto tb = bench::clock::now();
    for (int c = 0; c < characters; ++c) {
        for (auto& v : z_l) v = -v * 0.9f;
        if (!nemf::bind(m, z_l.data(), z_l.size(), z_g.data(), z_g.size(), mems[c].data(), mems[c].size() * 4, bs[c]))
            return 1;
    }
    const double bind_ms = bench::ms_since(tb) / characters;
    std::vector<unsigned char> ws(nemf::batch_workspace_size_bytes(m, batch));
    std::vector<float> t(batch), local(std::size_t(batch) * a.local_out), glob(std::size_t(batch) * a.global_out);
    for (int i = 0; i < batch; ++i) t[i] = nemf::frame_to_t(m, i);
    float* gp = global ? glob.data() : nullptr;
    bool ok = true;
    const nemf::latent_binding& b = bs[0];
    char extra[128];
    std::snprintf(extra, sizeof extra, ", \"kernels\": \"%s\", \"bind_ms\": %.4f", nemf::kernels::active_backend(), bind_ms);

    // One decode_job shape for every record: one clip (one binding) or one binding per frame.
    nemf::decode_job heads;
    heads.bindings = &b;
    heads.workspace = ws.data();
    heads.workspace_bytes = ws.size();
    heads.outputs.local_head = local.data();
    heads.outputs.global_head = gp;
    const bench::stats s1 = time_runs(runs, frames1, [&] {
        nemf::decode_job one = heads;
        one.count = 1;
        for (int i = 0; i < frames1; ++i) {
            one.t = &t[i];
            ok &= one.run() == nemf::status::ok;
        }
    });
    std::printf("%s\n", bench::json_record("nemf", name, "heads", 1, s1, w.folded_bytes, w.folded_flops, extra, prec).c_str());
    heads.t = t.data();
    heads.count = std::size_t(batch);
    const bench::stats sb = time_runs(runs, batch, [&] { ok &= heads.run() == nemf::status::ok; });
    std::printf("%s\n", bench::json_record("nemf", name, "heads", batch, sb, w.folded_bytes, w.folded_flops, extra, prec).c_str());

    // Many characters in one call: frame f belongs to character f % 8.
    std::vector<nemf::latent_binding> who(batch);
    for (int i = 0; i < batch; ++i) who[i] = bs[i % characters];
    nemf::decode_job crowd = heads;
    crowd.bindings = who.data();
    crowd.binding_count = std::size_t(batch);
    const bench::stats sc = time_runs(runs, batch, [&] { ok &= crowd.run() == nemf::status::ok; });
    std::printf("%s\n", bench::json_record("nemf", name, "heads_characters", batch, sc, w.folded_bytes, w.folded_flops, extra, prec).c_str());

    // Small jobs (passes of 2..16 frames run row-major, bit-identical to decode_frame): 4 and 16 t of
    // one clip, and one frame of each of 4 and 16 entries (characters f % 8) per call, with 4x the runs
    // (short calls, noisy machine). Then four one-frame calls of 4 characters against one call of the
    // same 4, alternated within each run so that both see the same machine state; ratio on stderr.
    const int small_runs = 4 * runs;
    for (int small : {4, 16}) {
        nemf::decode_job clip_job = heads;
        clip_job.count = std::size_t(small);
        const bench::stats sf = time_runs(small_runs, small, [&] { ok &= clip_job.run() == nemf::status::ok; });
        std::printf("%s\n", bench::json_record("nemf", name, "heads", small, sf, w.folded_bytes, w.folded_flops, extra, prec).c_str());
        if (small == 4) continue;  // 4 characters: the paired loop below
        nemf::decode_job chars = crowd;
        chars.count = chars.binding_count = std::size_t(small);
        const bench::stats sk = time_runs(small_runs, small, [&] { ok &= chars.run() == nemf::status::ok; });
        std::printf("%s\n", bench::json_record("nemf", name, "heads_characters", small, sk, w.folded_bytes, w.folded_flops, extra, prec).c_str());
    }
    {
        nemf::decode_job chars = crowd;
        chars.count = chars.binding_count = 4;
        std::vector<double> singles, joint;
        for (int r = -1; r < small_runs; ++r) {  // r = -1: warm-up
            auto t0 = bench::clock::now();
            for (int i = 0; i < 4; ++i) {
                nemf::decode_job o = crowd.frames(std::size_t(i), 1);
                ok &= o.run() == nemf::status::ok;
            }
            const double ms_singles = bench::ms_since(t0);
            t0 = bench::clock::now();
            ok &= chars.run() == nemf::status::ok;
            const double ms_joint = bench::ms_since(t0);
            if (r >= 0) singles.push_back(ms_singles / 4), joint.push_back(ms_joint / 4);
        }
        const bench::stats s4 = bench::summarize(singles), c4 = bench::summarize(joint);
        std::printf("%s\n", bench::json_record("nemf", name, "heads_characters", 4, c4, w.folded_bytes, w.folded_flops, extra, prec).c_str());
        std::printf("%s\n", bench::json_record("nemf", name, "heads_characters_singles", 4, s4, w.folded_bytes * 4, w.folded_flops, extra, prec).c_str());
        std::fprintf(stderr, "nemf %s %s: 4 characters in one decode_job %.4f ms/frame, as 4 one-frame jobs %.4f ms/frame: ratio %.2f\n",
                     name, prec, c4.median, s4.median, c4.median / s4.median);
    }

    // int8 weights with 8-bit activations quantized per frame (activation_arithmetic::dynamic_int8).
    const bool int8 = (!m.mixed_weight_precision() && m.weight_precision() == nemf::dtype::i8) || int16_head;
    nemf::decode_options dyn;
    dyn.activations = nemf::activation_arithmetic::dynamic_int8;
    const std::string dprec_label = (int16_head ? "int8-int16head-dynamic" : "int8-dynamic") + suffix;
    const char* dprec = dprec_label.c_str();
    if (int8) {
        nemf::decode_job dheads = heads;
        dheads.options = dyn;
        const bench::stats sd = time_runs(runs, batch, [&] { ok &= dheads.run() == nemf::status::ok; });
        std::printf("%s\n", bench::json_record("nemf", name, "heads", batch, sd, w.folded_bytes, w.folded_flops, extra, dprec).c_str());
        std::fprintf(stderr, "nemf %s int8 weights, 8-bit dynamic activations: batch %d %.4f ms/frame\n", name, batch, sd.median);
    }

    if (m.has_skeleton()) {
        std::vector<glm::quat> q(std::size_t(batch) * a.num_joints);
        std::vector<glm::vec3> p(std::size_t(batch) * a.num_joints);
        std::vector<glm::mat3> root(batch);
        nemf::frame_outputs out;
        out.local_quaternions = q.data();
        out.positions = p.data();
        out.root_orientation = a.find_segment(nemf::channel_meaning::root_orientation_6d) ? root.data() : nullptr;
        const bench::stats p1 = time_runs(runs, frames1, [&] {
            for (int i = 0; i < frames1; ++i)
                ok &= nemf::decode_frame(b, t[i], ws.data(), ws.size(), out) == nemf::status::ok;
        });
        std::printf("%s\n", bench::json_record("nemf", name, "poses", 1, p1, w.folded_bytes, w.folded_flops, extra, prec).c_str());
        nemf::decode_job poses = heads;
        poses.outputs = out;
        const bench::stats pb = time_runs(runs, batch, [&] { ok &= poses.run() == nemf::status::ok; });
        std::printf("%s\n", bench::json_record("nemf", name, "poses", batch, pb, w.folded_bytes, w.folded_flops, extra, prec).c_str());
        if (int8) {
            nemf::decode_job dposes = poses;
            dposes.options = dyn;
            const bench::stats pd = time_runs(runs, batch, [&] { ok &= dposes.run() == nemf::status::ok; });
            std::printf("%s\n", bench::json_record("nemf", name, "poses", batch, pd, w.folded_bytes, w.folded_flops, extra, dprec).c_str());
        }
    }
    if (m.has_fixed_point()) {
        // The integer-only decoder (fixed_point.hpp): batch 1, the same latents quantized to its exponent.
        const std::int32_t sz = nemf::fixed::latent_exponent(m);
        std::vector<std::int16_t> zq_l(a.z_l_size), zq_g(a.z_g_size);
        for (std::size_t i = 0; i < z_l.size(); ++i) zq_l[i] = static_cast<std::int16_t>(std::lround(z_l[i] * float(1 << sz)));
        for (std::size_t i = 0; i < z_g.size(); ++i) zq_g[i] = static_cast<std::int16_t>(std::lround(z_g[i] * float(1 << sz)));
        std::vector<std::int32_t> fmem(nemf::fixed::binding_size_bytes(m) / 4), fl(a.local_out), fg(a.global_out + 1);
        std::vector<unsigned char> fws(nemf::fixed::workspace_size_bytes(m));
        nemf::fixed::binding fb;
        if (!nemf::fixed::bind(m, zq_l.data(), zq_l.size(), zq_g.data(), zq_g.size(), fmem.data(), fmem.size() * 4, fb)) return 1;
        std::vector<std::int32_t> tq(frames1);
        for (int i = 0; i < frames1; ++i) tq[i] = nemf::fixed::frame_to_t(m, i);
        nemf::fixed::decode_job fone;
        fone.bindings = &fb;
        fone.count = 1;
        fone.workspace = fws.data();
        fone.workspace_bytes = fws.size();
        fone.outputs.local_head = fl.data();
        fone.outputs.global_head = global ? fg.data() : nullptr;
        const bench::stats f1 = time_runs(runs, frames1, [&] {
            for (int i = 0; i < frames1; ++i) {
                fone.t = &tq[i];
                ok &= fone.run() == nemf::status::ok;
            }
        });
        char fprec[32];
        std::snprintf(fprec, sizeof fprec, "%s-integer%s", nemf::dtype_name(m.weight_precision()), suffix.c_str());
        std::printf("%s\n", bench::json_record("nemf", name, "heads", 1, f1, w.folded_bytes, w.folded_flops, extra, fprec).c_str());
        // Batched: one pass of 128 frames (each weight row read once per pass).
        std::vector<std::int32_t> tqb(batch), flb(std::size_t(batch) * a.local_out), fgb(std::size_t(batch) * a.global_out + 1);
        for (int i = 0; i < batch; ++i) tqb[i] = nemf::fixed::frame_to_t(m, i);
        std::vector<unsigned char> fwsb(nemf::fixed::batch_workspace_size_bytes(m, batch));
        nemf::fixed::decode_job fbatch;
        fbatch.bindings = &fb;
        fbatch.t = tqb.data();
        fbatch.count = std::size_t(batch);
        fbatch.workspace = fwsb.data();
        fbatch.workspace_bytes = fwsb.size();
        fbatch.outputs.local_head = flb.data();
        fbatch.outputs.global_head = global ? fgb.data() : nullptr;
        const bench::stats fb128 = time_runs(runs, batch, [&] { ok &= fbatch.run() == nemf::status::ok; });
        std::printf("%s\n", bench::json_record("nemf", name, "heads", batch, fb128, w.folded_bytes, w.folded_flops, extra, fprec).c_str());
        std::fprintf(stderr, "nemf %s %s integer-only: batch 1 %.4f ms/frame, batch %d %.4f ms/frame\n", name, prec,
                     f1.median, batch, fb128.median);
    }
    std::fprintf(stderr, "nemf %s %s (%s): batch 1 %.4f ms/frame, batch %d %.4f ms/frame, bind %.3f ms\n", name,
                 prec, nemf::kernels::active_backend(), s1.median, batch, sb.median, bind_ms);
    if (!ok) {
        std::fprintf(stderr, "a decode call failed\n");
        return 1;
    }
    return 0;
}
