// nemf: implementation of fixed_point.hpp (the integer-only decoder). Not a public header.
#pragma once

#include <cstddef>
#include <cstdint>

#include "nemf/blob.hpp"
#include "nemf/error.hpp"
#include "nemf/fixed_point.hpp"
#include "nemf/kernels.hpp"
#include "nemf/memory.hpp"

namespace nemf {
namespace fixed {

namespace detail {
constexpr std::int64_t clamp(std::int64_t v, std::int64_t limit) noexcept { return v > limit ? limit : (v < -limit ? -limit : v); }
// PE(t) in Q30: [sin(t 2^0), cos(t 2^0), ...] (He et al., NeurIPS 2022: the positional encoding of t), or the raw t when bandwidth is 0.
inline void positional_encoding(std::int32_t t, std::uint32_t bandwidth, std::int64_t* out) noexcept {
    if (bandwidth == 0) {
        out[0] = std::int64_t{t} * (std::int64_t{1} << (pe_exponent - t_exponent));
        return;
    }
    const std::uint64_t p = static_cast<std::uint64_t>(std::int64_t{t} * phase_multiplier);  // modulo 2^64
    for (std::uint32_t i = 0; i < bandwidth; ++i) {
        const auto phase = static_cast<std::uint32_t>(p >> (25 - i));  // the turn fraction of t 2^i / (2 pi)
        out[2 * i] = sin_turns(phase);
        out[2 * i + 1] = sin_turns(phase + 0x40000000u);  // cos = sin a quarter turn later
    }
}
// Row r of an integer weight view times an int16 vector, exactly (int8: kernels::dot_i8_i16).
inline std::int64_t dot_row(const weight_view& w, std::uint32_t r, const std::int16_t* x) noexcept {
    const std::uint32_t n = w.cols;
    std::int64_t total = 0;
    if (w.type == dtype::i8) {
        kernels::dot_i8_i16(static_cast<const std::int8_t*>(w.data) + std::size_t{r} * w.stride, w.stride, 1, x, 0, n, 1,
                            &total, 1);
    } else {
        const std::int16_t* row = static_cast<const std::int16_t*>(w.data) + std::size_t{r} * w.stride;
        for (std::uint32_t c = 0; c < n; ++c) total += std::int64_t{std::int32_t{row[c]} * std::int32_t{x[c]}};
    }
    return total;
}
// acc (pre-shifted, saturated to 31 bits) times M 2^-n: at most 2^62 before the shift.
inline std::int64_t rescale(std::int64_t acc, std::uint32_t pre, std::int32_t multiplier, std::int32_t shift) noexcept {
    return round_shift(clamp(round_shift(acc, static_cast<std::int32_t>(pre)), accumulator_limit) * multiplier, shift);
}
}  // namespace detail

namespace detail {
// Bytes of workspace per frame of a decode pass: PE and the sums / pre-norm values (int64), and two
// int16 input rows [h, PE] (the layout of a block's weight columns, so one product covers both).
inline std::size_t workspace_frame_bytes(const architecture& a) noexcept {
    const std::size_t H = a.hidden, pe = a.pe_width();
    return 8 * (pe + H) + 4 * (H + pe);
}
// The most frames one decode pass evaluates.
constexpr std::size_t max_pass_frames = 128;
}  // namespace detail

inline std::size_t binding_size_bytes(const model& m) noexcept {
    if (!m.valid() || !m.has_fixed_point()) return 0;
    return std::size_t{m.arch().num_layers} * m.arch().hidden * sizeof(std::int32_t);
}

inline std::size_t workspace_size_bytes(const model& m) noexcept {
    if (!m.valid() || !m.has_fixed_point()) return 0;
    return detail::workspace_frame_bytes(m.arch()) + 16;
}

inline std::size_t batch_workspace_size_bytes(const model& m, std::size_t frames) noexcept {
    if (!m.valid() || !m.has_fixed_point()) return 0;
    if (frames < 1) frames = 1;
    if (frames > detail::max_pass_frames) frames = detail::max_pass_frames;
    return frames * detail::workspace_frame_bytes(m.arch()) + 16;
}

inline std::int32_t latent_exponent(const model& m) noexcept { return m.fixed_point().latent_exponent; }
inline std::int32_t head_exponent(const model& m, head_id head) noexcept {
    return head == head_id::local ? m.fixed_point().local.out_exponent : m.fixed_point().global.out_exponent;
}

inline std::int32_t frame_to_t(const model& m, std::int64_t numerator, std::int64_t denominator) noexcept {
    if (!m.valid() || denominator <= 0) return 0;
    const std::int64_t lim = std::int64_t{1} << 36;
    numerator = numerator > lim ? lim : (numerator < -lim ? -lim : numerator);
    if (denominator > lim) denominator = lim;
    const std::int64_t den = denominator * m.arch().clip_length;
    const std::int64_t t = div_round(numerator * (std::int64_t{2} << t_exponent), den) - (std::int64_t{1} << t_exponent);
    return static_cast<std::int32_t>(detail::clamp(t, 0x7FFFFFFF));
}

inline result bind(const model& m, const std::int16_t* z_l, std::size_t z_l_count, const std::int16_t* z_g,
                   std::size_t z_g_count, void* memory, std::size_t memory_bytes, binding& out) noexcept {
    using nemf::detail::fail;
    result r;
    out = binding{};
    if (!m.valid()) return fail(r, status::invalid_model).text("model was not created successfully"), r;
    if (!m.has_fixed_point()) return fail(r, status::bad_fixed_point).text("the model has no FXPT section (nemf_tools.fixed adds one)"), r;
    const architecture& a = m.arch();
    if (!nemf::detail::check_latent_arguments(a, z_l, z_l_count, z_g, z_g_count, r)) return r;
    if (!nemf::detail::check_binding_memory(memory, memory_bytes, fixed::binding_size_bytes(m), r)) return r;
    const fixed_program& p = m.fixed_point();
    auto* c = static_cast<std::int32_t*>(memory);
    for (std::uint32_t i = 0; i < a.num_layers; ++i) {
        const layer_info& l = a.layers[i];
        const fixed_layer& f = p.layers[i];
        const bool has_z = l.col_z_l != layer_info::no_column || l.col_z_g != layer_info::no_column;
        // The latent columns share the row multiplier; their inputs have another exponent and pre-shift.
        const std::int32_t z_delta = p.latent_exponent - f.in_exponent - static_cast<std::int32_t>(f.z_pre_shift) +
                                     static_cast<std::int32_t>(f.x_pre_shift);
        std::int32_t* ci = c + std::size_t{i} * a.hidden;
        for (std::uint32_t o = 0; o < a.hidden; ++o) {
            std::int64_t v = f.bias[o];
            if (has_z) {
                std::int64_t acc = 0;
                if (l.col_z_l != layer_info::no_column && a.z_l_size)
                    acc += detail::dot_row(l.columns(l.col_z_l, a.z_l_size), o, z_l);
                if (l.col_z_g != layer_info::no_column && a.z_g_size)
                    acc += detail::dot_row(l.columns(l.col_z_g, a.z_g_size), o, z_g);
                v += detail::rescale(acc, f.z_pre_shift, f.multiplier[o], f.shift[o] + z_delta);
            }
            ci[o] = static_cast<std::int32_t>(detail::clamp(v, pre_norm_limit));
        }
    }
    out.model_ = &m;
    out.constants_ = c;
    return r;
}

namespace detail {
// out[f * ldo + r] = W[r0 + r, :] . x[f * ldx + :] for r < rows, f < frames, exactly (int8 weights:
// the SIMD kernel of kernels.hpp; int16: int64 products).
inline void dot_rows(const weight_view& w, std::uint32_t r0, std::uint32_t rows, const std::int16_t* x, std::size_t ldx,
                     std::size_t frames, std::int64_t* out, std::size_t ldo, bool accumulate = false) noexcept {
    if (w.type == dtype::i8) {
        kernels::dot_i8_i16(static_cast<const std::int8_t*>(w.data) + std::size_t{r0} * w.stride, w.stride, rows, x, ldx,
                            w.cols, frames, out, ldo, accumulate);
        return;
    }
    for (std::size_t f = 0; f < frames; ++f)
        for (std::uint32_t r = 0; r < rows; ++r)
            out[f * ldo + r] = (accumulate ? out[f * ldo + r] : 0) + dot_row(w, r0 + r, x + f * ldx);
}

// y = clamp(R(acc, pre, multiplier, shift) + c, limit) over a row of sums, in place; returns the
// sum of the results. Written without branches (shift >= 1 is checked by model::create) so that
// compilers vectorise it.
inline std::int64_t requantize_row(std::int64_t* y, std::uint32_t n, std::uint32_t pre, const std::int32_t* multiplier,
                                   const std::int32_t* shift, const std::int32_t* c,
                                   std::int64_t limit = pre_norm_limit) noexcept {
    const std::int64_t pre_half = pre > 0 ? std::int64_t{1} << (pre - 1) : 0;
    const auto pre_s = static_cast<std::int32_t>(pre);
    std::int64_t sum = 0;
    for (std::uint32_t o = 0; o < n; ++o) {
        std::int64_t v = (y[o] + pre_half) >> pre_s;
        v = clamp(v, accumulator_limit) * std::int64_t{multiplier[o]};
        // rs(v, s) as ((v >> (s - 1)) + 1) >> 1: the same floor, in a form compilers vectorise.
        const std::int64_t s = shift[o];
        v = clamp((((v >> (s - 1)) + 1) >> 1) + std::int64_t{c[o]}, limit);
        y[o] = v;
        sum += v;
    }
    return sum;
}

// One decode pass over `frames` <= capacity frames.
inline void decode_pass(const binding& b, const std::int32_t* t, std::size_t frames, std::size_t capacity,
                        unsigned char* base, std::int32_t* local, std::int32_t* global) noexcept {
    const model& m = *b.bound_model();
    const architecture& a = m.arch();
    const fixed_program& p = m.fixed_point();
    const std::uint32_t H = a.hidden, pe_w = a.pe_width();
    auto* pe30 = reinterpret_cast<std::int64_t*>(base);
    std::int64_t* y = pe30 + capacity * pe_w;
    const std::size_t ldh = std::size_t{H} + pe_w;  // a frame's input row: h, then the PE at the block's exponent
    auto* h_cur = reinterpret_cast<std::int16_t*>(y + capacity * H);
    std::int16_t* h_nxt = h_cur + capacity * ldh;
    // Head products go through a small tile on the stack (a head may have more rows than hidden).
    constexpr std::uint32_t tile_rows = 8;
    constexpr std::size_t tile_frames = 4;
    std::int64_t acc[tile_rows * tile_frames];

    for (std::size_t f = 0; f < frames; ++f) positional_encoding(t[f], a.pe_bandwidth, pe30 + f * pe_w);
    const bool want_global = global != nullptr && a.has_global_head();
    const std::uint32_t last = want_global ? a.num_layers - 1 : a.local_head_layer;
    for (std::uint32_t i = 0; i <= last; ++i) {
        const layer_info& l = a.layers[i];
        const fixed_layer& fl = p.layers[i];
        const std::int32_t* c = b.layer_constants(i);
        if (l.col_pe != layer_info::no_column)
            for (std::size_t f = 0; f < frames; ++f)
                for (std::uint32_t k = 0; k < pe_w; ++k)
                    h_cur[f * ldh + H + k] = static_cast<std::int16_t>(
                        clamp(round_shift(pe30[f * pe_w + k], pe_exponent - fl.in_exponent), activation_limit));
        const weight_view wh = l.col_h != layer_info::no_column ? l.columns(l.col_h, H) : weight_view{};
        const weight_view wp = l.col_pe != layer_info::no_column ? l.columns(l.col_pe, pe_w) : weight_view{};
        if (wh.valid() && wp.valid() && l.col_pe == l.col_h + H) {  // [h, PE] side by side: one product
            dot_rows(l.columns(l.col_h, H + pe_w), 0, H, h_cur, ldh, frames, y, H);
        } else {
            if (wh.valid()) dot_rows(wh, 0, H, h_cur, ldh, frames, y, H);
            if (wp.valid()) dot_rows(wp, 0, H, h_cur + H, ldh, frames, y, H, wh.valid());
            if (!wh.valid() && !wp.valid())
                for (std::size_t k = 0; k < frames * H; ++k) y[k] = 0;
        }
        for (std::size_t f = 0; f < frames; ++f) {
            std::int64_t* yf = y + f * H;
            std::int16_t* hf = h_nxt + f * ldh;
            const std::int64_t sum = requantize_row(yf, H, fl.x_pre_shift, fl.multiplier, fl.shift, c);
            if (l.layer_norm) {
                // |y - mean| < 2^24, so the sum of squares stays below 2^61 for hidden <= 8192.
                const std::int64_t mean = div_round(sum, H);
                std::int64_t squares = 0;
                for (std::uint32_t o = 0; o < H; ++o) {
                    const std::int64_t d = yf[o] - mean;
                    squares += d * d;
                }
                const std::int64_t var = div_round(squares, H);
                const auto sd = static_cast<std::int64_t>(isqrt(static_cast<std::uint64_t>(var) + fl.eps));
                const std::int64_t reciprocal = ((std::int64_t{1} << (32 + xhat_exponent)) + sd / 2) / sd;
                const std::int32_t out_shift = gamma_exponent + xhat_exponent - fl.out_exponent;
                const std::int64_t out_half = out_shift > 0 ? std::int64_t{1} << (out_shift - 1) : 0;
                const std::int32_t out_s = out_shift > 0 ? out_shift : 0;
                const std::int64_t floor = l.relu ? 0 : -std::int64_t{activation_limit};
                for (std::uint32_t o = 0; o < H; ++o) {
                    // |d| <= sqrt(hidden) * sd (about), so d * reciprocal < 2^52.
                    const std::int64_t xhat = ((yf[o] - mean) * reciprocal + (std::int64_t{1} << 31)) >> 32;
                    std::int64_t v = ((std::int64_t{fl.gamma[o]} * xhat + out_half) >> out_s) + fl.beta[o];
                    v = v < floor ? floor : (v > activation_limit ? activation_limit : v);  // ReLU, then saturate
                    hf[o] = static_cast<std::int16_t>(v);
                }
            } else {
                for (std::uint32_t o = 0; o < H; ++o) {
                    std::int64_t v = round_shift(yf[o], fl.pre_norm_exponent - fl.out_exponent);
                    if (l.relu && v < 0) v = 0;
                    hf[o] = static_cast<std::int16_t>(clamp(v, activation_limit));
                }
            }
        }
        std::int16_t* tmp = h_cur;
        h_cur = h_nxt;
        h_nxt = tmp;
        for (int k = 0; k < 2; ++k) {
            const bool is_local = k == 0;
            if (i != (is_local ? a.local_head_layer : a.global_head_layer) || (!is_local && !want_global)) continue;
            const fixed_head& hd = is_local ? p.local : p.global;
            const weight_view& w = is_local ? m.local_head_weights() : m.global_head_weights();
            std::int32_t* out = is_local ? local : global;
            if (w.rows <= H) {  // all frames at once, through y (free again here)
                dot_rows(w, 0, w.rows, h_cur, ldh, frames, y, w.rows);
                for (std::size_t f = 0; f < frames; ++f) {
                    std::int64_t* yf = y + f * w.rows;
                    requantize_row(yf, w.rows, hd.pre_shift, hd.multiplier, hd.shift, hd.bias, head_limit);
                    for (std::uint32_t o = 0; o < w.rows; ++o) out[f * w.rows + o] = static_cast<std::int32_t>(yf[o]);
                }
                continue;
            }
            for (std::uint32_t o0 = 0; o0 < w.rows; o0 += tile_rows) {
                const std::uint32_t rows = w.rows - o0 < tile_rows ? w.rows - o0 : tile_rows;
                for (std::size_t f0 = 0; f0 < frames; f0 += tile_frames) {
                    const std::size_t nf = frames - f0 < tile_frames ? frames - f0 : tile_frames;
                    dot_rows(w, o0, rows, h_cur + f0 * ldh, ldh, nf, acc, tile_rows);
                    for (std::size_t f = 0; f < nf; ++f) {
                        std::int64_t* af = acc + f * tile_rows;
                        requantize_row(af, rows, hd.pre_shift, hd.multiplier + o0, hd.shift + o0, hd.bias + o0, head_limit);
                        for (std::uint32_t r = 0; r < rows; ++r) out[(f0 + f) * w.rows + o0 + r] = static_cast<std::int32_t>(af[r]);
                    }
                }
            }
        }
    }
}
}  // namespace detail

namespace detail {
inline status validate_job(const decode_job& job, const model** model_out, std::size_t* capacity) noexcept {
    if (job.bindings == nullptr) return status::null_argument;
    const bool characters = job.binding_count != 1;
    if (characters && job.binding_count != job.count) return status::bad_argument;
    if (characters && job.count == 0) return status::ok;  // nothing to decode, nothing to read
    const model* mp = job.bindings[0].bound_model();
    if (mp == nullptr || !mp->valid() || !mp->has_fixed_point()) return status::binding_mismatch;
    for (std::size_t f = 1; characters && f < job.count; ++f)
        if (job.bindings[f].bound_model() != mp) return status::binding_mismatch;
    if (job.count == 0) return status::ok;
    if (job.workspace == nullptr || job.outputs.local_head == nullptr || job.t == nullptr) return status::null_argument;
    if (job.workspace_bytes < fixed::workspace_size_bytes(*mp)) return status::buffer_too_small;
    std::size_t cap = (job.workspace_bytes - 16) / workspace_frame_bytes(mp->arch());
    if (cap > max_pass_frames) cap = max_pass_frames;
    if (model_out) *model_out = mp;
    if (capacity) *capacity = cap;
    return status::ok;
}
}  // namespace detail

inline status decode_job::validate() const noexcept { return detail::validate_job(*this, nullptr, nullptr); }

inline status decode_job::run() const noexcept {
    const model* mp = nullptr;
    std::size_t cap = 0;
    const status s = detail::validate_job(*this, &mp, &cap);
    if (s != status::ok || mp == nullptr) return s;
    const architecture& a = mp->arch();
    auto* base = static_cast<unsigned char*>(align_up(workspace, 8));  // int64 rows
    std::int32_t* global = outputs.global_head != nullptr && a.has_global_head() ? outputs.global_head : nullptr;
    // Characters: one pass per frame (each frame has its own constants); one clip: passes of cap frames.
    const std::size_t step = binding_count != 1 ? 1 : cap;
    for (std::size_t f0 = 0; f0 < count; f0 += step) {
        const std::size_t n = count - f0 < step ? count - f0 : step;
        detail::decode_pass(binding_count != 1 ? bindings[f0] : bindings[0], t + f0, n, cap, base,
                            outputs.local_head + f0 * a.local_out, global ? global + f0 * a.global_out : nullptr);
    }
    return status::ok;
}

inline decode_job decode_job::frames(std::size_t first, std::size_t n) const noexcept {
    decode_job j = *this;
    const model* m = bindings != nullptr ? bindings[0].bound_model() : nullptr;
    if (m == nullptr || !m->valid() || first > count || n > count - first) {
        j.count = 0;
        return j;
    }
    if (binding_count != 1) {
        j.bindings = bindings + first;
        j.binding_count = n;
    }
    j.t = t + first;
    j.count = n;
    const architecture& a = m->arch();
    j.outputs.local_head = outputs.local_head ? outputs.local_head + first * a.local_out : nullptr;
    j.outputs.global_head = outputs.global_head ? outputs.global_head + first * a.global_out : nullptr;
    return j;
}

}  // namespace fixed
}  // namespace nemf
