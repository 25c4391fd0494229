// nemf kernels, dynamic int8 arithmetic: activations quantized to 8 bits per frame times int8 weight
// rows, summed exactly in int32 (decode_options' dynamic_int8 mode). The contract is in
// nemf/kernels.hpp; the backends' operations (q8_ops) are in int8_dynamic_<backend>.hpp.
// No include guard: included once in a compile-time build, once per backend by dispatch.hpp.

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>

#include "nemf/detail/kernels/backend.hpp"
#include "nemf/precision.hpp"

// ---- Products with 8-bit activations (dynamic quantization) ----------------------------------------
// The arithmetic of decode_options' dynamic_int8 mode: int8 weight rows times activations quantized to
// 8 bits per frame, summed exactly in int32, then scaled to float (AVX-512 VNNI vpdpbusd; pmaddwd pairs
// on AVX-512 without VNNI and AVX2; NEON usdot with Armv8.6 I8MM, else widening multiplies; plain loops
// otherwise). Feature-major like gemm_t_accumulate
// (frames in the lanes). Activations are stored in "quad rows": row g holds one uint32 per lane whose
// byte k (little-endian) is input feature 4g + k of that frame (what vpdpbusd reads); features past the
// end are 0. quantize_u8_t makes them, one scale per lane:
//   unsigned (inputs >= 0, what a ReLU gives): s = max / 255, q = trunc(x * (255 / max) + 0.5),
//                                             so x ~= q * s with q in [0, 255];
//   signed:                                   s = max|x| / 127, q = trunc(x * (127 / max|x|) + 128.5),
//                                             so x ~= (q - 128) * s with q in [1, 255];
// (clamped to [0, 255]; a lane of zeros gets s = 0). A lane holding NaN or infinity gets s = NaN, so
// its outputs are NaN (as float arithmetic would make them) and the caller's finiteness checks see it.
// Products: |q * w| <= 255 * 128, at most 8192 columns (blob_layout::max_hidden): below 2^31.

#if defined(NEMF_KERNELS_AVX512)
#include "nemf/detail/kernels/int8_dynamic_avx512.hpp"
#elif defined(NEMF_KERNELS_AVX2)
#include "nemf/detail/kernels/int8_dynamic_avx2.hpp"
#elif defined(NEMF_KERNELS_NEON)
#include "nemf/detail/kernels/int8_dynamic_neon.hpp"
#endif

namespace nemf {
namespace kernels {
NEMF_KERNELS_INLINE namespace NEMF_KERNELS_BACKEND_NS {
namespace detail {
// The 4 weights of row w at columns 4g .. 4g+3 as one little-endian uint32 (zeros past n).
inline std::uint32_t weight_quad(const std::int8_t* w, std::uint32_t g, std::uint32_t n) noexcept {
    std::uint8_t b[4] = {0, 0, 0, 0};
    const std::uint32_t c = 4 * g, m = n - c < 4 ? n - c : 4;
    std::memcpy(b, w + c, m);
    return static_cast<std::uint32_t>(b[0]) | static_cast<std::uint32_t>(b[1]) << 8 | static_cast<std::uint32_t>(b[2]) << 16 |
           static_cast<std::uint32_t>(b[3]) << 24;
}
inline std::int32_t row_sum(const std::int8_t* w, std::uint32_t n) noexcept {
    std::int32_t s = 0;
    for (std::uint32_t c = 0; c < n; ++c) s += w[c];
    return s;
}

#if defined(NEMF_KERNELS_Q8_SIMD)
// R rows x V vectors of lanes: yt[r][f] += (sum_c w[r][c] q[c][f] - corr[r]) * (ws[r] * xs[f]).
template <int R, int V>
inline void q8_block(const std::int8_t* w, std::size_t w_stride, std::uint32_t n, const std::uint32_t* xq, std::size_t ldq,
                     const float* ws, const float* xs, const std::int32_t* corr, float* yt, std::size_t ldy) noexcept {
    using Q = q8_ops;
    constexpr std::uint32_t W = Q::width;
    typename Q::ivec a[R][V];
    for (int r = 0; r < R; ++r)
        for (int v = 0; v < V; ++v) a[r][v] = Q::zero_i();
    const std::uint32_t full = n / 4, groups = (n + 3) / 4;
    for (std::uint32_t g = 0; g < groups; ++g) {
        typename Q::ivec x[V];
        for (int v = 0; v < V; ++v) x[v] = Q::loadi(xq + g * ldq + v * W);
        for (int r = 0; r < R; ++r) {
            const std::int8_t* row = w + static_cast<std::size_t>(r) * w_stride;
            std::uint32_t w4;
            if (g < full) {
                std::memcpy(&w4, row + 4 * g, 4);  // little-endian: byte k is column 4g + k
            } else {
                w4 = weight_quad(row, g, n);
            }
            for (int v = 0; v < V; ++v) a[r][v] = Q::dp(a[r][v], x[v], w4);
        }
    }
    for (int v = 0; v < V; ++v) {
        const typename Q::fvec sx = Q::load(xs + v * W);
        for (int r = 0; r < R; ++r) {
            float* y = yt + static_cast<std::size_t>(r) * ldy + v * W;
            Q::store(y, Q::scaled(a[r][v], corr[r], Q::mul(Q::set1(ws[r]), sx), Q::load(y)));
        }
    }
}
#endif
}  // namespace detail

// The public calls (their contract: nemf/kernels.hpp; the activation format: above).

inline void quantize_u8_t(const float* xt, std::size_t ldx, std::uint32_t rows, std::size_t lanes, bool is_signed,
                          std::uint32_t* xq, std::size_t ldq, float* scale) noexcept {
    const float qmax = is_signed ? 127.0f : 255.0f, offset = is_signed ? 128.5f : 0.5f;
    const std::uint32_t groups = (rows + 3) / 4;
#if defined(NEMF_KERNELS_Q8_SIMD)
    using Q = detail::q8_ops;
    for (std::size_t f = 0; f < lanes; f += Q::width) {
        typename Q::fvec m = Q::set1(0.0f), bad = Q::set1(0.0f);
        for (std::uint32_t c = 0; c < rows; ++c) {
            const typename Q::fvec x = Q::load(xt + c * ldx + f);
            m = Q::maxf(m, is_signed ? Q::absf(x) : x);
            bad = Q::add(bad, Q::sub(x, x));  // NaN where any value is NaN or infinite, else 0
        }
        Q::store(scale + f, Q::add(Q::div(m, Q::set1(qmax)), bad));
        const typename Q::fvec inv = Q::positive_or_zero(Q::div(Q::set1(qmax), m), m);
        const typename Q::fvec off = Q::set1(offset);
        for (std::uint32_t g = 0; g < groups; ++g) {
            typename Q::ivec packed = Q::zero_i();
            for (std::uint32_t k = 0; k < 4 && 4 * g + k < rows; ++k)
                packed = Q::or_shifted(packed, Q::byte(Q::fma(Q::load(xt + (4 * g + k) * ldx + f), inv, off)), static_cast<int>(k));
            Q::storei(xq + g * ldq + f, packed);
        }
    }
#else
    for (std::size_t f = 0; f < lanes; ++f) {
        float m = 0.0f, bad = 0.0f;
        for (std::uint32_t c = 0; c < rows; ++c) {
            const float x = xt[c * ldx + f];
            const float v = is_signed ? std::fabs(x) : x;
            m = v > m ? v : m;
            bad += x - x;
        }
        scale[f] = m / qmax + bad;
        const float inv = m > 0.0f ? qmax / m : 0.0f;
        for (std::uint32_t g = 0; g < groups; ++g) {
            std::uint32_t packed = 0;
            for (std::uint32_t k = 0; k < 4 && 4 * g + k < rows; ++k) {
                const float v = std::fma(xt[(4 * g + k) * ldx + f], inv, offset);
                const std::uint32_t q = !(v >= 0.0f) ? 0u : (v >= 255.0f ? 255u : static_cast<std::uint32_t>(v));
                packed |= q << (8 * k);
            }
            xq[g * ldq + f] = packed;
        }
    }
#endif
}

inline void gemm_t_accumulate_u8(const weight_view& w, const std::uint32_t* xq, std::size_t ldq, const float* scale,
                                 bool is_signed, std::size_t lanes, float* yt, std::size_t ldy) noexcept {
    const auto* q = static_cast<const std::int8_t*>(w.data);
    const std::uint32_t n = w.cols;
#if defined(NEMF_KERNELS_Q8_SIMD)
    using Q = detail::q8_ops;
    constexpr int R = 4, V = 2;
    constexpr std::size_t block = std::size_t{V} * Q::width;
    std::int32_t corr[R];
    for (std::size_t f = 0; f < lanes; f += (lanes - f >= block ? block : Q::width)) {
        const bool wide = lanes - f >= block;
        std::uint32_t r = 0;
        for (; r < w.rows; r += R) {
            const std::uint32_t m = w.rows - r < R ? w.rows - r : R;
            const std::int8_t* wr = q + std::size_t{r} * w.stride;
            for (std::uint32_t k = 0; k < m; ++k) corr[k] = is_signed ? 128 * detail::row_sum(wr + k * w.stride, n) : 0;
            if (m == R) {
                if (wide) detail::q8_block<R, V>(wr, w.stride, n, xq + f, ldq, w.scales + r, scale + f, corr, yt + std::size_t{r} * ldy + f, ldy);
                else detail::q8_block<R, 1>(wr, w.stride, n, xq + f, ldq, w.scales + r, scale + f, corr, yt + std::size_t{r} * ldy + f, ldy);
            } else {
                for (std::uint32_t k = 0; k < m; ++k) {
                    if (wide) detail::q8_block<1, V>(wr + k * w.stride, w.stride, n, xq + f, ldq, w.scales + r + k, scale + f, corr + k, yt + std::size_t{r + k} * ldy + f, ldy);
                    else detail::q8_block<1, 1>(wr + k * w.stride, w.stride, n, xq + f, ldq, w.scales + r + k, scale + f, corr + k, yt + std::size_t{r + k} * ldy + f, ldy);
                }
            }
        }
    }
#else
    for (std::uint32_t r = 0; r < w.rows; ++r) {
        const std::int8_t* row = q + std::size_t{r} * w.stride;
        const std::int32_t corr = is_signed ? 128 * detail::row_sum(row, n) : 0;
        for (std::size_t f = 0; f < lanes; ++f) {
            std::int32_t acc = 0;
            for (std::uint32_t c = 0; c < n; ++c)
                acc += static_cast<std::int32_t>((xq[(c / 4) * ldq + f] >> (8 * (c % 4))) & 0xFFu) * row[c];
            float& y = yt[std::size_t{r} * ldy + f];
            y = std::fma(static_cast<float>(acc - corr), w.scales[r] * scale[f], y);
        }
    }
#endif
}

constexpr std::uint32_t u8_macs_per_step() noexcept {
#if defined(NEMF_KERNELS_Q8_SIMD)
    return detail::q8_ops::width * 4;
#else
    return 0;
#endif
}

inline std::int64_t u8_mac_probe(long iters) noexcept {
#if defined(NEMF_KERNELS_Q8_SIMD)
    using Q = detail::q8_ops;
    std::uint32_t x[Q::width + u8_mac_chains];
    for (std::uint32_t k = 0; k < Q::width + u8_mac_chains; ++k) x[k] = 0x01020304u * (k % 3 + 1);
    Q::ivec xv = Q::loadi(x);
    Q::ivec acc[u8_mac_chains];  // distinct starting values, as in int_mac_probe
    for (int k = 0; k < u8_mac_chains; ++k) acc[k] = Q::dp(Q::zero_i(), Q::loadi(x + k), 0x03FE02FDu + static_cast<std::uint32_t>(k));
    for (long i = 0; i < iters; ++i) {
#if defined(__GNUC__) && defined(__x86_64__)
        __asm__ volatile("" : "+v"(xv));  // keeps the compiler from folding the loop-invariant products
#elif defined(__GNUC__) && defined(__aarch64__)
        __asm__ volatile("" : "+w"(xv));
#endif
        NEMF_KERNEL_UNROLL
        for (int k = 0; k < u8_mac_chains; ++k) acc[k] = Q::dp(acc[k], xv, 0x7F81FF01u);
    }
    std::int64_t sum = 0;
    std::int32_t lanes[Q::width];
    for (const auto& a : acc) {
        std::memcpy(lanes, &a, sizeof lanes);
        sum += lanes[0];
    }
    return sum;
#else
    (void)iters;
    return 0;
#endif
}

}  // inline namespace NEMF_KERNELS_BACKEND_NS
}  // namespace kernels
}  // namespace nemf
