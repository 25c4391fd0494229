// nemf kernels, exact integer arithmetic, neon backend: int_ops. Part of int_exact.hpp (include
// nemf/kernels.hpp).
#pragma once

#include <cstdint>

#if defined(NEMF_KERNELS_NEON)

namespace nemf {
namespace kernels {
NEMF_KERNELS_INLINE namespace NEMF_KERNELS_BACKEND_NS {
namespace detail {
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
}  // namespace detail
}  // inline namespace NEMF_KERNELS_BACKEND_NS
}  // namespace kernels
}  // namespace nemf

#define NEMF_KERNELS_INT_SIMD 1

#endif  // defined(NEMF_KERNELS_NEON)
