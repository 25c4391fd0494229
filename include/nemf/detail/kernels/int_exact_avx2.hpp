// nemf kernels, exact integer arithmetic, avx2 backend: int_ops. Part of int_exact.hpp (include
// nemf/kernels.hpp).
// No include guard: included once in a compile-time build, once per backend by dispatch.hpp.

#include <cstdint>

#if defined(NEMF_KERNELS_AVX2)

namespace nemf {
namespace kernels {
NEMF_KERNELS_INLINE namespace NEMF_KERNELS_BACKEND_NS {
namespace detail {
struct int_ops {  // 16 columns a step into 8 int32 lanes
    static constexpr std::uint32_t step = 16, single_rows = 4, batch_rows = 4, batch_frames = 2;  // 8 of 16 ymm hold sums
    using acc = __m256i;
    using wvec = __m256i;
    using xvec = __m256i;
    static acc zero() noexcept { return _mm256_setzero_si256(); }
    static wvec load_w(const std::int8_t* p) noexcept { return _mm256_cvtepi8_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p))); }
    static xvec load_x(const std::int16_t* p) noexcept { return _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p)); }
    static void store16(std::int16_t* p, wvec v) noexcept { _mm256_storeu_si256(reinterpret_cast<__m256i*>(p), v); }
    static wvec load_w_partial(const std::int8_t* p, std::uint32_t n) noexcept { return load_int_padded<16>(p, n, load_w); }
    static xvec load_x_partial(const std::int16_t* p, std::uint32_t n) noexcept { return load_int_padded<16>(p, n, load_x); }
    static acc madd(acc a, wvec w, xvec x) noexcept { return _mm256_add_epi32(a, _mm256_madd_epi16(w, x)); }
    static void reduce4(const acc* a, std::int64_t* total) noexcept {
        add_widened4(_mm256_hadd_epi32(_mm256_hadd_epi32(a[0], a[1]), _mm256_hadd_epi32(a[2], a[3])), total);
    }
    static std::int64_t reduce1(acc a) noexcept { return lane_sum(a); }
};
}  // namespace detail
}  // inline namespace NEMF_KERNELS_BACKEND_NS
}  // namespace kernels
}  // namespace nemf

#define NEMF_KERNELS_INT_SIMD 1

#endif  // defined(NEMF_KERNELS_AVX2)
