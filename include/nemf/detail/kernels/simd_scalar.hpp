// nemf kernels, scalar backend: the portable vector of 8 partial sums. Part of backend.hpp.
#pragma once

#include <cmath>
#include <cstdint>

namespace nemf {
namespace kernels {
inline namespace NEMF_KERNELS_BACKEND_NS {
namespace detail {

// a * b + c, fused where the target has a hardware FMA (always on the SIMD backends), else with two
// roundings; written out, so that every kernel that uses it gets the same bits for the same terms
// whatever the compiler's contraction of a * b + c.
inline float fmadd(float a, float b, float c) noexcept {
#if defined(__FP_FAST_FMAF) || defined(FP_FAST_FMAF) || defined(NEMF_KERNELS_HAVE_SIMD)
    return std::fma(a, b, c);
#else
    return a * b + c;
#endif
}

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
    static vec div(vec a, const vec& b) noexcept {
        for (int i = 0; i < 8; ++i) a.v[i] /= b.v[i];
        return a;
    }
    static vec rsqrt_exact(vec a) noexcept {  // 1 / sqrt(a), correctly rounded steps
        for (int i = 0; i < 8; ++i) a.v[i] = 1.0f / std::sqrt(a.v[i]);
        return a;
    }
    // v[0..8) as the rows of an 8 x 8 tile, transposed in place (v[j] lane r = the old v[r] lane j).
    static void transpose(vec* v) noexcept {
        for (int r = 0; r < 8; ++r)
            for (int j = r + 1; j < 8; ++j) {
                const float t = v[r].v[j];
                v[r].v[j] = v[j].v[r];
                v[j].v[r] = t;
            }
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
