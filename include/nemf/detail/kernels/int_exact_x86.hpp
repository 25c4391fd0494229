// nemf kernels, exact integer arithmetic: the int32 -> int64 reductions shared by the avx512 and avx2
// int_ops. Part of int_exact.hpp (include nemf/kernels.hpp).
// No include guard: included once in a compile-time build, once per backend by dispatch.hpp.

#include <cstdint>

#if defined(NEMF_KERNELS_AVX512_BW) || defined(NEMF_KERNELS_AVX2)

namespace nemf {
namespace kernels {
NEMF_KERNELS_INLINE namespace NEMF_KERNELS_BACKEND_NS {
namespace detail {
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
}  // namespace detail
}  // inline namespace NEMF_KERNELS_BACKEND_NS
}  // namespace kernels
}  // namespace nemf

#endif  // defined(NEMF_KERNELS_AVX512_BW) || defined(NEMF_KERNELS_AVX2)
