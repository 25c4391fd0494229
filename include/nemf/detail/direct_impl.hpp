// nemf: implementation of direct_latents (include/nemf/inbetween.hpp): the in-betweening encoders LENM / GENM
// (weights_format.md §13) on a window's observed frames. Included at the end of inbetween.hpp.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>

#include <glm/gtc/quaternion.hpp>
#include <glm/vec3.hpp>

#include "nemf/blob.hpp"
#include "nemf/encoder.hpp"
#include "nemf/memory.hpp"
#include "nemf/motion.hpp"
#include "nemf/rotations.hpp"
#include "nemf/detail/message_writer.hpp"

namespace nemf {
namespace detail {

// Bytes of the workspace parts of direct_latents, each starting on a cache line: the filled poses
// (W x J quaternions, W translations), the plain features (local, global), the masked inputs (local,
// global), then the scratch that encoder_features and encode() share.
struct direct_layout {
    std::size_t quats = 0, trans = 0, xl = 0, xg = 0, ml = 0, mg = 0, scratch = 0;
    std::size_t total() const noexcept { return cache_line_bytes + quats + trans + xl + xg + ml + mg + scratch; }
};

inline bool direct_layout_of(const model& m, direct_layout& d) noexcept {
    if (!m.valid() || !m.has_inbetween_encoders()) return false;
    const encoder_program& lp = m.encoder(encoder_id::local);
    const encoder_program& gp = m.encoder(encoder_id::global);
    const std::size_t W = lp.input_frames, J = m.arch().num_joints;
    d.quats = round_up(W * J * sizeof(glm::quat), cache_line_bytes);
    d.trans = round_up(W * sizeof(glm::vec3), cache_line_bytes);
    d.xl = round_floats(W * lp.input_channels) * sizeof(float);
    d.xg = round_floats(W * gp.input_channels) * sizeof(float);
    d.ml = round_floats(W * (lp.input_channels + 1)) * sizeof(float);
    d.mg = round_floats(W * (gp.input_channels + 1)) * sizeof(float);
    std::size_t s = encoder_features_workspace_size_bytes(m);
    const std::size_t el = encoder_workspace_size_bytes(m, encoder_id::inbetween_local);
    const std::size_t eg = encoder_workspace_size_bytes(m, encoder_id::inbetween_global);
    s = s > el ? s : el;
    s = s > eg ? s : eg;
    d.scratch = round_up(s, cache_line_bytes);
    return true;
}

inline void quat_to_double(const glm::quat& q, double* out) noexcept {
    const double w = q.w, x = q.x, y = q.y, z = q.z;
    const double n = std::sqrt(w * w + x * x + y * y + z * z);
    out[0] = w / n;
    out[1] = x / n;
    out[2] = y / n;
    out[3] = z / n;
}

inline glm::quat quat_from_double(const double* q) noexcept {
    glm::quat g;
    g.w = static_cast<float>(q[0]);
    g.x = static_cast<float>(q[1]);
    g.y = static_cast<float>(q[2]);
    g.z = static_cast<float>(q[3]);
    return g;
}

// Interleaves a frame-major feature window (W x C) with the mask channel into W x (C + 1).
inline void append_mask(const float* x, std::uint32_t W, std::uint32_t C, const std::uint8_t* observed,
                        std::uint32_t frames, float* out) noexcept {
    for (std::uint32_t t = 0; t < W; ++t) {
        for (std::uint32_t c = 0; c < C; ++c) out[std::size_t{t} * (C + 1) + c] = x[std::size_t{t} * C + c];
        out[std::size_t{t} * (C + 1) + C] = t < frames && observed[t] ? 1.0f : 0.0f;
    }
}

}  // namespace detail

inline std::size_t direct_latents_workspace_size_bytes(const model& m) noexcept {
    detail::direct_layout d;
    return detail::direct_layout_of(m, d) ? d.total() : 0;
}

inline result direct_latents(const model& m, const pose_view& window, const std::uint8_t* observed, float* z_l,
                             std::size_t z_l_size, float* z_g, std::size_t z_g_size, void* workspace,
                             std::size_t workspace_bytes) noexcept {
    result r;
    if (!detail::front_model(m, r)) return r;
    if (!m.has_inbetween_encoders())
        return detail::fail(r, status::bad_argument)
                   .text("the model has no in-betweening encoders (LENM, GENM; weights_format.md section 13)"),
               r;
    if (observed == nullptr || z_l == nullptr || z_g == nullptr || workspace == nullptr)
        return detail::fail(r, status::null_argument).text("null observed, z_l, z_g or workspace"), r;
    if (window.local_rotations == nullptr || window.root_translations == nullptr)
        return detail::fail(r, status::null_argument).text("pose_view lacks local_rotations or root_translations"), r;
    const std::uint32_t J = m.arch().num_joints, F = window.frames;
    const encoder_program& lm = m.encoder(encoder_id::inbetween_local);
    const encoder_program& gm = m.encoder(encoder_id::inbetween_global);
    const std::uint32_t W = lm.input_frames;
    if (F == 0) return detail::fail(r, status::bad_argument).text("the window has no frames"), r;
    if (F > W)
        return detail::fail(r, status::bad_argument).text("the window has ").num(F)
                   .text(" frames, more than the in-betweening encoders take (").num(W).text(")"),
               r;
    if (window.joints != J)
        return detail::fail(r, status::bad_argument).text("pose_view has ").num(window.joints).text(" joints, the model ").num(J), r;
    const std::uint32_t n_obs = count_observed(observed, F);
    if (n_obs == 0) return detail::fail(r, status::bad_argument).text("no frame of the window is observed"), r;
    if (n_obs == 1)
        return detail::fail(r, status::bad_argument)
                   .text("only one frame of the window is observed; the direct in-betweening needs at least two"),
               r;
    if (z_l_size != lm.output_size || z_g_size != gm.output_size)
        return detail::fail(r, status::bad_latent_size).text("z_l / z_g hold ").num(z_l_size).text(" / ").num(z_g_size)
                   .text(" floats, the encoders give ").num(lm.output_size).text(" / ").num(gm.output_size),
               r;
    detail::direct_layout d;
    detail::direct_layout_of(m, d);
    if (workspace_bytes < d.total())
        return detail::fail(r, status::buffer_too_small).text("workspace below direct_latents_workspace_size_bytes"), r;
    // Only the observed frames are read (hidden frames of the caller's window may hold anything).
    for (std::uint32_t f = 0; f < F; ++f)
        if (observed[f] && !detail::front_poses(m, window, f, f, r)) return r;

    unsigned char* base = static_cast<unsigned char*>(align_up(workspace));
    glm::quat* q = reinterpret_cast<glm::quat*>(base);
    glm::vec3* t = reinterpret_cast<glm::vec3*>(base + d.quats);
    float* xl = reinterpret_cast<float*>(base + d.quats + d.trans);
    float* xg = reinterpret_cast<float*>(base + d.quats + d.trans + d.xl);
    float* ml = reinterpret_cast<float*>(base + d.quats + d.trans + d.xl + d.xg);
    float* mg = reinterpret_cast<float*>(base + d.quats + d.trans + d.xl + d.xg + d.ml);
    unsigned char* scratch = base + d.quats + d.trans + d.xl + d.xg + d.ml + d.mg;
    const std::size_t scratch_bytes = workspace_bytes - static_cast<std::size_t>(scratch - static_cast<unsigned char*>(workspace));

    // The SLERP in-between of the observed frames (as slerp_inbetween: shortest-arc slerp of every joint's
    // quaternion, joint 0 being the root's world orientation; the root translation linear; before the first
    // / after the last observed frame that frame held), in double.
    long prev = -1;
    for (std::uint32_t f = 0; f < F; ++f) {
        if (observed[f]) prev = static_cast<long>(f);
        long next = -1;
        if (!observed[f])
            for (std::uint32_t g = f + 1; g < F; ++g)
                if (observed[g]) {
                    next = static_cast<long>(g);
                    break;
                }
        const glm::quat* row = window.local_rotations;
        double qa[4], qb[4], qo[4];
        if (observed[f] || prev < 0 || next < 0) {
            const std::size_t src = observed[f] ? f : static_cast<std::size_t>(prev < 0 ? next : prev);
            for (std::uint32_t j = 0; j < J; ++j) {
                detail::quat_to_double(row[src * J + j], qa);
                q[std::size_t{f} * J + j] = detail::quat_from_double(qa);
            }
            t[f] = window.root_translations[src];
            continue;
        }
        const std::size_t A = static_cast<std::size_t>(prev), B = static_cast<std::size_t>(next);
        const double u = static_cast<double>(static_cast<long>(f) - prev) / static_cast<double>(next - prev);
        for (std::uint32_t j = 0; j < J; ++j) {
            detail::quat_to_double(row[A * J + j], qa);
            detail::quat_to_double(row[B * J + j], qb);
            rot::quat_slerp(qa, qb, u, qo);
            q[std::size_t{f} * J + j] = detail::quat_from_double(qo);
        }
        const glm::vec3 &ta = window.root_translations[A], &tb = window.root_translations[B];
        t[f].x = static_cast<float>((1.0 - u) * ta.x + u * tb.x);
        t[f].y = static_cast<float>((1.0 - u) * ta.y + u * tb.y);
        t[f].z = static_cast<float>((1.0 - u) * ta.z + u * tb.z);
    }
    pose_view filled;
    filled.frames = F;
    filled.joints = J;
    filled.local_rotations = q;
    filled.root_translations = t;
    filled.offsets = window.offsets;
    const std::size_t nl = encoder_input_floats(m, encoder_id::local), ng = encoder_input_floats(m, encoder_id::global);
    r = encoder_features(m, filled, 0, xl, nl, xg, ng, scratch, scratch_bytes, 0);
    if (!r) return r;
    const std::uint32_t Cl = m.encoder(encoder_id::local).input_channels, Cg = m.encoder(encoder_id::global).input_channels;
    detail::append_mask(xl, W, Cl, observed, F, ml);
    detail::append_mask(xg, W, Cg, observed, F, mg);
    status s = encode(m, encoder_id::inbetween_local, ml, std::size_t{W} * (Cl + 1), scratch, scratch_bytes, z_l);
    if (s != status::ok) return detail::fail(r, s).text("LENM: ").text(status_name(s)), r;
    s = encode(m, encoder_id::inbetween_global, mg, std::size_t{W} * (Cg + 1), scratch, scratch_bytes, z_g);
    if (s != status::ok) return detail::fail(r, s).text("GENM: ").text(status_name(s)), r;
    return r;
}

}  // namespace nemf
