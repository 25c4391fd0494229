// nemf: in-betweening — motion windows, observation masks, the classic baselines (SLERP,
// inertialization) and the constraint step that makes any method's output honour its observed frames.
// Also direct_latents: the in-betweening encoders' z from a window's observed frames (at the end).
//
// Conventions at this boundary: a motion window is frame-major caller memory at the model's frame
// rate; rotation matrices are row-major float[9] acting on column vectors (v' = R v); local joint
// rotations are parent-relative, G_j = G_parent(j) L_j, with joint 0's local rotation the identity
// (the root's world rotation lives in root_orientation, as the root orientation of the authors' code,
// src/datasets/amass.py);
// positions are root-relative forward-kinematics positions (root at the origin, root orientation
// removed), metres; root_translation is the root's world position in metres.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>

#include "nemf/error.hpp"
#include "nemf/motion.hpp"

namespace nemf {

// A read-only motion window.
struct motion_view {
    std::uint32_t frames = 0;
    std::uint32_t joints = 0;
    const float* local_rotations = nullptr;   // frames x joints x 9, parent-relative, joint 0 = identity
    const float* root_orientation = nullptr;  // frames x 9, world rotation of the root
    const float* root_translation = nullptr;  // frames x 3, world position of the root (metres)
    const float* positions = nullptr;         // frames x joints x 3, root-relative FK positions (metres); may be null
};

// A writable motion window (same layout as motion_view).
struct motion_span {
    std::uint32_t frames = 0;
    std::uint32_t joints = 0;
    float* local_rotations = nullptr;
    float* root_orientation = nullptr;
    float* root_translation = nullptr;
    float* positions = nullptr;  // may be null: not wanted
};

inline motion_view as_view(const motion_span& s) noexcept {
    motion_view v;
    v.frames = s.frames;
    v.joints = s.joints;
    v.local_rotations = s.local_rotations;
    v.root_orientation = s.root_orientation;
    v.root_translation = s.root_translation;
    v.positions = s.positions;
    return v;
}

// ---------------------------------------------------------------------------------------------
// Observation masks, the classic baselines and the constraint step.
//
// A mask is `frames` bytes, non-zero = observed (the frame's target is known and must be met).
// Every function below allocates nothing and throws nothing; those answering a `result` validate
// their input and name what was wrong. The rotation arithmetic runs in double on w-first unit
// quaternions (rot::quat_from_matrix, w >= 0 after conversion; rot::quat_slerp, shortest arcs).
//
// Output positions: when `out.positions` is set, the caller must pass the skeleton (`parents`,
// `offsets`: parents[0] = -1, 0 <= parents[j] < j, offsets joints x 3 metres, the convention of
// fk::forward_kinematics) and positions are forward kinematics (fk::joint_pose) of the output's local
// rotations; on observed frames they are copied from target.positions when the target has them. With
// out.positions null the skeleton may be null too.

// `--gap N`: frames e .. e+N-1 hidden, e = (frames - N) / 2 (integer division; the gap of the authors'
// code, src/application.py), all frames outside the gap observed. 1 <= gap < frames.
inline result gap_mask(std::uint32_t frames, std::uint32_t gap, std::uint8_t* observed) noexcept;

// `--every K`: frames 0, K, 2K, ... observed, and the last frame (the authors' code, src/application.py).
// K >= 1.
inline result keyframe_mask(std::uint32_t frames, std::uint32_t every, std::uint8_t* observed) noexcept;

// Number of observed frames (0 for a null mask).
inline std::uint32_t count_observed(const std::uint8_t* observed, std::uint32_t frames) noexcept;

// SLERP baseline (the initialisation of the in-betweening of He et al., NeurIPS 2022; the authors'
// code, src/application.py): observed frames are copied from the target; a hidden frame f between
// observed frames a < f < b gets, with u = (f - a) / (b - a), the shortest-arc slerp of every
// joint's local rotation and of the root orientation (w-first quaternions) and the linear
// interpolation of the root translation. Hidden frames before the first observed frame hold that
// frame; after the last, hold the last. `out` must not overlap the target.
inline result slerp_inbetween(const motion_view& target, const std::uint8_t* observed, motion_span& out,
                              const std::int32_t* parents = nullptr, const float* offsets = nullptr) noexcept;

// Bollo's quintic (GDC 2016/2018, "Inertialization"): the offset x(t) with x(0) = x0, x'(0) = v0 and
// x(t1) = x'(t1) = x''(t1) = 0, x0 >= 0; v0 is clamped to <= 0 (the offset never grows), t1 is
// shortened to -5 x0 / v0 when that is smaller (no overshoot through zero), and the initial
// acceleration a0 = (-8 v0 t1 - 20 x0) / t1^2 is the value that also makes the jerk vanish at t1.
// x(t) = 0 for t >= t1, and for x0 <= 0 or t1 <= 0.
inline double inertial_offset(double x0, double v0, double t1, double t) noexcept;

// Inertialization baseline (Bollo-style). Observed frames are copied. Across each run of hidden frames
// between observed frames a and b the output starts from the pose at a and transitions, by a decaying
// offset, to the pose at b held: frame f = a + t (t in frames, t1 = b - a) is
//   rotation q(f) = exp(n x(t)) q_b     (every joint's local rotation and the root orientation),
//   translation p(f) = p_b + d x(t),
// where the offset at a is q_a q_b^-1 = exp(n x0) (axis n, angle x0) or p_a - p_b = d x0 (|d| = 1),
// and its initial rate v0 is the output's velocity at a (q_a q_{a-1}^-1 as a rotation vector, or
// p_a - p_{a-1}, per frame; 0 at frame 0) projected on n or d — the held target has no velocity.
// x(t) is inertial_offset (x(t1) = x'(t1) = x''(t1) = 0, v0 <= 0, t1 shortened against overshoot).
// So the output is continuous with the input's pose and velocity along the offset at a and reaches b
// with zero offset velocity. Frames outside the first / last observed frame hold that frame. `out`
// must not overlap the target.
inline result inertialize_inbetween(const motion_view& target, const std::uint8_t* observed, motion_span& out,
                                    const std::int32_t* parents = nullptr, const float* offsets = nullptr) noexcept;

// Makes any method's output honour its observed frames, in place. Observed frames become exactly the
// target (rotation matrices and translation copied; positions copied from the target when it has
// them, else FK). Hidden frames keep their own motion plus a residual offset blended linearly between
// the residuals at the bordering observed frames a < f < b, u = (f - a) / (b - a):
//   rotations (each joint's local rotation, the root orientation): r_a = q_target(a) q_motion(a)^-1,
//     r(f) = slerp(r_a, r_b, u), q(f) = r(f) q_motion(f);
//   root translation: d_a = p_target(a) - p_motion(a), p(f) = p_motion(f) + (1 - u) d_a + u d_b.
// Hidden frames before the first / after the last observed frame keep that frame's residual. At a
// border the residual equals the one that makes the observed frame exact, so the output is
// continuous there, and its frame-to-frame change differs from the motion's own by the residual's
// steady drift (r_b - r_a) / (b - a) per frame: no jump at the transitions.
inline result honour_constraints(const motion_view& target, const std::uint8_t* observed, motion_span& motion,
                                 const std::int32_t* parents = nullptr, const float* offsets = nullptr) noexcept;

// Recomputes out.positions (all frames) by forward kinematics of out.local_rotations.
inline result motion_positions(const std::int32_t* parents, const float* offsets, motion_span& out) noexcept;

// Mixes `other` into the hidden frames of `motion`: every local rotation and the root orientation
// become slerp(motion, other, weight) (w-first quaternions, shortest arc), the root translation the
// linear mix (1 - weight) motion + weight other; observed frames are left as they are. Positions (when
// motion.positions is set) are recomputed by forward kinematics on the hidden frames. Both windows must
// hold valid rotations on every frame; 0 <= weight <= 1. Two in-betweens whose errors are not fully
// correlated average to a smaller error than either (benchmarks/inbetween_eval --slerp-blend).
inline result blend_motions(const motion_view& other, const std::uint8_t* observed, float weight, motion_span& motion,
                            const std::int32_t* parents = nullptr, const float* offsets = nullptr) noexcept;

// ---------------------------------------------------------------------------------------------
// Foot locking on generated frames (a clean-up for learned or interpolated in-betweens, as game
// engines do with foot IK). On the hidden frames of `motion`, a foot whose ankle is within
// `ankle_height` (or whose toe is within `toe_height`) of the floor along the up axis and whose ankle
// moves less than `max_speed` metres per frame horizontally is "in contact"; over each run of such
// frames the ankle is held at one horizontal place (where the run starts, or the observed frame before
// it when that frame is in contact too; when the observed frame after the run is in contact, the place
// moves linearly to that frame's) by two-bone IK of hip and knee, the foot keeping its root-frame
// orientation; over `release_frames` frames after a run the ankle returns to the motion's own path.
// Contact is judged on the motion as it comes in.
// Observed frames are never changed. Heights are the world positions' up coordinate above
// `floor_height` (metres, the floor's up coordinate; 0 by default).
struct foot_joints {
    std::uint32_t hip = 0, knee = 0, ankle = 0, toe = 0;  // toe: only read (contact test)
};
struct foot_lock_settings {
    std::uint32_t up_axis = 1;
    float ankle_height = 0.08f;  // metres (the contact heights of the authors' code, src/evaluation.py)
    float toe_height = 0.04f;
    float max_speed = 0.02f;     // metres per frame, horizontal
    std::uint32_t release_frames = 4;
    float floor_height = 0.0f;   // metres: the floor's up coordinate (the tools estimate it per window)
};

// Locks the feet of the hidden frames of `motion` (see foot_lock_settings). Needs the skeleton
// (parents, offsets); positions are recomputed when motion.positions is set. The foot joints must
// form chains hip -> knee -> ankle -> toe (each the parent of the next).
// `scratch` holds motion.frames bytes of caller memory (the contact flags of one foot).
inline result lock_feet(const std::uint8_t* observed, const std::int32_t* parents, const float* offsets,
                        const foot_joints* feet, std::uint32_t num_feet, const foot_lock_settings& st,
                        std::uint8_t* scratch, motion_span& motion) noexcept;

// ---------------------------------------------------------------------------------------------
// Direct in-betweening (issue #22): z = [z_l, z_g] in one pass from a window's observed frames, by the
// in-betweening encoders LENM / GENM of a model that has them (weights_format.md §13; nemf_tools.direct
// trains them). Conventions at this boundary are motion.hpp's pose_view: frame-major poses at the model's
// fps on its skeleton, w-first unit quaternions (glm::quat, parent-relative; joint 0's the root's world
// orientation), root translation in metres, y up (the 9-channel global input needs a y-up model).
//
// `window` holds frames 0 .. frames-1 of the window (frames <= the encoders' input_frames, normally the
// model's clip length); `observed` frames bytes, non-zero = observed. Only the observed frames of
// `window` are read and checked (finite, quaternion length >= 1e-3); the hidden ones may hold anything.
// The call fills each hidden frame with the SLERP in-between of the observed frames around it
// (slerp_inbetween's arithmetic on the quaternions: shortest-arc slerp in double, translation linear,
// hold before the first / after the last observed frame), computes the plain encoders' features of the
// filled window (encoder_features, start 0; frames past `frames` repeat the last), appends the mask
// channel (1 observed, 0 hidden; 0 on frames past `frames`) and runs LENM and GENM: z_l (z_l_size
// floats) and z_g (z_g_size floats), z = mu. Decode them (decode_window) and apply honour_constraints
// for an in-between whose observed frames are exact.
// Errors (a result with a message; nothing allocated or thrown): a model without LENM / GENM, a mask with
// no observed frame or only one, a window longer than the encoders take, the pose_view's joints not the
// model's, bad observed values, z sizes, a workspace below direct_latents_workspace_size_bytes.
inline std::size_t direct_latents_workspace_size_bytes(const model& m) noexcept;  // 0: the model has no LENM / GENM
inline result direct_latents(const model& m, const pose_view& window, const std::uint8_t* observed, float* z_l,
                             std::size_t z_l_size, float* z_g, std::size_t z_g_size, void* workspace,
                             std::size_t workspace_bytes) noexcept;

}  // namespace nemf

#include "nemf/detail/inbetween_impl.hpp"
#include "nemf/detail/foot_lock.hpp"
#include "nemf/detail/direct_impl.hpp"
