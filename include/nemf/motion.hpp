// nemf: the motion front end: a caller's poses -> the encoders' input windows -> latents z, and the
// window sampler that covers a clip of any length with the model's fixed-length windows (the path of
// `nemf reconstruct`; tools/motion/reconstruct.hpp runs its encoder input through these calls).
//
// Poses (pose_view) are frame-major caller memory at the model's fps on the model's skeleton (its SKEL
// parents; its SKEL offsets unless pose_view::offsets gives the subject's own): per frame, the local
// joint rotations as unit quaternions (glm::quat, parent-relative; joint 0's is the root's world
// orientation) and the root's world translation in metres, in the model's world axes (SKEL up_axis).
// Quaternions are normalised before use; a non-finite value or a quaternion of length below 1e-3 in the
// frames a call reads is rejected.
//
// Encoder input (the authors' features, src/datasets/amass.py, as the training tool builds them), frame
// t of a window starting at clip frame s reads clip frame r = min(s + t, frames - 1):
//   local, 15 J floats per frame: per joint [position 3, velocity 3, global rotation rows-6D 6,
//     angular velocity 3]. Positions are the FK with joint 0's rotation replaced by the identity (root at
//     0, root orientation removed); global rotations are that FK's; velocities are differences of the
//     positions over clip frames (r-1, r+1) / (2 dt), (0, 1) / dt at frame 0 and (T-2, T-1) / dt at the
//     last, dt = 1 / fps (zero for a one-frame clip); angular velocity is w of W = dL L^T, with dL the
//     same difference of the local rotation L (joint 0: the identity) and w = ((W21 - W12) / 2,
//     (W02 - W20) / 2, (W10 - W01) / 2).
//   global, 6 or 9 floats per frame (the global encoder's input_channels): the root orientation
//     rows-6D; then (9) the root velocity (the same differences of the root translation) rotated about
//     y by minus the heading, the yaw of the root's body +z axis (column 2 of its orientation; a column
//     within 1e-6 of vertical counts as yaw 0). The 9-channel input needs a y-up model (up_axis 1).
// Features, latents and the blend are computed in float (window frames and weights in double).
//
// Clips of any length: window_starts() gives W-frame windows (W = the encoders' input_frames) at
// 0, stride, 2 stride, ... with the last aligned to the clip's end (frames - W); a clip of at most W
// frames gets one window at 0 (its frames past the end repeat the last). window_weight() is the blend
// weight of a decode at window frame u. A clip reconstruction runs, per window k at start s_k:
// encode_window (z), nemf::bind, decode of the output frames i whose window frame
// u = window_frame(i, fps, model fps, s_k) has window_weight(u, W, k, count) > 0 (at nemf::frame_to_t(m, u)),
// and accumulates each output frame with those weights: quaternions sign-aligned to the running sum,
// positions, root velocity and height linearly; after the last window it normalises by the summed
// weight and integrates the root path with nemf::integrate_root_trajectory (skeleton.hpp).
// reconstruct_clip() is that loop over a whole clip, in caller memory (tools/motion/reconstruct.hpp's
// reconstruct() is the tools' double-precision version, with its mirror and refinement options).
//
// Caller memory throughout: no allocation, no exceptions; errors come back as a result with a message.
#pragma once

#include <cstddef>
#include <cstdint>

#include <glm/gtc/quaternion.hpp>
#include <glm/vec3.hpp>

#include "nemf/blob.hpp"
#include "nemf/error.hpp"

namespace nemf {

// A clip of poses in caller memory (see the top of the file).
struct pose_view {
    std::uint32_t frames = 0;
    std::uint32_t joints = 0;                     // must be the model's num_joints
    const glm::quat* local_rotations = nullptr;   // frames x joints, parent-relative; joint 0 = root world orientation
    const glm::vec3* root_translations = nullptr; // frames, world, metres
    const float* offsets = nullptr;               // optional joints x 3 metres (the subject's bones); null: the model's SKEL offsets
};

// Floats of one window's encoder input (input_frames * input_channels of the local / global encoder;
// 0 when the model lacks it).
inline std::size_t encoder_input_floats(const model& m, encoder_id id) noexcept;

// Bytes of workspace encoder_features() needs.
inline std::size_t encoder_features_workspace_size_bytes(const model& m) noexcept;

// The encoder input of the window of `poses` starting at clip frame `start` (0 <= start < frames):
// `local` gets encoder_input_floats(m, local) floats, `global` encoder_input_floats(m, global).
// window_frames 0: the window reads clip frames up to the clip's last (and repeats that one after it);
// n > 0 (start + n <= frames): it reads clip frames start .. start + n - 1 and repeats the last of them
// after, while the velocities of those frames still take the clip's neighbouring frames (the features
// of the whole clip, cut to the n frames).
inline result encoder_features(const model& m, const pose_view& poses, std::uint32_t start, float* local,
                        std::size_t local_count, float* global, std::size_t global_count, void* workspace,
                        std::size_t workspace_bytes, std::uint32_t window_frames = 0) noexcept;

// Bytes of workspace encode_window() needs (the features and either encoder's workspace).
inline std::size_t encode_window_workspace_size_bytes(const model& m) noexcept;

// encoder_features() then nemf::encode with both encoders: the window's latents z_l (z_l_size floats)
// and z_g (z_g_size floats), z = mu.
inline result encode_window(const model& m, const pose_view& poses, std::uint32_t start, float* z_l, std::size_t z_l_size,
                     float* z_g, std::size_t z_g_size, void* workspace, std::size_t workspace_bytes,
                     std::uint32_t window_frames = 0) noexcept;

// Number of windows over a clip of `frames` frames (1 when frames <= window or stride == 0).
inline std::size_t window_count(std::size_t frames, std::uint32_t window, std::uint32_t stride) noexcept;

// Writes the first min(count, capacity) window starts to `starts` (may be null when capacity is 0) and
// returns the count, window_count(frames, window, stride).
inline std::size_t window_starts(std::size_t frames, std::uint32_t window, std::uint32_t stride, std::uint32_t* starts,
                          std::size_t capacity) noexcept;

// Window frame of output frame `output_frame` (at output_frame / output_fps seconds) in the window starting at
// model frame `start`: output_frame / output_fps * model_fps - start, taken as the nearest integer when
// within 1e-9 of it (so that output frames on model frames land on them exactly, whatever the rounding).
inline double window_frame(std::size_t output_frame, double output_fps, double model_fps, std::uint32_t start) noexcept;

// Blend weight at window frame u of window `index` of `count`: 1 when index == 0 and u <= window / 2,
// or index == count - 1 and u >= window / 2; otherwise sin^2(pi (u + 0.5) / window) for
// 0 <= u <= window and 0 outside.
inline double window_weight(double u, std::uint32_t window, std::size_t index, std::size_t count) noexcept;

// A clip's reconstruction, in caller memory: output frame i is at i / fps seconds after the clip's
// first frame.
struct clip_span {
    std::uint32_t frames = 0;               // output frames
    glm::quat* local_rotations = nullptr;   // frames x joints (pose_view's convention: joint 0 = root world orientation), w >= 0
    glm::vec3* root_translations = nullptr; // frames, world, metres
    glm::vec3* positions = nullptr;         // optional frames x joints: root-relative, root-orientation-free FK positions (metres)
    glm::vec3* root_velocity = nullptr;     // optional frames: the blended decoder root velocity (world, m/s)
};

struct clip_options {
    float fps = 0.0f;           // output frame rate (0: the model's)
    std::uint32_t stride = 64;  // window stride in model frames
};

// Bytes of workspace reconstruct_clip() needs for `output_frames` output frames.
inline std::size_t reconstruct_clip_workspace_size_bytes(const model& m, std::uint32_t output_frames) noexcept;

// The clip `poses` through the model window by window (the loop at the top of the file): each window of
// window_starts(poses.frames, W, opt.stride) is encoded (encode_window), bound and decoded at the output
// times inside it (in passes of at most 128 frames; output frame i sits at window_frame(i, fps, model fps, s_k));
// the blend is accumulated in float; the root path
// integrates the blended root velocity from the clip's first root translation (horizontal axes), the up
// coordinate being the blended height. Needs a global head with root orientation, root velocity and root
// height (besides encode_window's needs).
inline result reconstruct_clip(const model& m, const pose_view& poses, const clip_options& opt, const clip_span& out,
                               void* workspace, std::size_t workspace_bytes) noexcept;

}  // namespace nemf

#include "nemf/detail/motion_impl.hpp"
