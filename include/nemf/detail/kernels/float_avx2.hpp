// nemf kernels, f32 arithmetic, avx2 backend: weight loaders (storage type -> f32 vector) and the
// register blockings. Part of float.hpp (include nemf/kernels.hpp).
// No include guard: included once in a compile-time build, once per backend by dispatch.hpp.

#include <cstdint>

#if defined(NEMF_KERNELS_AVX2)

namespace nemf {
namespace kernels {
NEMF_KERNELS_INLINE namespace NEMF_KERNELS_BACKEND_NS {
namespace detail {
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
#if defined(NEMF_KERNELS_F16C)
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

constexpr int gemv_rows = 4, gemm_rows = 2, gemm_frames = 5;  // 10 of 16 ymm
constexpr int gemm_t_rows = 4, gemm_t_vecs = 2;                // 8 of 16 ymm, 16 frames
}  // namespace detail
}  // inline namespace NEMF_KERNELS_BACKEND_NS
}  // namespace kernels
}  // namespace nemf

#endif  // defined(NEMF_KERNELS_AVX2)
