// nemf: the encoders (the authors' code, src/nemf/prior.py): a window of per-frame features -> the latent mean mu.
//
// The blob stores each encoder as a short program over channel-major buffers (weights_format.md §7),
// validated by model::create. encode() runs it in caller memory: no allocation, no exceptions.
// Input layout: frame-major, features[t * input_channels + c] for t < input_frames.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>

#include "nemf/blob.hpp"
#include "nemf/error.hpp"
#include "nemf/layers.hpp"
#include "nemf/memory.hpp"
#include "nemf/detail/encoder_ops.hpp"

namespace nemf {

// Bytes of workspace encode() needs for one encoder of the model (0 when the model lacks it).
inline std::size_t encoder_workspace_size_bytes(const model& m, encoder_id id) noexcept {
    if (!m.valid() || !m.encoder(id).present) return 0;
    const encoder_program& p = m.encoder(id);
    const std::size_t per_buffer = round_floats(p.buffer_floats);
    return std::size_t{p.num_buffers} * per_buffer * sizeof(float) + cache_line_bytes;
}

// Encodes one window: features (input_frames * input_channels floats, frame-major) -> mu
// (output_size floats, = the model's z_l_size for the local encoder, z_g_size for the global one).
inline status encode(const model& m, encoder_id id, const float* features, std::size_t feature_count, void* workspace,
                     std::size_t workspace_bytes, float* mu) noexcept {
    if (!m.valid()) return status::invalid_model;
    const encoder_program& p = m.encoder(id);
    if (!p.present) return status::bad_argument;
    if (features == nullptr || mu == nullptr || workspace == nullptr) return status::null_argument;
    if (feature_count != std::size_t{p.input_channels} * p.input_frames) return status::bad_argument;
    if (workspace_bytes < encoder_workspace_size_bytes(m, id)) return status::buffer_too_small;
    if (!layers::all_finite(features, static_cast<std::uint32_t>(feature_count))) return status::non_finite_input;

    float* base = static_cast<float*>(align_up(workspace));
    const std::size_t per_buffer = round_floats(p.buffer_floats);
    auto buffer = [&](std::uint32_t b) { return base + std::size_t{b} * per_buffer; };

    // Standardise and transpose into buffer 0 (channel-major).
    float* x0 = buffer(0);
    for (std::uint32_t t = 0; t < p.input_frames; ++t)
        for (std::uint32_t c = 0; c < p.input_channels; ++c) {
            float v = features[std::size_t{t} * p.input_channels + c];
            if (p.input_mean) v = (v - p.input_mean[c]) / p.input_std[c];
            x0[std::size_t{c} * p.input_frames + t] = v;
        }

    detail::encoder_reader ops(m, id);
    for (std::uint32_t i = 0; i < p.num_ops; ++i) {
        encoder_op_info op;
        if (!ops.next(op)) return status::invalid_model;
        const float* src = buffer(op.src);
        float* dst = buffer(op.dst);
        const std::size_t n = std::size_t{op.out_channels} * op.out_frames;
        switch (op.op) {
            case encoder_op::conv1d: detail::encoder_conv1d(op, src, dst); break;
            case encoder_op::group_norm: detail::encoder_group_norm(op, dst); break;
            case encoder_op::tanh:
                for (std::size_t k = 0; k < n; ++k) dst[k] = std::tanh(dst[k]);
                break;
            case encoder_op::relu:
                for (std::size_t k = 0; k < n; ++k) dst[k] = dst[k] < 0.0f ? 0.0f : dst[k];
                break;
            case encoder_op::prelu:
                for (std::uint32_t c = 0; c < op.out_channels; ++c) {
                    const float a = op.weight[op.weight_count == 1 ? 0 : c];
                    float* row = dst + std::size_t{c} * op.out_frames;
                    for (std::uint32_t t = 0; t < op.out_frames; ++t) row[t] = row[t] < 0.0f ? a * row[t] : row[t];
                }
                break;
            case encoder_op::channel_mix:
                for (std::uint32_t o = 0; o < op.out_channels; ++o) {
                    float* row = dst + std::size_t{o} * op.out_frames;
                    const float b = op.bias ? op.bias[o] : 0.0f;
                    for (std::uint32_t t = 0; t < op.out_frames; ++t) row[t] = b;
                    const float* w = op.weight + std::size_t{o} * op.in_channels;
                    for (std::uint32_t c = 0; c < op.in_channels; ++c) {
                        if (w[c] == 0.0f) continue;  // pooling matrices are mostly zeros
                        const float* in = src + std::size_t{c} * op.in_frames;
                        for (std::uint32_t t = 0; t < op.out_frames; ++t) row[t] += w[c] * in[t];
                    }
                }
                break;
            case encoder_op::avg_pool: {
                const float scale = 1.0f / static_cast<float>(op.window);
                for (std::uint32_t c = 0; c < op.out_channels; ++c)
                    for (std::uint32_t t = 0; t < op.out_frames; ++t) {
                        float s = 0.0f;
                        for (std::uint32_t k = 0; k < op.window; ++k) s += src[std::size_t{c} * op.in_frames + t * op.window + k];
                        dst[std::size_t{c} * op.out_frames + t] = s * scale;
                    }
                break;
            }
            case encoder_op::axpby:
                for (std::size_t k = 0; k < n; ++k) dst[k] = op.f0 * dst[k] + op.f1 * src[k];
                break;
            case encoder_op::copy:
                for (std::size_t k = 0; k < n; ++k) dst[k] = src[k];
                break;
            case encoder_op::linear_out: {
                const std::uint32_t flat = op.in_channels * op.in_frames;
                for (std::uint32_t o = 0; o < p.output_size; ++o)
                    mu[o] = op.bias[o] + layers::dot(op.weight + std::size_t{o} * flat, src, flat);
                break;
            }
        }
    }
    return layers::all_finite(mu, p.output_size) ? status::ok : status::non_finite_output;
}

}  // namespace nemf
