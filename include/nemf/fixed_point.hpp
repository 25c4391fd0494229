// nemf: the integer-only decoder, for microcontrollers without an FPU (weights_format.md §10).
//
// It evaluates the same network as field.hpp with no floating point at all, from a blob that stores
// int8 or int16 weight matrices and an FXPT section (made by tools/nemf_fixed.py):
//   * activations are int16 at a per-block exponent (v stands for v * 2^-s), latents int16 at the
//     blob's latent exponent, t int32 Q24;
//   * products accumulate exactly: int8 x int16 in int32 over chunks of 256 columns (no chunk can
//     overflow), int16 x int16 in int64; each row is then rescaled by its Q31 multiplier and shift;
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
// per frame. Outputs are the heads' raw channels, int32 at fixed::head_exponent(...) (the local head:
// rows-6D joint rotations, as field.hpp's decode_heads). Nothing allocates, throws or uses globals.
#pragma once

#include <cstddef>
#include <cstdint>

#include "nemf/blob.hpp"
#include "nemf/error.hpp"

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
// Row r of an integer weight view times an int16 vector, exactly.
inline std::int64_t dot_row(const weight_view& w, std::uint32_t r, const std::int16_t* x) noexcept {
    const std::uint32_t n = w.cols;
    std::int64_t total = 0;
    if (w.type == dtype::i8) {
        const std::int8_t* row = static_cast<const std::int8_t*>(w.data) + std::size_t{r} * w.stride;
        for (std::uint32_t c0 = 0; c0 < n; c0 += 256) {
            const std::uint32_t c1 = n - c0 < 256 ? n : c0 + 256;
            std::int32_t acc = 0;  // |127 * 32768| * 256 < 2^31
            for (std::uint32_t c = c0; c < c1; ++c) acc += std::int32_t{row[c]} * std::int32_t{x[c]};
            total += acc;
        }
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

// Bytes of workspace one decode_heads call needs (any alignment).
inline std::size_t workspace_size_bytes(const model& m) noexcept {
    if (!m.valid() || !m.has_fixed_point()) return 0;
    const std::size_t H = m.arch().hidden, pe = m.arch().pe_width();
    return 8 * pe + 4 * H + 2 * (2 * H + pe) + 16;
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
                    acc += detail::dot_row(l.weights.columns(l.col_z_l, a.z_l_size), o, z_l);
                if (l.col_z_g != layer_info::no_column && a.z_g_size)
                    acc += detail::dot_row(l.weights.columns(l.col_z_g, a.z_g_size), o, z_g);
                v += detail::rescale(acc, f.z_pre_shift, f.multiplier[o], f.shift[o] + z_delta);
            }
            ci[o] = static_cast<std::int32_t>(detail::clamp(v, pre_norm_limit));
        }
    }
    out.model_ = &m;
    out.constants_ = c;
    return r;
}

// Decodes the heads at t (Q24): local (local_out int32) and, when not null and the model has one,
// global (global_out int32), at head_exponent(). Needs workspace_size_bytes(m) bytes of workspace.
inline status decode_heads(const binding& b, std::int32_t t, void* workspace, std::size_t workspace_bytes,
                           std::int32_t* local, std::int32_t* global) noexcept {
    const model* mp = b.bound_model();
    if (mp == nullptr || !mp->valid() || !mp->has_fixed_point()) return status::binding_mismatch;
    const model& m = *mp;
    if (workspace == nullptr || local == nullptr) return status::null_argument;
    if (workspace_bytes < fixed::workspace_size_bytes(m)) return status::buffer_too_small;
    const architecture& a = m.arch();
    const fixed_program& p = m.fixed_point();
    const std::uint32_t H = a.hidden, pe_w = a.pe_width();
    // Workspace: PE (int64), pre-norm values (int32), two activation rows and the PE row (int16).
    const auto addr = reinterpret_cast<std::uintptr_t>(workspace);
    auto* base = static_cast<unsigned char*>(workspace) + (8 - addr % 8) % 8;
    auto* pe30 = reinterpret_cast<std::int64_t*>(base);
    auto* y = reinterpret_cast<std::int32_t*>(pe30 + pe_w);
    auto* h_cur = reinterpret_cast<std::int16_t*>(y + H);
    std::int16_t* h_nxt = h_cur + H;
    std::int16_t* x_pe = h_nxt + H;

    detail::positional_encoding(t, a.pe_bandwidth, pe30);
    const bool want_global = global != nullptr && a.has_global_head();
    const std::uint32_t last = want_global ? a.num_layers - 1 : a.local_head_layer;
    for (std::uint32_t i = 0; i <= last; ++i) {
        const layer_info& l = a.layers[i];
        const fixed_layer& f = p.layers[i];
        const std::int32_t* c = b.layer_constants(i);
        if (l.col_pe != layer_info::no_column)
            for (std::uint32_t k = 0; k < pe_w; ++k)
                x_pe[k] = static_cast<std::int16_t>(detail::clamp(detail::round_shift(pe30[k], pe_exponent - f.in_exponent), activation_limit));
        const weight_view wh = l.col_h != layer_info::no_column ? l.weights.columns(l.col_h, H) : weight_view{};
        const weight_view wp = l.col_pe != layer_info::no_column ? l.weights.columns(l.col_pe, pe_w) : weight_view{};
        std::int64_t sum = 0;
        for (std::uint32_t o = 0; o < H; ++o) {
            std::int64_t acc = 0;
            if (wh.valid()) acc += detail::dot_row(wh, o, h_cur);
            if (wp.valid()) acc += detail::dot_row(wp, o, x_pe);
            const std::int64_t v = detail::clamp(detail::rescale(acc, f.x_pre_shift, f.multiplier[o], f.shift[o]) + c[o], pre_norm_limit);
            y[o] = static_cast<std::int32_t>(v);
            sum += v;
        }
        if (l.layer_norm) {
            // |y - mean| < 2^24, so the sum of squares stays below 2^61 for hidden <= 8192.
            const std::int64_t mean = detail::div_round(sum, H);
            std::int64_t squares = 0;
            for (std::uint32_t o = 0; o < H; ++o) {
                const std::int64_t d = y[o] - mean;
                squares += d * d;
            }
            const std::int64_t var = detail::div_round(squares, H);
            const auto sd = static_cast<std::int64_t>(detail::isqrt(static_cast<std::uint64_t>(var) + f.eps));
            const std::int64_t reciprocal = ((std::int64_t{1} << (32 + xhat_exponent)) + sd / 2) / sd;
            const std::int32_t out_shift = gamma_exponent + xhat_exponent - f.out_exponent;
            for (std::uint32_t o = 0; o < H; ++o) {
                // |d| <= sqrt(hidden) * sd (about), so d * reciprocal < 2^52.
                const std::int64_t xhat = detail::round_shift((y[o] - mean) * reciprocal, 32);
                std::int64_t v = detail::round_shift(std::int64_t{f.gamma[o]} * xhat, out_shift) + f.beta[o];
                if (l.relu && v < 0) v = 0;
                h_nxt[o] = static_cast<std::int16_t>(detail::clamp(v, activation_limit));
            }
        } else {
            for (std::uint32_t o = 0; o < H; ++o) {
                std::int64_t v = detail::round_shift(y[o], f.pre_norm_exponent - f.out_exponent);
                if (l.relu && v < 0) v = 0;
                h_nxt[o] = static_cast<std::int16_t>(detail::clamp(v, activation_limit));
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
            for (std::uint32_t o = 0; o < w.rows; ++o) {
                const std::int64_t v = detail::rescale(detail::dot_row(w, o, h_cur), hd.pre_shift, hd.multiplier[o], hd.shift[o]) + hd.bias[o];
                out[o] = static_cast<std::int32_t>(detail::clamp(v, head_limit));
            }
        }
    }
    return status::ok;
}

// A fixed-point value as a double (for hosts with floating point: tests, tools).
inline double to_double(std::int64_t v, std::int32_t exponent) noexcept {
    double scale = 1.0;
    for (std::int32_t k = 0; k < exponent; ++k) scale *= 0.5;
    return static_cast<double>(v) * scale;
}

}  // namespace fixed
}  // namespace nemf
