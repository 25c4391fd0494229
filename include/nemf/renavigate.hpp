// nemf: motion re-navigating (He et al., NeurIPS 2022, §3.4, Eq. 10; the authors' motion_renavigating,
// reference §7.5) — find z_l, z_g whose decoded motion follows a new root path on the ground while it
// keeps the style of a reference motion, with Adam and analytic reverse-mode gradients.
//
// Energy of a window of F frames against a path (F points, world metres) and a reference (R frames):
//   trajectory * mean over frames and the two horizontal axes of |decoded root - path|        [metres, L1]
// + position   * D(canonical joint positions of the decoded frames, the reference's)          (soft_dtw.hpp)
// + angle      * D(cosine of heading to path tangent, decoded, the reference's)
// with D(x, y) = sdtw(x, y) - (sdtw(x, x) + sdtw(y, y)) / 2, smoothing `gamma`, squared-Euclidean frame cost.
// * Canonical positions of a frame: the root-relative joint positions turned by the root orientation R,
//   then expressed in the heading frame (right, up, forward), forward = R's body +z axis with its up
//   component removed, normalised; up = the skeleton's up axis; right = up x forward; the root height is
//   added to the up coordinate. (The authors add it to coordinate 2, the forward one, reference §10 item 13;
//   we put it where its name says: on both sides alike, as theirs.)
// * Cosine of a frame: forward . tangent, the tangent a forward / central / backward difference of the
//   path with its up component removed, normalised (0 where the path does not move). The decoded motion is
//   paired with the target path, the reference with its own root translation (as the authors).
// * The decoded root path integrates the decoded velocity from the path's first point (the solver's
//   anchored_root_path, anchor frame 0), its up coordinate the decoded height.
// Conventions as solver.hpp / inbetween.hpp: row-major rotations acting on column vectors, metres, the
// model's skeleton and up axis. Everything lives in caller memory; nothing allocates or throws.
#pragma once

#include <cstddef>
#include <cstdint>

#include "nemf/blob.hpp"
#include "nemf/error.hpp"
#include "nemf/inbetween.hpp"
#include "nemf/solver.hpp"

namespace nemf {

struct renavigate_options {
    float trajectory = 1.0f;  // the authors' weights: 1 L_trans + 0.5 D(positions) + 1 D(angles)
    float position = 0.5f;
    float angle = 1.0f;
    float gamma = 0.1f;  // soft-DTW smoothing (the authors' 0.1)
    std::uint32_t max_iterations = 600;  // Adam as the solver (the authors' lr 0.1, StepLR(200, 0.7), 600 steps)
    float learning_rate = 0.1f;
    std::uint32_t lr_step = 200;
    float lr_gamma = 0.7f;
    float beta1 = 0.9f, beta2 = 0.999f, adam_eps = 1e-8f;
    float* energy_log = nullptr;  // optional energy per iteration (of the latents the iteration started from)
    std::uint32_t energy_log_capacity = 0;
};

// A reference motion as the energy reads it: per frame, J x 3 canonical joint positions and one cosine.
struct renavigate_reference {
    std::uint32_t frames = 0;
    const float* canonical_positions = nullptr;  // frames x J x 3
    const float* cosines = nullptr;              // frames
};

// The reference's features from a motion window (its local rotations, root orientation and root
// translation; its positions, or forward kinematics of its rotations over the model's skeleton when null):
// canonical_positions (frames x J x 3) and cosines (frames) against the tangent of its own root translation.
inline result renavigate_features(const model& m, const motion_view& motion, float* canonical_positions,
                                  float* cosines) noexcept;

// Bytes of workspace renavigate_energy / renavigate need for a window of `frames` frames (1 .. clip_length)
// and a reference of `reference_frames`; 0 if the model cannot be re-navigated (no skeleton, no global head,
// no joint rotations) or a size is out of range.
inline std::size_t renavigate_workspace_size_bytes(const model& m, std::uint32_t frames,
                                                   std::uint32_t reference_frames) noexcept;

// Energy at (z_l, z_g) and, when both gradient pointers are set, its gradient. `path` holds frames x 3
// world points (metres; the up coordinate is not read).
inline result renavigate_energy(const model& m, const float* path, std::uint32_t frames, const renavigate_reference& reference,
                                const renavigate_options& opt, const float* z_l, const float* z_g, void* workspace,
                                std::size_t workspace_bytes, float& energy, float* grad_z_l, float* grad_z_g) noexcept;

// Adam on (z_l, z_g) from their initial values (in: the initialisation; out: the best latents seen).
// report as solve_latents (stop_reason iterations or error). decode_window(m, z_l, z_g, 0, path, ...)
// then decodes the result on the path.
inline result renavigate(const model& m, const float* path, std::uint32_t frames, const renavigate_reference& reference,
                         const renavigate_options& opt, float* z_l, float* z_g, void* workspace,
                         std::size_t workspace_bytes, solver_report& report) noexcept;

}  // namespace nemf

#include "nemf/detail/renavigate_impl.hpp"
