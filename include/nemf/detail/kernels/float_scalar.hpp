// nemf kernels, f32 arithmetic, scalar backend: the register blockings (weights convert through the
// generic weight_loader). Part of float.hpp (include nemf/kernels.hpp).
// No include guard: included once in a compile-time build, once per backend by dispatch.hpp.

#if !defined(NEMF_KERNELS_HAVE_SIMD)

namespace nemf {
namespace kernels {
NEMF_KERNELS_INLINE namespace NEMF_KERNELS_BACKEND_NS {
namespace detail {
constexpr int gemv_rows = 4, gemm_rows = 2, gemm_frames = 2;
constexpr int gemm_t_rows = 2, gemm_t_vecs = 1;
}  // namespace detail
}  // inline namespace NEMF_KERNELS_BACKEND_NS
}  // namespace kernels
}  // namespace nemf

#endif  // !defined(NEMF_KERNELS_HAVE_SIMD)
