// nemf kernels, exact integer arithmetic, avx512 (BW + VL) backend: int_ops. Part of int_exact.hpp (include
// nemf/kernels.hpp).
// No include guard: included once in a compile-time build, once per backend by dispatch.hpp.

#include <cstdint>

#if defined(NEMF_KERNELS_AVX512_BW)

namespace nemf {
namespace kernels {
NEMF_KERNELS_INLINE namespace NEMF_KERNELS_BACKEND_NS {
namespace detail {
struct int_ops {  // 32 columns a step: int8 -> int16, pairwise products into 16 int32 lanes
    // One frame: 8 rows stream at once (8 sums, 8 weight vectors); many frames: 8 widened rows x 2
    // frames (16 sums; 4 x 4 measured half as fast).
    static constexpr std::uint32_t step = 32, single_rows = 8, batch_rows = 8, batch_frames = 2;
    using acc = __m512i;
    using wvec = __m512i;
    using xvec = __m512i;
    static acc zero() noexcept { return _mm512_setzero_si512(); }
    static wvec load_w(const std::int8_t* p) noexcept {
        return _mm512_cvtepi8_epi16(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(p)));
    }
    static xvec load_x(const std::int16_t* p) noexcept { return _mm512_loadu_si512(p); }
    static void store16(std::int16_t* p, wvec v) noexcept { _mm512_storeu_si512(p, v); }
    static __mmask32 mask(std::uint32_t n) noexcept { return n >= 32 ? ~__mmask32{0} : static_cast<__mmask32>((1u << n) - 1u); }
    static wvec load_w_partial(const std::int8_t* p, std::uint32_t n) noexcept { return _mm512_cvtepi8_epi16(_mm256_maskz_loadu_epi8(mask(n), p)); }
    static xvec load_x_partial(const std::int16_t* p, std::uint32_t n) noexcept { return _mm512_maskz_loadu_epi16(mask(n), p); }
    static acc madd(acc a, wvec w, xvec x) noexcept {
#if defined(NEMF_KERNELS_VNNI)
        return _mm512_dpwssd_epi32(a, w, x);  // wrapping, not saturating: exact below 2^31
#else
        return _mm512_add_epi32(a, _mm512_madd_epi16(w, x));
#endif
    }
    // total[k] += the lane sum of a[k], k < 4 (int32 adds are exact within a chunk). The zero-masked
    // extracts: see simd_ops::sum.
    static void reduce4(const acc* a, std::int64_t* total) noexcept {
        const __m512i t0 = _mm512_add_epi32(_mm512_maskz_unpacklo_epi32(0xFFFF, a[0], a[1]), _mm512_maskz_unpackhi_epi32(0xFFFF, a[0], a[1]));
        const __m512i t1 = _mm512_add_epi32(_mm512_maskz_unpacklo_epi32(0xFFFF, a[2], a[3]), _mm512_maskz_unpackhi_epi32(0xFFFF, a[2], a[3]));
        const __m512i u = _mm512_add_epi32(_mm512_maskz_unpacklo_epi64(0xFF, t0, t1), _mm512_maskz_unpackhi_epi64(0xFF, t0, t1));
        const __m256i v = _mm256_add_epi32(_mm512_maskz_extracti64x4_epi64(0xFF, u, 0), _mm512_maskz_extracti64x4_epi64(0xFF, u, 1));
        add_widened4(v, total);
    }
    static std::int64_t reduce1(acc a) noexcept {
        return lane_sum(_mm256_add_epi32(_mm512_maskz_extracti64x4_epi64(0xFF, a, 0), _mm512_maskz_extracti64x4_epi64(0xFF, a, 1)));
    }
};
}  // namespace detail
}  // inline namespace NEMF_KERNELS_BACKEND_NS
}  // namespace kernels
}  // namespace nemf

#define NEMF_KERNELS_INT_SIMD 1

#endif  // defined(NEMF_KERNELS_AVX512_BW)
