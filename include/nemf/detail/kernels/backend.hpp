// nemf kernels: the backend chosen from the compiler's target macros, and its f32 vector operations.
// Included by nemf/kernels.hpp (the contract is documented there).
//   __AVX512F__             -> avx512 (16 lanes, masked tails; AVX-512 BW+VL for masked small loads)
//   __AVX2__ and __FMA__    -> avx2   (8 lanes, masked tails)
//   __ARM_NEON (aarch64)    -> neon   (4 lanes)
//   x86-64 with GCC or Clang, none of the above -> dispatch: the avx512, avx2 and scalar backends
//                              all compiled (under target pragmas, dispatch.hpp), one chosen at run time
//   otherwise               -> scalar (portable, 8 partial sums)
// NEMF_FORCE_SCALAR selects the scalar backend whatever the flags; NEMF_NO_DISPATCH keeps a baseline
// x86-64 build on the scalar backend. Each backend's definitions live in the namespace
// nemf::kernels::NEMF_KERNELS_BACKEND_NS (inline, except the ones dispatch.hpp compiles), so
// translation units built with different flags do not share (and silently mix) kernel definitions.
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
#elif defined(__x86_64__) && defined(__GNUC__) && !defined(NEMF_NO_DISPATCH)
#define NEMF_KERNELS_DISPATCH 1
#include <immintrin.h>
#endif
#endif

// The backend namespaces are inline; dispatch.hpp makes the ones it compiles plain namespaces.
#define NEMF_KERNELS_INLINE inline

#if defined(NEMF_KERNELS_DISPATCH)
#define NEMF_KERNELS_BACKEND_NS dispatch
#elif defined(NEMF_KERNELS_AVX512)
#define NEMF_KERNELS_BACKEND_NS avx512
#elif defined(NEMF_KERNELS_AVX2)
#define NEMF_KERNELS_BACKEND_NS avx2
#elif defined(NEMF_KERNELS_NEON)
#define NEMF_KERNELS_BACKEND_NS neon
#else
#define NEMF_KERNELS_BACKEND_NS scalar
#endif

#if defined(__GNUC__) || defined(__clang__)
#define NEMF_KERNEL_UNROLL _Pragma("GCC unroll 16")
#else
#define NEMF_KERNEL_UNROLL
#endif

#if !defined(NEMF_KERNELS_DISPATCH)
#if defined(NEMF_KERNELS_AVX512) || defined(NEMF_KERNELS_AVX2) || defined(NEMF_KERNELS_NEON)
#define NEMF_KERNELS_HAVE_SIMD 1
#endif
// The instruction-set extensions the x86 backends use where present (dispatch.hpp sets them per backend).
#if defined(NEMF_KERNELS_AVX512) && defined(__AVX512BW__) && defined(__AVX512VL__)
#define NEMF_KERNELS_AVX512_BW 1
#endif
#if defined(__F16C__)
#define NEMF_KERNELS_F16C 1
#endif
#if defined(__AVX512VNNI__)
#define NEMF_KERNELS_VNNI 1
#endif
#include "nemf/detail/kernels/backend_ops.hpp"
#endif
