// nemf kernels, f32 arithmetic: dense products (row-major and feature-major) over weights of any storage
// type, and the fused bias + LayerNorm + ReLU. The contract is in nemf/kernels.hpp; the backends' weight
// loaders and register blockings are in float_<backend>.hpp.
// No include guard: included once in a compile-time build, once per backend by dispatch.hpp.

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <type_traits>

#include "nemf/detail/kernels/backend.hpp"
#include "nemf/precision.hpp"

namespace nemf {
namespace kernels {
NEMF_KERNELS_INLINE namespace NEMF_KERNELS_BACKEND_NS {
namespace detail {

// Weight loaders: S::width consecutive weights of storage type T as one f32 vector (exact: every
// f16, bf16, int8 and int16 value is an f32). The generic one converts element by element (the
// scalar backend, and SIMD backends without a conversion instruction); f32 is the plain load.
template <class S, class T>
struct weight_loader {
    using vec = typename S::vec;
    static vec load(const T* p) noexcept {
        float tmp[S::width];
        for (std::uint32_t i = 0; i < S::width; ++i) tmp[i] = nemf::to_float(p[i]);
        return S::load(tmp);
    }
    static vec load_partial(const T* p, std::uint32_t n) noexcept {
        float tmp[S::width] = {};
        for (std::uint32_t i = 0; i < n; ++i) tmp[i] = nemf::to_float(p[i]);
        return S::load(tmp);
    }
};
template <class S>
struct weight_loader<S, float> {
    using vec = typename S::vec;
    static vec load(const float* p) noexcept { return S::load(p); }
    static vec load_partial(const float* p, std::uint32_t n) noexcept { return S::load_partial(p, n); }
};

// A tail of n < width elements copied into a zeroed full vector's worth (zero bits are 0 in every type).
template <class L, class T, std::uint32_t Width>
inline auto load_padded(const T* p, std::uint32_t n) noexcept {
    T tmp[Width];
    std::memset(tmp, 0, sizeof tmp);
    std::memcpy(tmp, p, n * sizeof(T));
    return L::load(tmp);
}

}  // namespace detail
}  // inline namespace NEMF_KERNELS_BACKEND_NS
}  // namespace kernels
}  // namespace nemf

#if defined(NEMF_KERNELS_AVX512)
#include "nemf/detail/kernels/float_avx512.hpp"
#elif defined(NEMF_KERNELS_AVX2)
#include "nemf/detail/kernels/float_avx2.hpp"
#elif defined(NEMF_KERNELS_NEON)
#include "nemf/detail/kernels/float_neon.hpp"
#else
#include "nemf/detail/kernels/float_scalar.hpp"
#endif

namespace nemf {
namespace kernels {
NEMF_KERNELS_INLINE namespace NEMF_KERNELS_BACKEND_NS {
namespace detail {

// out[0:n] = W[0:n] as f32 (times *scale when scale is not null). Vector and tail give the same
// value: the conversion is exact and the multiply is one IEEE f32 product either way.
template <class S, class T>
inline void dequantize_segment(const T* w, std::uint32_t n, const float* scale, float* out) noexcept {
    using WL = weight_loader<S, T>;
    std::uint32_t k = 0;
    if (scale != nullptr) {
        const typename S::vec sv = S::set1(*scale);
        for (; k + S::width <= n; k += S::width) S::store(out + k, S::mul(WL::load(w + k), sv));
        for (; k < n; ++k) out[k] = nemf::to_float(w[k]) * *scale;
    } else {
        for (; k + S::width <= n; k += S::width) S::store(out + k, WL::load(w + k));
        for (; k < n; ++k) out[k] = nemf::to_float(w[k]);
    }
}

// y + scale * s: one fused multiply-add where the compiler reports a fast one (__FP_FAST_FMAF,
// FP_FAST_FMAF: std::fma is then one instruction), else the plain expression. Written out because
// GCC's contraction of a * b + c differed between register blocks of different shapes, so that
// gemm_accumulate did not give gemv_accumulate's bits for int8 / int16 rows.
inline float scaled_add(float y, float scale, float s) noexcept {
#if defined(__FP_FAST_FMAF) || defined(FP_FAST_FMAF)
    return std::fma(scale, s, y);
#else
    return y + scale * s;
#endif
}

// Register block: R weight rows times F frames. y[f * ldy + r] += W[r, 0:n] . x[f * ldx + 0:n], the
// weights of type T converted to f32 in registers (weight_loader); with `scales` (int8 / int16 rows)
// the sum of row r is multiplied by scales[r] before it is added.
template <class S, int R, int F, class T>
inline void dense_block(const T* w, std::size_t w_stride, const float* x, std::size_t ldx, std::uint32_t n,
                        float* y, std::size_t ldy, const float* scales = nullptr) noexcept {
    using WL = weight_loader<S, T>;
    using vec = typename S::vec;
    vec acc[R][F];
    NEMF_KERNEL_UNROLL
    for (int r = 0; r < R; ++r) {
        NEMF_KERNEL_UNROLL
        for (int f = 0; f < F; ++f) acc[r][f] = S::zero();
    }
    std::uint32_t k = 0;
    for (; k + S::width <= n; k += S::width) {
        vec wv[R];
        NEMF_KERNEL_UNROLL
        for (int r = 0; r < R; ++r) wv[r] = WL::load(w + static_cast<std::size_t>(r) * w_stride + k);
        NEMF_KERNEL_UNROLL
        for (int f = 0; f < F; ++f) {
            const vec xv = S::load(x + static_cast<std::size_t>(f) * ldx + k);
            NEMF_KERNEL_UNROLL
            for (int r = 0; r < R; ++r) acc[r][f] = S::fma(wv[r], xv, acc[r][f]);
        }
    }
    if (k < n) {
        const std::uint32_t rest = n - k;
        vec wv[R];
        NEMF_KERNEL_UNROLL
        for (int r = 0; r < R; ++r) wv[r] = WL::load_partial(w + static_cast<std::size_t>(r) * w_stride + k, rest);
        NEMF_KERNEL_UNROLL
        for (int f = 0; f < F; ++f) {
            const vec xv = S::load_partial(x + static_cast<std::size_t>(f) * ldx + k, rest);
            NEMF_KERNEL_UNROLL
            for (int r = 0; r < R; ++r) acc[r][f] = S::fma(wv[r], xv, acc[r][f]);
        }
    }
    NEMF_KERNEL_UNROLL
    for (int f = 0; f < F; ++f) {
        NEMF_KERNEL_UNROLL
        for (int r = 0; r < R; ++r) {
            const float s = S::sum(acc[r][f]);
            float& yo = y[static_cast<std::size_t>(f) * ldy + static_cast<std::size_t>(r)];
            yo = scales != nullptr ? scaled_add(yo, scales[r], s) : yo + s;
        }
    }
}

// The last `rest` (< F) frames of a row block in one register block of `rest` frames, so that the
// block's weights are loaded once for all of them (the blocking changes no sum).
template <class S, int R, int F, class T>
inline void dense_block_rest(std::size_t rest, const T* w, std::size_t w_stride, const float* x, std::size_t ldx,
                             std::uint32_t n, float* y, std::size_t ldy, const float* scales) noexcept {
    if constexpr (F > 1) {
        if (rest == static_cast<std::size_t>(F - 1))
            dense_block<S, R, F - 1>(w, w_stride, x, ldx, n, y, ldy, scales);
        else
            dense_block_rest<S, R, F - 1>(rest, w, w_stride, x, ldx, n, y, ldy, scales);
    }
}

// Rows in blocks of R (then single rows), frames in blocks of F (then one block of the rest).
template <class S, int R, int F, class T>
inline void dense_rows(const T* w, std::size_t w_stride, std::uint32_t rows, const float* x, std::size_t ldx,
                       std::uint32_t n, std::size_t batch, float* y, std::size_t ldy,
                       const float* scales = nullptr) noexcept {
    std::uint32_t o = 0;
    for (; o + R <= rows; o += R) {
        const T* wo = w + static_cast<std::size_t>(o) * w_stride;
        const float* so = scales ? scales + o : nullptr;
        std::size_t f = 0;
        for (; f + F <= batch; f += F) dense_block<S, R, F>(wo, w_stride, x + f * ldx, ldx, n, y + f * ldy + o, ldy, so);
        if (f < batch) dense_block_rest<S, R, F>(batch - f, wo, w_stride, x + f * ldx, ldx, n, y + f * ldy + o, ldy, so);
    }
    for (; o < rows; ++o) {
        const T* wo = w + static_cast<std::size_t>(o) * w_stride;
        const float* so = scales ? scales + o : nullptr;
        std::size_t f = 0;
        for (; f + F <= batch; f += F) dense_block<S, 1, F>(wo, w_stride, x + f * ldx, ldx, n, y + f * ldy + o, ldy, so);
        if (f < batch) dense_block_rest<S, 1, F>(batch - f, wo, w_stride, x + f * ldx, ldx, n, y + f * ldy + o, ldy, so);
    }
}

// Feature-major register block: R outputs times FV vectors of frames (frames in the lanes).
// out[r * ldo + lane] (+)= sum_{j < n} A(r, j) * in[j * ldi + lane], one broadcast element of A per r and
// j, no horizontal sums. A(r, j) = w[r * w_stride + j] (the forward product, Transposed false) or
// w[j * w_stride + r] (the transposed product of the gradients, field_backward.hpp). The block's sum
// starts from zero and is added to `out` at the end (or overwrites it when accumulate is false); each
// lane's order depends only on n, whatever the blocking.
template <class S, int R, int FV, bool Transposed = false>
inline void dense_t_block(const float* w, std::size_t w_stride, const float* in, std::size_t ldi, std::uint32_t n,
                          float* out, std::size_t ldo, bool accumulate = true) noexcept {
    using vec = typename S::vec;
    constexpr std::uint32_t W = S::width;
    vec acc[R][FV];
    NEMF_KERNEL_UNROLL
    for (int r = 0; r < R; ++r) {
        NEMF_KERNEL_UNROLL
        for (int v = 0; v < FV; ++v) acc[r][v] = S::zero();
    }
    for (std::uint32_t j = 0; j < n; ++j) {
        vec xv[FV];
        const float* xj = in + static_cast<std::size_t>(j) * ldi;
        NEMF_KERNEL_UNROLL
        for (int v = 0; v < FV; ++v) xv[v] = S::load(xj + static_cast<std::size_t>(v) * W);
        NEMF_KERNEL_UNROLL
        for (int r = 0; r < R; ++r) {
            const vec wb = S::set1(Transposed ? w[static_cast<std::size_t>(j) * w_stride + static_cast<std::size_t>(r)]
                                              : w[static_cast<std::size_t>(r) * w_stride + j]);
            NEMF_KERNEL_UNROLL
            for (int v = 0; v < FV; ++v) acc[r][v] = S::fma(wb, xv[v], acc[r][v]);
        }
    }
    NEMF_KERNEL_UNROLL
    for (int r = 0; r < R; ++r) {
        NEMF_KERNEL_UNROLL
        for (int v = 0; v < FV; ++v) {
            float* y = out + static_cast<std::size_t>(r) * ldo + static_cast<std::size_t>(v) * W;
            S::store(y, accumulate ? S::add(S::load(y), acc[r][v]) : acc[r][v]);
        }
    }
}

constexpr std::uint32_t gemm_t_chunk = 64;

template <class S, int R, int FV>
inline void dense_t_row_block(const float* w, std::size_t w_stride, const float* xt, std::size_t ldx, std::uint32_t n,
                              std::size_t vecs, float* yt, std::size_t ldy, const float* = nullptr) noexcept {
    constexpr std::uint32_t W = S::width;
    for (std::uint32_t k = 0; k < n; k += gemm_t_chunk) {
        const std::uint32_t kn = n - k < gemm_t_chunk ? n - k : gemm_t_chunk;
        const float* xk = xt + static_cast<std::size_t>(k) * ldx;
        std::size_t v = 0;
        for (; v + FV <= vecs; v += FV) dense_t_block<S, R, FV>(w + k, w_stride, xk + v * W, ldx, kn, yt + v * W, ldy);
        for (; v < vecs; ++v) dense_t_block<S, R, 1>(w + k, w_stride, xk + v * W, ldx, kn, yt + v * W, ldy);
    }
}

// Other storage types: each chunk of R rows x gemm_t_chunk columns is converted once into an f32
// block on the stack (dequantize_segment: exactly the values dequantize() gives) and then used for
// every vector of frames, so the conversion costs 1 / (frames per pass) of the FMAs.
template <class S, int R, int FV, class T>
inline void dense_t_row_block(const T* w, std::size_t w_stride, const float* xt, std::size_t ldx, std::uint32_t n,
                              std::size_t vecs, float* yt, std::size_t ldy, const float* scales) noexcept {
    constexpr std::uint32_t W = S::width;
    alignas(64) float block[R * gemm_t_chunk];
    for (std::uint32_t k = 0; k < n; k += gemm_t_chunk) {
        const std::uint32_t kn = n - k < gemm_t_chunk ? n - k : gemm_t_chunk;
        NEMF_KERNEL_UNROLL
        for (int r = 0; r < R; ++r)
            dequantize_segment<S>(w + static_cast<std::size_t>(r) * w_stride + k, kn, scales ? scales + r : nullptr,
                                  block + r * gemm_t_chunk);
        const float* xk = xt + static_cast<std::size_t>(k) * ldx;
        std::size_t v = 0;
        for (; v + FV <= vecs; v += FV) dense_t_block<S, R, FV>(block, gemm_t_chunk, xk + v * W, ldx, kn, yt + v * W, ldy);
        for (; v < vecs; ++v) dense_t_block<S, R, 1>(block, gemm_t_chunk, xk + v * W, ldx, kn, yt + v * W, ldy);
    }
}

template <class S, int R, int FV, class T>
inline void dense_t_rows(const T* w, std::size_t w_stride, std::uint32_t rows, const float* xt, std::size_t ldx,
                         std::uint32_t n, std::size_t lanes, float* yt, std::size_t ldy,
                         const float* scales = nullptr) noexcept {
    const std::size_t vecs = (lanes + S::width - 1) / S::width;
    std::uint32_t o = 0;
    for (; o + R <= rows; o += R)
        dense_t_row_block<S, R, FV>(w + static_cast<std::size_t>(o) * w_stride, w_stride, xt, ldx, n, vecs,
                                    yt + static_cast<std::size_t>(o) * ldy, ldy, scales ? scales + o : nullptr);
    for (; o < rows; ++o)
        dense_t_row_block<S, 1, FV>(w + static_cast<std::size_t>(o) * w_stride, w_stride, xt, ldx, n, vecs,
                                    yt + static_cast<std::size_t>(o) * ldy, ldy, scales ? scales + o : nullptr);
}

// Calls fn(typed data pointer, row scales or null) for the storage type of w.
template <class Fn>
inline void with_weights(const weight_view& w, Fn&& fn) noexcept {
    switch (w.type) {
        case dtype::f32: fn(static_cast<const float*>(w.data), static_cast<const float*>(nullptr)); break;
        case dtype::f16: fn(static_cast<const f16_t*>(w.data), static_cast<const float*>(nullptr)); break;
        case dtype::bf16: fn(static_cast<const bf16_t*>(w.data), static_cast<const float*>(nullptr)); break;
        case dtype::i8: fn(static_cast<const std::int8_t*>(w.data), w.scales); break;
        case dtype::i16: fn(static_cast<const std::int16_t*>(w.data), w.scales); break;
    }
}
}  // namespace detail

// The public calls (their contract: nemf/kernels.hpp).

inline float dot(const float* a, const float* b, std::uint32_t n) noexcept {
    float y = 0.0f;
    detail::dense_block<detail::ops, 1, 1>(a, 0, b, 0, n, &y, 0);
    return y;
}

inline void gemv_accumulate(const float* w, std::size_t w_stride, std::uint32_t rows, const float* x, std::uint32_t n,
                            float* y) noexcept {
    detail::dense_rows<detail::ops, detail::gemv_rows, 1>(w, w_stride, rows, x, 0, n, 1, y, 0);
}

inline void gemm_accumulate(const float* w, std::size_t w_stride, std::uint32_t rows, const float* x, std::size_t ldx,
                            std::uint32_t n, std::size_t batch, float* y, std::size_t ldy) noexcept {
    if (batch == 1) {
        gemv_accumulate(w, w_stride, rows, x, n, y);
        return;
    }
    detail::dense_rows<detail::ops, detail::gemm_rows, detail::gemm_frames>(w, w_stride, rows, x, ldx, n, batch, y, ldy);
}

inline void gemv_accumulate(const weight_view& w, const float* x, float* y) noexcept {
    detail::with_weights(w, [&](auto p, const float* scales) {
        detail::dense_rows<detail::ops, detail::gemv_rows, 1>(p, w.stride, w.rows, x, 0, w.cols, 1, y, 0, scales);
    });
}

inline void gemm_accumulate(const weight_view& w, const float* x, std::size_t ldx, std::size_t batch, float* y,
                            std::size_t ldy) noexcept {
    if (batch == 1) {
        gemv_accumulate(w, x, y);
        return;
    }
    detail::with_weights(w, [&](auto p, const float* scales) {
        detail::dense_rows<detail::ops, detail::gemm_rows, detail::gemm_frames>(p, w.stride, w.rows, x, ldx, w.cols, batch,
                                                                                 y, ldy, scales);
    });
}

// Rows are taken in order, four at a time, each column's sum is one chain over the rows.
inline void gemv_t_accumulate(const weight_view& w, const float* y, float* x) noexcept {
    detail::with_weights(w, [&](auto p, const float* scales) {
        using S = detail::ops;
        using T = typename std::remove_cv<typename std::remove_pointer<decltype(p)>::type>::type;
        using WL = detail::weight_loader<S, T>;
        const std::uint32_t n = w.cols;
        std::uint32_t o = 0;
        for (; o < w.rows; o += 4) {
            const std::uint32_t m = w.rows - o < 4 ? w.rows - o : 4;
            float c[4] = {0, 0, 0, 0};
            const T* row[4];
            for (std::uint32_t r = 0; r < 4; ++r) {
                const std::uint32_t rr = r < m ? o + r : o;
                row[r] = p + static_cast<std::size_t>(rr) * w.stride;
                c[r] = r < m ? (scales ? y[rr] * scales[rr] : y[rr]) : 0.0f;
            }
            const typename S::vec c0 = S::set1(c[0]), c1 = S::set1(c[1]), c2 = S::set1(c[2]), c3 = S::set1(c[3]);
            std::uint32_t k = 0;
            for (; k + S::width <= n; k += S::width) {
                typename S::vec acc = S::load(x + k);
                acc = S::fma(WL::load(row[0] + k), c0, acc);
                acc = S::fma(WL::load(row[1] + k), c1, acc);
                acc = S::fma(WL::load(row[2] + k), c2, acc);
                acc = S::fma(WL::load(row[3] + k), c3, acc);
                S::store(x + k, acc);
            }
            for (; k < n; ++k) {
                float acc = x[k];
                for (std::uint32_t r = 0; r < 4; ++r) acc += nemf::to_float(row[r][k]) * c[r];
                x[k] = acc;
            }
        }
    });
}

// Non-f32 weights are converted to f32 once per pass (blocks of rows x 64 columns on the stack).
inline void gemm_t_accumulate(const weight_view& w, const float* xt, std::size_t ldx, std::size_t lanes, float* yt,
                              std::size_t ldy) noexcept {
    detail::with_weights(w, [&](auto p, const float* scales) {
        detail::dense_t_rows<detail::ops, detail::gemm_t_rows, detail::gemm_t_vecs>(p, w.stride, w.rows, xt, ldx, w.cols,
                                                                                     lanes, yt, ldy, scales);
    });
}

inline void dequantize(const weight_view& w, float* out, std::size_t ld) noexcept {
    detail::with_weights(w, [&](auto p, const float* scales) {
        for (std::uint32_t r = 0; r < w.rows; ++r)
            detail::dequantize_segment<detail::ops>(p + static_cast<std::size_t>(r) * w.stride, w.cols,
                                                    scales ? scales + r : nullptr, out + static_cast<std::size_t>(r) * ld);
    });
}

inline void gemm_t_accumulate(const float* w, std::size_t w_stride, std::uint32_t rows, const float* xt, std::size_t ldx,
                              std::uint32_t n, std::size_t lanes, float* yt, std::size_t ldy) noexcept {
    detail::dense_t_rows<detail::ops, detail::gemm_t_rows, detail::gemm_t_vecs>(w, w_stride, rows, xt, ldx, n, lanes, yt,
                                                                                 ldy);
}

inline void layer_norm_relu_t(float* xt, std::size_t ldx, std::uint32_t n, std::size_t lanes, const float* gamma,
                              const float* beta, float eps, bool relu) noexcept {
    using S = detail::ops;
    using vec = S::vec;
    constexpr std::uint32_t W = S::width;
    if (n == 0) return;
    const vec inv_n = S::set1(1.0f / static_cast<float>(n));
    for (std::size_t f = 0; f < lanes; f += W) {
        float* x = xt + f;
        vec mean = S::zero();
        if (gamma != nullptr) {
            // Eight partial sums per lane (features o, o + 8, ...), then a fixed tree.
            vec p[8];
            for (int q = 0; q < 8; ++q) p[q] = S::zero();
            std::uint32_t o = 0;
            for (; o + 8 <= n; o += 8)
                for (std::uint32_t q = 0; q < 8; ++q) p[q] = S::add(p[q], S::load(x + static_cast<std::size_t>(o + q) * ldx));
            for (int q = 0; o < n; ++o, ++q) p[q] = S::add(p[q], S::load(x + static_cast<std::size_t>(o) * ldx));
            mean = S::mul(S::add(S::add(S::add(p[0], p[4]), S::add(p[1], p[5])), S::add(S::add(p[2], p[6]), S::add(p[3], p[7]))),
                          inv_n);
            for (int q = 0; q < 8; ++q) p[q] = S::zero();
            for (o = 0; o + 8 <= n; o += 8)
                for (std::uint32_t q = 0; q < 8; ++q) {
                    const vec d = S::sub(S::load(x + static_cast<std::size_t>(o + q) * ldx), mean);
                    p[q] = S::fma(d, d, p[q]);
                }
            for (int q = 0; o < n; ++o, ++q) {
                const vec d = S::sub(S::load(x + static_cast<std::size_t>(o) * ldx), mean);
                p[q] = S::fma(d, d, p[q]);
            }
            const vec s0 = S::add(S::add(p[0], p[4]), S::add(p[1], p[5]));
            const vec s1 = S::add(S::add(p[2], p[6]), S::add(p[3], p[7]));
            const vec inv_std = S::rsqrt_exact(S::add(S::mul(S::add(s0, s1), inv_n), S::set1(eps)));
            for (o = 0; o < n; ++o) {
                float* xo = x + static_cast<std::size_t>(o) * ldx;
                vec y = S::fma(S::mul(S::sub(S::load(xo), mean), inv_std), S::set1(gamma[o]), S::set1(beta[o]));
                if (relu) y = S::relu(y);
                S::store(xo, y);
            }
        } else if (relu) {
            for (std::uint32_t o = 0; o < n; ++o) {
                float* xo = x + static_cast<std::size_t>(o) * ldx;
                S::store(xo, S::relu(S::load(xo)));
            }
        }
    }
}

inline void bias_layer_norm_relu(float* x, std::uint32_t n, const float* bias, const float* gamma, const float* beta,
                                 float eps, bool relu) noexcept {
#if defined(NEMF_KERNELS_HAVE_SIMD)
    using S = detail::ops;
    using vec = S::vec;
    constexpr std::uint32_t W = S::width;
    const std::uint32_t full = n / W * W;
    if (bias != nullptr) {
        for (std::uint32_t i = 0; i < full; i += W) S::store(x + i, S::add(S::load(x + i), S::load(bias + i)));
        for (std::uint32_t i = full; i < n; ++i) x[i] += bias[i];
    }
    if (gamma != nullptr && n > 0) {
        vec s0 = S::zero(), s1 = S::zero();
        std::uint32_t i = 0;
        for (; i + 2 * W <= n; i += 2 * W) {
            s0 = S::add(s0, S::load(x + i));
            s1 = S::add(s1, S::load(x + i + W));
        }
        if (i + W <= n) s0 = S::add(s0, S::load(x + i)), i += W;
        float tail = 0.0f;
        for (; i < n; ++i) tail += x[i];
        const float mean = (S::sum(S::add(s0, s1)) + tail) / static_cast<float>(n);
        const vec vm = S::set1(mean);
        s0 = S::zero(), s1 = S::zero();
        for (i = 0; i + 2 * W <= n; i += 2 * W) {
            const vec d0 = S::sub(S::load(x + i), vm), d1 = S::sub(S::load(x + i + W), vm);
            s0 = S::fma(d0, d0, s0);
            s1 = S::fma(d1, d1, s1);
        }
        if (i + W <= n) {
            const vec d0 = S::sub(S::load(x + i), vm);
            s0 = S::fma(d0, d0, s0);
            i += W;
        }
        tail = 0.0f;
        for (; i < n; ++i) tail += (x[i] - mean) * (x[i] - mean);
        const float var = (S::sum(S::add(s0, s1)) + tail) / static_cast<float>(n);
        const float inv_std = 1.0f / std::sqrt(var + eps);
        const vec vs = S::set1(inv_std);
        for (i = 0; i < full; i += W) {
            vec y = S::fma(S::mul(S::sub(S::load(x + i), vm), vs), S::load(gamma + i), S::load(beta + i));
            if (relu) y = S::relu(y);
            S::store(x + i, y);
        }
        for (; i < n; ++i) {
            const float y = (x[i] - mean) * inv_std * gamma[i] + beta[i];
            x[i] = (relu && y < 0.0f) ? 0.0f : y;
        }
    } else if (relu) {
        std::uint32_t i = 0;
        for (; i < full; i += W) S::store(x + i, S::relu(S::load(x + i)));
        for (; i < n; ++i) x[i] = x[i] < 0.0f ? 0.0f : x[i];
    }
#else
    if (bias != nullptr)
        for (std::uint32_t i = 0; i < n; ++i) x[i] += bias[i];
    if (gamma != nullptr && n > 0) {
        float s[8] = {0, 0, 0, 0, 0, 0, 0, 0};
        std::uint32_t i = 0;
        for (; i + 8 <= n; i += 8)
            for (std::uint32_t k = 0; k < 8; ++k) s[k] += x[i + k];
        float tail = 0.0f;
        for (; i < n; ++i) tail += x[i];
        const float mean =
            (((s[0] + s[4]) + (s[1] + s[5])) + ((s[2] + s[6]) + (s[3] + s[7])) + tail) / static_cast<float>(n);
        float v[8] = {0, 0, 0, 0, 0, 0, 0, 0};
        for (i = 0; i + 8 <= n; i += 8)
            for (std::uint32_t k = 0; k < 8; ++k) {
                const float d = x[i + k] - mean;
                v[k] += d * d;
            }
        tail = 0.0f;
        for (; i < n; ++i) tail += (x[i] - mean) * (x[i] - mean);
        const float var =
            (((v[0] + v[4]) + (v[1] + v[5])) + ((v[2] + v[6]) + (v[3] + v[7])) + tail) / static_cast<float>(n);
        const float inv_std = 1.0f / std::sqrt(var + eps);
        for (i = 0; i < n; ++i) {
            const float y = (x[i] - mean) * inv_std * gamma[i] + beta[i];
            x[i] = (relu && y < 0.0f) ? 0.0f : y;
        }
    } else if (relu) {
        for (std::uint32_t i = 0; i < n; ++i) x[i] = x[i] < 0.0f ? 0.0f : x[i];
    }
#endif
}

}  // inline namespace NEMF_KERNELS_BACKEND_NS
}  // namespace kernels
}  // namespace nemf
