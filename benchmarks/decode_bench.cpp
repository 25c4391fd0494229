// Times bind and per-frame decode_frame of a model: median, min and max over repeated runs.
//   decode_bench MODEL [frames-per-run] [runs]
// Speed is measured here, never asserted in tests.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "bench_common.hpp"
#include "nemf/nemf.hpp"

int main(int argc, char** argv) {
    if (argc < 2) {
        std::fprintf(stderr, "usage: decode_bench MODEL [frames-per-run] [runs]\n");
        return 2;
    }
    const int frames = argc > 2 ? std::atoi(argv[2]) : 128;
    const int runs = argc > 3 ? std::atoi(argv[3]) : 9;
    if (frames < 1 || runs < 1) return 2;
    bench::loaded_model loaded;
    if (!loaded.load(argv[1])) {
        std::fprintf(stderr, "cannot load %s\n", argv[1]);
        return 1;
    }
    const nemf::model& m = loaded.m;
    const auto& a = m.arch();
    std::vector<float> z_l(a.z_l_size, 0.1f), z_g(a.z_g_size, -0.1f), mem(nemf::binding_size_bytes(m) / 4);
    std::vector<unsigned char> ws(nemf::workspace_size_bytes(m));
    std::vector<glm::vec3> pos(a.num_joints);
    nemf::latent_binding b;
    using clock = std::chrono::steady_clock;
    const auto b0 = clock::now();
    if (!nemf::bind(m, z_l.data(), z_l.size(), z_g.data(), z_g.size(), mem.data(), mem.size() * 4, b)) return 1;
    const double bind_ms = std::chrono::duration<double, std::milli>(clock::now() - b0).count();
    nemf::frame_outputs out;
    out.positions = m.has_skeleton() ? pos.data() : nullptr;
    std::vector<float> heads(a.local_out);
    if (!out.positions) out.local_head = heads.data();
    std::vector<double> per_frame;
    for (int run = 0; run < runs; ++run) {
        const auto t0 = clock::now();
        for (int i = 0; i < frames; ++i)
            if (nemf::decode_frame(b, nemf::frame_to_t(m, i), ws.data(), ws.size(), out) != nemf::status::ok) return 1;
        per_frame.push_back(std::chrono::duration<double, std::milli>(clock::now() - t0).count() / frames);
    }
    std::sort(per_frame.begin(), per_frame.end());
    std::printf("model %s: %llu parameters; bind %.3f ms; decode_frame ms/frame median %.4f min %.4f max %.4f (%d runs x %d frames)\n",
                argv[1], static_cast<unsigned long long>(m.parameter_count()), bind_ms, per_frame[per_frame.size() / 2],
                per_frame.front(), per_frame.back(), runs, frames);
    return 0;
}
