// nemf: latent optimisation (He et al., NeurIPS 2022, Eq. 9; the authors' code, src/application.py) —
// find z_l, z_g whose decoded motion matches a target on its observed frames, with Adam and analytic
// reverse-mode gradients.
//
// How: the decoder runs once over the window's frames recording a tape (field_backward.hpp), the
// energy's gradient flows back through the post-processing by hand (rows-6D Gram-Schmidt, root := I,
// joint copies, global -> local, forward kinematics, root trajectory integration: rotations.hpp and
// skeleton.hpp carry each step's reverse mode) into the heads, then through the network to z.
// Everything lives in one caller workspace (solver_workspace_size_bytes); float32 throughout.
//
// The initialisation is the caller's: the authors' code (src/application.py) encodes a SLERP in-between
// of the observed frames (see inbetween.hpp for SLERP and tools/motion for the encoder features).
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>

#include "nemf/blob.hpp"
#include "nemf/error.hpp"
#include "nemf/field.hpp"
#include "nemf/field_backward.hpp"
#include "nemf/rotations.hpp"
#include "nemf/skeleton.hpp"
#include "nemf/inbetween.hpp"
#include "nemf/memory.hpp"

namespace nemf {

// Energy of the authors' latent optimisation (src/application.py) on the observed frames (means over
// observed frames, joints, axes):
//   rotation    * mean geodesic(decoded root-frame global joint rotations, target's)   [radians]
// + position    * mean |decoded root-relative positions - target's|                   [metres, L1]
// + orientation * mean geodesic(decoded root orientation, target's)                   [radians]
// + translation * mean |decoded root translation - target's|                          [metres, L1]
// + prior * 0.5 * (|z_l|^2 + |z_g|^2) / (z_l_size + z_g_size)     (0 in the authors' code)
// The decoded root translation integrates the decoded root velocity (forward Euler, dt = 1 / fps)
// with the decoded height on the up axis, its horizontal part anchored at the target's first
// observed frame.
struct energy_weights {
    float rotation = 1.0f;
    float position = 10.0f;
    float orientation = 1.0f;
    float translation = 1.0f;
    float prior = 0.0f;
};

enum class stop_reason : std::uint8_t { iterations = 0, time_budget = 1, converged = 2, error = 3 };

struct solver_options {
    energy_weights weights;
    std::uint32_t max_iterations = 600;       // Adam steps (the authors' code: 600)
    float learning_rate = 0.1f;               // StepLR(step 200, gamma 0.7) as the authors' code
    std::uint32_t lr_step = 200;
    float lr_gamma = 0.7f;
    float beta1 = 0.9f, beta2 = 0.999f, adam_eps = 1e-8f;
    // Time budget: with clock_us set and time_budget_us > 0, the solve stops once the budget is spent.
    // The clock is the caller's (the core reads no clock itself): microseconds, monotonic.
    std::uint64_t time_budget_us = 0;
    std::uint64_t (*clock_us)(void* user) = nullptr;
    void* clock_user = nullptr;
    // Early stopping: stop when the best energy has not dropped by more than min_relative_improvement
    // (relative) within `patience` iterations. patience 0 = never.
    std::uint32_t patience = 0;
    float min_relative_improvement = 1e-4f;
    // Optional energy per iteration (energy of the latents the iteration started from).
    float* energy_log = nullptr;
    std::uint32_t energy_log_capacity = 0;
};

struct solver_report {
    std::uint32_t iterations = 0;      // Adam steps taken
    std::uint32_t best_iteration = 0;  // iteration whose starting latents had the best energy (0 = the initial)
    float initial_energy = 0.0f;
    float best_energy = 0.0f;
    stop_reason reason = stop_reason::iterations;
};

// Bytes of workspace latent_energy / solve_latents / decode_window need for a window of `frames`
// frames (1 .. clip_length), 64 bytes of alignment slack included. 0 if the model is invalid, has no
// skeleton or global head, or frames is out of range.
inline std::size_t solver_workspace_size_bytes(const model& m, std::uint32_t frames) noexcept;

// Energy at (z_l, z_g) and, when grad_z_l and grad_z_g are non-null, its gradient (z_l_size and
// z_g_size floats; pass both or neither). `observed` holds target.frames flags (non-zero = observed);
// at least one frame must be observed. target.joints must equal the model's joints; target.positions
// may be null (then the target's positions are forward kinematics of its local rotations over the
// model's skeleton). Only observed frames of the target are read.
inline result latent_energy(const model& m, const motion_view& target, const std::uint8_t* observed,
                            const energy_weights& weights, const float* z_l, const float* z_g, void* workspace,
                            std::size_t workspace_bytes, float& energy, float* grad_z_l, float* grad_z_g) noexcept;

// Adam on (z_l, z_g) from their initial values (in: the initialisation, e.g. the encoders applied
// to a SLERP in-between, as the authors' code does in src/application.py; out: the best latents seen,
// also when the budget runs out or a later step fails). The learning rate follows StepLR(lr_step, lr_gamma) as the authors' code.
// Allocates nothing, throws nothing, touches only the model, the target, the options and the workspace.
inline result solve_latents(const model& m, const motion_view& target, const std::uint8_t* observed,
                            const solver_options& opt, float* z_l, float* z_g, void* workspace,
                            std::size_t workspace_bytes, solver_report& report) noexcept;

// Bytes of workspace decode_window needs for `frames` frames (the solver's).
inline std::size_t decode_window_size_bytes(const model& m, std::uint32_t frames) noexcept;

// Decodes frames 0 .. out.frames-1 of the window at (z_l, z_g) into a motion window: local rotations
// (joint 0 identity), root orientation (identity if the model predicts none), root translation
// (integrated root velocity + decoded height on the skeleton's up axis; the horizontal part passes
// through anchor[] at frame anchor_frame, exactly as in the energy), positions when out.positions is set.
inline result decode_window(const model& m, const float* z_l, const float* z_g, std::uint32_t anchor_frame,
                            const float anchor[3], void* workspace, std::size_t workspace_bytes, motion_span& out) noexcept;

}  // namespace nemf

#include "nemf/detail/solver_impl.hpp"
