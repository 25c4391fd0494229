// Latent-solver cost: one in-betweening solve of a W-frame window with the given
// model, gap 30 (the reference's widest), on a target the decoder can reach (the decoded motion of a
// seeded random z*, started from another random z). Prints one JSON line per repetition set:
//   solver_bench MODEL [--iters N] [--frames W] [--repeats R]
// benchmarks/solver_speed runs it beside the PyTorch reference doing the same iterations.
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "bench_common.hpp"
#include "nemf/nemf.hpp"
#include "nemf/solver.hpp"

namespace {
std::uint64_t now_us(void*) {
    return static_cast<std::uint64_t>(
        std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now().time_since_epoch()).count());
}
}  // namespace

int main(int argc, char** argv) {
    if (argc < 2) {
        std::fprintf(stderr, "usage: solver_bench MODEL [--iters N] [--frames W] [--repeats R]\n");
        return 2;
    }
    unsigned iters = 100, frames = 0, repeats = 5;
    for (int i = 2; i + 1 < argc; i += 2) {
        const unsigned v = static_cast<unsigned>(std::strtoul(argv[i + 1], nullptr, 10));
        if (!std::strcmp(argv[i], "--iters")) iters = v;
        else if (!std::strcmp(argv[i], "--frames")) frames = v;
        else if (!std::strcmp(argv[i], "--repeats")) repeats = v ? v : 1;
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
    std::vector<float> lr(F * J * 9), ro(F * 9), tr(F * 3), pos(F * J * 3);
    nemf::motion_span s{F, J, lr.data(), ro.data(), tr.data(), pos.data()};
    std::vector<unsigned char> ws(nemf::solver_workspace_size_bytes(m, F));
    const float anchor[3] = {0, 0, 0};
    if (!nemf::decode_window(m, zl.data(), zg.data(), 0, anchor, ws.data(), ws.size(), s)) return 1;
    std::vector<std::uint8_t> observed(F, 1);
    const std::uint32_t gap = F > 40 ? 30 : F / 3, e = (F - gap) / 2;
    for (std::uint32_t f = e; f < e + gap; ++f) observed[f] = 0;
    nemf::solver_options opt;
    opt.max_iterations = iters;
    opt.clock_us = &now_us;
    std::vector<double> ms;
    nemf::solver_report rep;
    for (unsigned k = 0; k < repeats; ++k) {
        std::vector<float> z_l = zl0, z_g = zg0;
        const auto t0 = std::chrono::steady_clock::now();
        const nemf::result rs = nemf::solve_latents(m, nemf::as_view(s), observed.data(), opt, z_l.data(), z_g.data(),
                                                    ws.data(), ws.size(), rep);
        const auto t1 = std::chrono::steady_clock::now();
        if (!rs) {
            std::fprintf(stderr, "solver_bench: %s\n", rs.message);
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
