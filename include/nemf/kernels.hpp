// nemf: the compute kernels of the field on raw float arrays (dense layers, fused LayerNorm + ReLU).
//
// One backend is chosen at compile time from the compiler's target macros:
//   __AVX512F__             -> avx512 (16 lanes, masked tails)
//   __AVX2__ and __FMA__    -> avx2   (8 lanes, masked tails)
//   __ARM_NEON (aarch64)    -> neon   (4 lanes)
//   otherwise               -> scalar (portable, 8 partial sums)
// Define NEMF_FORCE_SCALAR to use the scalar backend whatever the flags. The library adds no compiler
// flags: a consumer who wants SIMD builds with e.g. -mavx2 -mfma, -mavx512f or -march=native.
// Each backend lives in its own inline namespace, so translation units built with different flags
// do not share (and silently mix) kernel definitions.
//
// Summation order. Every dot product W[o,:] . x[f,:] is accumulated in one vector register, lane by
// lane over the columns in steps of the vector width (the tail zero-padded), then reduced by a fixed
// tree. The order depends only on n, never on which rows or frames share a register block, so the
// batched kernel gives bit-identical results to the single-frame one.
//
// The integer-only decoder's exact int8 x int16 products (dot_i8_i16, at the end) use the same
// backends: AVX-512 BW (VNNI's vpdpwssd where available), AVX2, NEON, or plain loops.
//
// Everything is noexcept, allocates nothing, keeps no state and never reads outside the arrays it is
// given (tails use masked loads or a zero-padded copy).
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <type_traits>

#include "nemf/precision.hpp"

#if !defined(NEMF_FORCE_SCALAR)
#if defined(__AVX512F__)
#define NEMF_KERNELS_AVX512 1
#include <immintrin.h>
#elif defined(__AVX2__) && defined(__FMA__)
#define NEMF_KERNELS_AVX2 1
#include <immintrin.h>
#elif defined(__ARM_NEON) && defined(__aarch64__)
#define NEMF_KERNELS_NEON 1
#include <arm_neon.h>
#endif
#endif

#if defined(NEMF_KERNELS_AVX512)
#define NEMF_KERNELS_BACKEND_NS avx512
#elif defined(NEMF_KERNELS_AVX2)
#define NEMF_KERNELS_BACKEND_NS avx2
#elif defined(NEMF_KERNELS_NEON)
#define NEMF_KERNELS_BACKEND_NS neon
#else
#define NEMF_KERNELS_BACKEND_NS scalar
#endif
#if defined(NEMF_KERNELS_AVX512) || defined(NEMF_KERNELS_AVX2) || defined(NEMF_KERNELS_NEON)
#define NEMF_KERNELS_HAVE_SIMD 1
#endif

#if defined(__GNUC__) || defined(__clang__)
#define NEMF_KERNEL_UNROLL _Pragma("GCC unroll 16")
#else
#define NEMF_KERNEL_UNROLL
#endif

namespace nemf {
namespace kernels {
inline namespace NEMF_KERNELS_BACKEND_NS {
namespace detail {

// The portable "vector": 8 independent partial sums, which compilers may vectorise themselves.
struct scalar_ops {
    static constexpr std::uint32_t width = 8;
    struct vec {
        float v[8];
    };
    static vec zero() noexcept { return vec{{0, 0, 0, 0, 0, 0, 0, 0}}; }
    static vec load(const float* p) noexcept {
        vec r;
        for (int i = 0; i < 8; ++i) r.v[i] = p[i];
        return r;
    }
    static vec load_partial(const float* p, std::uint32_t n) noexcept {
        vec r = zero();
        for (std::uint32_t i = 0; i < n; ++i) r.v[i] = p[i];
        return r;
    }
    // With a hardware FMA, the fused form explicitly: a compiler allowed to contract a * b + c would
    // otherwise fuse some blocks and not others, and the batch == single guarantee would be lost.
    static vec fma(const vec& a, const vec& b, vec c) noexcept {
#if defined(__FP_FAST_FMAF) || defined(FP_FAST_FMAF)
        for (int i = 0; i < 8; ++i) c.v[i] = std::fma(a.v[i], b.v[i], c.v[i]);
#else
        for (int i = 0; i < 8; ++i) c.v[i] += a.v[i] * b.v[i];
#endif
        return c;
    }
    static float sum(const vec& s) noexcept {
        return ((s.v[0] + s.v[4]) + (s.v[1] + s.v[5])) + ((s.v[2] + s.v[6]) + (s.v[3] + s.v[7]));
    }
    static void store(float* p, const vec& a) noexcept {
        for (int i = 0; i < 8; ++i) p[i] = a.v[i];
    }
    static vec set1(float x) noexcept { return vec{{x, x, x, x, x, x, x, x}}; }
    static vec add(vec a, const vec& b) noexcept {
        for (int i = 0; i < 8; ++i) a.v[i] += b.v[i];
        return a;
    }
    static vec sub(vec a, const vec& b) noexcept {
        for (int i = 0; i < 8; ++i) a.v[i] -= b.v[i];
        return a;
    }
    static vec mul(vec a, const vec& b) noexcept {
        for (int i = 0; i < 8; ++i) a.v[i] *= b.v[i];
        return a;
    }
    static vec rsqrt_exact(vec a) noexcept {  // 1 / sqrt(a), correctly rounded steps
        for (int i = 0; i < 8; ++i) a.v[i] = 1.0f / std::sqrt(a.v[i]);
        return a;
    }
    static vec relu(vec a) noexcept {
        for (int i = 0; i < 8; ++i) a.v[i] = a.v[i] < 0.0f ? 0.0f : a.v[i];
        return a;
    }
};

#if defined(NEMF_KERNELS_AVX512)
struct simd_ops {
    static constexpr std::uint32_t width = 16;
    using vec = __m512;
    static vec zero() noexcept { return _mm512_setzero_ps(); }
    static vec load(const float* p) noexcept { return _mm512_loadu_ps(p); }
    static __mmask16 mask(std::uint32_t n) noexcept { return static_cast<__mmask16>((1u << n) - 1u); }
    static vec load_partial(const float* p, std::uint32_t n) noexcept { return _mm512_maskz_loadu_ps(mask(n), p); }
    static void store(float* p, vec v) noexcept { _mm512_storeu_ps(p, v); }
    static void store_partial(float* p, vec v, std::uint32_t n) noexcept { _mm512_mask_storeu_ps(p, mask(n), v); }
    static vec fma(vec a, vec b, vec c) noexcept { return _mm512_fmadd_ps(a, b, c); }
    static vec add(vec a, vec b) noexcept { return _mm512_add_ps(a, b); }
    static vec sub(vec a, vec b) noexcept { return _mm512_sub_ps(a, b); }
    static vec mul(vec a, vec b) noexcept { return _mm512_mul_ps(a, b); }
    static vec set1(float x) noexcept { return _mm512_set1_ps(x); }
    static vec rsqrt_exact(vec a) noexcept {
        return _mm512_div_ps(_mm512_set1_ps(1.0f), _mm512_maskz_sqrt_ps(0xFFFF, a));  // maskz: see sum()
    }
    // max(0, x) with NaN passed through (the second operand is returned when either is NaN).
    static vec relu(vec x) noexcept { return _mm512_maskz_max_ps(0xFFFF, _mm512_setzero_ps(), x); }
    // A fixed tree of 512-bit adds. The zero-masked shuffles avoid GCC 12's false "used uninitialized"
    // warnings from the intrinsics that take an undefined pass-through operand.
    static float sum(vec v) noexcept {
        __m512 s = _mm512_add_ps(v, _mm512_maskz_shuffle_f32x4(0xFFFF, v, v, 0xEE));
        s = _mm512_add_ps(s, _mm512_maskz_shuffle_f32x4(0xFFFF, s, s, 0x55));
        s = _mm512_add_ps(s, _mm512_maskz_permute_ps(0xFFFF, s, 0x4E));
        s = _mm512_add_ps(s, _mm512_maskz_permute_ps(0xFFFF, s, 0xB1));
        return _mm512_cvtss_f32(s);
    }
};
#elif defined(NEMF_KERNELS_AVX2)
struct simd_ops {
    static constexpr std::uint32_t width = 8;
    using vec = __m256;
    static vec zero() noexcept { return _mm256_setzero_ps(); }
    static vec load(const float* p) noexcept { return _mm256_loadu_ps(p); }
    static __m256i mask(std::uint32_t n) noexcept {
        return _mm256_cmpgt_epi32(_mm256_set1_epi32(static_cast<int>(n)), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
    }
    static vec load_partial(const float* p, std::uint32_t n) noexcept { return _mm256_maskload_ps(p, mask(n)); }
    static void store(float* p, vec v) noexcept { _mm256_storeu_ps(p, v); }
    static void store_partial(float* p, vec v, std::uint32_t n) noexcept { _mm256_maskstore_ps(p, mask(n), v); }
    static vec fma(vec a, vec b, vec c) noexcept { return _mm256_fmadd_ps(a, b, c); }
    static vec add(vec a, vec b) noexcept { return _mm256_add_ps(a, b); }
    static vec sub(vec a, vec b) noexcept { return _mm256_sub_ps(a, b); }
    static vec mul(vec a, vec b) noexcept { return _mm256_mul_ps(a, b); }
    static vec set1(float x) noexcept { return _mm256_set1_ps(x); }
    static vec rsqrt_exact(vec a) noexcept { return _mm256_div_ps(_mm256_set1_ps(1.0f), _mm256_sqrt_ps(a)); }
    static vec relu(vec x) noexcept { return _mm256_max_ps(_mm256_setzero_ps(), x); }
    static float sum(vec v) noexcept {
        __m128 q = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
        q = _mm_add_ps(q, _mm_movehl_ps(q, q));
        q = _mm_add_ss(q, _mm_shuffle_ps(q, q, 1));
        return _mm_cvtss_f32(q);
    }
};
#elif defined(NEMF_KERNELS_NEON)
struct simd_ops {
    static constexpr std::uint32_t width = 4;
    using vec = float32x4_t;
    static vec zero() noexcept { return vdupq_n_f32(0.0f); }
    static vec load(const float* p) noexcept { return vld1q_f32(p); }
    static vec load_partial(const float* p, std::uint32_t n) noexcept {
        float tmp[4] = {0, 0, 0, 0};
        std::memcpy(tmp, p, n * sizeof(float));
        return vld1q_f32(tmp);
    }
    static void store(float* p, vec v) noexcept { vst1q_f32(p, v); }
    static void store_partial(float* p, vec v, std::uint32_t n) noexcept {
        float tmp[4];
        vst1q_f32(tmp, v);
        std::memcpy(p, tmp, n * sizeof(float));
    }
    static vec fma(vec a, vec b, vec c) noexcept { return vfmaq_f32(c, a, b); }
    static vec add(vec a, vec b) noexcept { return vaddq_f32(a, b); }
    static vec sub(vec a, vec b) noexcept { return vsubq_f32(a, b); }
    static vec mul(vec a, vec b) noexcept { return vmulq_f32(a, b); }
    static vec set1(float x) noexcept { return vdupq_n_f32(x); }
    static vec rsqrt_exact(vec a) noexcept { return vdivq_f32(vdupq_n_f32(1.0f), vsqrtq_f32(a)); }
    static vec relu(vec x) noexcept { return vmaxq_f32(vdupq_n_f32(0.0f), x); }  // vmax propagates NaN
    static float sum(vec v) noexcept {
        const float32x2_t h = vadd_f32(vget_low_f32(v), vget_high_f32(v));
        return vget_lane_f32(vpadd_f32(h, h), 0);
    }
};
#endif

}  // namespace detail

#if defined(NEMF_KERNELS_AVX512)
constexpr const char* backend_name = "avx512";
#elif defined(NEMF_KERNELS_AVX2)
constexpr const char* backend_name = "avx2";
#elif defined(NEMF_KERNELS_NEON)
constexpr const char* backend_name = "neon";
#else
constexpr const char* backend_name = "scalar";
#endif

namespace detail {
#if defined(NEMF_KERNELS_HAVE_SIMD)
using ops = simd_ops;
#else
using ops = scalar_ops;
#endif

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

#if defined(NEMF_KERNELS_AVX512)
// The zero-masked forms avoid GCC 12's false "used uninitialized" warnings (see simd_ops::sum).
#if defined(__AVX512BW__) && defined(__AVX512VL__)
#define NEMF_KERNELS_AVX512_BW 1
#endif
template <>
struct weight_loader<simd_ops, std::int8_t> {
    static __m512 load(const std::int8_t* p) noexcept {
        return _mm512_maskz_cvtepi32_ps(0xFFFF, _mm512_maskz_cvtepi8_epi32(0xFFFF, _mm_loadu_si128(reinterpret_cast<const __m128i*>(p))));
    }
    static __m512 load_partial(const std::int8_t* p, std::uint32_t n) noexcept {
#if defined(NEMF_KERNELS_AVX512_BW)
        return _mm512_maskz_cvtepi32_ps(0xFFFF, _mm512_maskz_cvtepi8_epi32(0xFFFF, _mm_maskz_loadu_epi8(simd_ops::mask(n), p)));
#else
        return load_padded<weight_loader, std::int8_t, 16>(p, n);
#endif
    }
};
template <>
struct weight_loader<simd_ops, std::int16_t> {
    static __m512 load(const std::int16_t* p) noexcept {
        return _mm512_maskz_cvtepi32_ps(0xFFFF, _mm512_maskz_cvtepi16_epi32(0xFFFF, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p))));
    }
    static __m512 load_partial(const std::int16_t* p, std::uint32_t n) noexcept {
#if defined(NEMF_KERNELS_AVX512_BW)
        return _mm512_maskz_cvtepi32_ps(0xFFFF, _mm512_maskz_cvtepi16_epi32(0xFFFF, _mm256_maskz_loadu_epi16(simd_ops::mask(n), p)));
#else
        return load_padded<weight_loader, std::int16_t, 16>(p, n);
#endif
    }
};
template <>
struct weight_loader<simd_ops, f16_t> {
    static __m512 load(const f16_t* p) noexcept { return _mm512_maskz_cvtph_ps(0xFFFF, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p))); }
    static __m512 load_partial(const f16_t* p, std::uint32_t n) noexcept {
#if defined(NEMF_KERNELS_AVX512_BW)
        return _mm512_maskz_cvtph_ps(0xFFFF, _mm256_maskz_loadu_epi16(simd_ops::mask(n), p));
#else
        return load_padded<weight_loader, f16_t, 16>(p, n);
#endif
    }
};
template <>
struct weight_loader<simd_ops, bf16_t> {
    static __m512 widen(__m256i h) noexcept { return _mm512_castsi512_ps(_mm512_maskz_slli_epi32(0xFFFF, _mm512_maskz_cvtepu16_epi32(0xFFFF, h), 16)); }
    static __m512 load(const bf16_t* p) noexcept { return widen(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(p))); }
    static __m512 load_partial(const bf16_t* p, std::uint32_t n) noexcept {
#if defined(NEMF_KERNELS_AVX512_BW)
        return widen(_mm256_maskz_loadu_epi16(simd_ops::mask(n), p));
#else
        return load_padded<weight_loader, bf16_t, 16>(p, n);
#endif
    }
};
#elif defined(NEMF_KERNELS_AVX2)
template <>
struct weight_loader<simd_ops, std::int8_t> {
    static __m256 load(const std::int8_t* p) noexcept {
        return _mm256_cvtepi32_ps(_mm256_cvtepi8_epi32(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(p))));
    }
    static __m256 load_partial(const std::int8_t* p, std::uint32_t n) noexcept { return load_padded<weight_loader, std::int8_t, 8>(p, n); }
};
template <>
struct weight_loader<simd_ops, std::int16_t> {
    static __m256 load(const std::int16_t* p) noexcept {
        return _mm256_cvtepi32_ps(_mm256_cvtepi16_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p))));
    }
    static __m256 load_partial(const std::int16_t* p, std::uint32_t n) noexcept { return load_padded<weight_loader, std::int16_t, 8>(p, n); }
};
#if defined(__F16C__)
template <>
struct weight_loader<simd_ops, f16_t> {
    static __m256 load(const f16_t* p) noexcept { return _mm256_cvtph_ps(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p))); }
    static __m256 load_partial(const f16_t* p, std::uint32_t n) noexcept { return load_padded<weight_loader, f16_t, 8>(p, n); }
};
#endif
template <>
struct weight_loader<simd_ops, bf16_t> {
    static __m256 load(const bf16_t* p) noexcept {
        return _mm256_castsi256_ps(_mm256_slli_epi32(_mm256_cvtepu16_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p))), 16));
    }
    static __m256 load_partial(const bf16_t* p, std::uint32_t n) noexcept { return load_padded<weight_loader, bf16_t, 8>(p, n); }
};
#elif defined(NEMF_KERNELS_NEON)
template <>
struct weight_loader<simd_ops, std::int8_t> {
    static float32x4_t load(const std::int8_t* p) noexcept {
        std::uint32_t four;
        std::memcpy(&four, p, 4);
        const int16x8_t h = vmovl_s8(vreinterpret_s8_u32(vdup_n_u32(four)));
        return vcvtq_f32_s32(vmovl_s16(vget_low_s16(h)));
    }
    static float32x4_t load_partial(const std::int8_t* p, std::uint32_t n) noexcept { return load_padded<weight_loader, std::int8_t, 4>(p, n); }
};
template <>
struct weight_loader<simd_ops, std::int16_t> {
    static float32x4_t load(const std::int16_t* p) noexcept { return vcvtq_f32_s32(vmovl_s16(vld1_s16(p))); }
    static float32x4_t load_partial(const std::int16_t* p, std::uint32_t n) noexcept { return load_padded<weight_loader, std::int16_t, 4>(p, n); }
};
template <>
struct weight_loader<simd_ops, f16_t> {
    static float32x4_t load(const f16_t* p) noexcept {
        return vcvt_f32_f16(vreinterpret_f16_u16(vld1_u16(reinterpret_cast<const std::uint16_t*>(p))));
    }
    static float32x4_t load_partial(const f16_t* p, std::uint32_t n) noexcept { return load_padded<weight_loader, f16_t, 4>(p, n); }
};
template <>
struct weight_loader<simd_ops, bf16_t> {
    static float32x4_t load(const bf16_t* p) noexcept {
        return vreinterpretq_f32_u32(vshlq_n_u32(vmovl_u16(vld1_u16(reinterpret_cast<const std::uint16_t*>(p))), 16));
    }
    static float32x4_t load_partial(const bf16_t* p, std::uint32_t n) noexcept { return load_padded<weight_loader, bf16_t, 4>(p, n); }
};
#endif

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
            y[static_cast<std::size_t>(f) * ldy + static_cast<std::size_t>(r)] += scales != nullptr ? scales[r] * s : s;
        }
    }
}

// Rows in blocks of R (then single rows), frames in blocks of F (then single frames).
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
        for (; f < batch; ++f) dense_block<S, R, 1>(wo, w_stride, x + f * ldx, ldx, n, y + f * ldy + o, ldy, so);
    }
    for (; o < rows; ++o) {
        const T* wo = w + static_cast<std::size_t>(o) * w_stride;
        const float* so = scales ? scales + o : nullptr;
        std::size_t f = 0;
        for (; f + F <= batch; f += F) dense_block<S, 1, F>(wo, w_stride, x + f * ldx, ldx, n, y + f * ldy + o, ldy, so);
        for (; f < batch; ++f) dense_block<S, 1, 1>(wo, w_stride, x + f * ldx, ldx, n, y + f * ldy + o, ldy, so);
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

#if defined(NEMF_KERNELS_AVX512)
constexpr int gemv_rows = 8, gemm_rows = 4, gemm_frames = 6;  // 24 of 32 zmm hold accumulators
constexpr int gemm_t_rows = 6, gemm_t_vecs = 4;                // 24 of 32 zmm, 64 frames
#elif defined(NEMF_KERNELS_AVX2)
constexpr int gemv_rows = 4, gemm_rows = 2, gemm_frames = 5;  // 10 of 16 ymm
constexpr int gemm_t_rows = 4, gemm_t_vecs = 2;                // 8 of 16 ymm, 16 frames
#elif defined(NEMF_KERNELS_NEON)
constexpr int gemv_rows = 8, gemm_rows = 4, gemm_frames = 5;  // 20 of 32 q registers
constexpr int gemm_t_rows = 6, gemm_t_vecs = 4;                // 24 of 32 q registers, 16 frames
#else
constexpr int gemv_rows = 4, gemm_rows = 2, gemm_frames = 2;
constexpr int gemm_t_rows = 2, gemm_t_vecs = 1;
#endif
}  // namespace detail

// sum_k a[k] b[k] over n elements.
inline float dot(const float* a, const float* b, std::uint32_t n) noexcept {
    float y = 0.0f;
    detail::dense_block<detail::ops, 1, 1>(a, 0, b, 0, n, &y, 0);
    return y;
}

// y[o] += W[o, 0:n] . x  for o in [0, rows); row o of W starts at w + o * w_stride.
inline void gemv_accumulate(const float* w, std::size_t w_stride, std::uint32_t rows, const float* x, std::uint32_t n,
                            float* y) noexcept {
    detail::dense_rows<detail::ops, detail::gemv_rows, 1>(w, w_stride, rows, x, 0, n, 1, y, 0);
}

// Batched: y[f * ldy + o] += W[o, 0:n] . x[f * ldx + 0:n]  for o < rows, f < batch. Each block of
// weight rows is read once per batch (from L1) while the frames stream past it. Bit-identical to
// gemv_accumulate frame by frame.
inline void gemm_accumulate(const float* w, std::size_t w_stride, std::uint32_t rows, const float* x, std::size_t ldx,
                            std::uint32_t n, std::size_t batch, float* y, std::size_t ldy) noexcept {
    if (batch == 1) {
        gemv_accumulate(w, w_stride, rows, x, n, y);
        return;
    }
    detail::dense_rows<detail::ops, detail::gemm_rows, detail::gemm_frames>(w, w_stride, rows, x, ldx, n, batch, y, ldy);
}

// ---- The same kernels over a weight_view (any storage precision, precision.hpp) ----------------
// f32 views run exactly the f32 kernels above (same results, bit for bit). int8 / int16 views sum
// q[o, k] * x[k] in f32 and multiply the row's sum by its scale; f16 / bf16 convert in registers.

namespace detail {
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

// y[o] += sum_k W(o, k) x[k]  for o < w.rows, k < w.cols.
inline void gemv_accumulate(const weight_view& w, const float* x, float* y) noexcept {
    detail::with_weights(w, [&](auto p, const float* scales) {
        detail::dense_rows<detail::ops, detail::gemv_rows, 1>(p, w.stride, w.rows, x, 0, w.cols, 1, y, 0, scales);
    });
}

// x[k] += sum_o W(o, k) y[o]  for k < w.cols, o < w.rows (the transposed product, for gradients).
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

// Feature-major batched dense of a weight_view (see gemm_t_accumulate above):
// yt[o * ldy + f] += sum_k W(o, k) xt[k * ldx + f]  for o < w.rows, f < lanes (padded as there).
// Non-f32 weights are converted to f32 once per pass (blocks of rows x 64 columns on the stack).
inline void gemm_t_accumulate(const weight_view& w, const float* xt, std::size_t ldx, std::size_t lanes, float* yt,
                              std::size_t ldy) noexcept {
    detail::with_weights(w, [&](auto p, const float* scales) {
        detail::dense_t_rows<detail::ops, detail::gemm_t_rows, detail::gemm_t_vecs>(p, w.stride, w.rows, xt, ldx, w.cols,
                                                                                     lanes, yt, ldy, scales);
    });
}

// out[r * ld + c] = W(r, c) as f32 for r < w.rows, c < w.cols: the exact values the batched kernels
// use (q * scale rounded to f32 for int8 / int16; exact for f16 / bf16 / f32). Rows [r0, r1) of a
// tensor: dequantize(w.row_block(r0, r1 - r0), out, ld).
inline void dequantize(const weight_view& w, float* out, std::size_t ld) noexcept {
    detail::with_weights(w, [&](auto p, const float* scales) {
        for (std::uint32_t r = 0; r < w.rows; ++r)
            detail::dequantize_segment<detail::ops>(p + static_cast<std::size_t>(r) * w.stride, w.cols,
                                                    scales ? scales + r : nullptr, out + static_cast<std::size_t>(r) * ld);
    });
}

// Lanes of the feature-major kernels are processed in whole vectors: rows of xt / yt must hold
// round_up(lanes, lane_multiple) readable and writable floats (the padding lanes compute garbage
// that the caller ignores; keep them finite).
constexpr std::size_t lane_multiple = 16;

// Feature-major ("transposed") batched dense, frames in the vector lanes:
// yt[o * ldy + f] += sum_k W[o, k] * xt[k * ldx + f]  for o < rows, f < lanes. Every weight is read
// once per call and broadcast over the frames; there are no horizontal sums, which makes this the
// fast form from a few frames up. Each output accumulates over k in order (one FMA chain), so results
// differ from gemv_accumulate in the last bits.
inline void gemm_t_accumulate(const float* w, std::size_t w_stride, std::uint32_t rows, const float* xt, std::size_t ldx,
                              std::uint32_t n, std::size_t lanes, float* yt, std::size_t ldy) noexcept {
    detail::dense_t_rows<detail::ops, detail::gemm_t_rows, detail::gemm_t_vecs>(w, w_stride, rows, xt, ldx, n, lanes, yt,
                                                                                 ldy);
}

// Feature-major LayerNorm (+ ReLU) of `lanes` frames (padded as for gemm_t_accumulate): feature o of
// frame f is xt[o * ldx + f]. Same maths as bias_layer_norm_relu without the bias (two passes).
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

// In place over n features, fused: x += bias (if bias is not null); then, if gamma is not null,
// LayerNorm x = (x - mean) / sqrt(var + eps) * gamma + beta with the biased variance (two passes:
// mean, then the squared deviations); then, if relu, max(0, x) with NaN passed through.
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

// ---- Exact integer products, for the integer-only decoder (fixed_point.hpp) -------------------
// int8 weights times int16 activations, summed exactly. An integer sum has one value whatever the
// order, so every backend (and the Python reference) gets the same bits; the only care is that
// nothing overflows: |w x| <= 128 * 32768 = 2^22, and the columns go in chunks of at most 511, so
// every partial sum of a chunk (in a lane, or in the reduction across lanes) stays below
// 511 * 2^22 < 2^31 in int32; the chunk sums are added in int64.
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
#if (defined(NEMF_KERNELS_AVX512) && defined(NEMF_KERNELS_AVX512_BW)) || defined(NEMF_KERNELS_AVX2)
// total[k] += v[k] + v[k + 4] for k < 4 (the two halves of four sums), in int64.
inline void add_widened4(__m256i v, std::int64_t* total) noexcept {
    const __m128i q = _mm_add_epi32(_mm256_castsi256_si128(v), _mm256_extracti128_si256(v, 1));
    __m256i* tp = reinterpret_cast<__m256i*>(total);
    _mm256_storeu_si256(tp, _mm256_add_epi64(_mm256_loadu_si256(tp), _mm256_cvtepi32_epi64(q)));
}
// The sum of the eight int32 lanes.
inline std::int32_t lane_sum(__m256i v) noexcept {
    __m128i q = _mm_add_epi32(_mm256_castsi256_si128(v), _mm256_extracti128_si256(v, 1));
    q = _mm_add_epi32(q, _mm_shuffle_epi32(q, 0x4E));
    q = _mm_add_epi32(q, _mm_shuffle_epi32(q, 0xB1));
    return _mm_cvtsi128_si32(q);
}
#endif
#if defined(NEMF_KERNELS_AVX512) && defined(NEMF_KERNELS_AVX512_BW)
struct int_ops {  // 32 columns a step: int8 -> int16, pairwise products into 16 int32 lanes
    // One frame: 8 rows stream at once (8 sums, 8 weight vectors); many frames: 8 widened rows x 2
    // frames (16 sums; 4 x 4 measured half as fast).
    static constexpr std::uint32_t step = 32, single_rows = 8, batch_rows = 8, batch_frames = 2;
    using acc = __m512i;
    using wvec = __m512i;
    using xvec = __m512i;
    static acc zero() noexcept { return _mm512_setzero_si512(); }
    static wvec load_w(const std::int8_t* p) noexcept {
        return _mm512_cvtepi8_epi16(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(p)));
    }
    static xvec load_x(const std::int16_t* p) noexcept { return _mm512_loadu_si512(p); }
    static void store16(std::int16_t* p, wvec v) noexcept { _mm512_storeu_si512(p, v); }
    static __mmask32 mask(std::uint32_t n) noexcept { return n >= 32 ? ~__mmask32{0} : static_cast<__mmask32>((1u << n) - 1u); }
    static wvec load_w_partial(const std::int8_t* p, std::uint32_t n) noexcept { return _mm512_cvtepi8_epi16(_mm256_maskz_loadu_epi8(mask(n), p)); }
    static xvec load_x_partial(const std::int16_t* p, std::uint32_t n) noexcept { return _mm512_maskz_loadu_epi16(mask(n), p); }
    static acc madd(acc a, wvec w, xvec x) noexcept {
#if defined(__AVX512VNNI__)
        return _mm512_dpwssd_epi32(a, w, x);  // wrapping, not saturating: exact below 2^31
#else
        return _mm512_add_epi32(a, _mm512_madd_epi16(w, x));
#endif
    }
    // total[k] += the lane sum of a[k], k < 4 (int32 adds are exact within a chunk). The zero-masked
    // extracts: see simd_ops::sum.
    static void reduce4(const acc* a, std::int64_t* total) noexcept {
        const __m512i t0 = _mm512_add_epi32(_mm512_maskz_unpacklo_epi32(0xFFFF, a[0], a[1]), _mm512_maskz_unpackhi_epi32(0xFFFF, a[0], a[1]));
        const __m512i t1 = _mm512_add_epi32(_mm512_maskz_unpacklo_epi32(0xFFFF, a[2], a[3]), _mm512_maskz_unpackhi_epi32(0xFFFF, a[2], a[3]));
        const __m512i u = _mm512_add_epi32(_mm512_maskz_unpacklo_epi64(0xFF, t0, t1), _mm512_maskz_unpackhi_epi64(0xFF, t0, t1));
        const __m256i v = _mm256_add_epi32(_mm512_maskz_extracti64x4_epi64(0xFF, u, 0), _mm512_maskz_extracti64x4_epi64(0xFF, u, 1));
        add_widened4(v, total);
    }
    static std::int64_t reduce1(acc a) noexcept {
        return lane_sum(_mm256_add_epi32(_mm512_maskz_extracti64x4_epi64(0xFF, a, 0), _mm512_maskz_extracti64x4_epi64(0xFF, a, 1)));
    }
};
#define NEMF_KERNELS_INT_SIMD 1
#elif defined(NEMF_KERNELS_AVX2)
struct int_ops {  // 16 columns a step into 8 int32 lanes
    static constexpr std::uint32_t step = 16, single_rows = 4, batch_rows = 4, batch_frames = 2;  // 8 of 16 ymm hold sums
    using acc = __m256i;
    using wvec = __m256i;
    using xvec = __m256i;
    static acc zero() noexcept { return _mm256_setzero_si256(); }
    static wvec load_w(const std::int8_t* p) noexcept { return _mm256_cvtepi8_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p))); }
    static xvec load_x(const std::int16_t* p) noexcept { return _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p)); }
    static void store16(std::int16_t* p, wvec v) noexcept { _mm256_storeu_si256(reinterpret_cast<__m256i*>(p), v); }
    static wvec load_w_partial(const std::int8_t* p, std::uint32_t n) noexcept { return load_int_padded<16>(p, n, load_w); }
    static xvec load_x_partial(const std::int16_t* p, std::uint32_t n) noexcept { return load_int_padded<16>(p, n, load_x); }
    static acc madd(acc a, wvec w, xvec x) noexcept { return _mm256_add_epi32(a, _mm256_madd_epi16(w, x)); }
    static void reduce4(const acc* a, std::int64_t* total) noexcept {
        add_widened4(_mm256_hadd_epi32(_mm256_hadd_epi32(a[0], a[1]), _mm256_hadd_epi32(a[2], a[3])), total);
    }
    static std::int64_t reduce1(acc a) noexcept { return lane_sum(a); }
};
#define NEMF_KERNELS_INT_SIMD 1
#elif defined(NEMF_KERNELS_NEON)
struct int_ops {  // 8 columns a step: two widening multiply-accumulates into 4 int32 lanes
    static constexpr std::uint32_t step = 8, single_rows = 8, batch_rows = 8, batch_frames = 2;  // 16 of 32 q registers hold sums
    using acc = int32x4_t;
    using wvec = int16x8_t;
    using xvec = int16x8_t;
    static acc zero() noexcept { return vdupq_n_s32(0); }
    static wvec load_w(const std::int8_t* p) noexcept { return vmovl_s8(vld1_s8(p)); }
    static xvec load_x(const std::int16_t* p) noexcept { return vld1q_s16(p); }
    static void store16(std::int16_t* p, wvec v) noexcept { vst1q_s16(p, v); }
    static wvec load_w_partial(const std::int8_t* p, std::uint32_t n) noexcept { return load_int_padded<8>(p, n, load_w); }
    static xvec load_x_partial(const std::int16_t* p, std::uint32_t n) noexcept { return load_int_padded<8>(p, n, load_x); }
    static acc madd(acc a, wvec w, xvec x) noexcept {
        return vmlal_high_s16(vmlal_s16(a, vget_low_s16(w), vget_low_s16(x)), w, x);
    }
    static void reduce4(const acc* a, std::int64_t* total) noexcept {
        const int32x4_t q = vpaddq_s32(vpaddq_s32(a[0], a[1]), vpaddq_s32(a[2], a[3]));
        vst1q_s64(total, vaddw_s32(vld1q_s64(total), vget_low_s32(q)));
        vst1q_s64(total + 2, vaddw_high_s32(vld1q_s64(total + 2), q));
    }
    static std::int64_t reduce1(acc a) noexcept { return vaddvq_s32(a); }
};
#define NEMF_KERNELS_INT_SIMD 1
#endif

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

// out[f * ldo + r] (+)= sum_c w[r * w_stride + c] * x[f * ldx + c], exactly, for r < rows, f < frames;
// with accumulate the sums are added to out, else they replace it.
inline void dot_i8_i16(const std::int8_t* w, std::size_t w_stride, std::uint32_t rows, const std::int16_t* x,
                       std::size_t ldx, std::uint32_t n, std::size_t frames, std::int64_t* out, std::size_t ldo,
                       bool accumulate = false) noexcept {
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
namespace detail {
#if defined(NEMF_KERNELS_AVX512)
struct q8_ops : simd_ops {  // 16 lanes; the float operations are simd_ops' (the zero-masked forms: see simd_ops::sum)
    using fvec = vec;
    using ivec = __m512i;
    static fvec maxf(fvec a, fvec b) noexcept { return _mm512_maskz_max_ps(0xFFFF, a, b); }
    static fvec absf(fvec a) noexcept { return _mm512_abs_ps(a); }
    static fvec div(fvec a, fvec b) noexcept { return _mm512_div_ps(a, b); }
    static fvec positive_or_zero(fvec num, fvec m) noexcept {  // m > 0 ? num : 0
        return _mm512_maskz_mov_ps(_mm512_cmp_ps_mask(m, _mm512_setzero_ps(), _CMP_GT_OQ), num);
    }
    static ivec byte(fvec v) noexcept {  // clamp(trunc(v), 0, 255); NaN -> 0
        return _mm512_maskz_min_epi32(0xFFFF, _mm512_maskz_max_epi32(0xFFFF, _mm512_maskz_cvttps_epi32(0xFFFF, v), _mm512_setzero_si512()),
                                      _mm512_set1_epi32(255));
    }
    static ivec zero_i() noexcept { return _mm512_setzero_si512(); }
    static ivec or_shifted(ivec acc, ivec b, int k) noexcept { return _mm512_or_si512(acc, _mm512_maskz_sll_epi32(0xFFFF, b, _mm_cvtsi32_si128(8 * k))); }
    static void storei(std::uint32_t* p, ivec v) noexcept { _mm512_storeu_si512(p, v); }
    static ivec loadi(const std::uint32_t* p) noexcept { return _mm512_loadu_si512(p); }
    // a + the four byte products of each lane: x unsigned, w signed.
    static ivec dp(ivec a, ivec x, std::uint32_t w4) noexcept {
#if defined(__AVX512VNNI__)
        return _mm512_dpbusd_epi32(a, x, _mm512_set1_epi32(static_cast<std::int32_t>(w4)));
#else
        return dp_madd(a, x, w4);
#endif
    }
#if !defined(__AVX512VNNI__)
    static ivec dp_madd(ivec a, ivec x, std::uint32_t w4) noexcept;
#endif
    // y + float(acc - corr) * s
    static fvec scaled(ivec acc, std::int32_t corr, fvec s, fvec y) noexcept {
        return _mm512_fmadd_ps(_mm512_maskz_cvtepi32_ps(0xFFFF, _mm512_sub_epi32(acc, _mm512_set1_epi32(corr))), s, y);
    }
};
#define NEMF_KERNELS_Q8_SIMD 1
#elif defined(NEMF_KERNELS_AVX2)
struct q8_ops : simd_ops {  // 8 lanes
    using fvec = vec;
    using ivec = __m256i;
    static fvec maxf(fvec a, fvec b) noexcept { return _mm256_max_ps(a, b); }
    static fvec absf(fvec a) noexcept { return _mm256_andnot_ps(_mm256_set1_ps(-0.0f), a); }
    static fvec div(fvec a, fvec b) noexcept { return _mm256_div_ps(a, b); }
    static fvec positive_or_zero(fvec num, fvec m) noexcept {
        return _mm256_and_ps(num, _mm256_cmp_ps(m, _mm256_setzero_ps(), _CMP_GT_OQ));
    }
    static ivec byte(fvec v) noexcept {  // cvtt of NaN / out of range gives INT_MIN -> 0
        return _mm256_min_epi32(_mm256_max_epi32(_mm256_cvttps_epi32(v), _mm256_setzero_si256()), _mm256_set1_epi32(255));
    }
    static ivec zero_i() noexcept { return _mm256_setzero_si256(); }
    static ivec or_shifted(ivec acc, ivec b, int k) noexcept { return _mm256_or_si256(acc, _mm256_sll_epi32(b, _mm_cvtsi32_si128(8 * k))); }
    static void storei(std::uint32_t* p, ivec v) noexcept { _mm256_storeu_si256(reinterpret_cast<__m256i*>(p), v); }
    static ivec loadi(const std::uint32_t* p) noexcept { return _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p)); }
    // Without VNNI: even and odd bytes as int16 pairs through pmaddwd (exact: 2 * 255 * 128 < 2^31).
    static ivec dp(ivec a, ivec x, std::uint32_t w4) noexcept {
        const ivec xe = _mm256_and_si256(x, _mm256_set1_epi32(0x00FF00FF));
        const ivec xo = _mm256_srli_epi16(x, 8);
        a = _mm256_add_epi32(a, _mm256_madd_epi16(xe, _mm256_set1_epi32(static_cast<std::int32_t>(pairs_even(w4)))));
        return _mm256_add_epi32(a, _mm256_madd_epi16(xo, _mm256_set1_epi32(static_cast<std::int32_t>(pairs_odd(w4)))));
    }
    static fvec scaled(ivec acc, std::int32_t corr, fvec s, fvec y) noexcept {
        return _mm256_fmadd_ps(_mm256_cvtepi32_ps(_mm256_sub_epi32(acc, _mm256_set1_epi32(corr))), s, y);
    }
    // Bytes 0, 2 (odd: 1, 3) of a weight quad, sign-extended into the two int16 halves of a uint32.
    static std::uint32_t pairs_even(std::uint32_t w4) noexcept {
        return (static_cast<std::uint32_t>(static_cast<std::uint16_t>(static_cast<std::int16_t>(static_cast<std::int8_t>(w4 & 0xFF))))) |
               (static_cast<std::uint32_t>(static_cast<std::uint16_t>(static_cast<std::int16_t>(static_cast<std::int8_t>((w4 >> 16) & 0xFF)))) << 16);
    }
    static std::uint32_t pairs_odd(std::uint32_t w4) noexcept { return pairs_even(w4 >> 8); }
};
#define NEMF_KERNELS_Q8_SIMD 1
#elif defined(NEMF_KERNELS_NEON)
struct q8_ops : simd_ops {  // 4 lanes
    using fvec = vec;
    using ivec = int32x4_t;
    static fvec maxf(fvec a, fvec b) noexcept { return vmaxq_f32(a, b); }
    static fvec absf(fvec a) noexcept { return vabsq_f32(a); }
    static fvec div(fvec a, fvec b) noexcept { return vdivq_f32(a, b); }
    static fvec positive_or_zero(fvec num, fvec m) noexcept {
        return vreinterpretq_f32_u32(vandq_u32(vreinterpretq_u32_f32(num), vcgtq_f32(m, vdupq_n_f32(0.0f))));
    }
    static ivec byte(fvec v) noexcept {  // vcvtq truncates and saturates, NaN -> 0
        return vminq_s32(vmaxq_s32(vcvtq_s32_f32(v), vdupq_n_s32(0)), vdupq_n_s32(255));
    }
    static ivec zero_i() noexcept { return vdupq_n_s32(0); }
    static ivec or_shifted(ivec acc, ivec b, int k) noexcept { return vorrq_s32(acc, vshlq_s32(b, vdupq_n_s32(8 * k))); }
    static void storei(std::uint32_t* p, ivec v) noexcept { vst1q_u32(p, vreinterpretq_u32_s32(v)); }
    static ivec loadi(const std::uint32_t* p) noexcept { return vreinterpretq_s32_u32(vld1q_u32(p)); }
#if defined(__ARM_FEATURE_MATMUL_INT8)
    // Armv8.6 I8MM: the four u8 x s8 products of each lane in one instruction (usdot).
    static ivec dp(ivec a, ivec x, std::uint32_t w4) noexcept {
        return vusdotq_s32(a, vreinterpretq_u8_s32(x), vreinterpretq_s8_u32(vdupq_n_u32(w4)));
    }
#else
    // Bytes widened to int16, four products per lane widened to int32, pairwise sums (exact).
    static ivec dp(ivec a, ivec x, std::uint32_t w4) noexcept {
        const uint8x16_t xb = vreinterpretq_u8_s32(x);
        const int16x8_t x01 = vreinterpretq_s16_u16(vmovl_u8(vget_low_u8(xb)));  // lanes 0, 1
        const int16x8_t x23 = vreinterpretq_s16_u16(vmovl_high_u8(xb));          // lanes 2, 3
        const int16x8_t w = vmovl_s8(vreinterpret_s8_u32(vdup_n_u32(w4)));       // w0..w3 twice
        const int32x4_t p0 = vmull_s16(vget_low_s16(x01), vget_low_s16(w)), p1 = vmull_high_s16(x01, w);
        const int32x4_t p2 = vmull_s16(vget_low_s16(x23), vget_low_s16(w)), p3 = vmull_high_s16(x23, w);
        return vaddq_s32(a, vpaddq_s32(vpaddq_s32(p0, p1), vpaddq_s32(p2, p3)));
    }
#endif
    static fvec scaled(ivec acc, std::int32_t corr, fvec s, fvec y) noexcept {
        return vfmaq_f32(y, vcvtq_f32_s32(vsubq_s32(acc, vdupq_n_s32(corr))), s);
    }
};
#define NEMF_KERNELS_Q8_SIMD 1
#endif
#if defined(NEMF_KERNELS_AVX512) && !defined(__AVX512VNNI__)
inline q8_ops::ivec q8_ops::dp_madd(ivec a, ivec x, std::uint32_t w4) noexcept {
    const std::uint32_t we = (w4 & 0xFFu) | ((w4 >> 16 & 0xFFu) << 16), wo = (w4 >> 8 & 0xFFu) | ((w4 >> 24) << 16);
    const auto sext = [](std::uint32_t v) {  // the two bytes at bits 0 and 16, sign-extended to int16 halves
        const auto lo = static_cast<std::uint16_t>(static_cast<std::int16_t>(static_cast<std::int8_t>(v & 0xFF)));
        const auto hi = static_cast<std::uint16_t>(static_cast<std::int16_t>(static_cast<std::int8_t>((v >> 16) & 0xFF)));
        return static_cast<std::int32_t>(static_cast<std::uint32_t>(lo) | (static_cast<std::uint32_t>(hi) << 16));
    };
    const ivec xe = _mm512_and_si512(x, _mm512_set1_epi32(0x00FF00FF));
    const ivec xo = _mm512_srli_epi16(x, 8);
    a = _mm512_add_epi32(a, _mm512_madd_epi16(xe, _mm512_set1_epi32(sext(we))));
    return _mm512_add_epi32(a, _mm512_madd_epi16(xo, _mm512_set1_epi32(sext(wo))));
}
#endif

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

// Quad rows of `rows` feature-major inputs xt (feature c of lane f at xt[c * ldx + f]) quantized to
// 8 bits: xq[g * ldq + f] (g < (rows + 3) / 4), the per-lane scales scale[f]; `is_signed` as above.
// lanes: padded as for gemm_t_accumulate (a multiple of lane_multiple).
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

// yt[o * ldy + f] += sum_c W(o, c) x[c][f] for the int8 view w (o < w.rows, f < lanes), the inputs x
// as quantize_u8_t left them in xq / scale (with the same is_signed): exact int32 sums of the 8-bit
// integers, then one float multiply by w.scales[o] * scale[f].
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

}  // inline namespace NEMF_KERNELS_BACKEND_NS
}  // namespace kernels
}  // namespace nemf
