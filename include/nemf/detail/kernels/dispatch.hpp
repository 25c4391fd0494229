// nemf kernels: run-time dispatch (backend "dispatch", see backend.hpp), and force_backend /
// active_backend for every build. Part of nemf/kernels.hpp (the contract is there).
//
// A dispatch build compiles the avx512, avx2 and scalar backends into this translation unit from the same
// sources as the compile-time backends (and the integer families once more with AVX-512 VNNI): the SIMD
// ones under target pragmas (GCC's target, Clang's attribute push), each in a plain (not inline) namespace
// rt_avx512, rt_avx512_vnni, rt_avx2, rt_scalar of nemf::kernels, so no definition is shared with a
// translation unit built with other flags. The public calls (inline namespace dispatch) go through a table
// of function pointers: one indirect call per kernel call (a whole product, at least one row of it; a whole
// layer), never per element. The table is chosen at the first call from __builtin_cpu_supports (which also
// checks that the OS saves the vector registers; F16C from cpuid) or by force_backend; a function-local
// static makes that first choice thread-safe.
#pragma once

#include <atomic>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <type_traits>

#include "nemf/detail/kernels/backend.hpp"
#include "nemf/error.hpp"
#include "nemf/precision.hpp"

#if defined(NEMF_KERNELS_DISPATCH)

#include <cpuid.h>

#undef NEMF_KERNELS_INLINE
#define NEMF_KERNELS_INLINE

// The SIMD backends' code compiled for their instruction sets: GCC's target pragma, or Clang's
// attribute pragma giving every function in the region the target attribute.
#if defined(__clang__)
#define NEMF_KERNELS_TARGET_PUSH(isa) \
    _Pragma(NEMF_KERNELS_STR(clang attribute push(__attribute__((target(isa))), apply_to = function)))
#define NEMF_KERNELS_TARGET_POP _Pragma("clang attribute pop")
#define NEMF_KERNELS_STR(x) #x
#else
#define NEMF_KERNELS_TARGET_PUSH(isa) _Pragma("GCC push_options") _Pragma(NEMF_KERNELS_STR(GCC target(isa)))
#define NEMF_KERNELS_TARGET_POP _Pragma("GCC pop_options")
#define NEMF_KERNELS_STR(x) #x
#endif

// ---- rt_avx512: AVX-512 F + BW + VL + DQ, with FMA and F16C (the integer products without VNNI) ----
NEMF_KERNELS_TARGET_PUSH("avx512f,avx512bw,avx512vl,avx512dq,avx2,fma,f16c")
#undef NEMF_KERNELS_BACKEND_NS
#define NEMF_KERNELS_BACKEND_NS rt_avx512
#define NEMF_KERNELS_AVX512 1
#define NEMF_KERNELS_AVX512_BW 1
#define NEMF_KERNELS_HAVE_SIMD 1
#define NEMF_KERNELS_F16C 1
#include "nemf/detail/kernels/backend_ops.hpp"
#include "nemf/detail/kernels/float.hpp"
#include "nemf/detail/kernels/int8_dynamic.hpp"
#include "nemf/detail/kernels/int_exact.hpp"
#undef NEMF_KERNELS_AVX512
#undef NEMF_KERNELS_AVX512_BW
#undef NEMF_KERNELS_HAVE_SIMD
#undef NEMF_KERNELS_F16C
#undef NEMF_KERNELS_Q8_SIMD
#undef NEMF_KERNELS_INT_SIMD
NEMF_KERNELS_TARGET_POP

// ---- rt_avx512_vnni: the integer families again with AVX-512 VNNI (vpdpwssd, vpdpbusd); its f32 calls are
// rt_avx512's (VNNI changes no f32 code) -----------------------------------------------------------------
NEMF_KERNELS_TARGET_PUSH("avx512f,avx512bw,avx512vl,avx512dq,avx512vnni,avx2,fma,f16c")
#undef NEMF_KERNELS_BACKEND_NS
#define NEMF_KERNELS_BACKEND_NS rt_avx512_vnni
#define NEMF_KERNELS_AVX512 1
#define NEMF_KERNELS_AVX512_BW 1
#define NEMF_KERNELS_HAVE_SIMD 1
#define NEMF_KERNELS_F16C 1
#define NEMF_KERNELS_VNNI 1
#include "nemf/detail/kernels/backend_ops.hpp"
#include "nemf/detail/kernels/int8_dynamic.hpp"
#include "nemf/detail/kernels/int_exact.hpp"
#undef NEMF_KERNELS_AVX512
#undef NEMF_KERNELS_AVX512_BW
#undef NEMF_KERNELS_HAVE_SIMD
#undef NEMF_KERNELS_F16C
#undef NEMF_KERNELS_VNNI
#undef NEMF_KERNELS_Q8_SIMD
#undef NEMF_KERNELS_INT_SIMD
NEMF_KERNELS_TARGET_POP

// ---- rt_avx2: AVX2 + FMA + F16C ---------------------------------------------------------------------
NEMF_KERNELS_TARGET_PUSH("avx2,fma,f16c")
#undef NEMF_KERNELS_BACKEND_NS
#define NEMF_KERNELS_BACKEND_NS rt_avx2
#define NEMF_KERNELS_AVX2 1
#define NEMF_KERNELS_HAVE_SIMD 1
#define NEMF_KERNELS_F16C 1
#include "nemf/detail/kernels/backend_ops.hpp"
#include "nemf/detail/kernels/float.hpp"
#include "nemf/detail/kernels/int8_dynamic.hpp"
#include "nemf/detail/kernels/int_exact.hpp"
#undef NEMF_KERNELS_AVX2
#undef NEMF_KERNELS_HAVE_SIMD
#undef NEMF_KERNELS_F16C
#undef NEMF_KERNELS_Q8_SIMD
#undef NEMF_KERNELS_INT_SIMD
NEMF_KERNELS_TARGET_POP

// ---- rt_scalar: the translation unit's own flags (baseline x86-64: SSE2) ---------------------------
#undef NEMF_KERNELS_BACKEND_NS
#define NEMF_KERNELS_BACKEND_NS rt_scalar
#include "nemf/detail/kernels/backend_ops.hpp"
#include "nemf/detail/kernels/float.hpp"
#include "nemf/detail/kernels/int8_dynamic.hpp"
#include "nemf/detail/kernels/int_exact.hpp"

#undef NEMF_KERNELS_BACKEND_NS
#define NEMF_KERNELS_BACKEND_NS dispatch
#undef NEMF_KERNELS_INLINE
#define NEMF_KERNELS_INLINE inline

namespace nemf {
namespace kernels {
inline namespace dispatch {

constexpr const char* backend_name = "dispatch";

namespace detail {
// One backend's public calls.
struct kernel_table {
    backend_choice id;
    const char* name;
    float (*dot)(const float*, const float*, std::uint32_t) noexcept;
    void (*gemv)(const float*, std::size_t, std::uint32_t, const float*, std::uint32_t, float*) noexcept;
    void (*gemm)(const float*, std::size_t, std::uint32_t, const float*, std::size_t, std::uint32_t, std::size_t, float*,
                 std::size_t) noexcept;
    void (*gemm_view)(const weight_view&, const float*, std::size_t, std::size_t, float*, std::size_t) noexcept;
    void (*gemv_view)(const weight_view&, const float*, float*) noexcept;
    void (*gemv_t_view)(const weight_view&, const float*, float*) noexcept;
    void (*gemm_t)(const float*, std::size_t, std::uint32_t, const float*, std::size_t, std::uint32_t, std::size_t, float*,
                   std::size_t) noexcept;
    void (*gemm_t_view)(const weight_view&, const float*, std::size_t, std::size_t, float*, std::size_t) noexcept;
    void (*dequantize)(const weight_view&, float*, std::size_t) noexcept;
    void (*bias_layer_norm_relu)(float*, std::uint32_t, const float*, const float*, const float*, float, bool) noexcept;
    void (*layer_norm_relu_t)(float*, std::size_t, std::uint32_t, std::size_t, const float*, const float*, float,
                              bool) noexcept;
    void (*dot_i8_i16)(const std::int8_t*, std::size_t, std::uint32_t, const std::int16_t*, std::size_t, std::uint32_t,
                       std::size_t, std::int64_t*, std::size_t, bool) noexcept;
    std::uint32_t (*int_macs_per_step)() noexcept;
    std::int64_t (*int_mac_probe)(long) noexcept;
    void (*quantize_u8_t)(const float*, std::size_t, std::uint32_t, std::size_t, bool, std::uint32_t*, std::size_t,
                          float*) noexcept;
    void (*gemm_t_accumulate_u8)(const weight_view&, const std::uint32_t*, std::size_t, const float*, bool, std::size_t,
                                 float*, std::size_t) noexcept;
    std::uint32_t (*u8_macs_per_step)() noexcept;
    std::int64_t (*u8_mac_probe)(long) noexcept;
};

// F: the namespace of the f32 calls, I: of the integer ones (exact and dynamic int8).
#define NEMF_KERNELS_TABLE(F, I, ID, NAME)                                                                      \
    kernel_table {                                                                                              \
        ID, NAME, &F::dot, &F::gemv_accumulate, &F::gemm_accumulate, &F::gemm_accumulate, &F::gemv_accumulate,   \
            &F::gemv_t_accumulate,                                                                              \
            &F::gemm_t_accumulate, &F::gemm_t_accumulate, &F::dequantize, &F::bias_layer_norm_relu,              \
            &F::layer_norm_relu_t, &I::dot_i8_i16, &I::int_macs_per_step, &I::int_mac_probe, &I::quantize_u8_t,  \
            &I::gemm_t_accumulate_u8, &I::u8_macs_per_step, &I::u8_mac_probe                                    \
    }
inline constexpr kernel_table scalar_table = NEMF_KERNELS_TABLE(rt_scalar, rt_scalar, backend_choice::scalar, "scalar");
inline constexpr kernel_table avx2_table = NEMF_KERNELS_TABLE(rt_avx2, rt_avx2, backend_choice::avx2, "avx2");
inline constexpr kernel_table avx512_table = NEMF_KERNELS_TABLE(rt_avx512, rt_avx512, backend_choice::avx512, "avx512");
inline constexpr kernel_table avx512_vnni_table =
    NEMF_KERNELS_TABLE(rt_avx512, rt_avx512_vnni, backend_choice::avx512_vnni, "avx512_vnni");
#undef NEMF_KERNELS_TABLE

// CPUID leaf 1, ECX bit 29 (Clang 14's __builtin_cpu_supports does not know "f16c").
inline bool cpu_has_f16c() noexcept {
    unsigned a = 0, b = 0, c = 0, d = 0;
    return __get_cpuid(1, &a, &b, &c, &d) != 0 && (c & bit_F16C) != 0;
}
inline bool cpu_has(backend_choice b) noexcept {
    __builtin_cpu_init();
    switch (b) {
        case backend_choice::automatic:
        case backend_choice::scalar: return true;
        case backend_choice::avx2:
            return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") && cpu_has_f16c();
        case backend_choice::avx512:
            return cpu_has(backend_choice::avx2) && __builtin_cpu_supports("avx512f") &&
                   __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512vl") &&
                   __builtin_cpu_supports("avx512dq");
        case backend_choice::avx512_vnni: return cpu_has(backend_choice::avx512) && __builtin_cpu_supports("avx512vnni");
    }
    return false;
}
inline const kernel_table* cpu_table() noexcept {
    if (cpu_has(backend_choice::avx512_vnni)) return &avx512_vnni_table;
    if (cpu_has(backend_choice::avx512)) return &avx512_table;
    if (cpu_has(backend_choice::avx2)) return &avx2_table;
    return &scalar_table;
}
// The process's table: the CPU's best at the first call, until force_backend changes it. The tables
// are constants, so relaxed loads see a complete one.
inline std::atomic<const kernel_table*>& selected_table() noexcept {
    static std::atomic<const kernel_table*> table{cpu_table()};
    return table;
}
inline const kernel_table& active() noexcept { return *selected_table().load(std::memory_order_relaxed); }

// The decoder's gradient block (field_backward.hpp) uses the scalar backend's register block.
using ops = rt_scalar::detail::ops;
using rt_scalar::detail::dense_t_block;
using rt_scalar::detail::gemm_t_rows;
using rt_scalar::detail::gemm_t_vecs;
}  // namespace detail

inline float dot(const float* a, const float* b, std::uint32_t n) noexcept { return detail::active().dot(a, b, n); }
inline void gemv_accumulate(const float* w, std::size_t w_stride, std::uint32_t rows, const float* x, std::uint32_t n,
                            float* y) noexcept {
    detail::active().gemv(w, w_stride, rows, x, n, y);
}
inline void gemm_accumulate(const float* w, std::size_t w_stride, std::uint32_t rows, const float* x, std::size_t ldx,
                            std::uint32_t n, std::size_t batch, float* y, std::size_t ldy) noexcept {
    detail::active().gemm(w, w_stride, rows, x, ldx, n, batch, y, ldy);
}
inline void gemm_accumulate(const weight_view& w, const float* x, std::size_t ldx, std::size_t batch, float* y,
                            std::size_t ldy) noexcept {
    detail::active().gemm_view(w, x, ldx, batch, y, ldy);
}
inline void gemv_accumulate(const weight_view& w, const float* x, float* y) noexcept { detail::active().gemv_view(w, x, y); }
inline void gemv_t_accumulate(const weight_view& w, const float* y, float* x) noexcept {
    detail::active().gemv_t_view(w, y, x);
}
inline void gemm_t_accumulate(const float* w, std::size_t w_stride, std::uint32_t rows, const float* xt, std::size_t ldx,
                              std::uint32_t n, std::size_t lanes, float* yt, std::size_t ldy) noexcept {
    detail::active().gemm_t(w, w_stride, rows, xt, ldx, n, lanes, yt, ldy);
}
inline void gemm_t_accumulate(const weight_view& w, const float* xt, std::size_t ldx, std::size_t lanes, float* yt,
                              std::size_t ldy) noexcept {
    detail::active().gemm_t_view(w, xt, ldx, lanes, yt, ldy);
}
inline void dequantize(const weight_view& w, float* out, std::size_t ld) noexcept { detail::active().dequantize(w, out, ld); }
inline void bias_layer_norm_relu(float* x, std::uint32_t n, const float* bias, const float* gamma, const float* beta,
                                 float eps, bool relu) noexcept {
    detail::active().bias_layer_norm_relu(x, n, bias, gamma, beta, eps, relu);
}
inline void layer_norm_relu_t(float* xt, std::size_t ldx, std::uint32_t n, std::size_t lanes, const float* gamma,
                              const float* beta, float eps, bool relu) noexcept {
    detail::active().layer_norm_relu_t(xt, ldx, n, lanes, gamma, beta, eps, relu);
}
inline void dot_i8_i16(const std::int8_t* w, std::size_t w_stride, std::uint32_t rows, const std::int16_t* x,
                       std::size_t ldx, std::uint32_t n, std::size_t frames, std::int64_t* out, std::size_t ldo,
                       bool accumulate) noexcept {
    detail::active().dot_i8_i16(w, w_stride, rows, x, ldx, n, frames, out, ldo, accumulate);
}
inline std::uint32_t int_macs_per_step() noexcept { return detail::active().int_macs_per_step(); }
inline std::int64_t int_mac_probe(long iters) noexcept { return detail::active().int_mac_probe(iters); }
inline void quantize_u8_t(const float* xt, std::size_t ldx, std::uint32_t rows, std::size_t lanes, bool is_signed,
                          std::uint32_t* xq, std::size_t ldq, float* scale) noexcept {
    detail::active().quantize_u8_t(xt, ldx, rows, lanes, is_signed, xq, ldq, scale);
}
inline void gemm_t_accumulate_u8(const weight_view& w, const std::uint32_t* xq, std::size_t ldq, const float* scale,
                                 bool is_signed, std::size_t lanes, float* yt, std::size_t ldy) noexcept {
    detail::active().gemm_t_accumulate_u8(w, xq, ldq, scale, is_signed, lanes, yt, ldy);
}
inline std::uint32_t u8_macs_per_step() noexcept { return detail::active().u8_macs_per_step(); }
inline std::int64_t u8_mac_probe(long iters) noexcept { return detail::active().u8_mac_probe(iters); }

inline const char* active_backend() noexcept { return detail::active().name; }
inline status force_backend(backend_choice b) noexcept {
    if (!detail::cpu_has(b)) return status::bad_argument;
    const detail::kernel_table* t = b == backend_choice::automatic     ? detail::cpu_table()
                                    : b == backend_choice::avx512_vnni ? &detail::avx512_vnni_table
                                    : b == backend_choice::avx512      ? &detail::avx512_table
                                    : b == backend_choice::avx2    ? &detail::avx2_table
                                                                   : &detail::scalar_table;
    detail::selected_table().store(t, std::memory_order_relaxed);
    return status::ok;
}

}  // inline namespace dispatch
}  // namespace kernels
}  // namespace nemf

#else  // one backend, chosen at compile time

namespace nemf {
namespace kernels {
inline namespace NEMF_KERNELS_BACKEND_NS {
inline const char* active_backend() noexcept {
#if defined(NEMF_KERNELS_VNNI) && defined(NEMF_KERNELS_AVX512)
    return "avx512_vnni";  // what a dispatch build calls the same kernels
#else
    return backend_name;
#endif
}
inline status force_backend(backend_choice b) noexcept {
    const char* want = b == backend_choice::scalar        ? "scalar"
                       : b == backend_choice::avx2        ? "avx2"
                       : b == backend_choice::avx512      ? "avx512"
                       : b == backend_choice::avx512_vnni ? "avx512_vnni"
                                                          : active_backend();
    return std::strcmp(want, active_backend()) == 0 ? status::ok : status::bad_argument;
}
}  // inline namespace NEMF_KERNELS_BACKEND_NS
}  // namespace kernels
}  // namespace nemf

#endif  // defined(NEMF_KERNELS_DISPATCH)
