// nemf kernels, exact integer arithmetic: int8 x int16 products summed exactly (the integer-only
// decoder, fixed_point.hpp). The contract is in nemf/kernels.hpp; the backends' multiply-accumulate
// operations (int_ops) are in int_exact_<backend>.hpp.
// No include guard: included once in a compile-time build, once per backend by dispatch.hpp.

#include <cstddef>
#include <cstdint>
#include <cstring>

#include "nemf/detail/kernels/backend.hpp"

// ---- Exact integer products, for the integer-only decoder (fixed_point.hpp) -------------------
// int8 weights times int16 activations, summed exactly. An integer sum has one value whatever the
// order, so every backend (and the Python reference) gets the same bits; the only care is that
// nothing overflows: |w x| <= 128 * 32768 = 2^22, and the columns go in chunks of at most 511, so
// every partial sum of a chunk (in a lane, or in the reduction across lanes) stays below
// 511 * 2^22 < 2^31 in int32; the chunk sums are added in int64.
namespace nemf {
namespace kernels {
NEMF_KERNELS_INLINE namespace NEMF_KERNELS_BACKEND_NS {
namespace detail {
// The end of the chunk that starts at c0: 256 columns, or all the rest when at most 511 remain (so
// a small remainder does not cost a reduction of its own).
constexpr std::uint32_t int_chunk_end(std::uint32_t c0, std::uint32_t n) noexcept { return n - c0 <= 511 ? n : c0 + 256; }
// The n < Width elements at p, zero-padded, through a full-width load (tails without masked loads).
template <std::uint32_t Width, class T, class Load>
inline auto load_int_padded(const T* p, std::uint32_t n, Load load) noexcept {
    T tmp[Width] = {};
    std::memcpy(tmp, p, n * sizeof(T));
    return load(tmp);
}
}  // namespace detail
}  // inline namespace NEMF_KERNELS_BACKEND_NS
}  // namespace kernels
}  // namespace nemf

#if defined(NEMF_KERNELS_AVX512_BW) || defined(NEMF_KERNELS_AVX2)
#include "nemf/detail/kernels/int_exact_x86.hpp"
#endif
#if defined(NEMF_KERNELS_AVX512_BW)
#include "nemf/detail/kernels/int_exact_avx512.hpp"
#elif defined(NEMF_KERNELS_AVX2)
#include "nemf/detail/kernels/int_exact_avx2.hpp"
#elif defined(NEMF_KERNELS_NEON)
#include "nemf/detail/kernels/int_exact_neon.hpp"
#endif
// Cortex-M with the DSP extension (M4 / M7, not M0+ / M3): dual 16-bit multiply-accumulates (Thumb-2).
#if !defined(NEMF_KERNELS_INT_SIMD) && !defined(NEMF_FORCE_SCALAR) && defined(__ARM_FEATURE_DSP) && \
    defined(__ARM_ARCH_PROFILE) && __ARM_ARCH_PROFILE == 'M' && defined(__thumb2__)
#define NEMF_KERNELS_ARM_DSP 1
#include "nemf/detail/kernels/int_exact_arm_dsp.hpp"
#endif

namespace nemf {
namespace kernels {
NEMF_KERNELS_INLINE namespace NEMF_KERNELS_BACKEND_NS {
namespace detail {
#if defined(NEMF_KERNELS_INT_SIMD)
// total[k] += the lane sum of a[k] for k < K, four at a time.
template <int K>
inline void reduce_sums(const int_ops::acc* a, std::int64_t* total) noexcept {
    int k = 0;
    for (; k + 4 <= K; k += 4) int_ops::reduce4(a + k, total + k);
    for (; k < K; ++k) total[k] += int_ops::reduce1(a[k]);
}
// out[f * ldo + r] = (add ? out[f * ldo + r] : 0) + total[f * R + r].
template <int R, int F>
inline void store_sums(const std::int64_t* total, std::int64_t* out, std::size_t ldo, bool add) noexcept {
    for (int f = 0; f < F; ++f)
        for (int r = 0; r < R; ++r) {
            std::int64_t& o = out[static_cast<std::size_t>(f) * ldo + r];
            o = (add ? o : 0) + total[f * R + r];
        }
}
// One step of a block: a[f * R + r] += wv[r] . x[f * ldx + c ...]; m < step: the x tail, zero-padded.
template <int R, int F, class W>
inline void madd_step(int_ops::acc* a, const W* wv, const std::int16_t* x, std::size_t ldx, std::uint32_t c,
                      std::uint32_t m = int_ops::step) noexcept {
    for (int f = 0; f < F; ++f) {
        const std::int16_t* xf = x + static_cast<std::size_t>(f) * ldx + c;
        const int_ops::xvec xv = m < int_ops::step ? int_ops::load_x_partial(xf, m) : int_ops::load_x(xf);
        for (int r = 0; r < R; ++r) a[f * R + r] = int_ops::madd(a[f * R + r], wv[r], xv);
    }
}
// A block of R rows x F frames, in chunks of 256 columns (int_chunk_end).
template <int R, int F>
inline void dot_i8_i16_block(const std::int8_t* w, std::size_t w_stride, const std::int16_t* x, std::size_t ldx,
                             std::uint32_t n, std::int64_t* out, std::size_t ldo, bool accumulate) noexcept {
    using I = int_ops;
    static_assert(256 % I::step == 0, "a chunk is whole steps");
    constexpr int K = R * F;
    std::int64_t total[K] = {};  // [f * R + r]
    const std::uint32_t full = n - n % I::step;
    for (std::uint32_t c0 = 0, c1 = 0; c0 < n; c0 = c1) {
        c1 = int_chunk_end(c0, n);
        typename I::acc a[K];
        for (int k = 0; k < K; ++k) a[k] = I::zero();
        const std::uint32_t c1_full = c1 < full ? c1 : full;
        std::uint32_t c = c0;
        for (; c < c1_full; c += I::step) {
            typename I::wvec wv[R];
            for (int r = 0; r < R; ++r) wv[r] = I::load_w(w + static_cast<std::size_t>(r) * w_stride + c);
            madd_step<R, F>(a, wv, x, ldx, c);
        }
        if (c < c1) {  // the tail, zero-padded: 0 * 0 adds nothing
            const std::uint32_t m = c1 - c;
            typename I::wvec wv[R];
            for (int r = 0; r < R; ++r) wv[r] = I::load_w_partial(w + static_cast<std::size_t>(r) * w_stride + c, m);
            madd_step<R, F>(a, wv, x, ldx, c, m);
        }
        reduce_sums<K>(a, total);
    }
    store_sums<R, F>(total, out, ldo, accumulate);
}
// Batched: the same sums with the weights of R rows x one chunk widened to int16 once (wb: R rows
// of 512, zero-padded to whole steps) and used for every frame.
template <int R, int F>
inline void dot_w16_chunk(const std::int16_t* wb, const std::int16_t* x, std::size_t ldx, std::uint32_t m,
                          std::int64_t* out, std::size_t ldo, bool add) noexcept {
    using I = int_ops;
    constexpr int K = R * F;
    typename I::acc a[K];
    for (int k = 0; k < K; ++k) a[k] = I::zero();
    const std::uint32_t full = m - m % I::step;
    std::uint32_t c = 0;
    typename I::xvec wv[R];
    for (; c < full; c += I::step) {
        for (int r = 0; r < R; ++r) wv[r] = I::load_x(wb + r * 512 + c);
        madd_step<R, F>(a, wv, x, ldx, c);
    }
    if (c < m) {  // the tail: wb is zero-padded, x is read only up to m
        for (int r = 0; r < R; ++r) wv[r] = I::load_x(wb + r * 512 + c);
        madd_step<R, F>(a, wv, x, ldx, c, m - c);
    }
    std::int64_t total[K] = {};
    reduce_sums<K>(a, total);
    store_sums<R, F>(total, out, ldo, add);
}
#endif
}  // namespace detail

// The public calls (their contract: nemf/kernels.hpp).

inline void dot_i8_i16(const std::int8_t* w, std::size_t w_stride, std::uint32_t rows, const std::int16_t* x,
                       std::size_t ldx, std::uint32_t n, std::size_t frames, std::int64_t* out, std::size_t ldo,
                       bool accumulate) noexcept {
#if defined(NEMF_KERNELS_INT_SIMD)
    using I = detail::int_ops;
    constexpr int R1 = static_cast<int>(I::single_rows);
    constexpr int RB = static_cast<int>(I::batch_rows), FB = static_cast<int>(I::batch_frames);
    std::uint32_t r = 0;
    if (frames == 1) {  // limited by reading the weights: many rows in flight at once
        for (; r + R1 <= rows; r += R1)
            detail::dot_i8_i16_block<R1, 1>(w + std::size_t{r} * w_stride, w_stride, x, ldx, n, out + r, ldo, accumulate);
    } else {
        // Many frames: each chunk of RB rows is widened to int16 once and used by every frame.
        alignas(64) std::int16_t wb[RB * 512];
        for (; r + RB <= rows; r += RB)
            for (std::uint32_t c0 = 0, c1 = 0; c0 < n; c0 = c1) {
                c1 = detail::int_chunk_end(c0, n);
                const std::uint32_t m = c1 - c0;
                for (int q = 0; q < RB; ++q) {
                    const std::int8_t* src = w + (std::size_t{r} + q) * w_stride + c0;
                    std::int16_t* dst = wb + q * 512;
                    std::uint32_t c = 0;
                    for (; c + I::step <= m; c += I::step) I::store16(dst + c, I::load_w(src + c));
                    if (c < m) I::store16(dst + c, I::load_w_partial(src + c, m - c));  // zero-padded to the step
                }
                const bool add = accumulate || c0 > 0;
                std::size_t f = 0;
                for (; f + FB <= frames; f += FB)
                    detail::dot_w16_chunk<RB, FB>(wb, x + f * ldx + c0, ldx, m, out + f * ldo + r, ldo, add);
                for (; f < frames; ++f) detail::dot_w16_chunk<RB, 1>(wb, x + f * ldx + c0, ldx, m, out + f * ldo + r, ldo, add);
            }
    }
    for (; r < rows; ++r)
        for (std::size_t f = 0; f < frames; ++f)
            detail::dot_i8_i16_block<1, 1>(w + std::size_t{r} * w_stride, w_stride, x + f * ldx, ldx, n, out + f * ldo + r,
                                           ldo, accumulate);
#elif defined(NEMF_KERNELS_ARM_DSP)
    detail::arm_dsp::dot_i8_i16(w, w_stride, rows, x, ldx, n, frames, out, ldo, accumulate);
#else
    for (std::size_t f = 0; f < frames; ++f)
        for (std::uint32_t r = 0; r < rows; ++r) {
            const std::int8_t* row = w + std::size_t{r} * w_stride;
            const std::int16_t* xf = x + f * ldx;
            std::int64_t total = 0;
            for (std::uint32_t c0 = 0, c1 = 0; c0 < n; c0 = c1) {
                c1 = detail::int_chunk_end(c0, n);
                std::int32_t acc = 0;  // at most 511 products of at most 2^22
                for (std::uint32_t c = c0; c < c1; ++c) acc += std::int32_t{row[c]} * std::int32_t{xf[c]};
                total += acc;
            }
            out[f * ldo + r] = (accumulate ? out[f * ldo + r] : 0) + total;
        }
#endif
}

constexpr std::uint32_t int_macs_per_step() noexcept {
#if defined(NEMF_KERNELS_INT_SIMD)
    return detail::int_ops::step;
#elif defined(NEMF_KERNELS_ARM_DSP)
    return 2;  // one smlad
#else
    return 0;
#endif
}

inline std::int64_t int_mac_probe(long iters) noexcept {
#if defined(NEMF_KERNELS_INT_SIMD)
    using I = detail::int_ops;
    std::int8_t w[I::step + int_mac_chains];
    std::int16_t x[I::step];
    for (std::uint32_t k = 0; k < I::step + int_mac_chains; ++k) w[k] = static_cast<std::int8_t>(k % 7 - 3);
    for (std::uint32_t k = 0; k < I::step; ++k) x[k] = static_cast<std::int16_t>(k % 5 - 2);
    I::wvec wv = I::load_w(w);
    const I::xvec xv = I::load_x(x);
    I::acc acc[int_mac_chains];  // distinct starting values: identical chains could be merged into one
    for (int k = 0; k < int_mac_chains; ++k) acc[k] = I::madd(I::zero(), I::load_w(w + k), xv);
    for (long i = 0; i < iters; ++i) {
#if defined(__GNUC__) && defined(__x86_64__)
        __asm__ volatile("" : "+v"(wv));  // keeps the compiler from folding the loop-invariant products
#elif defined(__GNUC__) && defined(__aarch64__)
        __asm__ volatile("" : "+w"(wv));
#endif
        NEMF_KERNEL_UNROLL
        for (int k = 0; k < int_mac_chains; ++k) acc[k] = I::madd(acc[k], wv, xv);
    }
    std::int64_t sum = 0;
    for (const auto& a : acc) sum += I::reduce1(a);
    return sum;
#elif defined(NEMF_KERNELS_ARM_DSP)
    std::int32_t wv = 0x0003FFFD, xv = 0x0002FFFE;  // the int16 pairs [-3, 3] and [-2, 2]
    std::int32_t acc[int_mac_chains];  // distinct starting values: identical chains could be merged into one
    for (int k = 0; k < int_mac_chains; ++k) acc[k] = k;
    for (long i = 0; i < iters; ++i) {
        __asm__ volatile("" : "+r"(wv), "+r"(xv));  // keeps the compiler from folding the loop-invariant products
        NEMF_KERNEL_UNROLL
        for (int k = 0; k < int_mac_chains; ++k) acc[k] = __smlad(wv, xv, acc[k]);
    }
    std::int64_t sum = 0;
    for (const auto a : acc) sum += a;
    return sum;
#else
    (void)iters;
    return 0;
#endif
}

}  // inline namespace NEMF_KERNELS_BACKEND_NS
}  // namespace kernels
}  // namespace nemf
