// nemf kernels, neon backend: the f32 vector operations (simd_ops). Part of backend.hpp.
#pragma once

#include <cstdint>
#include <cstring>

#if defined(NEMF_KERNELS_NEON)

namespace nemf {
namespace kernels {
NEMF_KERNELS_INLINE namespace NEMF_KERNELS_BACKEND_NS {
namespace detail {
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
}  // namespace detail
}  // inline namespace NEMF_KERNELS_BACKEND_NS
}  // namespace kernels
}  // namespace nemf

#endif  // defined(NEMF_KERNELS_NEON)
