// nemf kernels, f32 arithmetic, scalar backend: the register blockings (weights convert through the
// generic weight_loader). Part of float.hpp (include nemf/kernels.hpp).
// No include guard: included once in a compile-time build, once per backend by dispatch.hpp.

#if !defined(NEMF_KERNELS_HAVE_SIMD)

namespace nemf {
namespace kernels {
NEMF_KERNELS_INLINE namespace NEMF_KERNELS_BACKEND_NS {
namespace detail {
// gemm: one frame per register block (blocks of 2 rows x 2 frames were slower than one-frame
// products on x86-64, docs/speed.md); each block of 4 rows is then used by every frame from L1.
constexpr int gemv_rows = 4, gemm_rows = 4, gemm_frames = 1;
constexpr int gemm_t_rows = 2, gemm_t_vecs = 1;
}  // namespace detail
}  // inline namespace NEMF_KERNELS_BACKEND_NS
}  // namespace kernels
}  // namespace nemf

#endif  // !defined(NEMF_KERNELS_HAVE_SIMD)
