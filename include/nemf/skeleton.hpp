// nemf: skeleton, global <-> local rotations and forward kinematics (the authors' code, src/nemf/fk.py
// and the decode step of src/nemf/generative.py).
//
// Joints are in topological order (parents[j] < j, parents[0] = -1). Rotations act on column
// vectors; a joint's global rotation is G_j = G_parent(j) * L_j. The root offset is taken as 0, so
// positions come out with the root at the origin, in the body frame of the skeleton's offsets.
#pragma once

#include <cstddef>
#include <cstdint>

#include <glm/mat3x3.hpp>
#include <glm/vec3.hpp>

#include "nemf/blob.hpp"
#include "nemf/rotations.hpp"

namespace nemf {
namespace fk {

// Local rotations from global ones: L_0 = G_0, L_j = inverse(G_parent) * G_j (a general inverse,
// as the authors' code). Row-major float[9] per joint; `local` must not alias `global`.
inline void global_to_local(const std::int32_t* parents, std::uint32_t num_joints, const float* global,
                            float* local) noexcept {
    rot::copy(global, local);
    float inv[9];
    for (std::uint32_t j = 1; j < num_joints; ++j) {
        rot::inverse(global + 9 * parents[j], inv);
        rot::multiply(inv, global + 9 * j, local + 9 * j);
    }
}

// One forward-kinematics step in the arithmetic of T (float or double), the one recurrence every FK in
// nemf and its tools runs: the child's global rotation g = gp * l and position p = pp + gp * o, from the
// parent's global rotation gp (row-major 9) and position pp, the child's local rotation l and offset o
// (stored as S). g and p must not alias gp, pp, l or o.
template <class T, class S>
inline void fk_step(const T* gp, const T* pp, const S* l, const S* o, T* g, T* p) noexcept {
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c)
            g[3 * r + c] = gp[3 * r] * T(l[c]) + gp[3 * r + 1] * T(l[3 + c]) + gp[3 * r + 2] * T(l[6 + c]);
    T step[3];
    for (int r = 0; r < 3; ++r) step[r] = gp[3 * r] * T(o[0]) + gp[3 * r + 1] * T(o[1]) + gp[3 * r + 2] * T(o[2]);
    for (int k = 0; k < 3; ++k) p[k] = pp[k] + step[k];
}

// Forward kinematics: global rotations (row-major float[9] per joint) and positions (float[3]
// per joint) from local rotations. `global` must not alias `local`; children read their parent's
// global rotation from it, so it is always required.
inline void forward_kinematics(const std::int32_t* parents, const float* offsets, std::uint32_t num_joints,
                               const float* local, float* global, float* positions) noexcept {
    rot::copy(local, global);
    positions[0] = positions[1] = positions[2] = 0.0f;
    for (std::uint32_t j = 1; j < num_joints; ++j) {
        const std::size_t p = static_cast<std::size_t>(parents[j]);
        fk_step(global + 9 * p, positions + 3 * p, local + 9 * j, offsets + 3 * j, global + 9 * j, positions + 3 * j);
    }
}

// Global rotation g (row-major 9) and position p of joint j alone, in T, without scratch memory: the
// fk_step recurrence down the path from the root to j, with joint 0's rotation taken as the identity
// (root-frame FK: the root orientation removed) and the root at the origin. Joints in topological
// order (0 <= parents[k] < k for k > 0); costs depth(j)^2 / 2 parent look-ups.
template <class T>
inline void joint_pose(const std::int32_t* parents, const float* offsets, const float* local, std::uint32_t j, T* g,
                       T* p) noexcept {
    for (int i = 0; i < 9; ++i) g[i] = (i % 4 == 0) ? T(1) : T(0);
    p[0] = p[1] = p[2] = T(0);
    std::uint32_t depth = 0;
    for (std::uint32_t k = j; k > 0; k = static_cast<std::uint32_t>(parents[k])) ++depth;
    T gp[9], pp[3];
    while (depth-- > 0) {  // the ancestor `depth` steps above j, root side first
        std::uint32_t k = j;
        for (std::uint32_t i = 0; i < depth; ++i) k = static_cast<std::uint32_t>(parents[k]);
        for (int i = 0; i < 9; ++i) gp[i] = g[i];
        for (int i = 0; i < 3; ++i) pp[i] = p[i];
        fk_step(gp, pp, local + 9 * std::size_t{k}, offsets + 3 * std::size_t{k}, g, p);
    }
}

// Reverse mode of global_to_local: adds dE/dG to global_grad (J x 9) given dE/dL (local_grad, J x 9)
// at `global`. L_j = inv(G_p) G_j: dG_j += inv(G_p)^T dL_j, dG_p -= inv(G_p)^T dL_j G_j^T inv(G_p)^T.
inline void global_to_local_backward(const std::int32_t* parents, std::uint32_t num_joints, const float* global,
                                     const float* local_grad, float* global_grad) noexcept {
    for (int i = 0; i < 9; ++i) global_grad[i] += local_grad[i];
    float inv[9], inv_t[9], a[9], b[9], g_t[9];
    for (std::uint32_t j = 1; j < num_joints; ++j) {
        const std::size_t p = static_cast<std::size_t>(parents[j]);
        rot::inverse(global + 9 * p, inv);
        for (int r = 0; r < 3; ++r)
            for (int c = 0; c < 3; ++c) {
                inv_t[3 * r + c] = inv[3 * c + r];
                g_t[3 * r + c] = global[9 * j + 3 * c + r];
            }
        rot::multiply(inv_t, local_grad + 9 * j, a);  // inv^T dL
        for (int i = 0; i < 9; ++i) global_grad[9 * j + i] += a[i];
        rot::multiply(a, g_t, b);  // inv^T dL G^T
        rot::multiply(b, inv_t, a);
        for (int i = 0; i < 9; ++i) global_grad[9 * p + i] -= a[i];
    }
}

// Reverse mode of forward_kinematics: writes dE/dL (local_grad, J x 9) from dE/dpositions (J x 3) and
// dE/dglobal (J x 9) at the forward pass's local and global rotations. position_grad and global_grad
// are consumed as scratch (parents accumulate their children's terms in place).
inline void forward_kinematics_backward(const std::int32_t* parents, const float* offsets, std::uint32_t num_joints,
                                        const float* local, const float* global, float* position_grad,
                                        float* global_grad, float* local_grad) noexcept {
    for (std::uint32_t j = num_joints; j-- > 1;) {
        const std::size_t p = static_cast<std::size_t>(parents[j]);
        const float* dp = position_grad + 3 * j;
        const float* o = offsets + 3 * j;
        const float* dg = global_grad + 9 * j;
        const float* l = local + 9 * j;
        const float* gp = global + 9 * p;
        float* dgp = global_grad + 9 * p;
        // p_j = p_p + G_p o_j
        for (int k = 0; k < 3; ++k) position_grad[3 * p + k] += dp[k];
        for (int r = 0; r < 3; ++r)
            for (int c = 0; c < 3; ++c) dgp[3 * r + c] += dp[r] * o[c];
        // G_j = G_p L_j: dG_p += dG_j L_j^T, dL_j = G_p^T dG_j
        for (int r = 0; r < 3; ++r)
            for (int c = 0; c < 3; ++c) {
                dgp[3 * r + c] += dg[3 * r] * l[3 * c] + dg[3 * r + 1] * l[3 * c + 1] + dg[3 * r + 2] * l[3 * c + 2];
                local_grad[9 * j + 3 * r + c] = gp[r] * dg[c] + gp[3 + r] * dg[3 + c] + gp[6 + r] * dg[6 + c];
            }
    }
    for (int i = 0; i < 9; ++i) local_grad[i] = global_grad[i];  // G_0 = L_0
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
    float gp[9], l[9], g[9], p[3];
    for (std::uint32_t j = 1; j < skeleton.num_joints; ++j) {
        const std::size_t k = static_cast<std::size_t>(skeleton.parents[j]);
        const float pp[3] = {positions[k].x, positions[k].y, positions[k].z};
        rot::from_glm(global[k], gp);
        rot::from_glm(local[j], l);
        fk::fk_step(gp, pp, l, skeleton.offsets + 3 * std::size_t{j}, g, p);
        global[j] = rot::to_glm(g);
        positions[j] = glm::vec3(p[0], p[1], p[2]);
    }
    return status::ok;
}

// Root translation from the decoder's per-frame root velocity and height (the authors' code, src/utils.py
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
