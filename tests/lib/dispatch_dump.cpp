// Writes the bits of every kernel call (seeded inputs, every size class, storage type and tail) and of
// whole decodes of the given models to one file, so that builds with different flags can be compared
// byte for byte (tests/lib/dispatch_tests.cmake). Built once per compile-time backend and once with
// baseline x86-64 flags (run-time dispatch), each as its own program: separate programs, because the
// non-kernel inline functions of nemf would otherwise be shared between translation units built with
// different flags.
//   dispatch_dump OUT [--force scalar|avx2|avx512|avx512_vnni] [MODEL.nemf ...]
// Exit 0 on success, 77 when --force names a backend this CPU or build cannot run, 1 on error.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "nemf/fixed_point.hpp"
#include "nemf/kernels.hpp"
#include "nemf/nemf.hpp"

namespace k = nemf::kernels;

namespace {

std::vector<unsigned char> out;

template <class T>
void put(const T* p, std::size_t n) {
    const auto* b = reinterpret_cast<const unsigned char*>(p);
    out.insert(out.end(), b, b + n * sizeof(T));
}
template <class T>
void put(const std::vector<T>& v) {
    put(v.data(), v.size());
}

std::uint32_t rng_state = 12345;
std::uint32_t next_u32() {
    rng_state = rng_state * 1664525u + 1013904223u;
    return rng_state;
}
float next_float() { return float(next_u32() >> 8) / float(1u << 24) * 2.0f - 1.0f; }
std::vector<float> floats(std::size_t n, bool non_negative = false) {
    std::vector<float> v(n);
    for (auto& x : v) x = non_negative ? std::fabs(next_float()) : next_float();
    return v;
}

// A weight matrix of each storage type with `rows` x `cols` (stride cols + pad), and its view.
struct weights {
    std::vector<float> f;
    std::vector<std::uint16_t> h;
    std::vector<std::int8_t> i8;
    std::vector<std::int16_t> i16;
    std::vector<float> scales;
    nemf::weight_view view(nemf::dtype t) const {
        nemf::weight_view w;
        w.type = t;
        w.rows = rows;
        w.cols = cols;
        w.stride = stride;
        switch (t) {
            case nemf::dtype::f32: w.data = f.data(); break;
            case nemf::dtype::f16:
            case nemf::dtype::bf16: w.data = h.data(); break;
            case nemf::dtype::i8: w.data = i8.data(), w.scales = scales.data(); break;
            case nemf::dtype::i16: w.data = i16.data(), w.scales = scales.data(); break;
        }
        return w;
    }
    std::uint32_t rows = 0, cols = 0;
    std::size_t stride = 0;
};
weights make_weights(std::uint32_t rows, std::uint32_t cols, bool bf16) {
    weights w;
    w.rows = rows, w.cols = cols, w.stride = cols + 3;
    const std::size_t n = rows * w.stride;
    w.f = floats(n);
    w.h.resize(n), w.i8.resize(n), w.i16.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
        std::uint32_t b;
        std::memcpy(&b, &w.f[i], 4);
        // bf16: the top half; f16: a finite half with a random mantissa and a small exponent.
        w.h[i] = bf16 ? std::uint16_t(b >> 16) : std::uint16_t((next_u32() & 0x83FFu) | 0x3400u);
        w.i8[i] = std::int8_t(int(next_u32() % 255) - 127);
        w.i16[i] = std::int16_t(int(next_u32() % 65535) - 32767);
    }
    w.scales = floats(rows, true);
    return w;
}

const std::uint32_t kSizes[] = {1, 3, 8, 15, 16, 17, 31, 33, 64, 65, 100, 257};
const std::uint32_t kRows[] = {1, 3, 5, 8, 13};

void kernel_battery() {
    for (std::uint32_t n : kSizes) {
        const std::vector<float> a = floats(n + 1), b = floats(n + 1);
        const float d = k::dot(a.data() + 1, b.data(), n);
        put(&d, 1);
        // Fused bias + LayerNorm + ReLU, every combination.
        for (int mode = 0; mode < 4; ++mode) {
            std::vector<float> x = floats(n);
            const std::vector<float> bias = floats(n), gamma = floats(n), beta = floats(n);
            k::bias_layer_norm_relu(x.data(), n, mode & 1 ? bias.data() : nullptr, mode & 2 ? gamma.data() : nullptr,
                                    beta.data(), 1e-5f, mode != 1);
            put(x);
        }
        for (std::size_t lanes : {std::size_t{16}, std::size_t{48}, std::size_t{128}}) {
            std::vector<float> xt = floats(n * lanes);
            const std::vector<float> gamma = floats(n), beta = floats(n);
            k::layer_norm_relu_t(xt.data(), lanes, n, lanes, gamma.data(), beta.data(), 1e-5f, true);
            put(xt);
        }
        for (std::uint32_t rows : kRows) {
            for (bool bf16 : {false, true}) {
                const weights w = make_weights(rows, n, bf16);
                for (nemf::dtype t :
                     {nemf::dtype::f32, nemf::dtype::f16, nemf::dtype::bf16, nemf::dtype::i8, nemf::dtype::i16}) {
                    if ((t == nemf::dtype::bf16) != bf16 && (t == nemf::dtype::f16 || t == nemf::dtype::bf16)) continue;
                    if (bf16 && t != nemf::dtype::bf16) continue;
                    const nemf::weight_view v = w.view(t);
                    const std::vector<float> x = floats(n);
                    std::vector<float> y = floats(rows);
                    k::gemv_accumulate(v, x.data(), y.data());
                    put(y);
                    std::vector<float> xg = floats(n), yg = floats(rows);
                    k::gemv_t_accumulate(v, yg.data(), xg.data());
                    put(xg);
                    std::vector<float> dq(std::size_t(rows) * (n + 1));
                    k::dequantize(v, dq.data(), n + 1);
                    put(dq);
                    for (std::size_t lanes : {std::size_t{16}, std::size_t{64}, std::size_t{128}}) {
                        const std::vector<float> xt = floats(n * lanes);
                        std::vector<float> yt = floats(rows * lanes);
                        k::gemm_t_accumulate(v, xt.data(), lanes, lanes, yt.data(), lanes);
                        put(yt);
                    }
                    for (std::size_t batch : {std::size_t{3}, std::size_t{16}}) {  // the small passes' kernel
                        const std::vector<float> xb = floats(batch * (n + 1));
                        std::vector<float> yb = floats(batch * (rows + 2));
                        k::gemm_accumulate(v, xb.data(), n + 1, batch, yb.data(), rows + 2);
                        put(yb);
                    }
                }
                if (bf16) continue;
                // Raw f32 rows: gemv, gemm (batch 2 .. 130), gemm_t.
                std::vector<float> y = floats(rows);
                const std::vector<float> x = floats(n);
                k::gemv_accumulate(w.f.data(), w.stride, rows, x.data(), n, y.data());
                put(y);
                for (std::size_t batch : {std::size_t{2}, std::size_t{7}, std::size_t{130}}) {
                    const std::vector<float> xb = floats(batch * (n + 2));
                    std::vector<float> yb = floats(batch * (rows + 1));
                    k::gemm_accumulate(w.f.data(), w.stride, rows, xb.data(), n + 2, n, batch, yb.data(), rows + 1);
                    put(yb);
                    const std::size_t lanes = (batch + 15) / 16 * 16;
                    const std::vector<float> xt = floats(n * lanes);
                    std::vector<float> yt = floats(rows * lanes);
                    k::gemm_t_accumulate(w.f.data(), w.stride, rows, xt.data(), lanes, n, lanes, yt.data(), lanes);
                    put(yt);
                }
                // Exact integer products.
                for (std::size_t frames : {std::size_t{1}, std::size_t{3}}) {
                    std::vector<std::int16_t> xi(frames * n);
                    for (auto& v : xi) v = std::int16_t(int(next_u32() % 65535) - 32767);
                    std::vector<std::int64_t> o(frames * rows, 7);
                    k::dot_i8_i16(w.i8.data(), w.stride, rows, xi.data(), n, n, frames, o.data(), rows, frames == 3);
                    put(o);
                }
                // 8-bit dynamic activations, unsigned and signed.
                for (bool is_signed : {false, true}) {
                    const std::size_t lanes = 32;
                    const std::vector<float> xt = floats(n * lanes, !is_signed);
                    const std::size_t groups = (n + 3) / 4;
                    std::vector<std::uint32_t> xq(groups * lanes);
                    std::vector<float> scale(lanes), yt = floats(rows * lanes);
                    k::quantize_u8_t(xt.data(), lanes, n, lanes, is_signed, xq.data(), lanes, scale.data());
                    put(xq);
                    put(scale);
                    k::gemm_t_accumulate_u8(w.view(nemf::dtype::i8), xq.data(), lanes, scale.data(), is_signed, lanes,
                                            yt.data(), lanes);
                    put(yt);
                }
            }
        }
    }
}

bool decode_model(const char* path) {
    std::FILE* f = std::fopen(path, "rb");
    if (!f) return std::fprintf(stderr, "cannot open %s\n", path), false;
    std::fseek(f, 0, SEEK_END);
    const long size = std::ftell(f);
    std::fseek(f, 0, SEEK_SET);
    std::unique_ptr<std::uint64_t[]> buf(new std::uint64_t[std::size_t(size) / 8 + 8]);
    auto* bytes = reinterpret_cast<unsigned char*>(buf.get());
    const bool read = std::fread(bytes, 1, std::size_t(size), f) == std::size_t(size);
    std::fclose(f);
    if (!read) return false;
    nemf::model m;
    const nemf::result r = nemf::model::create(bytes, std::size_t(size), m);
    if (!r) return std::fprintf(stderr, "%s: %s\n", path, r.message), false;
    const nemf::architecture& a = m.arch();
    std::vector<float> z_l(a.z_l_size), z_g(a.z_g_size);
    for (std::size_t i = 0; i < z_l.size(); ++i) z_l[i] = std::sin(float(i) * 0.37f);
    for (std::size_t i = 0; i < z_g.size(); ++i) z_g[i] = std::cos(float(i) * 0.21f);
    std::vector<float> mem(nemf::binding_size_bytes(m) / 4);
    nemf::latent_binding b;
    if (!nemf::bind(m, z_l.data(), z_l.size(), z_g.data(), z_g.size(), mem.data(), mem.size() * 4, b)) return false;
    const std::size_t batch = 128;
    std::vector<unsigned char> ws(nemf::batch_workspace_size_bytes(m, batch));
    std::vector<float> t(batch), local(batch * a.local_out), glob(batch * a.global_out + 1);
    for (std::size_t i = 0; i < batch; ++i) t[i] = nemf::frame_to_t(m, double(i) + 0.25);
    const bool int8 = !m.mixed_weight_precision() && m.weight_precision() == nemf::dtype::i8;
    for (int mode = 0; mode < (int8 ? 2 : 1); ++mode) {
        nemf::decode_job job;
        job.bindings = &b;
        job.workspace = ws.data();
        job.workspace_bytes = ws.size();
        job.outputs.local_head = local.data();
        job.outputs.global_head = a.has_global_head() ? glob.data() : nullptr;
        if (mode == 1) job.options.activations = nemf::activation_arithmetic::dynamic_int8;
        for (std::size_t count : {std::size_t{1}, batch}) {
            for (std::size_t i = 0; i < (count == 1 ? 8 : 1); ++i) {
                job.t = &t[i];
                job.count = count;
                if (job.run() != nemf::status::ok) return std::fprintf(stderr, "%s: decode failed\n", path), false;
                put(local.data(), count * a.local_out);
                if (a.has_global_head()) put(glob.data(), count * a.global_out);
            }
        }
    }
    if (m.has_fixed_point()) {  // the integer-only decoder (dot_i8_i16 for int8 weights)
        const std::int32_t sz = nemf::fixed::latent_exponent(m);
        std::vector<std::int16_t> zq_l(a.z_l_size), zq_g(a.z_g_size);
        for (std::size_t i = 0; i < z_l.size(); ++i) zq_l[i] = std::int16_t(std::lround(z_l[i] * float(1 << sz)));
        for (std::size_t i = 0; i < z_g.size(); ++i) zq_g[i] = std::int16_t(std::lround(z_g[i] * float(1 << sz)));
        std::vector<std::int32_t> fmem(nemf::fixed::binding_size_bytes(m) / 4), fl(batch * a.local_out),
            fg(batch * a.global_out + 1), tq(batch);
        for (std::size_t i = 0; i < batch; ++i) tq[i] = nemf::fixed::frame_to_t(m, std::int32_t(i));
        nemf::fixed::binding fb;
        if (!nemf::fixed::bind(m, zq_l.data(), zq_l.size(), zq_g.data(), zq_g.size(), fmem.data(), fmem.size() * 4, fb))
            return false;
        std::vector<unsigned char> fws(nemf::fixed::batch_workspace_size_bytes(m, batch));
        nemf::fixed::decode_job job;
        job.bindings = &fb;
        job.t = tq.data();
        job.count = batch;
        job.workspace = fws.data();
        job.workspace_bytes = fws.size();
        job.outputs.local_head = fl.data();
        job.outputs.global_head = a.has_global_head() ? fg.data() : nullptr;
        if (job.run() != nemf::status::ok) return std::fprintf(stderr, "%s: integer decode failed\n", path), false;
        put(fl);
        put(fg);
    }
    return true;
}

}  // namespace

int main(int argc, char** argv) {
    if (argc < 2) {
        std::fprintf(stderr, "usage: dispatch_dump OUT [--force scalar|avx2|avx512|avx512_vnni] [MODEL.nemf ...]\n");
        return 1;
    }
    int i = 2;
    if (argc > 3 && std::strcmp(argv[2], "--force") == 0) {
        const std::string b = argv[3];
        const k::backend_choice c = b == "scalar"        ? k::backend_choice::scalar
                                    : b == "avx2"        ? k::backend_choice::avx2
                                    : b == "avx512"      ? k::backend_choice::avx512
                                    : b == "avx512_vnni" ? k::backend_choice::avx512_vnni
                                                         : k::backend_choice::automatic;
        if (k::force_backend(c) != nemf::status::ok) {
            std::fprintf(stderr, "dispatch_dump: this build or CPU cannot run %s (build: %s)\n", argv[3],
                         k::backend_name);
            return 77;
        }
        i = 4;
    }
    std::fprintf(stderr, "dispatch_dump: backend %s (build %s)\n", k::active_backend(), k::backend_name);
    kernel_battery();
    for (; i < argc; ++i)
        if (!decode_model(argv[i])) return 1;
    std::FILE* f = std::fopen(argv[1], "wb");
    if (!f || std::fwrite(out.data(), 1, out.size(), f) != out.size()) return 1;
    std::fclose(f);
    std::fprintf(stderr, "dispatch_dump: %zu bytes\n", out.size());
    return 0;
}
