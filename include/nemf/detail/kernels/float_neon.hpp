// nemf kernels, f32 arithmetic, neon backend: weight loaders (storage type -> f32 vector) and the
// register blockings. Part of float.hpp (include nemf/kernels.hpp).
#pragma once

#include <cstdint>
#include <cstring>

#if defined(NEMF_KERNELS_NEON)

namespace nemf {
namespace kernels {
NEMF_KERNELS_INLINE namespace NEMF_KERNELS_BACKEND_NS {
namespace detail {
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

constexpr int gemv_rows = 8, gemm_rows = 4, gemm_frames = 5;  // 20 of 32 q registers
constexpr int gemm_t_rows = 6, gemm_t_vecs = 4;                // 24 of 32 q registers, 16 frames
}  // namespace detail
}  // inline namespace NEMF_KERNELS_BACKEND_NS
}  // namespace kernels
}  // namespace nemf

#endif  // defined(NEMF_KERNELS_NEON)
