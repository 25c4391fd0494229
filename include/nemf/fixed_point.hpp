// nemf: the integer-only decoder, for microcontrollers without an FPU (weights_format.md §10).
//
// It evaluates the same network as field.hpp with no floating point at all, from a blob that stores
// int8 or int16 weight matrices and an FXPT section (made by tools/nemf_fixed.py):
//   * activations are int16 at a per-block exponent (v stands for v * 2^-s), latents int16 at the
//     blob's latent exponent, t int32 Q24;
//   * products accumulate exactly: int8 x int16 in int32 over chunks of at most 511 columns (no chunk
//     can overflow; kernels::dot_i8_i16, SIMD where the target has it: an exact integer sum is the same
//     in any order), int16 x int16 in int64; each row is then rescaled by its Q31 multiplier and shift;
//   * LayerNorm in integers: mean and variance by rounded division, floor square root, one
//     reciprocal per block; the positional encoding from a 32-bit phase (one turn = 2^32) and an
//     odd polynomial in Q30.
// Every operation is exact integer arithmetic with one rounding rule (add half, shift right), so
// the outputs are the same bits on every platform and compiler; tools/nemf_fixed.py holds the
// reference that tests/test_fixed_point.cpp compares them with. The FXPT validation in
// model::create bounds every exponent and shift, and each step saturates, so no input (t, z) and no
// blob that passed validation can overflow.
//
// Use: fixed::bind(model, z_l, z_g, memory) once per clip, then fixed::decode_heads(binding, t, ...)
// per frame, or fixed::decode_heads_batch for many t at once (each weight row read once per pass;
// the same bits). Outputs are the heads' raw channels, int32 at fixed::head_exponent(...) (the local
// head: rows-6D joint rotations, as field.hpp's decode_heads). Nothing allocates, throws or uses globals.
#pragma once

#include <cstddef>
#include <cstdint>

#include "nemf/blob.hpp"
#include "nemf/error.hpp"
#include "nemf/kernels.hpp"

namespace nemf {
namespace fixed {

static_assert((-3 >> 1) == -2, "nemf's integer decoder needs arithmetic right shifts of negative numbers");

constexpr int t_exponent = 24;       // t: int32 Q24
constexpr int pe_exponent = 30;      // PE before each block takes it at its own exponent
constexpr int xhat_exponent = 12;    // (x - mean) / std
constexpr int gamma_exponent = 16;   // LayerNorm gamma
constexpr std::int32_t activation_limit = 32767;
constexpr std::int64_t pre_norm_limit = (std::int64_t{1} << 23) - 1;
constexpr std::int64_t head_limit = (std::int64_t{1} << 30) - 1;
constexpr std::int64_t accumulator_limit = (std::int64_t{1} << 31) - 1;
constexpr std::int64_t phase_multiplier = 1367130551;  // 2^33 / (2 pi): t (Q24) * this = phase in 2^-25 turns
// sin(pi/2 x) on [0, 1] ~ x (c1 + x^2 (c3 + x^2 (c5 + x^2 (c7 + x^2 c9)))), Q30, max error 5e-9.
constexpr std::int64_t sin_coefficients[5] = {1686629674, -693597876, 85564855, -5016767, 161942};

namespace detail {
constexpr std::int64_t round_shift(std::int64_t v, std::int32_t s) noexcept {
    return s <= 0 ? v : (v + (std::int64_t{1} << (s - 1))) >> s;
}
constexpr std::int64_t clamp(std::int64_t v, std::int64_t limit) noexcept { return v > limit ? limit : (v < -limit ? -limit : v); }
// a / b for b > 0, rounded half away from zero.
constexpr std::int64_t div_round(std::int64_t a, std::int64_t b) noexcept {
    return a >= 0 ? (a + b / 2) / b : -((-a + b / 2) / b);
}
// floor(sqrt(v)), bit by bit.
inline std::uint64_t isqrt(std::uint64_t v) noexcept {
    std::uint64_t root = 0, bit = std::uint64_t{1} << 62;
    while (bit > v) bit >>= 2;
    while (bit != 0) {
        if (v >= root + bit) {
            v -= root + bit;
            root = (root >> 1) + bit;
        } else {
            root >>= 1;
        }
        bit >>= 2;
    }
    return root;
}
// sin(pi/2 x), x in Q30 within [0, 2^30], as Q30.
inline std::int64_t sin_quarter(std::int64_t x) noexcept {
    const std::int64_t x2 = round_shift(x * x, 30);
    std::int64_t p = sin_coefficients[4];
    for (int k = 3; k >= 0; --k) p = sin_coefficients[k] + round_shift(p * x2, 30);
    const std::int64_t s = round_shift(p * x, 30);
    return s < 0 ? 0 : (s > (std::int64_t{1} << 30) ? (std::int64_t{1} << 30) : s);
}
// sin of a phase in 2^-32 turns, Q30.
inline std::int64_t sin_turns(std::uint32_t phase) noexcept {
    const std::uint32_t quadrant = phase >> 30;
    const std::int64_t f = phase & 0x3FFFFFFFu;
    const std::int64_t s = sin_quarter((quadrant & 1u) ? (std::int64_t{1} << 30) - f : f);
    return quadrant >= 2 ? -s : s;
}
// PE(t) in Q30: [sin(t 2^0), cos(t 2^0), ...] (reference §1.3), or the raw t when bandwidth is 0.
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

// Bytes of caller memory a binding needs (one int32 per hidden unit and block). 0 if the model has
// no FXPT section.
inline std::size_t binding_size_bytes(const model& m) noexcept {
    if (!m.valid() || !m.has_fixed_point()) return 0;
    return std::size_t{m.arch().num_layers} * m.arch().hidden * sizeof(std::int32_t);
}

namespace detail {
// Bytes of workspace per frame of a decode pass: PE and the sums / pre-norm values (int64), and two
// int16 input rows [h, PE] (the layout of a block's weight columns, so one product covers both).
inline std::size_t workspace_frame_bytes(const architecture& a) noexcept {
    const std::size_t H = a.hidden, pe = a.pe_width();
    return 8 * (pe + H) + 4 * (H + pe);
}
// The most frames one pass of decode_heads_batch evaluates.
constexpr std::size_t max_pass_frames = 128;
}  // namespace detail

// Bytes of workspace one decode_heads call needs (any alignment).
inline std::size_t workspace_size_bytes(const model& m) noexcept {
    if (!m.valid() || !m.has_fixed_point()) return 0;
    return detail::workspace_frame_bytes(m.arch()) + 16;
}

// Bytes of workspace with which decode_heads_batch evaluates `frames` frames (at most 128) per pass.
// Any workspace of at least workspace_size_bytes(m) works for any count: the call goes through the
// frames in passes of as many as the workspace holds.
inline std::size_t batch_workspace_size_bytes(const model& m, std::size_t frames) noexcept {
    if (!m.valid() || !m.has_fixed_point()) return 0;
    if (frames < 1) frames = 1;
    if (frames > detail::max_pass_frames) frames = detail::max_pass_frames;
    return frames * detail::workspace_frame_bytes(m.arch()) + 16;
}

// The exponent of the int16 latents bind takes (v stands for v * 2^-latent_exponent).
inline std::int32_t latent_exponent(const model& m) noexcept { return m.fixed_point().latent_exponent; }
// The exponent of a head's int32 outputs.
inline std::int32_t head_exponent(const model& m, head_id head) noexcept {
    return head == head_id::local ? m.fixed_point().local.out_exponent : m.fixed_point().global.out_exponent;
}

// t (Q24) of the frame numerator / denominator of the training window: frame / clip_length * 2 - 1
// (reference §1.2), rounded half away from zero, saturated to int32. Frame 0 is t = -1.
inline std::int32_t frame_to_t(const model& m, std::int64_t numerator, std::int64_t denominator = 1) noexcept {
    if (!m.valid() || denominator <= 0) return 0;
    const std::int64_t lim = std::int64_t{1} << 36;
    numerator = numerator > lim ? lim : (numerator < -lim ? -lim : numerator);
    if (denominator > lim) denominator = lim;
    const std::int64_t den = denominator * m.arch().clip_length;
    const std::int64_t t = detail::div_round(numerator * (std::int64_t{2} << t_exponent), den) - (std::int64_t{1} << t_exponent);
    return static_cast<std::int32_t>(detail::clamp(t, 0x7FFFFFFF));
}

// An integer binding: per block, c = bias + W_z z at the block's pre-norm exponent.
class binding {
public:
    bool is_bound_to(const model& m) const noexcept { return model_ == &m; }
    const model* bound_model() const noexcept { return model_; }
    const std::int32_t* layer_constants(std::uint32_t i) const noexcept {
        return constants_ + std::size_t{i} * model_->arch().hidden;
    }

private:
    friend result bind(const model&, const std::int16_t*, std::size_t, const std::int16_t*, std::size_t, void*,
                       std::size_t, binding&) noexcept;
    const model* model_ = nullptr;
    const std::int32_t* constants_ = nullptr;
};

// Folds z_l and z_g (int16 at latent_exponent(m)) into `memory` (binding_size_bytes(m), 4-aligned).
inline result bind(const model& m, const std::int16_t* z_l, std::size_t z_l_count, const std::int16_t* z_g,
                   std::size_t z_g_count, void* memory, std::size_t memory_bytes, binding& out) noexcept {
    using nemf::detail::fail;
    result r;
    out = binding{};
    if (!m.valid()) return fail(r, status::invalid_model).text("model was not created successfully"), r;
    if (!m.has_fixed_point()) return fail(r, status::bad_fixed_point).text("the model has no FXPT section (tools/nemf_fixed.py adds one)"), r;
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

// One pass of decode_heads_batch over `frames` <= capacity frames.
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

// Decodes the heads at count times t[f] (Q24) of one clip: local[f * local_out + c] (int32) and, when
// not null and the model has one, global[f * global_out + c], at head_exponent(). Any workspace of at
// least workspace_size_bytes(m) works; with batch_workspace_size_bytes(m, n) it evaluates n frames
// per pass, reading each weight row once per pass. Frame by frame the same bits as decode_heads.
inline status decode_heads_batch(const binding& b, const std::int32_t* t, std::size_t count, void* workspace,
                                 std::size_t workspace_bytes, std::int32_t* local, std::int32_t* global) noexcept {
    const model* mp = b.bound_model();
    if (mp == nullptr || !mp->valid() || !mp->has_fixed_point()) return status::binding_mismatch;
    const model& m = *mp;
    if (count == 0) return status::ok;
    if (workspace == nullptr || local == nullptr || t == nullptr) return status::null_argument;
    if (workspace_bytes < fixed::workspace_size_bytes(m)) return status::buffer_too_small;
    const architecture& a = m.arch();
    std::size_t capacity = (workspace_bytes - 16) / detail::workspace_frame_bytes(a);
    if (capacity > detail::max_pass_frames) capacity = detail::max_pass_frames;
    const auto addr = reinterpret_cast<std::uintptr_t>(workspace);
    auto* base = static_cast<unsigned char*>(workspace) + (8 - addr % 8) % 8;
    const bool want_global = global != nullptr && a.has_global_head();
    for (std::size_t f0 = 0; f0 < count; f0 += capacity) {
        const std::size_t n = count - f0 < capacity ? count - f0 : capacity;
        detail::decode_pass(b, t + f0, n, capacity, base, local + f0 * a.local_out,
                            want_global ? global + f0 * a.global_out : nullptr);
    }
    return status::ok;
}

// Decodes the heads at t (Q24): local (local_out int32) and, when not null and the model has one,
// global (global_out int32), at head_exponent(). Needs workspace_size_bytes(m) bytes of workspace.
inline status decode_heads(const binding& b, std::int32_t t, void* workspace, std::size_t workspace_bytes,
                           std::int32_t* local, std::int32_t* global) noexcept {
    return decode_heads_batch(b, &t, 1, workspace, workspace_bytes, local, global);
}

// A fixed-point value as a double (for hosts with floating point: tests, tools).
inline double to_double(std::int64_t v, std::int32_t exponent) noexcept {
    double scale = 1.0;
    for (std::int32_t k = 0; k < exponent; ++k) scale *= 0.5;
    return static_cast<double>(v) * scale;
}

}  // namespace fixed
}  // namespace nemf
