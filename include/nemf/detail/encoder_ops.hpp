// nemf: the encoder programs' operations (convolution, group norm, ...) for encoder.hpp. Not a public header.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>

#include "nemf/blob.hpp"
#include "nemf/layers.hpp"

namespace nemf {

namespace detail {

inline void encoder_conv1d(const encoder_op_info& op, const float* x, float* y) noexcept {
    const std::uint32_t T = op.in_frames, K = op.kernel;
    for (std::uint32_t o = 0; o < op.out_channels; ++o) {
        const float b = op.bias ? op.bias[o] : 0.0f;
        for (std::uint32_t t = 0; t < op.out_frames; ++t) y[std::size_t{o} * op.out_frames + t] = b;
    }
    for (std::uint32_t o = 0; o < op.out_channels; ++o) {
        float* yo = y + std::size_t{o} * op.out_frames;
        for (std::uint32_t i = 0; i < op.in_channels; ++i) {
            const float* w = op.weight + (std::size_t{o} * op.in_channels + i) * K;
            const float* xi = x + std::size_t{i} * T;
            for (std::uint32_t t = 0; t < op.out_frames; ++t) {
                float acc = 0.0f;
                const std::int64_t start = std::int64_t{t} * op.stride - op.pad_left;
                for (std::uint32_t k = 0; k < K; ++k) {
                    std::int64_t s = start + k;
                    if (s < 0 || s >= std::int64_t{T}) {
                        if (!op.reflect) continue;  // zero padding
                        s = s < 0 ? -s : 2 * (std::int64_t{T} - 1) - s;  // PyTorch reflect: edge not repeated
                    }
                    acc += w[k] * xi[s];
                }
                yo[t] += acc;
            }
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
