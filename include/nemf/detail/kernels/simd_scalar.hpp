// nemf kernels, scalar backend: the portable vector of 8 partial sums. Part of backend.hpp.
// No include guard: included once in a compile-time build, once per backend by dispatch.hpp.

#include <cmath>
#include <cstdint>

namespace nemf {
namespace kernels {
NEMF_KERNELS_INLINE namespace NEMF_KERNELS_BACKEND_NS {
namespace detail {

// The portable "vector": 8 independent partial sums, which compilers may vectorise themselves.
struct scalar_ops {
    static constexpr std::uint32_t width = 8;
    struct vec {
        float v[8];
    };
    static vec zero() noexcept { return vec{{0, 0, 0, 0, 0, 0, 0, 0}}; }
    static vec load(const float* p) noexcept {
        vec r;
        for (int i = 0; i < 8; ++i) r.v[i] = p[i];
        return r;
    }
    static vec load_partial(const float* p, std::uint32_t n) noexcept {
        vec r = zero();
        for (std::uint32_t i = 0; i < n; ++i) r.v[i] = p[i];
        return r;
    }
    // With a hardware FMA, the fused form explicitly: a compiler allowed to contract a * b + c would
    // otherwise fuse some blocks and not others, and the batch == single guarantee would be lost.
    static vec fma(const vec& a, const vec& b, vec c) noexcept {
#if defined(__FP_FAST_FMAF) || defined(FP_FAST_FMAF)
        for (int i = 0; i < 8; ++i) c.v[i] = std::fma(a.v[i], b.v[i], c.v[i]);
#else
        for (int i = 0; i < 8; ++i) c.v[i] += a.v[i] * b.v[i];
#endif
        return c;
    }
    static float sum(const vec& s) noexcept {
        return ((s.v[0] + s.v[4]) + (s.v[1] + s.v[5])) + ((s.v[2] + s.v[6]) + (s.v[3] + s.v[7]));
    }
    static void store(float* p, const vec& a) noexcept {
        for (int i = 0; i < 8; ++i) p[i] = a.v[i];
    }
    static vec set1(float x) noexcept { return vec{{x, x, x, x, x, x, x, x}}; }
    static vec add(vec a, const vec& b) noexcept {
        for (int i = 0; i < 8; ++i) a.v[i] += b.v[i];
        return a;
    }
    static vec sub(vec a, const vec& b) noexcept {
        for (int i = 0; i < 8; ++i) a.v[i] -= b.v[i];
        return a;
    }
    static vec mul(vec a, const vec& b) noexcept {
        for (int i = 0; i < 8; ++i) a.v[i] *= b.v[i];
        return a;
    }
    static vec rsqrt_exact(vec a) noexcept {  // 1 / sqrt(a), correctly rounded steps
        for (int i = 0; i < 8; ++i) a.v[i] = 1.0f / std::sqrt(a.v[i]);
        return a;
    }
    static vec relu(vec a) noexcept {
        for (int i = 0; i < 8; ++i) a.v[i] = a.v[i] < 0.0f ? 0.0f : a.v[i];
        return a;
    }
};
}  // namespace detail
}  // inline namespace NEMF_KERNELS_BACKEND_NS
}  // namespace kernels
}  // namespace nemf
