// nemf: the small building blocks of the field, on raw float arrays.
//
// Each function works on caller memory, allocates nothing and has no state. The dense and
// normalisation functions forward to the compile-time selected kernels of kernels.hpp (AVX-512,
// AVX2/FMA, NEON or portable scalar); dot products accumulate in independent lanes, which also
// lowers the rounding error of one long running sum.
#pragma once

#include <cmath>
#include <cstdint>

#include "nemf/kernels.hpp"

namespace nemf {
namespace layers {

inline float dot(const float* a, const float* b, std::uint32_t n) noexcept { return kernels::dot(a, b, n); }

// y[o] += W[o, col : col + n] . x  for o in [0, rows); W row-major with `row_stride` columns.
inline void dense_accumulate(const float* w, std::uint32_t rows, std::uint32_t row_stride, std::uint32_t col,
                             const float* x, std::uint32_t n, float* y) noexcept {
    kernels::gemv_accumulate(w + col, row_stride, rows, x, n, y);
}

// The same over a weight matrix in any storage precision (precision.hpp): y[o] += W[o, col : col + n] . x.
inline void dense_accumulate(const weight_view& w, std::uint32_t col, const float* x, std::uint32_t n, float* y) noexcept {
    kernels::gemv_accumulate(w.columns(col, n), x, y);
}

// Positional encoding of t as the authors' PositionalEncoding (src/nemf/neural_motion.py): [sin(t 2^0), cos(t 2^0), ..., sin(t 2^(n-1)),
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
    kernels::bias_layer_norm_relu(x, n, nullptr, gamma, beta, eps, false);
}

// NaN passes through, as in PyTorch, so that the decoder's finiteness check still sees it.
inline void relu(float* x, std::uint32_t n) noexcept { kernels::bias_layer_norm_relu(x, n, nullptr, nullptr, nullptr, 0.0f, true); }

inline bool all_finite(const float* x, std::uint32_t n) noexcept {
    for (std::uint32_t i = 0; i < n; ++i)
        if (!std::isfinite(x[i])) return false;
    return true;
}

}  // namespace layers
}  // namespace nemf
