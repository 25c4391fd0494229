// nemf kernels: one backend's f32 vector operations (simd_ops / scalar_ops), detail::ops and
// backend_name, for the backend the NEMF_KERNELS_* macros name. Part of backend.hpp.
// No include guard: included once in a compile-time build, once per backend by dispatch.hpp.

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
NEMF_KERNELS_INLINE namespace NEMF_KERNELS_BACKEND_NS {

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
}  // namespace NEMF_KERNELS_BACKEND_NS
}  // namespace kernels
}  // namespace nemf
