// nemf kernels, f32 arithmetic, avx512 backend: weight loaders (storage type -> f32 vector) and the
// register blockings. Part of float.hpp (include nemf/kernels.hpp).
// No include guard: included once in a compile-time build, once per backend by dispatch.hpp.

#include <cstdint>

#if defined(NEMF_KERNELS_AVX512)

namespace nemf {
namespace kernels {
NEMF_KERNELS_INLINE namespace NEMF_KERNELS_BACKEND_NS {
namespace detail {
// The zero-masked forms avoid GCC 12's false "used uninitialized" warnings (see simd_ops::sum).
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

constexpr int gemv_rows = 8, gemm_rows = 4, gemm_frames = 6;  // 24 of 32 zmm hold accumulators
constexpr int gemm_t_rows = 6, gemm_t_vecs = 4;                // 24 of 32 zmm, 64 frames
}  // namespace detail
}  // inline namespace NEMF_KERNELS_BACKEND_NS
}  // namespace kernels
}  // namespace nemf

#endif  // defined(NEMF_KERNELS_AVX512)
