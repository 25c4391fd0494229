// nemf: the implementation of include/nemf/renavigate.hpp (workspace layout, the canonical features, the
// energy and its reverse mode, Adam); included at its end. It reuses the solver's pieces (solver_impl.hpp):
// the decoder tape, the joint matrices of a frame, the anchored root path and its reverse mode, Adam.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>

#include "nemf/detail/solver_impl.hpp"
#include "nemf/renavigate.hpp"
#include "nemf/soft_dtw.hpp"

namespace nemf {

namespace detail {

// Float offsets of the re-navigating workspace: the solver's parts, then per-frame features.
struct renavigate_layout {
    solver_layout base;
    std::size_t rot = 0, pos = 0, canon = 0, dcanon = 0, cosv = 0, dcos = 0, tangent = 0, fwd = 0, fwd_len = 0;
    std::size_t self = 0, sdtw = 0, sdtw_count = 0, total = 0;
    renavigate_layout(const architecture& a, std::uint32_t frames, std::uint32_t reference_frames) noexcept
        : base(a, frames) {
        const std::size_t J = a.num_joints, F = frames;
        std::size_t o = base.total;
        auto take = [&o](std::size_t& at, std::size_t n) { at = o, o += round_floats(n); };
        take(rot, F * 9);
        take(pos, F * J * 3);
        take(canon, F * J * 3);
        take(dcanon, F * J * 3);
        take(cosv, F);
        take(dcos, F);
        take(tangent, F * 3);
        take(fwd, F * 3);
        take(fwd_len, F);
        take(self, 2);  // sdtw(y, y) of the reference's positions and cosines: constant, computed once
        sdtw_count = soft_dtw_divergence_workspace_count(frames, reference_frames);
        take(sdtw, sdtw_count);
        total = o;
    }
};

inline void cross3(const float* a, const float* b, float* out) noexcept {
    out[0] = a[1] * b[2] - a[2] * b[1];
    out[1] = a[2] * b[0] - a[0] * b[2];
    out[2] = a[0] * b[1] - a[1] * b[0];
}
inline float dot3(const float* a, const float* b) noexcept { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

// The heading's forward axis of root orientation R: R's body +z (column 2) with the up component
// removed, normalised. Returns the length before normalising; a forward within 1e-6 of vertical has no
// heading: forward is then the horizontal axis after `up` (x for y-up) and the length 0 (no gradient).
inline float heading_forward(const float* R, std::uint32_t up, float* fwd) noexcept {
    float w[3] = {R[2], R[5], R[8]};
    w[up] = 0.0f;
    const float len = std::sqrt(dot3(w, w));
    if (!(len > 1e-6f)) {
        fwd[0] = fwd[1] = fwd[2] = 0.0f;
        fwd[(up + 1) % 3] = 1.0f;
        return 0.0f;
    }
    for (int k = 0; k < 3; ++k) fwd[k] = w[k] / len;
    return len;
}

// Canonical positions of one frame: c_j = (r . v_j, u . v_j + height, fwd . v_j), v_j = R p_j,
// u the up axis, r = u x fwd.
inline void canonical_frame(const float* R, const float* p, std::uint32_t J, std::uint32_t up, float height,
                            const float* fwd, float* c) noexcept {
    float u[3] = {0.0f, 0.0f, 0.0f}, r[3], v[3];
    u[up] = 1.0f;
    cross3(u, fwd, r);
    for (std::uint32_t j = 0; j < J; ++j) {
        rot::transform(R, p + 3 * j, v);
        c[3 * j] = dot3(r, v);
        c[3 * j + 1] = v[up] + height;
        c[3 * j + 2] = dot3(fwd, v);
    }
}

// Unit horizontal tangents of a path (frames x 3): forward difference at the first frame, central in
// the middle, backward at the last, up component removed; 0 where the path does not move.
inline void path_tangents(const float* path, std::uint32_t F, std::uint32_t up, float* t) noexcept {
    for (std::uint32_t f = 0; f < F; ++f) {
        const std::uint32_t a = f > 0 ? f - 1 : f, b = f + 1 < F ? f + 1 : f;
        float d[3];
        for (int k = 0; k < 3; ++k) d[k] = path[3 * b + k] - path[3 * a + k];
        d[up] = 0.0f;
        const float len = std::sqrt(dot3(d, d));
        for (int k = 0; k < 3; ++k) t[3 * f + k] = len > 1e-9f ? d[k] / len : 0.0f;
    }
}

inline bool check_renavigate(const model& m, std::uint32_t frames, const renavigate_reference& ref, const renavigate_options& o,
                             result& r, solver_channels& ch) noexcept {
    if (!check_solver_model(m, frames, r, ch)) return false;
    if (!ch.rotations) return fail(r, status::bad_argument).text("the model has no joint rotation channels"), false;
    if (!(std::isfinite(o.trajectory) && std::isfinite(o.position) && std::isfinite(o.angle) && o.trajectory >= 0.0f &&
          o.position >= 0.0f && o.angle >= 0.0f))
        return fail(r, status::bad_argument).text("re-navigating weights must be finite and >= 0"), false;
    if (!(std::isfinite(o.gamma) && o.gamma > 0.0f))
        return fail(r, status::bad_argument).text("soft-DTW gamma must be finite and > 0"), false;
    if (ref.frames == 0) return fail(r, status::bad_argument).text("the reference has no frame"), false;
    if (!ref.canonical_positions || !ref.cosines)
        return fail(r, status::null_argument).text("the reference's canonical positions and cosines are required"), false;
    if (soft_dtw_divergence_workspace_count(frames, ref.frames) == 0)
        return fail(r, status::bad_argument).text("reference too long"), false;
    return true;
}

// Checks the path and the reference values, writes the network inputs and the path's tangents.
inline bool prepare_renavigate(const model& m, const float* path, std::uint32_t F, const renavigate_reference& ref,
                               const renavigate_options& o, const renavigate_layout& lay, float* ws, result& r) noexcept {
    if (!path) return fail(r, status::null_argument).text("path is null"), false;
    const std::uint32_t up = m.skeleton().up_axis, J = m.arch().num_joints;
    for (std::uint32_t f = 0; f < F; ++f)
        for (std::uint32_t k = 0; k < 3; ++k)
            if (k != up && !std::isfinite(path[3 * f + k]))
                return fail(r, status::non_finite_input).text("path point ").num(f).text(" is not finite"), false;
    if (!sdtw_all_finite(ref.canonical_positions, std::size_t{ref.frames} * J * 3) || !sdtw_all_finite(ref.cosines, ref.frames))
        return fail(r, status::non_finite_input).text("the reference's features contain NaN or infinity"), false;
    for (std::uint32_t f = 0; f < F; ++f) ws[lay.base.times + f] = frame_to_t(m, f);
    path_tangents(path, F, up, ws + lay.tangent);
    const float one = 1.0f;
    ws[lay.self] = sdtw_core(ref.canonical_positions, ref.frames, ref.canonical_positions, ref.frames, 3 * J, o.gamma,
                             ws + lay.sdtw, one, static_cast<float*>(nullptr), one, static_cast<float*>(nullptr));
    ws[lay.self + 1] = sdtw_core(ref.cosines, ref.frames, ref.cosines, ref.frames, 1u, o.gamma, ws + lay.sdtw, one,
                                 static_cast<float*>(nullptr), one, static_cast<float*>(nullptr));
    return true;
}

// Energy (and gradient) at z; prepare_renavigate has run.
inline result renavigate_evaluate(const model& m, const float* path, std::uint32_t F, const renavigate_reference& ref,
                                  const renavigate_options& o, const solver_channels& ch, const renavigate_layout& lay, float* ws,
                                  const float* z_l, const float* z_g, bool want_grad, double& energy, float* g_zl,
                                  float* g_zg) noexcept {
    result r;
    const architecture& a = m.arch();
    const skeleton_view& sk = m.skeleton();
    const std::uint32_t J = a.num_joints, up = sk.up_axis;
    const solver_layout& bl = lay.base;
    latent_binding b;
    r = bind(m, z_l, a.z_l_size, z_g, a.z_g_size, ws + bl.binding, bl.tape * sizeof(float), b);
    if (!r) return r;
    float* tp = ws + bl.tape;
    const status s = tape::forward(m, b, ws + bl.times, F, tp);
    if (s != status::ok) return fail(r, s).text("the decoder produced NaN or infinity"), r;
    const tape::tape_layout tl(a, F);
    if (want_grad) tape::clear_head_gradients(a, F, tp);
    float* fl = ws + bl.frame_local;
    float* G = ws + bl.g;
    float* Lr = ws + bl.l;
    float* Gfk = ws + bl.gfk;
    float* rots = ws + lay.rot;
    float* pos = ws + lay.pos;
    float* canon = ws + lay.canon;
    float* cosv = ws + lay.cosv;
    float* fwd = ws + lay.fwd;
    float* fwd_len = ws + lay.fwd_len;
    const float* tangent = ws + lay.tangent;

    // Decoded features, frame by frame.
    for (std::uint32_t f = 0; f < F; ++f) {
        frame_local_head(a, tp, tl, f, fl);
        frame_joint_matrices(a, fl, *ch.rotations, G);
        fk::global_to_local(sk.parents, J, G, Lr);
        fk::forward_kinematics(sk.parents, sk.offsets, J, Lr, Gfk, pos + std::size_t{f} * J * 3);
        float* R = rots + 9 * std::size_t{f};
        if (ch.orientation) {
            float d6[6];
            for (int k = 0; k < 6; ++k) d6[k] = head_row(tp, tl, *ch.orientation, k, false)[f];
            rot::matrix_from_6d(d6, R);
        } else {
            rot::set_identity(R);
        }
        const float h = ch.height ? head_row(tp, tl, *ch.height, 0, false)[f] : 0.0f;
        fwd_len[f] = heading_forward(R, up, fwd + 3 * f);
        canonical_frame(R, pos + std::size_t{f} * J * 3, J, up, h, fwd + 3 * f, canon + std::size_t{f} * J * 3);
        cosv[f] = dot3(fwd + 3 * f, tangent + 3 * f);
    }

    // The two soft-DTW divergences D = sdtw(x, y) - (sdtw(x, x) + sdtw(y, y)) / 2, the reference's
    // sdtw(y, y) from prepare_renavigate; their gradients are scaled by the weights below.
    float* dcanon = ws + lay.dcanon;
    float* dcos = ws + lay.dcos;
    const float one = 1.0f, minus_half = -0.5f;
    float* none = nullptr;
    double d_pos = 0.0, d_ang = 0.0;
    if (o.position != 0.0f) {
        float* g = want_grad ? dcanon : nullptr;
        if (g) sdtw_zero(g, std::size_t{F} * J * 3);
        const float xy = sdtw_core(canon, F, ref.canonical_positions, ref.frames, 3 * J, o.gamma, ws + lay.sdtw, one, g, one, none);
        const float xx = sdtw_core(canon, F, canon, F, 3 * J, o.gamma, ws + lay.sdtw, minus_half, g, minus_half, g);
        d_pos = double(xy) - 0.5 * (double(xx) + ws[lay.self]);
    }
    if (o.angle != 0.0f) {
        float* g = want_grad ? dcos : nullptr;
        if (g) sdtw_zero(g, F);
        const float xy = sdtw_core(cosv, F, ref.cosines, ref.frames, 1u, o.gamma, ws + lay.sdtw, one, g, one, none);
        const float xx = sdtw_core(cosv, F, cosv, F, 1u, o.gamma, ws + lay.sdtw, minus_half, g, minus_half, g);
        d_ang = double(xy) - 0.5 * (double(xx) + ws[lay.self + 1]);
    }

    // The trajectory term: the decoded root path from the path's first point.
    const float dt = 1.0f / a.fps;
    float* trans = ws + bl.trans;
    float* gtr = ws + bl.dtrans;
    anchored_root_path(tp, tl, ch, F, up, dt, 0, path, trans);
    const double k_tr = o.trajectory / (2.0 * F);
    double e_tr = 0.0;
    for (std::uint32_t f = 0; f < F; ++f)
        for (std::uint32_t k = 0; k < 3; ++k) {
            gtr[3 * f + k] = 0.0f;
            if (k == up) continue;
            const float d = trans[3 * f + k] - path[3 * f + k];
            e_tr += std::fabs(d);
            gtr[3 * f + k] = static_cast<float>(k_tr) * sign_of(d);
        }
    energy = k_tr * e_tr + double(o.position) * d_pos + double(o.angle) * d_ang;
    if (!std::isfinite(energy)) return fail(r, status::non_finite_output).text("energy is not finite"), r;
    if (!want_grad) return r;

    if (o.trajectory != 0.0f) anchored_root_path_backward(tp, tl, ch, F, up, dt, 0, gtr);
    float* dG = ws + bl.dg;
    float* dL = ws + bl.dl;
    float* dGfk = ws + bl.dgfk;
    float* dP = ws + bl.dp;
    float* pscratch = ws + bl.pos;
    float u[3] = {0.0f, 0.0f, 0.0f};
    u[up] = 1.0f;
    for (std::uint32_t f = 0; f < F; ++f) {
        const float* R = rots + 9 * std::size_t{f};
        const float* P = pos + std::size_t{f} * J * 3;
        const float* fw = fwd + 3 * f;
        float rr[3], dR[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0}, gf[3];
        cross3(u, fw, rr);
        const float dc_ang = o.angle != 0.0f ? o.angle * dcos[f] : 0.0f;
        for (int k = 0; k < 3; ++k) gf[k] = dc_ang * tangent[3 * f + k];
        float dh = 0.0f;
        for (std::uint32_t j = 0; j < J; ++j) {
            float dc[3] = {0.0f, 0.0f, 0.0f};
            if (o.position != 0.0f)
                for (int k = 0; k < 3; ++k) dc[k] = o.position * dcanon[(std::size_t{f} * J + j) * 3 + k];
            float v[3], dv[3], vxu[3];
            rot::transform(R, P + 3 * j, v);
            for (int k = 0; k < 3; ++k) dv[k] = rr[k] * dc[0] + u[k] * dc[1] + fw[k] * dc[2];
            for (int k = 0; k < 3; ++k) dP[3 * j + k] = R[k] * dv[0] + R[3 + k] * dv[1] + R[6 + k] * dv[2];  // R^T dv
            for (int i = 0; i < 3; ++i)
                for (int k = 0; k < 3; ++k) dR[3 * i + k] += dv[i] * P[3 * j + k];
            cross3(v, u, vxu);  // r . v = fwd . (v x u)
            for (int k = 0; k < 3; ++k) gf[k] += dc[2] * v[k] + dc[0] * vxu[k];
            dh += dc[1];
        }
        if (fwd_len[f] > 0.0f) {
            const float along = dot3(gf, fw);
            float dw[3];
            for (int k = 0; k < 3; ++k) dw[k] = (gf[k] - along * fw[k]) / fwd_len[f];
            dw[up] = 0.0f;
            dR[2] += dw[0], dR[5] += dw[1], dR[8] += dw[2];
        }
        if (ch.orientation) {
            float d6[6], g6[6] = {0, 0, 0, 0, 0, 0};
            for (int k = 0; k < 6; ++k) d6[k] = head_row(tp, tl, *ch.orientation, k, false)[f];
            rot::matrix_from_6d_backward(d6, dR, g6);
            for (int k = 0; k < 6; ++k) head_row(tp, tl, *ch.orientation, k, true)[f] += g6[k];
        }
        if (ch.height) head_row(tp, tl, *ch.height, 0, true)[f] += dh;
        // The joint chain of this frame again (the forward pass kept only its positions).
        frame_local_head(a, tp, tl, f, fl);
        frame_joint_matrices(a, fl, *ch.rotations, G);
        fk::global_to_local(sk.parents, J, G, Lr);
        fk::forward_kinematics(sk.parents, sk.offsets, J, Lr, Gfk, pscratch);
        for (std::uint32_t k = 0; k < 9 * J; ++k) dGfk[k] = 0.0f, dG[k] = 0.0f;
        fk::forward_kinematics_backward(sk.parents, sk.offsets, J, Lr, Gfk, dP, dGfk, dL);
        fk::global_to_local_backward(sk.parents, J, G, dL, dG);
        for (std::uint32_t k = a.num_joint_copies; k-- > 0;) {
            float* dd = dG + 9 * a.joint_copies[k].dst;
            float* dsrc = dG + 9 * a.joint_copies[k].src;
            for (int i = 0; i < 9; ++i) dsrc[i] += dd[i], dd[i] = 0.0f;
        }
        if (a.root_transform)
            for (int i = 0; i < 9; ++i) dG[i] = 0.0f;
        const segment_info& rs = *ch.rotations;
        for (std::uint32_t j = 0; j < J; ++j) {
            float g6[6] = {0, 0, 0, 0, 0, 0};
            rot::matrix_from_6d_backward(fl + rs.first + 6 * j, dG + 9 * j, g6);
            for (int k = 0; k < 6; ++k) head_row(tp, tl, rs, 6 * j + k, true)[f] += g6[k];
        }
    }
    for (std::uint32_t k = 0; k < a.z_l_size; ++k) g_zl[k] = 0.0f;
    for (std::uint32_t k = 0; k < a.z_g_size; ++k) g_zg[k] = 0.0f;
    tape::backward(m, F, tp, g_zl, g_zg);
    return r;
}

inline float* renavigate_workspace(const model& m, std::uint32_t frames, std::uint32_t reference_frames,
                                   const renavigate_layout& lay, void* workspace, std::size_t bytes, result& r) noexcept;

}  // namespace detail

inline result renavigate_features(const model& m, const motion_view& motion, float* canonical_positions,
                                  float* cosines) noexcept {
    result r;
    if (!m.valid()) return detail::fail(r, status::invalid_model).text("model was not created successfully"), r;
    if (!m.has_skeleton()) return detail::fail(r, status::bad_argument).text("the model has no skeleton"), r;
    const std::uint32_t J = m.arch().num_joints, F = motion.frames, up = m.skeleton().up_axis;
    if (motion.joints != J)
        return detail::fail(r, status::bad_argument).text("reference has ").num(motion.joints).text(" joints, the model ").num(J), r;
    if (F == 0) return detail::fail(r, status::bad_argument).text("the reference has no frame"), r;
    if (!motion.root_orientation || !motion.root_translation || !motion.positions || !canonical_positions || !cosines)
        return detail::fail(r, status::null_argument)
                   .text("reference root orientation, root translation, positions and the outputs are required"),
               r;
    if (!layers::all_finite(motion.root_orientation, std::size_t{F} * 9) ||
        !layers::all_finite(motion.root_translation, std::size_t{F} * 3) ||
        !detail::sdtw_all_finite(motion.positions, std::size_t{F} * J * 3))
        return detail::fail(r, status::non_finite_input).text("the reference contains NaN or infinity"), r;
    for (std::uint32_t f = 0; f < F; ++f) {
        const float* R = motion.root_orientation + std::size_t{f} * 9;
        const float* tr = motion.root_translation;
        const std::uint32_t a = f > 0 ? f - 1 : f, b = f + 1 < F ? f + 1 : f;
        float d[3], t[3], fw[3];
        for (int k = 0; k < 3; ++k) d[k] = tr[3 * b + k] - tr[3 * a + k];
        d[up] = 0.0f;
        const float len = std::sqrt(detail::dot3(d, d));
        for (int k = 0; k < 3; ++k) t[k] = len > 1e-9f ? d[k] / len : 0.0f;
        detail::heading_forward(R, up, fw);
        detail::canonical_frame(R, motion.positions + std::size_t{f} * J * 3, J, up, tr[3 * f + up], fw,
                                canonical_positions + std::size_t{f} * J * 3);
        cosines[f] = detail::dot3(fw, t);
    }
    return r;
}

inline std::size_t renavigate_workspace_size_bytes(const model& m, std::uint32_t frames, std::uint32_t reference_frames) noexcept {
    result r;
    detail::solver_channels ch;
    if (!detail::check_solver_model(m, frames, r, ch) || !ch.rotations || reference_frames == 0) return 0;
    if (soft_dtw_divergence_workspace_count(frames, reference_frames) == 0) return 0;
    return detail::renavigate_layout(m.arch(), frames, reference_frames).total * sizeof(float) + cache_line_bytes;
}

namespace detail {
inline float* renavigate_workspace(const model& m, std::uint32_t frames, std::uint32_t reference_frames,
                                   const renavigate_layout& lay, void* workspace, std::size_t bytes, result& r) noexcept {
    float* ws = solver_base(workspace, bytes, lay.total);
    if (!ws)
        fail(r, workspace ? status::buffer_too_small : status::null_argument)
            .text("re-navigating workspace needs ")
            .num(renavigate_workspace_size_bytes(m, frames, reference_frames))
            .text(" bytes");
    return ws;
}
}  // namespace detail

inline result renavigate_energy(const model& m, const float* path, std::uint32_t frames, const renavigate_reference& reference,
                                const renavigate_options& opt, const float* z_l, const float* z_g, void* workspace,
                                std::size_t workspace_bytes, float& energy, float* grad_z_l, float* grad_z_g) noexcept {
    result r;
    detail::solver_channels ch;
    if (!detail::check_renavigate(m, frames, reference, opt, r, ch)) return r;
    const architecture& a = m.arch();
    if ((a.z_l_size && !z_l) || (a.z_g_size && !z_g)) return detail::fail(r, status::null_argument).text("latent pointer is null"), r;
    const bool want_grad = grad_z_l != nullptr || grad_z_g != nullptr;
    if (want_grad && ((a.z_l_size && !grad_z_l) || (a.z_g_size && !grad_z_g)))
        return detail::fail(r, status::null_argument).text("pass both gradient pointers or neither"), r;
    const detail::renavigate_layout lay(a, frames, reference.frames);
    float* ws = detail::renavigate_workspace(m, frames, reference.frames, lay, workspace, workspace_bytes, r);
    if (!ws || !detail::prepare_renavigate(m, path, frames, reference, opt, lay, ws, r)) return r;
    double e = 0.0;
    r = detail::renavigate_evaluate(m, path, frames, reference, opt, ch, lay, ws, z_l, z_g, want_grad, e, grad_z_l, grad_z_g);
    energy = static_cast<float>(e);
    return r;
}

inline result renavigate(const model& m, const float* path, std::uint32_t frames, const renavigate_reference& reference,
                         const renavigate_options& opt, float* z_l, float* z_g, void* workspace,
                         std::size_t workspace_bytes, solver_report& report) noexcept {
    result r;
    report = solver_report{};
    report.reason = stop_reason::error;
    detail::solver_channels ch;
    if (!detail::check_renavigate(m, frames, reference, opt, r, ch)) return r;
    const architecture& a = m.arch();
    if ((a.z_l_size && !z_l) || (a.z_g_size && !z_g)) return detail::fail(r, status::null_argument).text("latent pointer is null"), r;
    detail::adam_settings as;
    as.max_iterations = opt.max_iterations, as.lr_step = opt.lr_step, as.learning_rate = opt.learning_rate;
    as.lr_gamma = opt.lr_gamma, as.beta1 = opt.beta1, as.beta2 = opt.beta2, as.eps = opt.adam_eps;
    as.energy_log = opt.energy_log, as.energy_log_capacity = opt.energy_log_capacity;
    if (!detail::check_adam(as, r)) return r;
    const detail::renavigate_layout lay(a, frames, reference.frames);
    float* ws = detail::renavigate_workspace(m, frames, reference.frames, lay, workspace, workspace_bytes, r);
    if (!ws || !detail::prepare_renavigate(m, path, frames, reference, opt, lay, ws, r)) return r;

    const std::uint32_t Zl = a.z_l_size;
    return detail::adam_minimise(as, lay.base, ws, Zl, a.z_g_size, z_l, z_g, report,
                                 [&](const float* zz, float* gg, double& e) noexcept {
                                     return detail::renavigate_evaluate(m, path, frames, reference, opt, ch, lay, ws, zz, zz + Zl,
                                                                        true, e, gg, gg + Zl);
                                 });
}

}  // namespace nemf
