// nemf: the encoder programs' operations (convolution, group norm, ...) for encoder.hpp. Not a public header.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>

#include "nemf/blob.hpp"
#include "nemf/layers.hpp"

namespace nemf {

namespace detail {

// One output row's taps at frame t: acc = sum over k of w[k] * x[t * stride - pad_left + k], in k
// order from 0, taps outside the row skipped (zero padding) or mirrored (reflect). The interior frames
// (every tap inside the row) run the same sum without the bounds test, unrolled for the usual kernels
// of 1 and 4 taps, so the compiler can vectorise over t. Each output is the same sum in the same order as
// on the edge path; whether its multiply-adds are fused is the compiler's choice per loop (so the two paths
// may differ in the last bit where it fuses one and not the other: GCC 12 for aarch64 does).
inline float encoder_conv_tap_edge(const encoder_op_info& op, const float* w, const float* xi, std::uint32_t t) noexcept {
    const std::uint32_t T = op.in_frames;
    float acc = 0.0f;
    const std::int64_t start = std::int64_t{t} * op.stride - op.pad_left;
    for (std::uint32_t k = 0; k < op.kernel; ++k) {
        std::int64_t s = start + k;
        if (s < 0 || s >= std::int64_t{T}) {
            if (!op.reflect) continue;  // zero padding
            s = s < 0 ? -s : 2 * (std::int64_t{T} - 1) - s;  // PyTorch reflect: edge not repeated
        }
        acc += w[k] * xi[s];
    }
    return acc;
}

template <std::uint32_t K, std::uint32_t S>
inline void encoder_conv_interior(const float* w, const float* x, std::uint32_t pad, float* y, std::uint32_t t0,
                                  std::uint32_t t1) noexcept {
    for (std::uint32_t t = t0; t < t1; ++t) {
        const float* xs = x + (std::size_t{t} * S - pad);  // t * S >= pad on the interior
        float acc = 0.0f;
        for (std::uint32_t k = 0; k < K; ++k) acc += w[k] * xs[k];
        y[t] += acc;
    }
}

inline void encoder_conv1d(const encoder_op_info& op, const float* x, float* y) noexcept {
    const std::uint32_t T = op.in_frames, K = op.kernel, S = op.stride, P = op.pad_left, TO = op.out_frames;
    // Interior frames t0 <= t < t1: t * S >= P and t * S - P + K - 1 <= T - 1.
    const std::uint32_t t0 = std::min<std::uint32_t>(TO, (P + S - 1) / S);
    std::uint32_t t1 = T + P >= K ? (T + P - K) / S + 1 : 0;
    t1 = std::max(t0, std::min(t1, TO));
    for (std::uint32_t o = 0; o < op.out_channels; ++o) {
        const float b = op.bias ? op.bias[o] : 0.0f;
        for (std::uint32_t t = 0; t < TO; ++t) y[std::size_t{o} * TO + t] = b;
    }
    for (std::uint32_t o = 0; o < op.out_channels; ++o) {
        float* yo = y + std::size_t{o} * TO;
        for (std::uint32_t i = 0; i < op.in_channels; ++i) {
            const float* w = op.weight + (std::size_t{o} * op.in_channels + i) * K;
            const float* xi = x + std::size_t{i} * T;
            for (std::uint32_t t = 0; t < t0; ++t) yo[t] += encoder_conv_tap_edge(op, w, xi, t);
            if (K == 4 && S == 2) encoder_conv_interior<4, 2>(w, xi, P, yo, t0, t1);
            else if (K == 4 && S == 1) encoder_conv_interior<4, 1>(w, xi, P, yo, t0, t1);
            else if (K == 1 && S == 2) encoder_conv_interior<1, 2>(w, xi, P, yo, t0, t1);
            else if (K == 1 && S == 1) encoder_conv_interior<1, 1>(w, xi, P, yo, t0, t1);
            else
                for (std::uint32_t t = t0; t < t1; ++t) yo[t] += encoder_conv_tap_edge(op, w, xi, t);
            for (std::uint32_t t = t1; t < TO; ++t) yo[t] += encoder_conv_tap_edge(op, w, xi, t);
        }
    }
}

inline void encoder_group_norm(const encoder_op_info& op, float* x) noexcept {
    const std::uint32_t per_group = op.in_channels / op.groups;
    const std::size_t count = std::size_t{per_group} * op.in_frames;
    for (std::uint32_t g = 0; g < op.groups; ++g) {
        float* xg = x + std::size_t{g} * count;
        double sum = 0.0;  // groups span up to C*T values: accumulate the statistics in double
        for (std::size_t i = 0; i < count; ++i) sum += xg[i];
        const double mean = sum / static_cast<double>(count);
        double var = 0.0;
        for (std::size_t i = 0; i < count; ++i) var += (xg[i] - mean) * (xg[i] - mean);
        var /= static_cast<double>(count);
        const float inv_std = static_cast<float>(1.0 / std::sqrt(var + double(op.f0)));
        const float mean_f = static_cast<float>(mean);
        for (std::uint32_t c = 0; c < per_group; ++c) {
            const std::uint32_t channel = g * per_group + c;
            float* xc = xg + std::size_t{c} * op.in_frames;
            for (std::uint32_t t = 0; t < op.in_frames; ++t)
                xc[t] = (xc[t] - mean_f) * inv_std * op.weight[channel] + op.bias[channel];
        }
    }
}

}  // namespace detail

}  // namespace nemf
