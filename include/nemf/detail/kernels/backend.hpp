// nemf kernels: the backend chosen at compile time from the compiler's target macros, and its f32
// vector operations. Included by nemf/kernels.hpp (the contract is documented there).
//   __AVX512F__             -> avx512 (16 lanes, masked tails; AVX-512 BW+VL for masked small loads)
//   __AVX2__ and __FMA__    -> avx2   (8 lanes, masked tails)
//   __ARM_NEON (aarch64)    -> neon   (4 lanes)
//   otherwise               -> scalar (portable, 8 partial sums)
// NEMF_FORCE_SCALAR selects the scalar backend whatever the flags. Each backend's definitions live in
// the inline namespace nemf::kernels::NEMF_KERNELS_BACKEND_NS, so translation units built with
// different flags do not share (and silently mix) kernel definitions.
#pragma once

#include <cstdint>

#if !defined(NEMF_FORCE_SCALAR)
#if defined(__AVX512F__)
#define NEMF_KERNELS_AVX512 1
#include <immintrin.h>
#elif defined(__AVX2__) && defined(__FMA__)
#define NEMF_KERNELS_AVX2 1
#include <immintrin.h>
#elif defined(__ARM_NEON) && defined(__aarch64__)
#define NEMF_KERNELS_NEON 1
#include <arm_neon.h>
#endif
#endif

#if defined(NEMF_KERNELS_AVX512)
#define NEMF_KERNELS_BACKEND_NS avx512
#elif defined(NEMF_KERNELS_AVX2)
#define NEMF_KERNELS_BACKEND_NS avx2
#elif defined(NEMF_KERNELS_NEON)
#define NEMF_KERNELS_BACKEND_NS neon
#else
#define NEMF_KERNELS_BACKEND_NS scalar
#endif
#if defined(NEMF_KERNELS_AVX512) || defined(NEMF_KERNELS_AVX2) || defined(NEMF_KERNELS_NEON)
#define NEMF_KERNELS_HAVE_SIMD 1
#endif

#if defined(__GNUC__) || defined(__clang__)
#define NEMF_KERNEL_UNROLL _Pragma("GCC unroll 16")
#else
#define NEMF_KERNEL_UNROLL
#endif
#if defined(NEMF_KERNELS_AVX512) && defined(__AVX512BW__) && defined(__AVX512VL__)
#define NEMF_KERNELS_AVX512_BW 1
#endif

#include "nemf/detail/kernels/simd_scalar.hpp"
#if defined(NEMF_KERNELS_AVX512)
#include "nemf/detail/kernels/simd_avx512.hpp"
#elif defined(NEMF_KERNELS_AVX2)
#include "nemf/detail/kernels/simd_avx2.hpp"
#elif defined(NEMF_KERNELS_NEON)
#include "nemf/detail/kernels/simd_neon.hpp"
#endif

namespace nemf {
namespace kernels {
inline namespace NEMF_KERNELS_BACKEND_NS {

#if defined(NEMF_KERNELS_AVX512)
constexpr const char* backend_name = "avx512";
#elif defined(NEMF_KERNELS_AVX2)
constexpr const char* backend_name = "avx2";
#elif defined(NEMF_KERNELS_NEON)
constexpr const char* backend_name = "neon";
#else
constexpr const char* backend_name = "scalar";
#endif

namespace detail {
#if defined(NEMF_KERNELS_HAVE_SIMD)
using ops = simd_ops;
#else
using ops = scalar_ops;
#endif
}  // namespace detail
}  // inline namespace NEMF_KERNELS_BACKEND_NS
}  // namespace kernels
}  // namespace nemf
