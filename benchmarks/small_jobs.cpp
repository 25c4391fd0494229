// Small decode jobs against single-frame calls: for n = 1..16, the per-entry cost of n one-frame
// decode_jobs (heads only, what decode_frame runs), of one job of n t of one clip and of one job of one
// frame of each of n characters, timed alternately within each run (the three see the same machine
// state; medians over runs). Public API only, so it builds against any version of the headers.
//   small_jobs MODEL [runs]        (one line per n on stdout: microseconds per entry and the ratios)
// Speed is measured here, never asserted in tests.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "bench_common.hpp"
#include "nemf/nemf.hpp"

int main(int argc, char** argv) {
    if (argc < 2) {
        std::fprintf(stderr, "usage: small_jobs MODEL [runs]\n");
        return 2;
    }
    const int runs = argc > 2 ? std::atoi(argv[2]) : 60;
    if (runs < 1) return 2;
    bench::loaded_model lm;
    if (!lm.load(argv[1])) return 1;
    const nemf::model& m = lm.m;
    const nemf::architecture& a = m.arch();
    constexpr int max_n = 16;
    std::vector<std::vector<float>> mem(max_n, std::vector<float>(nemf::binding_size_bytes(m) / sizeof(float)));
    std::vector<nemf::latent_binding> who(max_n);
    std::vector<float> z_l(a.z_l_size), z_g(a.z_g_size), t(max_n);
    for (int c = 0; c < max_n; ++c) {
        for (std::size_t i = 0; i < z_l.size(); ++i) z_l[i] = std::sin(0.37f * float(i) + float(c));
        for (std::size_t i = 0; i < z_g.size(); ++i) z_g[i] = std::cos(0.21f * float(i) + float(c));
        if (!nemf::bind(m, z_l.data(), z_l.size(), z_g.data(), z_g.size(), mem[c].data(), mem[c].size() * sizeof(float), who[c]))
            return 1;
        t[c] = nemf::frame_to_t(m, 3.0 * c);
    }
    std::vector<unsigned char> ws(nemf::batch_workspace_size_bytes(m, max_n));
    std::vector<float> local(std::size_t{max_n} * a.local_out), global(std::size_t{max_n} * a.global_out);
    nemf::decode_job job;
    job.bindings = who.data();
    job.t = t.data();
    job.workspace = ws.data();
    job.workspace_bytes = ws.size();
    job.outputs.local_head = local.data();
    job.outputs.global_head = a.has_global_head() ? global.data() : nullptr;
    bool ok = true;
    std::printf("# %s (kernels %s): n, us per entry: n one-frame jobs, one job of n t of one clip, one job of n "
                "characters; clip / singles, characters / singles (medians of %d runs)\n",
                argv[1], nemf::kernels::backend_name, runs);
    for (int n = 1; n <= max_n; ++n) {
        nemf::decode_job clip = job, chars = job;
        clip.count = std::size_t(n);  // binding_count 1: who[0]
        chars.count = chars.binding_count = std::size_t(n);
        std::vector<double> s1, sc, sk;
        for (int r = -2; r < runs; ++r) {  // two warm-up rounds
            auto t0 = bench::clock::now();
            for (int i = 0; i < n; ++i) ok &= chars.frames(std::size_t(i), 1).run() == nemf::status::ok;
            const double singles = bench::ms_since(t0);
            t0 = bench::clock::now();
            ok &= clip.run() == nemf::status::ok;
            const double one_clip = bench::ms_since(t0);
            t0 = bench::clock::now();
            ok &= chars.run() == nemf::status::ok;
            const double characters = bench::ms_since(t0);
            if (r < 0) continue;
            s1.push_back(1e3 * singles / n);
            sc.push_back(1e3 * one_clip / n);
            sk.push_back(1e3 * characters / n);
        }
        const double a1 = bench::summarize(s1).median, ac = bench::summarize(sc).median, ak = bench::summarize(sk).median;
        std::printf("%2d %10.2f %10.2f %10.2f   %.2f %.2f\n", n, a1, ac, ak, ac / a1, ak / a1);
    }
    if (!ok) {
        std::fprintf(stderr, "a decode call failed\n");
        return 1;
    }
    return 0;
}
