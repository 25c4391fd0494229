// nemf kernels, dynamic int8 arithmetic, avx2 backend: q8_ops. Part of int8_dynamic.hpp (include
// nemf/kernels.hpp).
// No include guard: included once in a compile-time build, once per backend by dispatch.hpp.

#include <cstdint>

#if defined(NEMF_KERNELS_AVX2)

namespace nemf {
namespace kernels {
NEMF_KERNELS_INLINE namespace NEMF_KERNELS_BACKEND_NS {
namespace detail {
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
}  // namespace detail
}  // inline namespace NEMF_KERNELS_BACKEND_NS
}  // namespace kernels
}  // namespace nemf

#define NEMF_KERNELS_Q8_SIMD 1

#endif  // defined(NEMF_KERNELS_AVX2)
