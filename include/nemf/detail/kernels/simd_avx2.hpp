// nemf kernels, avx2 backend: the f32 vector operations (simd_ops). Part of backend.hpp.
// No include guard: included once in a compile-time build, once per backend by dispatch.hpp.

#include <cstdint>
#include <cstring>

#if defined(NEMF_KERNELS_AVX2)

namespace nemf {
namespace kernels {
NEMF_KERNELS_INLINE namespace NEMF_KERNELS_BACKEND_NS {
namespace detail {
struct simd_ops {
    static constexpr std::uint32_t width = 8;
    using vec = __m256;
    static vec zero() noexcept { return _mm256_setzero_ps(); }
    static vec load(const float* p) noexcept { return _mm256_loadu_ps(p); }
    static __m256i mask(std::uint32_t n) noexcept {
        return _mm256_cmpgt_epi32(_mm256_set1_epi32(static_cast<int>(n)), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
    }
    static vec load_partial(const float* p, std::uint32_t n) noexcept { return _mm256_maskload_ps(p, mask(n)); }
    static void store(float* p, vec v) noexcept { _mm256_storeu_ps(p, v); }
    static void store_partial(float* p, vec v, std::uint32_t n) noexcept { _mm256_maskstore_ps(p, mask(n), v); }
    static vec fma(vec a, vec b, vec c) noexcept { return _mm256_fmadd_ps(a, b, c); }
    static vec add(vec a, vec b) noexcept { return _mm256_add_ps(a, b); }
    static vec sub(vec a, vec b) noexcept { return _mm256_sub_ps(a, b); }
    static vec mul(vec a, vec b) noexcept { return _mm256_mul_ps(a, b); }
    static vec set1(float x) noexcept { return _mm256_set1_ps(x); }
    static vec rsqrt_exact(vec a) noexcept { return _mm256_div_ps(_mm256_set1_ps(1.0f), _mm256_sqrt_ps(a)); }
    static vec relu(vec x) noexcept { return _mm256_max_ps(_mm256_setzero_ps(), x); }
    static float sum(vec v) noexcept {
        __m128 q = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
        q = _mm_add_ps(q, _mm_movehl_ps(q, q));
        q = _mm_add_ss(q, _mm_shuffle_ps(q, q, 1));
        return _mm_cvtss_f32(q);
    }
};
}  // namespace detail
}  // inline namespace NEMF_KERNELS_BACKEND_NS
}  // namespace kernels
}  // namespace nemf

#endif  // defined(NEMF_KERNELS_AVX2)
