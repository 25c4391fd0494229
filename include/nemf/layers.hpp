// nemf: the small building blocks of the field, on raw float arrays (portable scalar versions).
//
// Each function works on caller memory, allocates nothing and has no state. Dot products use eight
// independent partial sums: that keeps the compiler free to vectorise and halves the rounding error
// of one long running sum.
#pragma once

#include <cmath>
#include <cstdint>

namespace nemf {
namespace layers {

inline float dot(const float* a, const float* b, std::uint32_t n) noexcept {
    float s[8] = {0, 0, 0, 0, 0, 0, 0, 0};
    std::uint32_t i = 0;
    for (; i + 8 <= n; i += 8)
        for (int k = 0; k < 8; ++k) s[k] += a[i + k] * b[i + k];
    float tail = 0.0f;
    for (; i < n; ++i) tail += a[i] * b[i];
    return ((s[0] + s[4]) + (s[1] + s[5])) + ((s[2] + s[6]) + (s[3] + s[7])) + tail;
}

// y[o] += W[o, col : col + n] . x  for o in [0, rows); W row-major with `row_stride` columns.
inline void dense_accumulate(const float* w, std::uint32_t rows, std::uint32_t row_stride, std::uint32_t col,
                             const float* x, std::uint32_t n, float* y) noexcept {
    for (std::uint32_t o = 0; o < rows; ++o) y[o] += dot(w + static_cast<std::size_t>(o) * row_stride + col, x, n);
}

// Positional encoding of the reference (§1.3): [sin(t 2^0), cos(t 2^0), ..., sin(t 2^(n-1)),
// cos(t 2^(n-1))], interleaved, no pi, no raw t. n = 0 gives the raw t (width 1).
inline void positional_encoding(float t, std::uint32_t bandwidth, float* out) noexcept {
    if (bandwidth == 0) {
        out[0] = t;
        return;
    }
    float frequency = 1.0f;
    for (std::uint32_t i = 0; i < bandwidth; ++i) {
        const float f = t * frequency;  // exact: scaling by a power of two
        out[2 * i] = std::sin(f);
        out[2 * i + 1] = std::cos(f);
        frequency *= 2.0f;
    }
}

// In-place LayerNorm over n features: biased variance, (x - mean) / sqrt(var + eps) * gamma + beta.
inline void layer_norm(float* x, std::uint32_t n, const float* gamma, const float* beta, float eps) noexcept {
    float s[8] = {0, 0, 0, 0, 0, 0, 0, 0};
    std::uint32_t i = 0;
    for (; i + 8 <= n; i += 8)
        for (int k = 0; k < 8; ++k) s[k] += x[i + k];
    float tail = 0.0f;
    for (; i < n; ++i) tail += x[i];
    const float mean = (((s[0] + s[4]) + (s[1] + s[5])) + ((s[2] + s[6]) + (s[3] + s[7])) + tail) / static_cast<float>(n);
    float v[8] = {0, 0, 0, 0, 0, 0, 0, 0};
    for (i = 0; i + 8 <= n; i += 8)
        for (int k = 0; k < 8; ++k) {
            const float d = x[i + k] - mean;
            v[k] += d * d;
        }
    tail = 0.0f;
    for (; i < n; ++i) tail += (x[i] - mean) * (x[i] - mean);
    const float var = (((v[0] + v[4]) + (v[1] + v[5])) + ((v[2] + v[6]) + (v[3] + v[7])) + tail) / static_cast<float>(n);
    const float inv_std = 1.0f / std::sqrt(var + eps);
    for (i = 0; i < n; ++i) x[i] = (x[i] - mean) * inv_std * gamma[i] + beta[i];
}

// NaN passes through, as in PyTorch, so that the decoder's finiteness check still sees it.
inline void relu(float* x, std::uint32_t n) noexcept {
    for (std::uint32_t i = 0; i < n; ++i) x[i] = x[i] < 0.0f ? 0.0f : x[i];
}

inline bool all_finite(const float* x, std::uint32_t n) noexcept {
    for (std::uint32_t i = 0; i < n; ++i)
        if (!std::isfinite(x[i])) return false;
    return true;
}

}  // namespace layers
}  // namespace nemf
