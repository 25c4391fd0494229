// nemf: the integer-only decoder, for microcontrollers without an FPU (weights_format.md §10).
//
// It evaluates the same network as field.hpp with no floating point at all, from a blob that stores
// int8 or int16 weight matrices and an FXPT section (made by nemf_tools.fixed):
//   * activations are int16 at a per-block exponent (v stands for v * 2^-s), latents int16 at the
//     blob's latent exponent, t int32 Q24;
//   * products accumulate exactly: int8 x int16 in int32 over chunks of at most 511 columns (no chunk
//     can overflow; kernels::dot_i8_i16, SIMD where the target has it: an exact integer sum is the same
//     in any order), int16 x int16 in int64; each row is then rescaled by its Q31 multiplier and shift;
//   * LayerNorm in integers: mean and variance by rounded division, floor square root, one
//     reciprocal per block; the positional encoding from a 32-bit phase (one turn = 2^32) and an
//     odd polynomial in Q30.
// Every operation is exact integer arithmetic with one rounding rule (add half, shift right), so
// the outputs are the same bits on every platform and compiler; nemf_tools.fixed holds the
// reference that tests/lib/test_fixed_point.cpp compares them with. The FXPT validation in
// model::create bounds every exponent and shift, and each step saturates, so no input (t, z) and no
// blob that passed validation can overflow.
//
// Use: fixed::bind(model, z_l, z_g, memory) once per clip or character, then a fixed::decode_job, the
// same call shape as field.hpp's decode_job: one frame, many frames of one clip, or one frame of each of
// many characters (each weight row read once per pass; a frame's bits never depend on the pass). Outputs
// are the heads' raw channels, int32 at fixed::head_exponent(...) (the local head: rows-6D joint
// rotations). Nothing allocates, throws or uses globals.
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

// The integer arithmetic of every step, exact and the same on every platform (the reference
// nemf_tools.fixed uses the same rules): v / 2^s rounded half up, a / b rounded half away from zero,
// floor(sqrt(v)), and sin of a phase in 2^-32 turns as Q30 (an odd polynomial, |error| < 1e-7).
constexpr std::int64_t round_shift(std::int64_t v, std::int32_t s) noexcept {
    return s <= 0 ? v : (v + (std::int64_t{1} << (s - 1))) >> s;
}
constexpr std::int64_t div_round(std::int64_t a, std::int64_t b) noexcept {
    return a >= 0 ? (a + b / 2) / b : -((-a + b / 2) / b);
}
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

// Bytes of caller memory a binding needs (one int32 per hidden unit and block). 0 if the model has
// no FXPT section.
inline std::size_t binding_size_bytes(const model& m) noexcept;
// Bytes of workspace a one-frame decode needs (any alignment). 0 without an FXPT section.
inline std::size_t workspace_size_bytes(const model& m) noexcept;
// Bytes of workspace with which a decode evaluates `frames` frames (at most 128) per pass. Any
// workspace of at least workspace_size_bytes(m) works for any count: a job goes through its frames in
// passes of as many as the workspace holds.
inline std::size_t batch_workspace_size_bytes(const model& m, std::size_t frames) noexcept;

// The exponent of the int16 latents bind takes (v stands for v * 2^-latent_exponent).
inline std::int32_t latent_exponent(const model& m) noexcept;
// The exponent of a head's int32 outputs.
inline std::int32_t head_exponent(const model& m, head_id head) noexcept;

// t (Q24) of the frame numerator / denominator of the training window: frame / clip_length * 2 - 1,
// rounded half away from zero, saturated to int32. Frame 0 is t = -1.
inline std::int32_t frame_to_t(const model& m, std::int64_t numerator, std::int64_t denominator = 1) noexcept;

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
                   std::size_t z_g_count, void* memory, std::size_t memory_bytes, binding& out) noexcept;

// What a fixed-point decode writes, frame-major: local[f * local_out + c] (required) and, when not
// null and the model has a global head, global[f * global_out + c], int32 at head_exponent().
struct head_outputs {
    std::int32_t* local_head = nullptr;
    std::int32_t* global_head = nullptr;
};

// One integer decode: frame f at t[f] (Q24) with bindings[0] (binding_count 1: the frames of one clip)
// or bindings[f] (binding_count == count: one frame of each of many characters, all bound to one model).
struct decode_job {
    const binding* bindings = nullptr;
    std::size_t binding_count = 1;  // 1, or count
    const std::int32_t* t = nullptr;
    std::size_t count = 0;
    void* workspace = nullptr;      // at least workspace_size_bytes(model) bytes, any alignment
    std::size_t workspace_bytes = 0;
    head_outputs outputs;

    // ok when run() can decode (else null_argument, binding_mismatch, buffer_too_small or bad_argument).
    status validate() const noexcept;
    // validate(), then the decode.
    status run() const noexcept;
    // The same job restricted to frames [first, first + n), for splitting over threads.
    decode_job frames(std::size_t first, std::size_t n) const noexcept;
};

// A fixed-point value as a double (for hosts with floating point: tests, tools).
inline double to_double(std::int64_t v, std::int32_t exponent) noexcept {
    double scale = 1.0;
    for (std::int32_t k = 0; k < exponent; ++k) scale *= 0.5;
    return static_cast<double>(v) * scale;
}

}  // namespace fixed
}  // namespace nemf

#include "nemf/detail/fixed_point_impl.hpp"
