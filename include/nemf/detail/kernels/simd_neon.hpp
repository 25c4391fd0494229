// nemf kernels, neon backend: the f32 vector operations (simd_ops). Part of backend.hpp.
#pragma once

#include <cstdint>
#include <cstring>

#if defined(NEMF_KERNELS_NEON)

namespace nemf {
namespace kernels {
inline namespace NEMF_KERNELS_BACKEND_NS {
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
    static vec div(vec a, vec b) noexcept { return vdivq_f32(a, b); }
    static vec rsqrt_exact(vec a) noexcept { return vdivq_f32(vdupq_n_f32(1.0f), vsqrtq_f32(a)); }
    // v[0..4) as the rows of a 4 x 4 tile, transposed in place (v[j] lane r = the old v[r] lane j).
    static void transpose(vec* v) noexcept {
        const vec t0 = vtrn1q_f32(v[0], v[1]), t1 = vtrn2q_f32(v[0], v[1]);
        const vec t2 = vtrn1q_f32(v[2], v[3]), t3 = vtrn2q_f32(v[2], v[3]);
        const auto d = [](vec a) { return vreinterpretq_f64_f32(a); };
        v[0] = vreinterpretq_f32_f64(vtrn1q_f64(d(t0), d(t2)));
        v[1] = vreinterpretq_f32_f64(vtrn1q_f64(d(t1), d(t3)));
        v[2] = vreinterpretq_f32_f64(vtrn2q_f64(d(t0), d(t2)));
        v[3] = vreinterpretq_f32_f64(vtrn2q_f64(d(t1), d(t3)));
    }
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
