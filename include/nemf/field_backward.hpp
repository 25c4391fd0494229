// nemf: reverse-mode gradients of the decoder f(t; z) with respect to the latents (for latent
// optimisation, the authors' code, src/application.py). Weights are constants here: only dE/dz_l and dE/dz_g are formed.
//
// A "tape" in caller memory holds one forward pass over `frames` times of one clip, feature-major
// (frames in the vector lanes, as field.hpp's batched path): the positional encoding, every block's
// output and, for LayerNorm blocks, the normalised pre-activation and 1/sigma per frame. The caller
// then writes dE/d(local head) and dE/d(global head) into the tape's gradient rows and runs the
// backward pass. Because z enters every block through the same columns for every frame, the z
// gradient of block i is W_z,i^T (sum over frames of dE/dy_i): one transposed product per block,
// not one per frame.
//
// Numbers agree with decode_frames to rounding (the [h | PE] product is split in two here).
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>

#include "nemf/blob.hpp"
#include "nemf/field.hpp"
#include "nemf/kernels.hpp"
#include "nemf/layers.hpp"
#include "nemf/memory.hpp"
#include "nemf/detail/field_backward_kernels.hpp"

namespace nemf {
namespace tape {

// dx[c * ldx + f] (+)= sum_{o < rows} W[o, c] * dy[o * ldy + f] for c < cols, f < lanes, W row-major
// with w_stride columns (pass w + first column); accumulate false overwrites dx. lanes is a multiple of
// kernels::lane_multiple.
inline void dense_transposed(const float* w, std::size_t w_stride, std::uint32_t rows, std::uint32_t cols, const float* dy,
                             std::size_t ldy, std::size_t lanes, float* dx, std::size_t ldx, bool accumulate) noexcept {
    using S = kernels::detail::ops;
    constexpr int R = kernels::detail::gemm_t_rows, FV = kernels::detail::gemm_t_vecs;
    const std::size_t vecs = (lanes + S::width - 1) / S::width;
    std::uint32_t c = 0;
    for (; c + R <= cols; c += R)
        detail::dense_transposed_cols<S, R, FV>(w + c, w_stride, rows, dy, ldy, vecs, dx + static_cast<std::size_t>(c) * ldx,
                                                ldx, accumulate);
    for (; c < cols; ++c)
        detail::dense_transposed_cols<S, 1, FV>(w + c, w_stride, rows, dy, ldy, vecs, dx + static_cast<std::size_t>(c) * ldx,
                                                ldx, accumulate);
}

// Columns of a non-f32 weight matrix converted to f32 at a time for the transposed product.
constexpr std::uint32_t weight_tile_columns = 16;

// The transposed product over a weight_view of any precision: f32 views are read in place, other
// precisions go through a tile of weight_tile_columns columns converted to f32 in `tile` (rows x
// weight_tile_columns floats): the same values the forward kernels use (kernels::dequantize).
inline void dense_transposed(const weight_view& w, const float* dy, std::size_t ldy, std::size_t lanes, float* dx,
                             std::size_t ldx, bool accumulate, float* tile) noexcept {
    if (const float* f = w.f32()) {
        dense_transposed(f, w.stride, w.rows, w.cols, dy, ldy, lanes, dx, ldx, accumulate);
        return;
    }
    for (std::uint32_t c0 = 0; c0 < w.cols; c0 += weight_tile_columns) {
        const std::uint32_t n = w.cols - c0 < weight_tile_columns ? w.cols - c0 : weight_tile_columns;
        kernels::dequantize(w.columns(c0, n), tile, weight_tile_columns);
        dense_transposed(tile, weight_tile_columns, w.rows, n, dy, ldy, lanes, dx + static_cast<std::size_t>(c0) * ldx, ldx,
                         accumulate);
    }
}

// Where each part of a tape lives (float offsets from its 64-byte aligned base).
struct tape_layout {
    std::size_t lanes = 0;  // frames rounded up to kernels::lane_multiple
    std::uint32_t layers = 0;
    std::size_t pe = 0, act = 0, xhat = 0, rstd = 0, local = 0, global = 0;
    std::size_t d_local = 0, d_global = 0, d_a = 0, d_b = 0, lane_tmp = 0, row_sum = 0, weight_tile = 0, total = 0;
    std::size_t hidden_rows = 0;  // floats of one hidden x lanes block

    tape_layout(const architecture& a, std::uint32_t frames) noexcept {
        lanes = round_up(std::size_t{frames}, kernels::lane_multiple);
        layers = a.num_layers;
        hidden_rows = std::size_t{a.hidden} * lanes;
        std::size_t o = 0;
        pe = o, o += round_floats(std::size_t{a.pe_width()} * lanes);
        act = o, o += hidden_rows * layers;
        xhat = o, o += hidden_rows * layers;
        rstd = o, o += lanes * layers;
        local = o, o += round_floats(std::size_t{a.local_out} * lanes);
        global = o, o += round_floats(std::size_t{a.global_out} * lanes);
        d_local = o, o += round_floats(std::size_t{a.local_out} * lanes);
        d_global = o, o += round_floats(std::size_t{a.global_out} * lanes);
        d_a = o, o += hidden_rows;
        d_b = o, o += hidden_rows;
        lane_tmp = o, o += 2 * lanes;
        row_sum = o, o += round_floats(a.hidden);
        std::uint32_t rows = a.hidden > a.local_out ? a.hidden : a.local_out;
        rows = rows > a.global_out ? rows : a.global_out;
        weight_tile = o, o += std::size_t{rows} * weight_tile_columns;  // non-f32 weights, as f32 columns
        total = o;
    }
};

// Floats a tape over `frames` frames needs.
inline std::size_t tape_floats(const architecture& a, std::uint32_t frames) noexcept {
    return tape_layout(a, frames).total;
}

// Forward pass of the whole decoder (both heads) over t[0..frames) with binding b, recording the tape.
// The local head lands in tape + local (local_out rows x lanes), the global head in tape + global.
inline status forward(const model& m, const latent_binding& b, const float* t, std::uint32_t frames, float* tp) noexcept {
    const architecture& a = m.arch();
    const tape_layout lay(a, frames);
    const std::size_t L = lay.lanes;
    const std::uint32_t H = a.hidden, P = a.pe_width();
    float pe[2 * blob_layout::max_pe_bandwidth + 1];
    float* pe_rows = tp + lay.pe;
    for (std::size_t f = 0; f < L; ++f) {
        layers::positional_encoding(f < frames ? t[f] : 0.0f, a.pe_bandwidth, pe);
        for (std::uint32_t k = 0; k < P; ++k) pe_rows[k * L + f] = pe[k];
    }
    const float inv_h = 1.0f / static_cast<float>(H);
    for (std::uint32_t i = 0; i < a.num_layers; ++i) {
        const layer_info& l = a.layers[i];
        float* out = tp + lay.act + i * lay.hidden_rows;
        const float* c = b.layer_constants(i);
        for (std::uint32_t o = 0; o < H; ++o)
            for (std::size_t f = 0; f < L; ++f) out[o * L + f] = c[o];
        if (l.col_h != layer_info::no_column && i > 0)
            kernels::gemm_t_accumulate(l.columns(l.col_h, H), out - lay.hidden_rows, L, L, out, L);
        if (l.col_pe != layer_info::no_column)
            kernels::gemm_t_accumulate(l.columns(l.col_pe, P), pe_rows, L, L, out, L);
        if (l.layer_norm) {
            float* mean = tp + lay.lane_tmp;
            float* var = mean + L;
            float* rstd = tp + lay.rstd + i * L;
            float* xh = tp + lay.xhat + i * lay.hidden_rows;
            for (std::size_t f = 0; f < L; ++f) mean[f] = var[f] = 0.0f;
            for (std::uint32_t o = 0; o < H; ++o)
                for (std::size_t f = 0; f < L; ++f) mean[f] += out[o * L + f];
            for (std::size_t f = 0; f < L; ++f) mean[f] *= inv_h;
            for (std::uint32_t o = 0; o < H; ++o)
                for (std::size_t f = 0; f < L; ++f) {
                    const float d = out[o * L + f] - mean[f];
                    var[f] += d * d;
                }
            for (std::size_t f = 0; f < L; ++f) rstd[f] = 1.0f / std::sqrt(var[f] * inv_h + a.layer_norm_eps);
            for (std::uint32_t o = 0; o < H; ++o) {
                const float g = l.ln_weight[o], be = l.ln_bias[o];
                float* row = out + o * L;
                float* xrow = xh + o * L;
                if (l.relu) {
                    for (std::size_t f = 0; f < L; ++f) {
                        const float x = (row[f] - mean[f]) * rstd[f];
                        xrow[f] = x;
                        const float y = x * g + be;
                        row[f] = y > 0.0f ? y : (y == y ? 0.0f : y);
                    }
                } else {
                    for (std::size_t f = 0; f < L; ++f) {
                        const float x = (row[f] - mean[f]) * rstd[f];
                        xrow[f] = x;
                        row[f] = x * g + be;
                    }
                }
            }
        } else if (l.relu)
            for (std::size_t k = 0; k < lay.hidden_rows; ++k) out[k] = out[k] > 0.0f ? out[k] : (out[k] == out[k] ? 0.0f : out[k]);
    }
    float* local = tp + lay.local;
    for (std::uint32_t o = 0; o < a.local_out; ++o)
        for (std::size_t f = 0; f < L; ++f) local[o * L + f] = m.local_head_bias()[o];
    kernels::gemm_t_accumulate(m.local_head_weights(), tp + lay.act + a.local_head_layer * lay.hidden_rows, L, L, local, L);
    if (a.has_global_head()) {
        float* global = tp + lay.global;
        for (std::uint32_t o = 0; o < a.global_out; ++o)
            for (std::size_t f = 0; f < L; ++f) global[o * L + f] = m.global_head_bias()[o];
        kernels::gemm_t_accumulate(m.global_head_weights(), tp + lay.act + a.global_head_layer * lay.hidden_rows, L, L,
                                   global, L);
    }
    for (std::size_t k = 0; k < std::size_t{a.local_out} * L; ++k)
        if (!std::isfinite(local[k])) return status::non_finite_output;
    if (a.has_global_head())
        for (std::size_t k = 0; k < std::size_t{a.global_out} * L; ++k)
            if (!std::isfinite(tp[lay.global + k])) return status::non_finite_output;
    return status::ok;
}

// Zeroes the head gradient rows (call before writing dE/dheads for a new backward pass).
inline void clear_head_gradients(const architecture& a, std::uint32_t frames, float* tp) noexcept {
    const tape_layout lay(a, frames);
    for (std::size_t k = lay.d_local; k < lay.d_a; ++k) tp[k] = 0.0f;
}

// Backward pass: from dE/d(local head) and dE/d(global head) in the tape (rows x lanes, padding lanes
// zero) to dE/dz_l and dE/dz_g, ADDED to grad_z_l / grad_z_g (either may be null when its size is 0).
inline void backward(const model& m, std::uint32_t frames, float* tp, float* grad_z_l, float* grad_z_g) noexcept {
    const architecture& a = m.arch();
    const tape_layout lay(a, frames);
    const std::size_t L = lay.lanes;
    const std::uint32_t H = a.hidden;
    const float inv_h = 1.0f / static_cast<float>(H);
    float* d_cur = tp + lay.d_a;   // dE/d(output of block i)
    float* d_prev = tp + lay.d_b;  // dE/d(output of block i - 1)
    const std::uint32_t last = a.has_global_head() ? a.global_head_layer : a.local_head_layer;
    float* tile = tp + lay.weight_tile;
    if (a.has_global_head())
        dense_transposed(m.global_head_weights(), tp + lay.d_global, L, L, d_cur, L, false, tile);
    else
        for (std::size_t k = 0; k < lay.hidden_rows; ++k) d_cur[k] = 0.0f;
    float* s = tp + lay.row_sum;
    for (std::uint32_t i = last + 1; i-- > 0;) {
        const layer_info& l = a.layers[i];
        const float* out = tp + lay.act + i * lay.hidden_rows;
        if (i == a.local_head_layer)
            dense_transposed(m.local_head_weights(), tp + lay.d_local, L, L, d_cur, L, true, tile);
        float* dy = d_cur;  // becomes dE/d(pre-activation y_i) in place
        // Per-row sums over the frames (padding lanes carry zero gradient), in 16 partial sums.
        auto row_sum = [L](const float* row) {
            float part[16] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0};
            for (std::size_t f0 = 0; f0 < L; f0 += 16)
                for (std::size_t q = 0; q < 16; ++q) part[q] += row[f0 + q];
            float acc = 0.0f;
            for (float p : part) acc += p;
            return acc;
        };
        if (l.layer_norm) {
            const float* xh = tp + lay.xhat + i * lay.hidden_rows;
            const float* rstd = tp + lay.rstd + i * L;
            float* mg = tp + lay.lane_tmp;
            float* mgx = mg + L;
            for (std::size_t f = 0; f < L; ++f) mg[f] = mgx[f] = 0.0f;
            for (std::uint32_t o = 0; o < H; ++o) {
                const float g = l.ln_weight[o];
                float* row = dy + o * L;
                const float* orow = out + o * L;
                const float* xrow = xh + o * L;
                for (std::size_t f = 0; f < L; ++f) {
                    const float gx = (l.relu && !(orow[f] > 0.0f) ? 0.0f : row[f]) * g;  // dE/dxhat
                    row[f] = gx;
                    mg[f] += gx;
                    mgx[f] += gx * xrow[f];
                }
            }
            for (std::size_t f = 0; f < L; ++f) mg[f] *= inv_h, mgx[f] *= inv_h;
            for (std::uint32_t o = 0; o < H; ++o) {
                float* row = dy + o * L;
                const float* xrow = xh + o * L;
                for (std::size_t f = 0; f < L; ++f) row[f] = rstd[f] * (row[f] - mg[f] - xrow[f] * mgx[f]);
                s[o] = row_sum(row);
            }
        } else {
            for (std::uint32_t o = 0; o < H; ++o) {
                float* row = dy + o * L;
                const float* orow = out + o * L;
                if (l.relu)
                    for (std::size_t f = 0; f < L; ++f) row[f] = orow[f] > 0.0f ? row[f] : 0.0f;
                s[o] = row_sum(row);
            }
        }
        // z enters through the same columns for every frame: one transposed product of the frame sum.
        if (l.col_z_l != layer_info::no_column && grad_z_l)
            kernels::gemv_t_accumulate(l.columns(l.col_z_l, a.z_l_size), s, grad_z_l);
        if (l.col_z_g != layer_info::no_column && grad_z_g)
            kernels::gemv_t_accumulate(l.columns(l.col_z_g, a.z_g_size), s, grad_z_g);
        if (i == 0) break;  // block 0 reads only PE and z
        if (l.col_h == layer_info::no_column)
            for (std::size_t k = 0; k < lay.hidden_rows; ++k) d_prev[k] = 0.0f;
        else
            dense_transposed(l.columns(l.col_h, H), dy, L, L, d_prev, L, false, tile);
        float* tmp = d_cur;
        d_cur = d_prev;
        d_prev = tmp;
    }
}

}  // namespace tape
}  // namespace nemf
