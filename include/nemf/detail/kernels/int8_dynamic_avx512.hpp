// nemf kernels, dynamic int8 arithmetic, avx512 backend: q8_ops. Part of int8_dynamic.hpp (include
// nemf/kernels.hpp).
// No include guard: included once in a compile-time build, once per backend by dispatch.hpp.

#include <cstdint>

#if defined(NEMF_KERNELS_AVX512)

namespace nemf {
namespace kernels {
NEMF_KERNELS_INLINE namespace NEMF_KERNELS_BACKEND_NS {
namespace detail {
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
#if defined(NEMF_KERNELS_VNNI)
        return _mm512_dpbusd_epi32(a, x, _mm512_set1_epi32(static_cast<std::int32_t>(w4)));
#else
        return dp_madd(a, x, w4);
#endif
    }
#if !defined(NEMF_KERNELS_VNNI)
    static ivec dp_madd(ivec a, ivec x, std::uint32_t w4) noexcept;
#endif
    // y + float(acc - corr) * s
    static fvec scaled(ivec acc, std::int32_t corr, fvec s, fvec y) noexcept {
        return _mm512_fmadd_ps(_mm512_maskz_cvtepi32_ps(0xFFFF, _mm512_sub_epi32(acc, _mm512_set1_epi32(corr))), s, y);
    }
};
#if defined(NEMF_KERNELS_AVX512) && !defined(NEMF_KERNELS_VNNI)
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
}  // namespace detail
}  // inline namespace NEMF_KERNELS_BACKEND_NS
}  // namespace kernels
}  // namespace nemf

#define NEMF_KERNELS_Q8_SIMD 1

#endif  // defined(NEMF_KERNELS_AVX512)
