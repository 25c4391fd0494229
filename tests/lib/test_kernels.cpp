// Tests of include/nemf/kernels.hpp and of the batched decode of field.hpp: the compile-time selected
// kernels against the portable scalar ones and against double-precision closed forms (odd sizes,
// every tail), and batched decode against single-frame decode: bit-identical for passes of up to 16
// frames (row-major kernels), within float tolerance for larger ones (the feature-major kernels), and
// those bit-identical across pass sizes, thread splits and characters.
// Built with this machine's SIMD (NEMF_NATIVE), with NEMF_FORCE_SCALAR and with baseline x86-64 flags
// (run-time dispatch, tests/lib/dispatch_tests.cmake).
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <thread>
#include <vector>

#include "nemf/nemf.hpp"
#include "test_support.hpp"
#if defined(NEMF_KERNELS_DISPATCH)
#include <cpuid.h>
#endif
#include "decode_support.hpp"

namespace k = nemf::kernels;
using nemf_test::aligned_buffer;

namespace {

std::vector<float> random_floats(std::size_t n, std::uint32_t seed, float scale = 1.0f) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(-scale, scale);
    std::vector<float> v(n);
    for (float& x : v) x = u(rng);
    return v;
}

// Bound on |float dot - exact dot| for n terms: a few n * eps * sum |a_i b_i|.
double dot_bound(const float* a, const float* b, std::uint32_t n) {
    double s = 0;
    for (std::uint32_t i = 0; i < n; ++i) s += std::fabs(double(a[i]) * b[i]);
    return 2.0 * (n + 4) * std::numeric_limits<float>::epsilon() * s + 1e-30;
}

const std::uint32_t kSizes[] = {1, 2, 3, 4, 5, 7, 8, 9, 15, 16, 17, 31, 32, 33, 47, 63, 64, 65, 100, 1038};

}  // namespace

TEST_CASE("the selected backend is reported") {
    MESSAGE("kernel backend: " << std::string(k::backend_name));
#if defined(NEMF_FORCE_SCALAR)
    CHECK(std::strcmp(k::backend_name, "scalar") == 0);
#endif
}

TEST_CASE("force_backend runs the backends this build and this CPU can run and refuses the others") {
    REQUIRE(k::force_backend(k::backend_choice::automatic) == nemf::status::ok);
    const std::string chosen = k::active_backend();
    MESSAGE("active backend: " << chosen);
    const k::backend_choice choices[] = {k::backend_choice::scalar, k::backend_choice::avx2, k::backend_choice::avx512,
                                         k::backend_choice::avx512_vnni};
    const char* names[] = {"scalar", "avx2", "avx512", "avx512_vnni"};
#if defined(NEMF_KERNELS_DISPATCH)
    CHECK(std::strcmp(k::backend_name, "dispatch") == 0);
    // automatic: the best of the three the CPU has (what __builtin_cpu_supports says).
    __builtin_cpu_init();
    unsigned eax = 0, ebx = 0, ecx = 0, edx = 0;  // F16C: CPUID leaf 1, ECX bit 29
    const bool f16c = __get_cpuid(1, &eax, &ebx, &ecx, &edx) != 0 && (ecx & (1u << 29)) != 0;
    const bool avx2 = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") && f16c;
    const bool avx512 = avx2 && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
                        __builtin_cpu_supports("avx512vl") && __builtin_cpu_supports("avx512dq");
    const bool vnni = avx512 && __builtin_cpu_supports("avx512vnni");
    CHECK(chosen == (vnni ? "avx512_vnni" : avx512 ? "avx512" : avx2 ? "avx2" : "scalar"));
    const bool runs[] = {true, avx2, avx512, vnni};
    for (int i = 0; i < 4; ++i) {
        const std::string before = k::active_backend();
        const nemf::status s = k::force_backend(choices[i]);
        CHECK((s == nemf::status::ok) == runs[i]);
        CHECK(std::string(k::active_backend()) == (runs[i] ? names[i] : before));
    }
#else
    CHECK(chosen.compare(0, std::strlen(k::backend_name), k::backend_name) == 0);  // avx512 or avx512_vnni
    for (int i = 0; i < 4; ++i) {
        CHECK((k::force_backend(choices[i]) == nemf::status::ok) == (chosen == names[i]));
        CHECK(std::string(k::active_backend()) == chosen);
    }
#endif
    CHECK(k::force_backend(k::backend_choice::automatic) == nemf::status::ok);
    CHECK(std::string(k::active_backend()) == chosen);
}

TEST_CASE("dot matches the double-precision sum for every size and tail") {
    for (std::uint32_t n : kSizes) {
        // Odd offsets: the kernels must not assume alignment.
        std::vector<float> a = random_floats(n + 3, n), b = random_floats(n + 3, n + 100);
        const float* pa = a.data() + 1;
        const float* pb = b.data() + 3;
        double exact = 0;
        for (std::uint32_t i = 0; i < n; ++i) exact += double(pa[i]) * pb[i];
        CHECK(std::fabs(k::dot(pa, pb, n) - exact) <= dot_bound(pa, pb, n));
        CHECK(std::fabs(nemf::layers::dot(pa, pb, n) - exact) <= dot_bound(pa, pb, n));
    }
}

TEST_CASE("exact int8 x int16 products: every size, tail, block shape and the extreme values") {
    // Extremes (-128 x -32768 in every column) are where an int32 lane would overflow without the
    // widening every 256 products; 4100 and 8200 columns cross that flush.
    std::mt19937 rng(7);
    std::uniform_int_distribution<int> wd(-128, 127), xd(-32768, 32767);
    for (std::uint32_t n : {1u, 7u, 8u, 15u, 16u, 17u, 31u, 32u, 33u, 64u, 100u, 256u, 1038u, 4100u, 8200u}) {
        for (bool extreme : {false, true}) {
            CAPTURE(n);
            CAPTURE(extreme);
            const std::uint32_t rows = 11, stride = n + 5;
            const std::size_t frames = 7, ldx = n + 3;
            std::vector<std::int8_t> w(std::size_t{rows} * stride + 1);
            std::vector<std::int16_t> x(frames * ldx + 1);
            for (auto& v : w) v = static_cast<std::int8_t>(extreme ? -128 : wd(rng));
            for (auto& v : x) v = static_cast<std::int16_t>(extreme ? -32768 : xd(rng));
            // Odd offsets: the kernel must not assume alignment.
            const std::int8_t* pw = w.data() + 1;
            const std::int16_t* px = x.data() + 1;
            std::vector<std::int64_t> out(frames * rows, -1);
            k::dot_i8_i16(pw, stride, rows, px, ldx, n, frames, out.data(), rows);
            std::size_t bad = 0;
            for (std::size_t f = 0; f < frames; ++f)
                for (std::uint32_t r = 0; r < rows; ++r) {
                    std::int64_t exact = 0;
                    for (std::uint32_t c = 0; c < n; ++c) exact += std::int64_t{pw[std::size_t{r} * stride + c]} * px[f * ldx + c];
                    bad += out[f * rows + r] != exact;
                }
            CHECK(bad == 0);
        }
    }
}

namespace {
// The documented quantization of kernels::quantize_u8_t, one lane at a time (the test's reference).
void reference_quantize(const std::vector<float>& xt, std::size_t ldx, std::uint32_t rows, std::size_t f, bool is_signed,
                        std::vector<std::uint8_t>& q, float& scale) {
    const float qmax = is_signed ? 127.0f : 255.0f, offset = is_signed ? 128.5f : 0.5f;
    float m = 0.0f;
    for (std::uint32_t c = 0; c < rows; ++c) m = std::max(m, is_signed ? std::fabs(xt[c * ldx + f]) : xt[c * ldx + f]);
    scale = m / qmax;
    const float inv = m > 0.0f ? qmax / m : 0.0f;
    q.assign(rows, 0);
    for (std::uint32_t c = 0; c < rows; ++c) {
        const float v = std::fma(xt[c * ldx + f], inv, offset);
        q[c] = static_cast<std::uint8_t>(v < 0.0f ? 0.0f : (v >= 255.0f ? 255.0f : std::trunc(v)));
    }
}
}  // namespace

TEST_CASE("8-bit activations: quantize_u8_t follows its definition, gemm_t_accumulate_u8 sums exactly") {
    std::mt19937 rng(11);
    std::uniform_int_distribution<int> wd(-128, 127);
    for (std::uint32_t n : {1u, 2u, 3u, 4u, 5u, 14u, 63u, 256u, 271u, 8192u}) {
        for (std::size_t lanes : {16u, 32u, 48u, 128u}) {
            for (int mode = 0; mode < 3; ++mode) {  // 0 unsigned, 1 signed, 2 extremes (unsigned)
                if (n == 8192u && lanes > 16) continue;
                const bool is_signed = mode == 1;
                CAPTURE(n);
                CAPTURE(lanes);
                CAPTURE(mode);
                const std::size_t ldx = lanes + 16, ldq = lanes + 16, ldy = lanes + 16;
                const std::uint32_t rows = 9, stride = n + 3;
                std::vector<float> xt(std::size_t{n} * ldx);
                std::uniform_real_distribution<float> xd(is_signed ? -2.0f : 0.0f, 3.0f);
                for (std::size_t i = 0; i < xt.size(); ++i) xt[i] = mode == 2 ? 5.0f : xd(rng);
                for (std::size_t f = 0; f < lanes; f += 7)  // some lanes all zero
                    if (f % 3 == 2)
                        for (std::uint32_t c = 0; c < n; ++c) xt[c * ldx + f] = 0.0f;
                std::vector<std::int8_t> w(std::size_t{rows} * stride + 1);
                for (auto& v : w) v = static_cast<std::int8_t>(mode == 2 ? -128 : wd(rng));
                const std::int8_t* pw = w.data() + 1;  // odd offset: no alignment assumed
                std::vector<float> ws(rows);
                for (std::uint32_t r = 0; r < rows; ++r) ws[r] = 0.001f * float(r + 1);
                nemf::weight_view view;
                view.type = nemf::dtype::i8;
                view.data = pw;
                view.rows = rows;
                view.cols = n;
                view.stride = stride;
                view.scales = ws.data();

                const std::size_t groups = (n + 3) / 4;
                std::vector<std::uint32_t> xq(groups * ldq, 0xDEADBEEFu);
                std::vector<float> scale(lanes, -1.0f);
                k::quantize_u8_t(xt.data(), ldx, n, lanes, is_signed, xq.data(), ldq, scale.data());
                std::vector<float> y(std::size_t{rows} * ldy), y0;
                for (std::size_t i = 0; i < y.size(); ++i) y[i] = 0.25f * float(i % 5);
                y0 = y;
                k::gemm_t_accumulate_u8(view, xq.data(), ldq, scale.data(), is_signed, lanes, y.data(), ldy);

                std::size_t bad_q = 0, bad_scale = 0, bad_y = 0;
                std::vector<std::uint8_t> q;
                for (std::size_t f = 0; f < lanes; ++f) {
                    float s = 0;
                    reference_quantize(xt, ldx, n, f, is_signed, q, s);
                    bad_scale += scale[f] != s;
                    for (std::uint32_t c = 0; c < n; ++c) bad_q += ((xq[(c / 4) * ldq + f] >> (8 * (c % 4))) & 0xFFu) != q[c];
                    for (std::uint32_t c = n; c < groups * 4; ++c) bad_q += ((xq[(c / 4) * ldq + f] >> (8 * (c % 4))) & 0xFFu) != 0;
                    for (std::uint32_t r = 0; r < rows; ++r) {
                        std::int64_t acc = 0;
                        for (std::uint32_t c = 0; c < n; ++c)
                            acc += std::int64_t{pw[std::size_t{r} * stride + c]} * (std::int64_t{q[c]} - (is_signed ? 128 : 0));
                        // The one float step: y + float(acc) * (ws[r] * scale[f]), fused or not.
                        const double expect = double(y0[r * ldy + f]) + double(float(acc)) * double(ws[r] * s);
                        const double tol = 1e-6 * (std::fabs(expect) + std::fabs(double(float(acc)) * double(ws[r] * s))) + 1e-30;
                        bad_y += !(std::fabs(double(y[r * ldy + f]) - expect) <= tol);
                    }
                }
                CHECK(bad_scale == 0);
                CHECK(bad_q == 0);
                CHECK(bad_y == 0);
            }
        }
    }
}

TEST_CASE("8-bit activations: a lane with NaN or infinity gets a NaN scale, the other lanes are unaffected") {
    const std::uint32_t n = 10;
    const std::size_t lanes = 32, ld = 32;
    std::vector<float> xt(n * ld, 1.0f);
    xt[3 * ld + 5] = std::numeric_limits<float>::quiet_NaN();
    xt[7 * ld + 20] = std::numeric_limits<float>::infinity();
    std::vector<std::uint32_t> xq(3 * ld);
    std::vector<float> scale(lanes);
    for (bool is_signed : {false, true}) {
        k::quantize_u8_t(xt.data(), ld, n, lanes, is_signed, xq.data(), ld, scale.data());
        CHECK(std::isnan(scale[5]));
        CHECK(std::isnan(scale[20]));
        CHECK(scale[0] == (is_signed ? 1.0f / 127.0f : 1.0f / 255.0f));
        CHECK(xq[0] == 0xFFFFFFFFu);  // 1.0 is the lane maximum: byte 255 signed or unsigned
    }
}

// The scalar backend runs these through the same public calls in test_kernels_scalar (NEMF_FORCE_SCALAR).
TEST_CASE("gemv and gemm accumulate W x into y: closed form, batch == single") {
    for (std::uint32_t rows : {1u, 3u, 4u, 5u, 8u, 9u, 13u, 32u}) {
        for (std::uint32_t n : kSizes) {
            for (std::size_t batch : {std::size_t{1}, std::size_t{2}, std::size_t{5}, std::size_t{6}, std::size_t{7},
                                      std::size_t{13}}) {
                const std::size_t stride = n + 5;  // a sub-block of wider rows, as in the model
                const std::size_t ldx = n + 2, ldy = rows + 3;
                const std::vector<float> w = random_floats(rows * stride, rows * 7 + n);
                const std::vector<float> x = random_floats(batch * ldx, n * 3 + static_cast<std::uint32_t>(batch));
                const std::vector<float> y0 = random_floats(batch * ldy, 11);
                std::vector<float> y = y0, y_single = y0;
                k::gemm_accumulate(w.data() + 2, stride, rows, x.data(), ldx, n, batch, y.data(), ldy);
                for (std::size_t f = 0; f < batch; ++f)
                    k::gemv_accumulate(w.data() + 2, stride, rows, x.data() + f * ldx, n, y_single.data() + f * ldy);
                bool same = true, close = true, untouched = true;
                for (std::size_t f = 0; f < batch; ++f) {
                    for (std::uint32_t o = 0; o < rows; ++o) {
                        const float* wr = w.data() + 2 + o * stride;
                        const float* xf = x.data() + f * ldx;
                        double exact = y0[f * ldy + o];
                        for (std::uint32_t i = 0; i < n; ++i) exact += double(wr[i]) * xf[i];
                        const double bound = dot_bound(wr, xf, n) + 2 * std::numeric_limits<float>::epsilon() *
                                                                          (std::fabs(exact) + std::fabs(y0[f * ldy + o]));
                        const std::size_t idx = f * ldy + o;
                        same = same && y[idx] == y_single[idx];
                        close = close && std::fabs(y[idx] - exact) <= bound;
                    }
                    for (std::size_t o = rows; o < ldy; ++o) untouched = untouched && y[f * ldy + o] == y0[f * ldy + o];
                }
                INFO("rows " << rows << " n " << n << " batch " << batch);
                CHECK(same);
                CHECK(close);
                CHECK(untouched);
            }
        }
    }
}

TEST_CASE("feature-major gemm_t and LayerNorm_t: closed form, independent lanes") {
    for (std::uint32_t rows : {1u, 5u, 6u, 7u, 13u, 32u}) {
        for (std::uint32_t n : {1u, 3u, 14u, 17u, 64u, 1038u}) {
            for (std::size_t lanes : {std::size_t{1}, std::size_t{5}, std::size_t{16}, std::size_t{37}, std::size_t{128}}) {
                const std::size_t ld = nemf::round_up(lanes, k::lane_multiple) + 16;
                const std::size_t stride = n + 3;
                const std::vector<float> w = random_floats(rows * stride, rows + 7 * n);
                const std::vector<float> xt = random_floats(n * ld, n + 5 * static_cast<std::uint32_t>(lanes));
                const std::vector<float> y0 = random_floats(rows * ld, 17);
                std::vector<float> y = y0, y_one(rows * ld);
                k::gemm_t_accumulate(w.data() + 1, stride, rows, xt.data(), ld, n, lanes, y.data(), ld);
                bool close = true, padding_only = true;
                for (std::uint32_t o = 0; o < rows; ++o)
                    for (std::size_t f = 0; f < lanes; ++f) {
                        double exact = y0[o * ld + f], mag = std::fabs(exact);
                        for (std::uint32_t i = 0; i < n; ++i) {
                            exact += double(w[1 + o * stride + i]) * xt[i * ld + f];
                            mag += std::fabs(double(w[1 + o * stride + i]) * xt[i * ld + f]);
                        }
                        const double bound = 2.0 * (n + 4) * std::numeric_limits<float>::epsilon() * mag;
                        close = close && std::fabs(y[o * ld + f] - exact) <= bound;
                    }
                // Nothing beyond the padded lanes is written.
                const std::size_t padded = nemf::round_up(lanes, k::lane_multiple);
                for (std::uint32_t o = 0; o < rows; ++o)
                    for (std::size_t f = padded; f < ld; ++f) padding_only = padding_only && y[o * ld + f] == y0[o * ld + f];
                INFO("rows " << rows << " n " << n << " lanes " << lanes);
                CHECK(close);
                CHECK(padding_only);
            }
        }
    }
    // LayerNorm over features of each lane.
    for (std::uint32_t n : {1u, 2u, 7u, 32u, 1024u}) {
        const std::size_t lanes = 37, ld = 48;
        const std::vector<float> x0 = random_floats(n * ld, n, 3.0f), g = random_floats(n, n + 2, 2.0f),
                                 b = random_floats(n, n + 3);
        for (bool relu : {false, true}) {
            std::vector<float> x = x0;
            k::layer_norm_relu_t(x.data(), ld, n, lanes, g.data(), b.data(), 1e-5f, relu);
            bool ok = true;
            for (std::size_t f = 0; f < lanes; ++f) {
                double mean = 0, var = 0;
                for (std::uint32_t o = 0; o < n; ++o) mean += x0[o * ld + f];
                mean /= n;
                for (std::uint32_t o = 0; o < n; ++o) var += (x0[o * ld + f] - mean) * (x0[o * ld + f] - mean);
                var /= n;
                for (std::uint32_t o = 0; o < n; ++o) {
                    double e = (x0[o * ld + f] - mean) / std::sqrt(var + 1e-5) * g[o] + b[o];
                    if (relu) e = std::max(e, 0.0);
                    ok = ok && std::fabs(x[o * ld + f] - e) <= 2e-5 * (1.0 + std::fabs(e));
                }
            }
            INFO("n " << n << " relu " << relu);
            CHECK(ok);
        }
    }
}

// ---- Storage precisions (precision.hpp): weight_view kernels ---------------------------------------

namespace {
// A random rows x stride matrix stored in `type` (values of a few units, f16 subnormals included), with
// positive per-row scales for int8 / int16.
struct stored_matrix {
    nemf::dtype type;
    std::vector<unsigned char> bytes;
    std::vector<float> scales;
    std::uint32_t rows, stride;
    stored_matrix(nemf::dtype t, std::uint32_t r, std::uint32_t s, std::uint32_t seed)
        : type(t), bytes(std::size_t{r} * s * nemf::dtype_size(t) + 64), rows(r), stride(s) {
        std::mt19937 rng(seed);
        std::uniform_real_distribution<float> u(-1.0f, 1.0f);
        std::uniform_int_distribution<int> i8(-128, 127), i16(-32768, 32767);
        for (std::size_t i = 0; i < std::size_t{r} * s; ++i) {
            unsigned char* p = bytes.data() + i * nemf::dtype_size(t);
            if (t == nemf::dtype::f32) {
                const float v = u(rng) * 2.0f;
                std::memcpy(p, &v, 4);
            } else if (t == nemf::dtype::f16) {
                // sign, exponent 0..16 (0 = subnormal), any mantissa: |v| < 2
                const std::uint16_t h = static_cast<std::uint16_t>(((rng() & 1u) << 15) | ((rng() % 17u) << 10) | (rng() & 0x3FFu));
                std::memcpy(p, &h, 2);
            } else if (t == nemf::dtype::bf16) {
                const float v = u(rng) * 2.0f;
                std::uint32_t bits;
                std::memcpy(&bits, &v, 4);
                const std::uint16_t h = static_cast<std::uint16_t>(bits >> 16);
                std::memcpy(p, &h, 2);
            } else if (t == nemf::dtype::i8) {
                *reinterpret_cast<std::int8_t*>(p) = static_cast<std::int8_t>(i8(rng));
            } else {
                const std::int16_t v = static_cast<std::int16_t>(i16(rng));
                std::memcpy(p, &v, 2);
            }
        }
        if (nemf::dtype_has_scales(t)) {
            const float q = t == nemf::dtype::i8 ? 127.0f : 32767.0f;
            for (std::uint32_t k = 0; k < r; ++k) scales.push_back((0.5f + std::fabs(u(rng))) / q);
        }
    }
    // A view of columns [c0, c0 + n) of all rows; data starts at an odd element offset `skew`.
    nemf::weight_view view(std::uint32_t c0, std::uint32_t n) const {
        nemf::weight_view v;
        v.type = type;
        v.data = bytes.data();
        v.scales = scales.empty() ? nullptr : scales.data();
        v.rows = rows;
        v.cols = stride;
        v.stride = stride;
        return v.columns(c0, n);
    }
};

const nemf::dtype kTypes[] = {nemf::dtype::f32, nemf::dtype::f16, nemf::dtype::bf16, nemf::dtype::i8, nemf::dtype::i16};
}  // namespace

TEST_CASE("f16 and bf16 convert exactly: every finite f16, the bf16 bit rule, SIMD == scalar") {
    // Every finite f16 bit pattern against the closed form (-1)^s (e == 0 ? m 2^-24 : (1024 + m) 2^(e - 25)).
    std::vector<std::uint16_t> all;
    for (std::uint32_t h = 0; h < 65536; ++h)
        if (nemf::is_finite_f16(static_cast<std::uint16_t>(h))) all.push_back(static_cast<std::uint16_t>(h));
    CHECK(all.size() == 63488u);
    bool scalar_ok = true, kernel_ok = true;
    std::vector<float> out(all.size() + 1, -7.0f);
    nemf::weight_view v;
    v.type = nemf::dtype::f16;
    v.data = all.data();
    v.rows = 1;
    v.cols = static_cast<std::uint32_t>(all.size());
    v.stride = all.size();
    k::dequantize(v, out.data(), out.size());
    for (std::size_t i = 0; i < all.size(); ++i) {
        const std::uint32_t h = all[i], e = (h >> 10) & 0x1F, m = h & 0x3FF;
        const double mag = e == 0 ? std::ldexp(double(m), -24) : std::ldexp(double(1024 + m), int(e) - 25);
        const double expect = (h & 0x8000) ? -mag : mag;
        const float f = nemf::to_float(nemf::f16_t{all[i]});
        scalar_ok = scalar_ok && double(f) == expect && std::signbit(f) == bool(h & 0x8000);
        kernel_ok = kernel_ok && std::memcmp(&out[i], &f, 4) == 0;
    }
    CHECK(scalar_ok);
    CHECK(kernel_ok);
    CHECK(out[all.size()] == -7.0f);  // nothing written past the row
    CHECK(nemf::to_float(nemf::f16_t{0x3C00}) == 1.0f);
    CHECK(nemf::to_float(nemf::f16_t{0x7BFF}) == 65504.0f);
    CHECK(std::isinf(nemf::to_float(nemf::f16_t{0x7C00})));
    CHECK_FALSE(nemf::is_finite_f16(0xFC00));
    CHECK(nemf::to_float(nemf::bf16_t{0x3F80}) == 1.0f);
    CHECK(nemf::to_float(nemf::bf16_t{0xC040}) == -3.0f);
    CHECK_FALSE(nemf::is_finite_bf16(0x7F80));
    CHECK(nemf::is_finite_bf16(0x7F7F));
}

TEST_CASE("weight views of every precision: dequantize, gemv, gemm, gemv_t and gemm_t against double sums") {
    for (nemf::dtype type : kTypes) {
        for (std::uint32_t rows : {1u, 3u, 8u, 13u}) {
            for (std::uint32_t n : {1u, 5u, 15u, 16u, 17u, 33u, 100u, 1038u}) {
                const std::uint32_t c0 = 3, stride = n + 7;
                const stored_matrix sm(type, rows, stride, rows * 131 + n);
                const nemf::weight_view w = sm.view(c0, n);
                INFO("dtype " << nemf::dtype_name(type) << " rows " << rows << " n " << n);
                // dequantize == at(), exactly, and nothing outside the block is written.
                std::vector<float> deq(std::size_t{rows} * (n + 1), 99.0f);
                k::dequantize(w, deq.data(), n + 1);
                bool exact = true, untouched = true;
                for (std::uint32_t r = 0; r < rows; ++r) {
                    for (std::uint32_t c = 0; c < n; ++c) exact = exact && deq[r * (n + 1) + c] == w.at(r, c);
                    untouched = untouched && deq[r * (n + 1) + n] == 99.0f;
                }
                CHECK(exact);
                CHECK(untouched);
                // Exact values in double: q * scale (int) or the stored float.
                auto exact_w = [&](std::uint32_t r, std::uint32_t c) {
                    return sm.scales.empty() ? double(w.at(r, c))
                                             : std::nearbyint(double(w.at(r, c)) / sm.scales[r]) * double(sm.scales[r]);
                };
                const std::vector<float> x = random_floats(n, n + 5), y0 = random_floats(rows, rows + 9);
                std::vector<float> y = y0;
                k::gemv_accumulate(w, x.data(), y.data());
                bool gemv_ok = true;
                for (std::uint32_t r = 0; r < rows; ++r) {
                    double e = y0[r], mag = std::fabs(y0[r]);
                    for (std::uint32_t c = 0; c < n; ++c) e += exact_w(r, c) * x[c], mag += std::fabs(exact_w(r, c) * x[c]);
                    gemv_ok = gemv_ok && std::fabs(y[r] - e) <= 2.0 * (n + 6) * std::numeric_limits<float>::epsilon() * mag;
                }
                CHECK(gemv_ok);
                // Batched row-major over the view: frame by frame the bits of gemv_accumulate (every
                // batch 1..16, so every register block of frames and every rest block), nothing else written.
                for (std::size_t batch = 1; batch <= 16; ++batch) {
                    const std::size_t ldx = n + 3, ldy = rows + 2;
                    const std::vector<float> xb = random_floats(batch * ldx, n * 7 + std::uint32_t(batch));
                    const std::vector<float> yb0 = random_floats(batch * ldy, rows + std::uint32_t(batch));
                    std::vector<float> yb = yb0, ys = yb0;
                    k::gemm_accumulate(w, xb.data(), ldx, batch, yb.data(), ldy);
                    for (std::size_t f = 0; f < batch; ++f) k::gemv_accumulate(w, xb.data() + f * ldx, ys.data() + f * ldy);
                    INFO("batch " << batch);
                    CHECK(std::memcmp(yb.data(), ys.data(), yb.size() * sizeof(float)) == 0);
                    bool rest_untouched = true;
                    for (std::size_t f = 0; f < batch; ++f)
                        for (std::size_t o = rows; o < ldy; ++o) rest_untouched = rest_untouched && yb[f * ldy + o] == yb0[f * ldy + o];
                    CHECK(rest_untouched);
                }
                // x += W^T y
                const std::vector<float> yy = random_floats(rows, rows * 3 + 1), x0 = random_floats(n, 77);
                std::vector<float> xt = x0;
                k::gemv_t_accumulate(w, yy.data(), xt.data());
                bool gemv_t_ok = true;
                for (std::uint32_t c = 0; c < n; ++c) {
                    double e = x0[c], mag = std::fabs(x0[c]);
                    for (std::uint32_t r = 0; r < rows; ++r) e += exact_w(r, c) * yy[r], mag += std::fabs(exact_w(r, c) * yy[r]);
                    gemv_t_ok = gemv_t_ok && std::fabs(xt[c] - e) <= 2.0 * (rows + 6) * std::numeric_limits<float>::epsilon() * mag;
                }
                CHECK(gemv_t_ok);
                // Feature-major batched: every lane against its own double sum.
                for (std::size_t lanes : {std::size_t{16}, std::size_t{48}}) {
                    const std::size_t ld = lanes + 16;
                    const std::vector<float> xs = random_floats(n * ld, n + 1000), ys0 = random_floats(rows * ld, 3);
                    std::vector<float> ys = ys0;
                    k::gemm_t_accumulate(w, xs.data(), ld, lanes, ys.data(), ld);
                    bool gemm_ok = true;
                    for (std::uint32_t r = 0; r < rows; ++r)
                        for (std::size_t f = 0; f < lanes; ++f) {
                            double e = ys0[r * ld + f], mag = std::fabs(ys0[r * ld + f]);
                            for (std::uint32_t c = 0; c < n; ++c)
                                e += double(w.at(r, c)) * xs[c * ld + f], mag += std::fabs(double(w.at(r, c)) * xs[c * ld + f]);
                            gemm_ok = gemm_ok && std::fabs(ys[r * ld + f] - e) <= 2.0 * (n + 6) * std::numeric_limits<float>::epsilon() * mag;
                        }
                    CHECK(gemm_ok);
                }
                // f32 views run the f32 kernels: bit-identical to the pointer interface.
                if (type == nemf::dtype::f32) {
                    std::vector<float> yp = y0;
                    k::gemv_accumulate(static_cast<const float*>(w.data), w.stride, rows, x.data(), n, yp.data());
                    CHECK(std::memcmp(yp.data(), y.data(), rows * sizeof(float)) == 0);
                }
            }
        }
    }
}

TEST_CASE("fused bias + LayerNorm + ReLU matches the closed form; NaN passes through") {
    for (std::uint32_t n : kSizes) {
        const std::vector<float> x0 = random_floats(n, n, 3.0f), bias = random_floats(n, n + 1),
                                 g = random_floats(n, n + 2, 2.0f), b = random_floats(n, n + 3);
        for (int mode = 0; mode < 4; ++mode) {
            const bool use_bias = mode & 1, relu = mode & 2;
            std::vector<float> y = x0;
            k::bias_layer_norm_relu(y.data(), n, use_bias ? bias.data() : nullptr, g.data(), b.data(), 1e-5f, relu);
            std::vector<double> v(n);
            double mean = 0, var = 0;
            for (std::uint32_t i = 0; i < n; ++i) mean += v[i] = double(x0[i]) + (use_bias ? bias[i] : 0.0f);
            mean /= n;
            for (double e : v) var += (e - mean) * (e - mean);
            var /= n;
            bool ok = true;
            for (std::uint32_t i = 0; i < n; ++i) {
                double e = (v[i] - mean) / std::sqrt(var + 1e-5) * g[i] + b[i];
                if (relu) e = std::max(e, 0.0);
                ok = ok && std::fabs(y[i] - e) <= 1e-5 * (1.0 + std::fabs(e));
            }
            INFO("n " << n << " mode " << mode);
            CHECK(ok);
        }
        // ReLU alone (no LayerNorm): exact, NaN kept, -0 kept as in the scalar rule x < 0 ? 0 : x.
        std::vector<float> r = x0;
        r[0] = std::numeric_limits<float>::quiet_NaN();
        k::bias_layer_norm_relu(r.data(), n, nullptr, nullptr, nullptr, 0.0f, true);
        CHECK(std::isnan(r[0]));
        bool exact = true;
        for (std::uint32_t i = 1; i < n; ++i) exact = exact && r[i] == (x0[i] < 0.0f ? 0.0f : x0[i]);
        CHECK(exact);
    }
}

namespace {
struct small_model {
    aligned_buffer bytes;
    nemf::model m;
    explicit small_model(const char* fixture = "small_v1.nemf") {
        REQUIRE(nemf_test::read_file(nemf_test::fixture_path(fixture), bytes));
        REQUIRE(nemf::model::create(bytes.data(), bytes.size(), m).ok());
    }
};

struct bound_clip {
    std::vector<float> mem;
    nemf::latent_binding b;
    bound_clip(const nemf::model& m, std::uint32_t seed) : mem(nemf::binding_size_bytes(m) / sizeof(float)) {
        const auto& a = m.arch();
        const std::vector<float> zl = random_floats(a.z_l_size, seed), zg = random_floats(a.z_g_size, seed + 1);
        REQUIRE(nemf::bind(m, zl.data(), zl.size(), zg.data(), zg.size(), mem.data(), mem.size() * 4, b).ok());
    }
};

struct frame_arrays {
    std::vector<float> local, global;
    std::vector<glm::mat3> rots, locals, root;
    std::vector<glm::quat> quats;
    std::vector<glm::vec3> pos;
    nemf::frame_outputs out;
    frame_arrays(const nemf::architecture& a, std::size_t frames)
        : local(frames * a.local_out), global(frames * a.global_out), rots(frames * a.num_joints),
          locals(frames * a.num_joints), root(frames), quats(frames * a.num_joints), pos(frames * a.num_joints) {
        out.local_head = local.data();
        out.global_head = global.data();
        out.joint_rotations = rots.data();
        out.local_rotations = locals.data();
        out.local_quaternions = quats.data();
        out.positions = pos.data();
        out.root_orientation = root.data();
    }
    // Max |difference| over every output of frame f here and frame g of o (0 when bit-identical).
    double diff(const frame_arrays& o, std::size_t f, std::size_t g, const nemf::architecture& a) const {
        const std::size_t J = a.num_joints;
        double d = 0;
        auto upd = [&d](const float* x, const float* y, std::size_t count) {
            for (std::size_t i = 0; i < count; ++i) d = std::max(d, std::fabs(double(x[i]) - double(y[i])));
        };
        upd(&local[f * a.local_out], &o.local[g * a.local_out], a.local_out);
        upd(&global[f * a.global_out], &o.global[g * a.global_out], a.global_out);
        upd(&rots[f * J][0][0], &o.rots[g * J][0][0], J * 9);
        upd(&locals[f * J][0][0], &o.locals[g * J][0][0], J * 9);
        upd(&quats[f * J][0], &o.quats[g * J][0], J * 4);
        upd(&pos[f * J][0], &o.pos[g * J][0], J * 3);
        upd(&root[f][0][0], &o.root[g][0][0], 9);
        return d;
    }
    double head_diff(const frame_arrays& o, std::size_t f, std::size_t g, const nemf::architecture& a) const {
        double d = 0;
        for (std::size_t i = 0; i < a.local_out; ++i)
            d = std::max(d, std::fabs(double(local[f * a.local_out + i]) - o.local[g * a.local_out + i]));
        for (std::size_t i = 0; i < a.global_out; ++i)
            d = std::max(d, std::fabs(double(global[f * a.global_out + i]) - o.global[g * a.global_out + i]));
        return d;
    }
    bool same_frame(const frame_arrays& o, std::size_t f, std::size_t g, const nemf::architecture& a) const {
        const std::size_t J = a.num_joints;
        return std::memcmp(&local[f * a.local_out], &o.local[g * a.local_out], a.local_out * 4) == 0 &&
               std::memcmp(&global[f * a.global_out], &o.global[g * a.global_out], a.global_out * 4) == 0 &&
               std::memcmp(&rots[f * J], &o.rots[g * J], J * sizeof(glm::mat3)) == 0 &&
               std::memcmp(&locals[f * J], &o.locals[g * J], J * sizeof(glm::mat3)) == 0 &&
               std::memcmp(&quats[f * J], &o.quats[g * J], J * sizeof(glm::quat)) == 0 &&
               std::memcmp(&pos[f * J], &o.pos[g * J], J * sizeof(glm::vec3)) == 0 &&
               std::memcmp(&root[f], &o.root[g], sizeof(glm::mat3)) == 0;
    }
};
}  // namespace

// Float tolerance between the batched (feature-major) and the single-frame (dot-product) kernels:
// the same sums in another order. The raw heads agree to about 5e-7; the post-processing (6D
// Gram-Schmidt, general 3x3 inverses in global -> local, FK, quaternions) amplifies that up to a
// few 1e-5 for this random small model at extrapolated t, hence two bounds.
constexpr double kBatchHeadTolerance = 1e-5;
constexpr double kBatchTolerance = 1e-4;

TEST_CASE("decode_job over many frames equals one-frame jobs frame by frame") {
    small_model sm;
    const nemf::model& m = sm.m;
    const auto& a = m.arch();
    bound_clip clip(m, 5);
    const std::size_t count = 300;  // more than two passes of 128
    std::vector<float> t(count);
    for (std::size_t i = 0; i < count; ++i) t[i] = nemf::frame_to_t(m, double(i) * 0.61 - 20.0);

    frame_arrays single(a, count);
    aligned_buffer ws1(nemf::workspace_size_bytes(m));
    CHECK(nemf::workspace_size_bytes(m) == nemf::batch_workspace_size_bytes(m, 1));
    for (std::size_t i = 0; i < count; ++i)
        REQUIRE(nemf::decode_frame(clip.b, t[i], ws1.data(), ws1.size(), nemf::frame_outputs_at(single.out, a, i)) ==
                nemf::status::ok);

    // Passes of up to small_pass_frames frames (16 with SIMD kernels, 6 scalar) run the row-major
    // kernels and give the single-frame bits; larger passes run feature-major and agree with each other
    // bit for bit (every lane accumulates alone) and with single frames within tolerance. 300 frames in
    // passes of 128 (2 and a 44, the reference), 1, 16 (18 and a 12), 64 (4 and a 44) and 128 again.
    const std::size_t small = nemf::detail::small_pass_frames;
    frame_arrays reference(a, count);
    bool have_reference = false;
    for (std::size_t frames_per_pass : {std::size_t{128}, std::size_t{1}, std::size_t{3}, std::size_t{16}, std::size_t{64},
                                        std::size_t{1000}}) {
        aligned_buffer ws(nemf::batch_workspace_size_bytes(m, frames_per_pass) + 3);
        frame_arrays batch(a, count);
        // An odd workspace address: the calls align it themselves.
        REQUIRE(nemf_test::frames_clip(clip.b, t.data(), count, ws.data() + 3, ws.size() - 3, batch.out) == nemf::status::ok);
        const std::size_t cap = nemf::detail::pass_capacity(frames_per_pass);
        if (!have_reference) {
            reference = batch;  // (its out pointers are not used)
            have_reference = true;
        }
        double d = 0, dh = 0;
        bool expected_bits = true;
        std::size_t row_major = 0;
        for (std::size_t i = 0; i < count; ++i) {
            d = std::max(d, batch.diff(single, i, i, a));
            dh = std::max(dh, batch.head_diff(single, i, i, a));
            const std::size_t first = i / cap * cap, pass = std::min(cap, count - first);
            row_major += pass <= small ? 1 : 0;
            expected_bits = expected_bits && (pass <= small ? batch.same_frame(single, i, i, a) : batch.same_frame(reference, i, i, a));
        }
        INFO("frames per pass " << frames_per_pass << " (" << row_major << " frames in row-major passes): max |batch - single| = "
                                << d << " (heads " << dh << ")");
        CHECK(dh <= kBatchHeadTolerance);
        CHECK(d <= kBatchTolerance);
        CHECK(expected_bits);
        if (cap <= small) CHECK(row_major == count);
        if (cap == 128) CHECK(row_major == 0);

        std::vector<float> local(count * a.local_out), global(count * a.global_out), local_only(count * a.local_out);
        REQUIRE(nemf_test::heads_clip(clip.b, t.data(), count, ws.data(), ws.size(), local.data(), global.data()) ==
                nemf::status::ok);
        REQUIRE(nemf_test::heads_clip(clip.b, t.data(), count, ws.data(), ws.size(), local_only.data(), nullptr) ==
                nemf::status::ok);
        CHECK(local == batch.local);
        CHECK(global == batch.global);
        CHECK(local_only == batch.local);
    }
    // A one-frame job is the batch of one.
    std::vector<float> l1(a.local_out), g1(a.global_out);
    REQUIRE(nemf_test::heads_one(clip.b, t[17], ws1.data(), ws1.size(), l1.data(), g1.data()) == nemf::status::ok);
    CHECK(std::memcmp(l1.data(), &single.local[17 * a.local_out], a.local_out * 4) == 0);
    CHECK(std::memcmp(g1.data(), &single.global[17 * a.global_out], a.global_out * 4) == 0);
}

// A decode_job of 128 frames (feature-major kernels, frames in the lanes) against decode_frame (dot-product kernels)
// for the shipped model, the committed fixtures, the generated paper-size model and every weight
// storage type of the f32 arithmetic: within the bounds above (the two sum the same terms in another
// order). Files that a build tree does not have (generated, or the precision set) are reported and
// skipped; the message gives, per model, how many quaternion components differ and by how much.
TEST_CASE("a batched decode_job agrees with decode_frame within the batch bounds, every model and storage type") {
    std::vector<std::string> paths = {std::string(NEMF_SOURCE_DIR) + "/models/default.nemf"};
    for (const char* f : {"small_v1.nemf", "small_v2_int8.nemf", "small_v3.nemf", "small_v3_int8.nemf"})
        paths.push_back(nemf_test::fixture_path(f));
    paths.push_back(nemf_test::generated_path("paper.nemf"));
#ifdef NEMF_PRECISION_DIR
    for (const char* f : {"small_f16", "small_bf16", "small_int16", "small_int8", "small_int8_int16head", "default_dense",
                          "default_dense.f16", "default_dense.bf16", "default_dense.int16", "default_dense.int8",
                          "default_dense.int8_int16head", "paper_dense.f16", "paper_dense.bf16", "paper_dense.int16"})
        paths.push_back(std::string(NEMF_PRECISION_DIR) + "/" + f + ".nemf");
#endif
    std::size_t tested = 0;
    for (const std::string& path : paths) {
        nemf_test::aligned_buffer bytes;
        if (!nemf_test::read_file(path, bytes)) {
            MESSAGE("no " << path << ": skipped");
            continue;
        }
        nemf::model m;
        REQUIRE_MESSAGE(nemf::model::create(bytes.data(), bytes.size(), m).ok(), path);
        const auto& a = m.arch();
        bound_clip clip(m, 11);
        const std::size_t count = 128;  // one pass
        std::vector<float> t(count);
        for (std::size_t i = 0; i < count; ++i) t[i] = nemf::frame_to_t(m, double(i) * 0.73 - 10.0);
        frame_arrays single(a, count), batch(a, count);
        aligned_buffer ws1(nemf::workspace_size_bytes(m)), ws(nemf::batch_workspace_size_bytes(m, count));
        for (std::size_t i = 0; i < count; ++i)
            REQUIRE(nemf::decode_frame(clip.b, t[i], ws1.data(), ws1.size(), nemf::frame_outputs_at(single.out, a, i)) ==
                    nemf::status::ok);
        REQUIRE(nemf_test::frames_clip(clip.b, t.data(), count, ws.data(), ws.size(), batch.out) == nemf::status::ok);
        double d = 0, dh = 0, dq = 0;
        std::size_t q_differ = 0;
        for (std::size_t i = 0; i < count; ++i) {
            d = std::max(d, batch.diff(single, i, i, a));
            dh = std::max(dh, batch.head_diff(single, i, i, a));
            for (std::size_t j = 0; j < a.num_joints; ++j)
                for (int c = 0; c < 4; ++c) {
                    const float x = batch.quats[i * a.num_joints + j][c], y = single.quats[i * a.num_joints + j][c];
                    q_differ += std::memcmp(&x, &y, sizeof x) != 0 ? 1 : 0;
                    dq = std::max(dq, std::fabs(double(x) - double(y)));
                }
        }
        MESSAGE(path << ": " << q_differ << " of " << count * a.num_joints * 4 << " quaternion components differ, by up to "
                     << dq << "; max |batch - single| " << d << " (heads " << dh << ")");
        CHECK(dh <= kBatchHeadTolerance);
        CHECK(d <= kBatchTolerance);
        ++tested;
    }
    CHECK(tested >= 5);
}

// Jobs of 1..16 frames of one clip, or one frame of each of 1..16 characters, run in one pass, row-major
// up to small_pass_frames (16; 6 with the scalar kernels): every output has the bits of decode_frame,
// for every model and storage type the build tree has (larger counts within the batch bounds); the
// workspace batch_workspace_size_bytes(m, count) is enough (bytes past it are never written, at an odd
// address too). A pass of 5 frames at the end of a longer job gives decode_frame's bits too.
TEST_CASE("small decode_jobs (up to 16 frames or characters, 6 scalar) give decode_frame's bits, every model and storage type") {
    std::vector<std::string> paths = {std::string(NEMF_SOURCE_DIR) + "/models/default.nemf"};
    for (const char* f : {"small_v1.nemf", "small_v2_int8.nemf", "small_v3.nemf", "small_v3_int8.nemf"})
        paths.push_back(nemf_test::fixture_path(f));
#ifdef NEMF_PRECISION_DIR
    for (const char* f : {"small_f16", "small_bf16", "small_int16", "small_int8", "small_int8_int16head", "default_dense.f16",
                          "default_dense.bf16", "default_dense.int16", "default_dense.int8", "default_dense.int8_int16head"})
        paths.push_back(std::string(NEMF_PRECISION_DIR) + "/" + f + ".nemf");
#endif
    std::size_t tested = 0;
    for (const std::string& path : paths) {
        nemf_test::aligned_buffer bytes;
        if (!nemf_test::read_file(path, bytes)) {
            MESSAGE("no " << path << ": skipped");
            continue;
        }
        nemf::model m;
        REQUIRE_MESSAGE(nemf::model::create(bytes.data(), bytes.size(), m).ok(), path);
        const auto& a = m.arch();
        const std::size_t max_count = 16;
        std::vector<bound_clip> clips;
        clips.reserve(max_count);
        for (std::uint32_t c = 0; c < max_count; ++c) clips.emplace_back(m, 300 + 5 * c);
        std::vector<nemf::latent_binding> who(max_count);
        std::vector<float> t(max_count);
        for (std::size_t i = 0; i < max_count; ++i) {
            who[i] = clips[i].b;
            t[i] = nemf::frame_to_t(m, double(i) * 1.37 - 3.0);
        }
        // decode_frame of every (character, t) pair the jobs below decode.
        frame_arrays clip_single(a, max_count), char_single(a, max_count);
        aligned_buffer ws1(nemf::workspace_size_bytes(m));
        for (std::size_t i = 0; i < max_count; ++i) {
            REQUIRE(nemf::decode_frame(clips[0].b, t[i], ws1.data(), ws1.size(), nemf::frame_outputs_at(clip_single.out, a, i)) ==
                    nemf::status::ok);
            REQUIRE(nemf::decode_frame(who[i], t[i], ws1.data(), ws1.size(), nemf::frame_outputs_at(char_single.out, a, i)) ==
                    nemf::status::ok);
        }
        bool clip_same = true, char_same = true, guard_kept = true;
        std::size_t bitwise = 0;
        double d = 0;
        for (std::size_t count = 1; count <= max_count; ++count) {
            const std::size_t bytes_needed = nemf::batch_workspace_size_bytes(m, count);
            const std::size_t guard = 256;
            std::vector<unsigned char> ws(bytes_needed + guard + 3);
            unsigned char* base = ws.data() + 3;  // an odd address: the job aligns it itself
            std::memset(base + bytes_needed, 0xA5, guard);
            frame_arrays clip_job(a, count), char_job(a, count);
            REQUIRE(nemf_test::frames_clip(clips[0].b, t.data(), count, base, bytes_needed, clip_job.out) == nemf::status::ok);
            REQUIRE(nemf_test::frames_characters(who.data(), t.data(), count, base, bytes_needed, char_job.out) ==
                    nemf::status::ok);
            for (std::size_t g = 0; g < guard; ++g) guard_kept = guard_kept && base[bytes_needed + g] == 0xA5;
            for (std::size_t i = 0; i < count; ++i) {
                if (count <= nemf::detail::small_pass_frames) {
                    clip_same = clip_same && clip_job.same_frame(clip_single, i, i, a);
                    char_same = char_same && char_job.same_frame(char_single, i, i, a);
                    ++bitwise;
                } else {  // scalar kernels: counts 7..16 are one feature-major pass
                    d = std::max({d, clip_job.diff(clip_single, i, i, a), char_job.diff(char_single, i, i, a)});
                }
            }
        }
        INFO(path << ": " << bitwise << " frames compared bitwise, the others within " << d);
        CHECK(clip_same);
        CHECK(char_same);
        CHECK(guard_kept);
        CHECK(bitwise >= 21);  // counts 1..6 at least
        CHECK(d <= kBatchTolerance);
        // 128 + 5 frames with a 128-frame workspace: the last pass (5 frames, row-major) has decode_frame's bits.
        const std::size_t long_count = 133;
        std::vector<float> tl(long_count);
        for (std::size_t i = 0; i < long_count; ++i) tl[i] = nemf::frame_to_t(m, double(i) * 0.41);
        frame_arrays long_job(a, long_count), tail_single(a, long_count);
        aligned_buffer wsl(nemf::batch_workspace_size_bytes(m, 128));
        REQUIRE(nemf_test::frames_clip(clips[1].b, tl.data(), long_count, wsl.data(), wsl.size(), long_job.out) ==
                nemf::status::ok);
        bool tail_same = true;
        for (std::size_t i = 128; i < long_count; ++i) {
            REQUIRE(nemf::decode_frame(clips[1].b, tl[i], ws1.data(), ws1.size(), nemf::frame_outputs_at(tail_single.out, a, i)) ==
                    nemf::status::ok);
            tail_same = tail_same && long_job.same_frame(tail_single, i, i, a);
        }
        CHECK(tail_same);
        ++tested;
    }
    CHECK(tested >= 5);
}

TEST_CASE("decode_job with one binding per frame decodes many characters of one model at once") {
    small_model sm;
    const nemf::model& m = sm.m;
    const auto& a = m.arch();
    std::vector<bound_clip> clips;
    clips.reserve(7);
    for (std::uint32_t c = 0; c < 7; ++c) clips.emplace_back(m, 100 + 3 * c);
    const std::size_t count = 150;
    std::vector<nemf::latent_binding> who(count);
    std::vector<float> t(count);
    for (std::size_t i = 0; i < count; ++i) {
        who[i] = clips[(i * 5) % clips.size()].b;
        t[i] = nemf::frame_to_t(m, double(i) * 0.37);
    }
    frame_arrays single(a, count), many(a, count);
    aligned_buffer ws(nemf::batch_workspace_size_bytes(m, 128));
    for (std::size_t i = 0; i < count; ++i)
        REQUIRE(nemf::decode_frame(who[i], t[i], ws.data(), ws.size(), nemf::frame_outputs_at(single.out, a, i)) ==
                nemf::status::ok);
    REQUIRE(nemf_test::frames_characters(who.data(), t.data(), count, ws.data(), ws.size(), many.out) == nemf::status::ok);
    double d = 0, dh = 0;
    for (std::size_t i = 0; i < count; ++i) d = std::max(d, many.diff(single, i, i, a)), dh = std::max(dh, many.head_diff(single, i, i, a));
    INFO("max |characters - single| = " << d << " (heads " << dh << ")");
    CHECK(dh <= kBatchHeadTolerance);
    CHECK(d <= kBatchTolerance);
    // Each character alone through a one-clip job gives the same bits as the mixed call.
    bool same = true;
    for (std::size_t c = 0; c < clips.size(); ++c) {
        std::vector<float> tc;
        std::vector<std::size_t> idx;
        for (std::size_t i = 0; i < count; ++i)
            if ((i * 5) % clips.size() == c) tc.push_back(t[i]), idx.push_back(i);
        frame_arrays alone(a, tc.size());
        REQUIRE(nemf_test::frames_clip(clips[c].b, tc.data(), tc.size(), ws.data(), ws.size(), alone.out) == nemf::status::ok);
        for (std::size_t k = 0; k < idx.size(); ++k) same = same && alone.same_frame(many, k, idx[k], a);
    }
    CHECK(same);
    std::vector<float> local(count * a.local_out), global(count * a.global_out);
    REQUIRE(nemf_test::heads_characters(who.data(), t.data(), count, ws.data(), ws.size(), local.data(),
                                          global.data()) == nemf::status::ok);
    CHECK(local == many.local);
    CHECK(global == many.global);
}

TEST_CASE("a batch split into frame ranges over caller threads gives the same frames") {
    small_model sm;
    const nemf::model& m = sm.m;
    const auto& a = m.arch();
    bound_clip clip(m, 9);
    const std::size_t count = 257;
    std::vector<float> t(count);
    for (std::size_t i = 0; i < count; ++i) t[i] = nemf::frame_to_t(m, double(i) * 0.5);
    frame_arrays whole(a, count), split(a, count);
    aligned_buffer ws(nemf::batch_workspace_size_bytes(m, 128));
    REQUIRE(nemf_test::frames_clip(clip.b, t.data(), count, ws.data(), ws.size(), whole.out) == nemf::status::ok);
    const int threads = 3;
    std::vector<aligned_buffer> wss(threads, aligned_buffer(nemf::batch_workspace_size_bytes(m, 32)));
    std::vector<nemf::status> st(threads, nemf::status::bad_argument);
    std::vector<std::thread> pool;
    for (int i = 0; i < threads; ++i) {
        const std::size_t first = count * i / threads, last = count * (i + 1) / threads;
        pool.emplace_back([&, i, first, last] {
            st[i] = nemf_test::frames_clip(clip.b, t.data() + first, last - first, wss[i].data(), wss[i].size(),
                                        nemf::frame_outputs_at(split.out, a, first));
        });
    }
    for (auto& th : pool) th.join();
    for (int i = 0; i < threads; ++i) CHECK(st[i] == nemf::status::ok);
    // 257 = 128 + 128 + 1 in one call: the last frame goes through the single-frame path.
    bool same = true;
    for (std::size_t i = 0; i + 1 < count; ++i) same = same && split.same_frame(whole, i, i, a);
    CHECK(same);
    CHECK(split.diff(whole, count - 1, count - 1, a) <= kBatchTolerance);
}

TEST_CASE("the batched calls check their arguments") {
    small_model sm;
    const nemf::model& m = sm.m;
    const auto& a = m.arch();
    bound_clip clip(m, 1);
    aligned_buffer ws(nemf::batch_workspace_size_bytes(m, 8));
    std::vector<float> t = {0.0f, 0.5f, -0.25f}, local(3 * a.local_out), global(3 * a.global_out);
    using nemf::status;
    CHECK(nemf_test::heads_clip(clip.b, t.data(), 3, nullptr, 0, local.data(), nullptr) == status::null_argument);
    CHECK(nemf_test::heads_clip(clip.b, t.data(), 3, ws.data(), nemf::workspace_size_bytes(m) - 65, local.data(),
                                   nullptr) == status::buffer_too_small);
    CHECK(nemf_test::heads_clip(clip.b, nullptr, 3, ws.data(), ws.size(), local.data(), nullptr) == status::null_argument);
    CHECK(nemf_test::heads_clip(clip.b, t.data(), 0, ws.data(), ws.size(), local.data(), nullptr) == status::ok);
    nemf::latent_binding unbound;
    CHECK(nemf_test::heads_clip(unbound, t.data(), 3, ws.data(), ws.size(), local.data(), nullptr) ==
          status::binding_mismatch);
    t[2] = std::numeric_limits<float>::infinity();
    CHECK(nemf_test::heads_clip(clip.b, t.data(), 3, ws.data(), ws.size(), local.data(), nullptr) ==
          status::non_finite_input);
    t[2] = 0.1f;
    nemf::frame_outputs out;
    out.local_head = local.data();
    CHECK(nemf_test::frames_clip(clip.b, t.data(), 3, ws.data(), ws.size(), out) == status::ok);
    // Bindings of two different models cannot share a call.
    small_model other;
    bound_clip foreign(other.m, 1);
    const nemf::latent_binding mixed[3] = {clip.b, foreign.b, clip.b};
    CHECK(nemf_test::heads_characters(mixed, t.data(), 3, ws.data(), ws.size(), local.data(), global.data()) ==
          status::binding_mismatch);
    CHECK(nemf_test::frames_characters(mixed, t.data(), 3, ws.data(), ws.size(), out) == status::binding_mismatch);
    CHECK(nemf_test::frames_characters(nullptr, t.data(), 3, ws.data(), ws.size(), out) == status::null_argument);
    CHECK(nemf_test::frames_characters(mixed, t.data(), 0, ws.data(), ws.size(), out) == status::ok);
    CHECK(nemf_test::heads_characters(mixed, nullptr, 0, nullptr, 0, nullptr, nullptr) == status::ok);
    CHECK(nemf::batch_workspace_size_bytes(nemf::model{}, 4) == 0);
    CHECK(nemf::batch_workspace_size_bytes(m, 1000) == nemf::batch_workspace_size_bytes(m, 128));
}

TEST_CASE("dynamic_int8: frames are independent of their batch, characters and threads agree, arguments are checked") {
    small_model sm("small_v2_int8.nemf");
    const nemf::model& m = sm.m;
    const auto& a = m.arch();
    REQUIRE(m.weight_precision() == nemf::dtype::i8);
    bound_clip clip(m, 3), other(m, 9);
    constexpr std::size_t frames = 150;  // two passes of 128
    std::vector<float> t(frames);
    for (std::size_t i = 0; i < frames; ++i) t[i] = nemf::frame_to_t(m, double(i) * 0.83);
    nemf::decode_options dyn;
    dyn.activations = nemf::activation_arithmetic::dynamic_int8;
    aligned_buffer ws(nemf::batch_workspace_size_bytes(m, 128)), ws16(nemf::batch_workspace_size_bytes(m, 16));
    frame_arrays all(a, frames), one(a, frames), split(a, frames), flt(a, frames), chars(a, frames);
    REQUIRE(nemf_test::frames_clip(clip.b, t.data(), frames, ws.data(), ws.size(), all.out, dyn) == nemf::status::ok);
    REQUIRE(nemf_test::frames_clip(clip.b, t.data(), frames, ws.data(), ws.size(), flt.out) == nemf::status::ok);
    for (std::size_t f = 0; f < frames; ++f)  // one frame per call, the 16-frame workspace
        REQUIRE(nemf_test::frames_clip(clip.b, t.data() + f, 1, ws16.data(), ws16.size(), nemf::frame_outputs_at(one.out, a, f),
                                    dyn) == nemf::status::ok);
    for (std::size_t first = 0; first < frames; first += 37)  // uneven ranges, as threads would take them
        REQUIRE(nemf_test::frames_clip(clip.b, t.data() + first, std::min<std::size_t>(37, frames - first), ws16.data(),
                                    ws16.size(), nemf::frame_outputs_at(split.out, a, first), dyn) == nemf::status::ok);
    std::vector<nemf::latent_binding> who(frames);
    for (std::size_t i = 0; i < frames; ++i) who[i] = i % 2 ? other.b : clip.b;
    REQUIRE(nemf_test::frames_characters(who.data(), t.data(), frames, ws.data(), ws.size(), chars.out, dyn) ==
            nemf::status::ok);
    frame_arrays other_all(a, frames);
    REQUIRE(nemf_test::frames_clip(other.b, t.data(), frames, ws.data(), ws.size(), other_all.out, dyn) == nemf::status::ok);
    std::size_t differ = 0, float_same = 0;
    double max_head = 0;
    for (std::size_t f = 0; f < frames; ++f) {
        differ += !all.same_frame(one, f, f, a);
        differ += !all.same_frame(split, f, f, a);
        differ += !chars.same_frame(f % 2 ? other_all : all, f, f, a);
        float_same += all.same_frame(flt, f, f, a);
        max_head = std::max(max_head, all.head_diff(flt, f, f, a));
    }
    CHECK(differ == 0);
    // It is a different arithmetic from float32 (not silently the same path), and close to it.
    CHECK(float_same < frames / 10);
    MESSAGE("small int8 model: max |head difference| dynamic_int8 vs float32 activations " << max_head);
    CHECK(max_head > 0);
    CHECK(max_head < 0.05);
    std::vector<float> local(frames * a.local_out), global(frames * a.global_out);
    REQUIRE(nemf_test::heads_clip(clip.b, t.data(), frames, ws.data(), ws.size(), local.data(), global.data(), dyn) ==
            nemf::status::ok);
    CHECK(std::memcmp(local.data(), all.local.data(), local.size() * 4) == 0);
    CHECK(std::memcmp(global.data(), all.global.data(), global.size() * 4) == 0);
    REQUIRE(nemf_test::heads_characters(who.data(), t.data(), frames, ws.data(), ws.size(), local.data(), global.data(),
                                          dyn) == nemf::status::ok);
    CHECK(std::memcmp(local.data(), chars.local.data(), local.size() * 4) == 0);

    using nemf::status;
    // Passes of whole vector lanes: the single-frame workspace is too small for this mode.
    aligned_buffer ws1(nemf::workspace_size_bytes(m));
    CHECK(nemf_test::heads_clip(clip.b, t.data(), 1, ws1.data(), ws1.size(), local.data(), nullptr, dyn) ==
          status::buffer_too_small);
    CHECK(nemf_test::frames_clip(clip.b, t.data(), 3, ws1.data(), ws1.size(), all.out, dyn) == status::buffer_too_small);
    CHECK(nemf_test::heads_clip(clip.b, t.data(), 3, nullptr, 0, local.data(), nullptr, dyn) == status::null_argument);
    nemf::decode_options bogus;
    bogus.activations = static_cast<nemf::activation_arithmetic>(7);
    CHECK(nemf_test::heads_clip(clip.b, t.data(), 3, ws.data(), ws.size(), local.data(), nullptr, bogus) ==
          status::bad_argument);
    CHECK(nemf_test::frames_characters(who.data(), t.data(), 3, ws.data(), ws.size(), all.out, bogus) == status::bad_argument);
}

TEST_CASE("dynamic_int8 on a float model multiplies in float: the float32 batched results within float rounding") {
    small_model sm;
    const nemf::model& m = sm.m;
    const auto& a = m.arch();
    bound_clip clip(m, 4);
    constexpr std::size_t frames = 40;
    std::vector<float> t(frames);
    for (std::size_t i = 0; i < frames; ++i) t[i] = nemf::frame_to_t(m, double(i) * 1.3);
    nemf::decode_options dyn;
    dyn.activations = nemf::activation_arithmetic::dynamic_int8;
    aligned_buffer ws(nemf::batch_workspace_size_bytes(m, 64));
    frame_arrays d(a, frames), f32(a, frames);
    REQUIRE(nemf_test::frames_clip(clip.b, t.data(), frames, ws.data(), ws.size(), d.out, dyn) == nemf::status::ok);
    REQUIRE(nemf_test::frames_clip(clip.b, t.data(), frames, ws.data(), ws.size(), f32.out) == nemf::status::ok);
    double worst = 0;
    for (std::size_t f = 0; f < frames; ++f) worst = std::max(worst, d.head_diff(f32, f, f, a));
    // h and PE as two products instead of one: the same terms summed in another order (measured 4e-7).
    CHECK(worst <= kBatchHeadTolerance);
}

TEST_CASE("batched decode matches the committed golden outputs (small fixture)") {
    small_model sm;
    const nemf::model& m = sm.m;
    const auto& a = m.arch();
    nemf_test::golden g;
    REQUIRE(nemf_test::read_golden(nemf_test::fixture_path("small_v1.golden"), g));
    aligned_buffer ws(nemf::batch_workspace_size_bytes(m, 128));
    double max_head = 0, max_pos = 0;
    for (const auto& c : g.cases) {
        std::vector<float> mem(nemf::binding_size_bytes(m) / 4);
        nemf::latent_binding b;
        REQUIRE(nemf::bind(m, c.z_l.data(), c.z_l.size(), c.z_g.data(), c.z_g.size(), mem.data(), mem.size() * 4, b).ok());
        frame_arrays fa(a, c.t.size());
        REQUIRE(nemf_test::frames_clip(b, c.t.data(), c.t.size(), ws.data(), ws.size(), fa.out) == nemf::status::ok);
        for (std::size_t i = 0; i < c.local.size(); ++i) max_head = std::max(max_head, std::fabs(double(fa.local[i]) - c.local[i]));
        for (std::size_t i = 0; i < c.global.size(); ++i) max_head = std::max(max_head, std::fabs(double(fa.global[i]) - c.global[i]));
        for (std::size_t i = 0; i < c.t.size() * a.num_joints; ++i)
            for (int d = 0; d < 3; ++d) max_pos = std::max(max_pos, std::fabs(double(fa.pos[i][d]) - c.positions[i * 3 + d]));
    }
    MESSAGE("batched small golden (" << std::string(k::backend_name) << "): max |head error| = " << max_head
                                      << ", max |position error| = " << max_pos << " m");
    CHECK(max_head <= 1e-5);
    CHECK(max_pos <= 1e-5);
}

TEST_CASE("golden paper, batched: a decode_job over the paper-size model matches the PyTorch reference") {
    nemf_test::aligned_buffer bytes;
    if (!nemf_test::read_file(nemf_test::generated_path("paper.nemf"), bytes)) {
        MESSAGE("no generated paper.nemf in " << NEMF_GOLDEN_DIR << ": skipped");
        return;
    }
    nemf::model m;
    REQUIRE(nemf::model::create(bytes.data(), bytes.size(), m).ok());
    const auto& a = m.arch();
    nemf_test::golden g;
    REQUIRE(nemf_test::read_golden(nemf_test::generated_path("paper.golden"), g));
    aligned_buffer ws(nemf::batch_workspace_size_bytes(m, 128));
    double max_head = 0, max_pos = 0;
    std::size_t frames = 0;
    for (const auto& c : g.cases) {
        std::vector<float> mem(nemf::binding_size_bytes(m) / 4);
        nemf::latent_binding b;
        REQUIRE(nemf::bind(m, c.z_l.data(), c.z_l.size(), c.z_g.data(), c.z_g.size(), mem.data(), mem.size() * 4, b).ok());
        frame_arrays fa(a, c.t.size());
        REQUIRE(nemf_test::frames_clip(b, c.t.data(), c.t.size(), ws.data(), ws.size(), fa.out) == nemf::status::ok);
        for (std::size_t i = 0; i < c.local.size(); ++i) max_head = std::max(max_head, std::fabs(double(fa.local[i]) - c.local[i]));
        for (std::size_t i = 0; i < c.global.size(); ++i) max_head = std::max(max_head, std::fabs(double(fa.global[i]) - c.global[i]));
        for (std::size_t i = 0; i < c.t.size() * a.num_joints; ++i)
            for (int d = 0; d < 3; ++d) max_pos = std::max(max_pos, std::fabs(double(fa.pos[i][d]) - c.positions[i * 3 + d]));
        frames += c.t.size();
    }
    MESSAGE("batched paper golden (" << std::string(k::backend_name) << "): " << frames << " frames; max |head error| = "
                                      << max_head << ", max |position error| = " << max_pos << " m");
    CHECK(frames >= 200);
    CHECK(max_head <= 1e-5);
    CHECK(max_pos <= 1e-5);
}
