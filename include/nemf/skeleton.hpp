// nemf: skeleton, global <-> local rotations and forward kinematics (reference §1.5, §6.1).
//
// Joints are in topological order (parents[j] < j, parents[0] = -1). Rotations act on column
// vectors; a joint's global rotation is G_j = G_parent(j) * L_j. The root offset is taken as 0, so
// positions come out with the root at the origin, in the body frame of the skeleton's offsets.
#pragma once

#include <cstdint>

#include <glm/mat3x3.hpp>
#include <glm/vec3.hpp>

#include "nemf/blob.hpp"
#include "nemf/rotations.hpp"

namespace nemf {
namespace fk {

// Local rotations from global ones: L_0 = G_0, L_j = inverse(G_parent) * G_j (a general inverse,
// as the reference). Row-major float[9] per joint; `local` must not alias `global`.
inline void global_to_local(const std::int32_t* parents, std::uint32_t num_joints, const float* global,
                            float* local) noexcept {
    rot::copy(global, local);
    float inv[9];
    for (std::uint32_t j = 1; j < num_joints; ++j) {
        rot::inverse(global + 9 * parents[j], inv);
        rot::multiply(inv, global + 9 * j, local + 9 * j);
    }
}

// Forward kinematics: global rotations (row-major float[9] per joint) and positions (float[3]
// per joint) from local rotations. `global` must not alias `local`; children read their parent's
// global rotation from it, so it is always required.
inline void forward_kinematics(const std::int32_t* parents, const float* offsets, std::uint32_t num_joints,
                               const float* local, float* global, float* positions) noexcept {
    rot::copy(local, global);
    positions[0] = positions[1] = positions[2] = 0.0f;
    float step[3];
    for (std::uint32_t j = 1; j < num_joints; ++j) {
        const std::int32_t p = parents[j];
        rot::multiply(global + 9 * p, local + 9 * j, global + 9 * j);
        rot::transform(global + 9 * p, offsets + 3 * j, step);
        for (int k = 0; k < 3; ++k) positions[3 * j + k] = positions[3 * p + k] + step[k];
    }
}

}  // namespace fk

// GLM-facing forward kinematics over a model's skeleton: local rotations in; global rotations and
// positions (metres, root at the origin, body frame) out, one entry per joint each.
inline status forward_kinematics(const skeleton_view& skeleton, const glm::mat3* local, glm::mat3* global,
                                 glm::vec3* positions) noexcept {
    if (skeleton.parents == nullptr || local == nullptr || global == nullptr || positions == nullptr)
        return status::null_argument;
    global[0] = local[0];
    positions[0] = glm::vec3(0.0f);
    for (std::uint32_t j = 1; j < skeleton.num_joints; ++j) {
        const std::int32_t p = skeleton.parents[j];
        const glm::vec3 o(skeleton.offsets[3 * j], skeleton.offsets[3 * j + 1], skeleton.offsets[3 * j + 2]);
        global[j] = global[p] * local[j];
        positions[j] = positions[p] + global[p] * o;
    }
    return status::ok;
}

// Root translation from the decoder's per-frame root velocity and height (reference §4.3,
// compute_trajectory): the horizontal axes integrate by forward Euler with the previous frame's velocity,
// p[t] = p[t-1] + v[t-1] * dt, from the origin's horizontal coordinates; the up coordinate of every frame,
// frame 0 included, is the predicted height. velocity: frames x 3 (world, m/s); height: frames; out:
// frames x 3. dt = 1 / fps of the decoded frames.
inline status integrate_root_trajectory(const float* velocity, const float* height, std::uint32_t frames,
                                        std::uint32_t up_axis, float dt, const float* origin, float* out) noexcept {
    if (velocity == nullptr || height == nullptr || origin == nullptr || out == nullptr) return status::null_argument;
    if (up_axis > 2 || !(dt > 0.0f)) return status::bad_argument;
    for (std::uint32_t t = 0; t < frames; ++t)
        for (std::uint32_t k = 0; k < 3; ++k) {
            if (k == up_axis)
                out[3 * t + k] = height[t];
            else
                out[3 * t + k] = t == 0 ? origin[k] : out[3 * (t - 1) + k] + velocity[3 * (t - 1) + k] * dt;
        }
    return status::ok;
}

}  // namespace nemf
