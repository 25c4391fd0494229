// nemf kernels, dynamic int8 arithmetic, neon backend: q8_ops. Part of int8_dynamic.hpp (include
// nemf/kernels.hpp).
#pragma once

#include <cstdint>

#if defined(NEMF_KERNELS_NEON)

namespace nemf {
namespace kernels {
NEMF_KERNELS_INLINE namespace NEMF_KERNELS_BACKEND_NS {
namespace detail {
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
}  // namespace detail
}  // inline namespace NEMF_KERNELS_BACKEND_NS
}  // namespace kernels
}  // namespace nemf

#define NEMF_KERNELS_Q8_SIMD 1

#endif  // defined(NEMF_KERNELS_NEON)
