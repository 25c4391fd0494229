// nemf kernels, avx512 backend: the f32 vector operations (simd_ops). Part of backend.hpp.
// No include guard: included once in a compile-time build, once per backend by dispatch.hpp.

#include <cstdint>
#include <cstring>

#if defined(NEMF_KERNELS_AVX512)

namespace nemf {
namespace kernels {
NEMF_KERNELS_INLINE namespace NEMF_KERNELS_BACKEND_NS {
namespace detail {
struct simd_ops {
    static constexpr std::uint32_t width = 16;
    using vec = __m512;
    static vec zero() noexcept { return _mm512_setzero_ps(); }
    static vec load(const float* p) noexcept { return _mm512_loadu_ps(p); }
    static __mmask16 mask(std::uint32_t n) noexcept { return static_cast<__mmask16>((1u << n) - 1u); }
    static vec load_partial(const float* p, std::uint32_t n) noexcept { return _mm512_maskz_loadu_ps(mask(n), p); }
    static void store(float* p, vec v) noexcept { _mm512_storeu_ps(p, v); }
    static void store_partial(float* p, vec v, std::uint32_t n) noexcept { _mm512_mask_storeu_ps(p, mask(n), v); }
    static vec fma(vec a, vec b, vec c) noexcept { return _mm512_fmadd_ps(a, b, c); }
    static vec add(vec a, vec b) noexcept { return _mm512_add_ps(a, b); }
    static vec sub(vec a, vec b) noexcept { return _mm512_sub_ps(a, b); }
    static vec mul(vec a, vec b) noexcept { return _mm512_mul_ps(a, b); }
    static vec set1(float x) noexcept { return _mm512_set1_ps(x); }
    static vec rsqrt_exact(vec a) noexcept {
        return _mm512_div_ps(_mm512_set1_ps(1.0f), _mm512_maskz_sqrt_ps(0xFFFF, a));  // maskz: see sum()
    }
    // max(0, x) with NaN passed through (the second operand is returned when either is NaN).
    static vec relu(vec x) noexcept { return _mm512_maskz_max_ps(0xFFFF, _mm512_setzero_ps(), x); }
    // A fixed tree of 512-bit adds. The zero-masked shuffles avoid GCC 12's false "used uninitialized"
    // warnings from the intrinsics that take an undefined pass-through operand.
    static float sum(vec v) noexcept {
        __m512 s = _mm512_add_ps(v, _mm512_maskz_shuffle_f32x4(0xFFFF, v, v, 0xEE));
        s = _mm512_add_ps(s, _mm512_maskz_shuffle_f32x4(0xFFFF, s, s, 0x55));
        s = _mm512_add_ps(s, _mm512_maskz_permute_ps(0xFFFF, s, 0x4E));
        s = _mm512_add_ps(s, _mm512_maskz_permute_ps(0xFFFF, s, 0xB1));
        return _mm512_cvtss_f32(s);
    }
};
}  // namespace detail
}  // inline namespace NEMF_KERNELS_BACKEND_NS
}  // namespace kernels
}  // namespace nemf

#endif  // defined(NEMF_KERNELS_AVX512)
