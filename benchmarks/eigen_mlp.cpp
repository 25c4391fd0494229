// The hand-written C++ baseline of benchmarks/run: the NeMF decoder as a plain Eigen 3.4 MLP, the way
// a C++ programmer would write it without nemf: every layer multiplies its whole concatenated input
// [h, PE(t), z_l, z_g] (the naive network, like PyTorch and ONNX Runtime run it), then LayerNorm and
// ReLU. Same weights (read through nemf's model view of the same .nemf file), one thread.
//   eigen_mlp --model FILE --name NAME [--smoke] [--runs N]
#include <cmath>

#include <Eigen/Dense>

#include "bench_common.hpp"

namespace {

using Mat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic>;  // column-major: one column per frame
using RowMap = Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>;
using VecMap = Eigen::Map<const Eigen::VectorXf>;

struct eigen_decoder {
    const nemf::model& m;
    const std::vector<float>& z_l;
    const std::vector<float>& z_g;
    Mat x[nemf::blob_layout::max_layers], h, local, global;

    eigen_decoder(const nemf::model& mm, const std::vector<float>& zl, const std::vector<float>& zg)
        : m(mm), z_l(zl), z_g(zg) {}

    void run(const float* t, int batch) {
        const nemf::architecture& a = m.arch();
        const int pe_w = static_cast<int>(a.pe_width());
        std::vector<float> pe(pe_w);
        for (std::uint32_t i = 0; i < a.num_layers; ++i) {
            const nemf::layer_info& l = a.layers[i];
            Mat& in = x[i];
            in.resize(l.in_features, batch);
            for (int f = 0; f < batch; ++f) {
                nemf::layers::positional_encoding(t[f], a.pe_bandwidth, pe.data());
                if (l.col_h != nemf::layer_info::no_column) in.col(f).segment(l.col_h, a.hidden) = h.col(f);
                if (l.col_pe != nemf::layer_info::no_column)
                    in.col(f).segment(l.col_pe, pe_w) = Eigen::Map<const Eigen::VectorXf>(pe.data(), pe_w);
                if (l.col_z_l != nemf::layer_info::no_column)
                    in.col(f).segment(l.col_z_l, a.z_l_size) = VecMap(z_l.data(), a.z_l_size);
                if (l.col_z_g != nemf::layer_info::no_column)
                    in.col(f).segment(l.col_z_g, a.z_g_size) = VecMap(z_g.data(), a.z_g_size);
            }
            // The stored layout: one (hidden, in) matrix, or (format v3) the latent columns apart.
            const int lead = static_cast<int>(l.latent_col);
            h.noalias() = RowMap(l.weight, a.hidden, lead) * in.topRows(lead);
            if (l.latent_apart) {
                const int rest = static_cast<int>(l.in_features) - lead;
                h.noalias() += RowMap(static_cast<const float*>(l.latent_weights.data), a.hidden, rest) * in.bottomRows(rest);
            }
            h.colwise() += VecMap(l.bias, a.hidden);
            if (l.layer_norm) {
                for (int f = 0; f < batch; ++f) {
                    auto c = h.col(f);
                    const float mean = c.mean();
                    const float var = (c.array() - mean).square().mean();
                    c = ((c.array() - mean) / std::sqrt(var + a.layer_norm_eps)) * VecMap(l.ln_weight, a.hidden).array() +
                        VecMap(l.ln_bias, a.hidden).array();
                }
            }
            if (l.relu) h = h.cwiseMax(0.0f);
            if (i == a.local_head_layer) {
                local.noalias() = RowMap(m.local_head_weight(), a.local_out, a.hidden) * h;
                local.colwise() += VecMap(m.local_head_bias(), a.local_out);
                if (!a.has_global_head()) return;
            }
        }
        global.noalias() = RowMap(m.global_head_weight(), a.global_out, a.hidden) * h;
        global.colwise() += VecMap(m.global_head_bias(), a.global_out);
    }
};

}  // namespace

int main(int argc, char** argv) {
    Eigen::setNbThreads(1);
    const bool smoke = bench::has_flag(argc, argv, "--smoke");
    const char* path = bench::arg_value(argc, argv, "--model", nullptr);
    const char* name = bench::arg_value(argc, argv, "--name", "model");
    if (!path) return 2;
    bench::loaded_model lm;
    if (!lm.load(path)) return 1;
    const nemf::model& m = lm.m;
    const nemf::architecture& a = m.arch();
    const int runs = std::atoi(bench::arg_value(argc, argv, "--runs", smoke ? "3" : "15"));
    const int frames1 = smoke ? 4 : 32;
    const int batch = 128;
    std::vector<float> z_l(a.z_l_size), z_g(a.z_g_size), t(batch);
    for (std::size_t i = 0; i < z_l.size(); ++i) z_l[i] = std::sin(float(i) * 0.37f);
    for (std::size_t i = 0; i < z_g.size(); ++i) z_g[i] = std::cos(float(i) * 0.21f);
    for (int i = 0; i < batch; ++i) t[i] = nemf::frame_to_t(m, i);
    const bench::frame_work w = bench::work_of(m, a.has_global_head());
    eigen_decoder d(m, z_l, z_g);

    // Check once against nemf on the same frame, so that the baseline is known to compute the same thing.
    {
        std::vector<float> mem(nemf::binding_size_bytes(m) / 4), local(a.local_out), glob(a.global_out);
        std::vector<unsigned char> ws(nemf::workspace_size_bytes(m));
        nemf::latent_binding b;
        nemf::bind(m, z_l.data(), z_l.size(), z_g.data(), z_g.size(), mem.data(), mem.size() * 4, b);
        nemf::decode_job job;
        job.bindings = &b;
        job.t = &t[5];
        job.count = 1;
        job.workspace = ws.data();
        job.workspace_bytes = ws.size();
        job.outputs.local_head = local.data();
        job.outputs.global_head = a.has_global_head() ? glob.data() : nullptr;
        job.run();
        d.run(&t[5], 1);
        double err = 0;
        for (std::uint32_t k = 0; k < a.local_out; ++k) err = std::max(err, double(std::fabs(local[k] - d.local(k, 0))));
        std::fprintf(stderr, "eigen %s: max |local head - nemf| = %.3g\n", name, err);
    }
    for (int bsz : {1, batch}) {
        const int frames = bsz == 1 ? frames1 : batch;
        auto body = [&] {
            if (bsz == 1)
                for (int i = 0; i < frames; ++i) d.run(&t[i], 1);
            else
                d.run(t.data(), batch);
        };
        body();
        std::vector<double> per_frame;
        for (int r = 0; r < runs; ++r) {
            const auto t0 = bench::clock::now();
            body();
            per_frame.push_back(bench::ms_since(t0) / frames);
        }
        const bench::stats s = bench::summarize(per_frame);
        std::printf("%s\n", bench::json_record("eigen", name, "heads", bsz, s, w.naive_bytes, w.naive_flops).c_str());
        std::fprintf(stderr, "eigen %s: batch %d %.4f ms/frame\n", name, bsz, s.median);
    }
    return 0;
}
