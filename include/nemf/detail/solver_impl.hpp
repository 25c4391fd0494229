// nemf: the implementation of include/nemf/solver.hpp (the solver's workspace layout, target
// preparation, the energy and its reverse-mode gradient, Adam, decode_window); included at its end.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>

#include "nemf/blob.hpp"
#include "nemf/error.hpp"
#include "nemf/field.hpp"
#include "nemf/field_backward.hpp"
#include "nemf/inbetween.hpp"
#include "nemf/memory.hpp"
#include "nemf/rotations.hpp"
#include "nemf/skeleton.hpp"
#include "nemf/solver.hpp"

namespace nemf {

namespace detail {
// Float offsets of the solver workspace parts (after aligning the base to 64 bytes).
struct solver_layout {
    std::size_t binding = 0, tape = 0, times = 0, target_g = 0, target_p = 0, frame_local = 0, frame_global = 0;
    std::size_t g = 0, l = 0, gfk = 0, pos = 0, dg = 0, dl = 0, dgfk = 0, dp = 0, trans = 0, dtrans = 0;
    std::size_t z = 0, grad = 0, adam_m = 0, adam_v = 0, best = 0, total = 0;
    solver_layout(const architecture& a, std::uint32_t frames) noexcept {
        const std::size_t J = a.num_joints, F = frames, Z = std::size_t{a.z_l_size} + a.z_g_size;
        std::size_t o = 0;
        auto take = [&o](std::size_t& at, std::size_t n) { at = o, o += round_floats(n); };
        take(binding, std::size_t{a.num_layers} * a.hidden);
        take(tape, tape::tape_floats(a, frames));
        take(times, F);
        take(target_g, F * J * 9);
        take(target_p, F * J * 3);
        take(frame_local, a.local_out);
        take(frame_global, a.global_out);
        take(g, J * 9);
        take(l, J * 9);
        take(gfk, J * 9);
        take(pos, J * 3);
        take(dg, J * 9);
        take(dl, J * 9);
        take(dgfk, J * 9);
        take(dp, J * 3);
        take(trans, F * 3);
        take(dtrans, F * 3);
        take(z, Z);
        take(grad, Z);
        take(adam_m, Z);
        take(adam_v, Z);
        take(best, Z);
        total = o;
    }
};

// The model's channels the solver reads (null when the model lacks them).
struct solver_channels {
    const segment_info* rotations = nullptr;
    const segment_info* orientation = nullptr;
    const segment_info* velocity = nullptr;
    const segment_info* height = nullptr;
};

inline bool check_solver_model(const model& m, std::uint32_t frames, result& r, solver_channels& ch) noexcept {
    if (!m.valid()) return fail(r, status::invalid_model).text("model was not created successfully"), false;
    const architecture& a = m.arch();
    if (!m.has_skeleton()) return fail(r, status::bad_argument).text("the model has no skeleton"), false;
    if (!a.has_global_head()) return fail(r, status::bad_argument).text("the model has no global head"), false;
    if (a.z_l_size + a.z_g_size == 0) return fail(r, status::bad_argument).text("the model has no latents to optimise"), false;
    if (frames == 0 || frames > a.clip_length)
        return fail(r, status::bad_argument).text("window of ").num(frames).text(" frames; the model takes 1 to ").num(a.clip_length), false;
    ch.rotations = a.find_segment(channel_meaning::joint_rotations_6d);
    ch.orientation = a.find_segment(channel_meaning::root_orientation_6d);
    ch.velocity = a.find_segment(channel_meaning::root_velocity);
    ch.height = a.find_segment(channel_meaning::root_height);
    return true;
}

inline float* solver_base(void* workspace, std::size_t bytes, std::size_t floats) noexcept {
    return align_workspace(workspace, bytes, floats);
}

// Head row `channel` of the segment's head in the tape (values or gradients), lanes floats per row.
inline float* head_row(float* tp, const tape::tape_layout& tl, const segment_info& s, std::uint32_t channel, bool grad) noexcept {
    const std::size_t base = s.head == head_id::global ? (grad ? tl.d_global : tl.global) : (grad ? tl.d_local : tl.local);
    return tp + base + (std::size_t{s.first} + channel) * tl.lanes;
}

inline float sign_of(float d) noexcept { return d > 0.0f ? 1.0f : (d < 0.0f ? -1.0f : 0.0f); }

// Joint matrices of one frame from the local head column: 6D -> matrix, root := I, joint copies.
inline void frame_joint_matrices(const architecture& a, const float* frame_local, const segment_info& rs, float* g) noexcept {
    for (std::uint32_t j = 0; j < a.num_joints; ++j) rot::matrix_from_6d(frame_local + rs.first + 6 * j, g + 9 * j);
    if (a.root_transform) rot::set_identity(g);
    for (std::uint32_t k = 0; k < a.num_joint_copies; ++k)
        rot::copy(g + 9 * a.joint_copies[k].src, g + 9 * a.joint_copies[k].dst);
}

// Frame f's local head (local_out floats) out of the tape's feature-major rows.
inline void frame_local_head(const architecture& a, const float* tp, const tape::tape_layout& tl, std::uint32_t f,
                             float* out) noexcept {
    for (std::uint32_t c = 0; c < a.local_out; ++c) out[c] = tp[tl.local + c * tl.lanes + f];
}

// The decoded root path of frames 0 .. F-1 (the energy's and decode_window's, one definition):
// horizontal = anchor + dt (S[f] - S[anchor_frame]) with S[f] = sum_{k<f} velocity[k] (forward Euler,
// as integrate_root_trajectory), the up axis = the decoded height. A missing velocity or height
// channel counts as zero velocity / the anchor's coordinate.
inline void anchored_root_path(float* tp, const tape::tape_layout& tl, const solver_channels& ch, std::uint32_t F,
                               std::uint32_t up, float dt, std::uint32_t anchor_frame, const float* anchor,
                               float* trans) noexcept {
    double S[3] = {0, 0, 0}, S0[3] = {0, 0, 0};
    for (std::uint32_t f = 0; f < F; ++f) {
        if (f == anchor_frame)
            for (int k = 0; k < 3; ++k) S0[k] = S[k];
        for (std::uint32_t k = 0; k < 3; ++k) {
            trans[3 * f + k] = static_cast<float>(S[k]);  // the cumulative sum for now
            if (ch.velocity) S[k] += head_row(tp, tl, *ch.velocity, k, false)[f];
        }
    }
    for (std::uint32_t f = 0; f < F; ++f)
        for (std::uint32_t k = 0; k < 3; ++k)
            trans[3 * f + k] = (k == up && ch.height) ? head_row(tp, tl, *ch.height, 0, false)[f]
                                                      : anchor[k] + dt * static_cast<float>(trans[3 * f + k] - S0[k]);
}

// Reverse mode of anchored_root_path: adds to the velocity and height rows of the tape's head
// gradients, given dE/dtrans (F x 3). A missing channel receives nothing.
inline void anchored_root_path_backward(float* tp, const tape::tape_layout& tl, const solver_channels& ch, std::uint32_t F,
                                        std::uint32_t up, float dt, std::uint32_t anchor_frame, const float* gtr) noexcept {
    for (std::uint32_t k = 0; k < 3; ++k) {
        if (k == up) {
            if (!ch.height) continue;
            float* dh = head_row(tp, tl, *ch.height, 0, true);
            for (std::uint32_t f = 0; f < F; ++f) dh[f] += gtr[3 * f + k];
            continue;
        }
        if (!ch.velocity) continue;
        double total = 0.0, suffix = 0.0;
        for (std::uint32_t f = 0; f < F; ++f) total += gtr[3 * f + k];
        float* dv = head_row(tp, tl, *ch.velocity, k, true);
        for (std::uint32_t f = F; f-- > 0;) {
            dv[f] += dt * static_cast<float>(suffix - (f < anchor_frame ? total : 0.0));
            suffix += gtr[3 * f + k];
        }
    }
}

// One Adam step (PyTorch's form, the learning rate after StepLR): z -= lr / bc1 * m / (sqrt(v) / sqrt(bc2) + eps),
// with bc1 = 1 - beta1^(it+1), bc2 = 1 - beta2^(it+1); pow1 and pow2 carry beta1^it and beta2^it between steps.
inline void adam_step(std::uint32_t it, float learning_rate, std::uint32_t lr_step, float lr_gamma, float beta1, float beta2,
                      float eps, std::uint32_t Z, const float* g, float* am, float* av, float* z, double& pow1,
                      double& pow2) noexcept {
    std::uint32_t decays = it / lr_step;
    double lr = learning_rate;
    while (decays-- > 0) lr *= lr_gamma;
    pow1 *= beta1;
    pow2 *= beta2;
    const float step = static_cast<float>(lr / (1.0 - pow1));
    const float sq_bc2 = static_cast<float>(std::sqrt(1.0 - pow2));
    for (std::uint32_t k = 0; k < Z; ++k) {
        am[k] = beta1 * am[k] + (1.0f - beta1) * g[k];
        av[k] = beta2 * av[k] + (1.0f - beta2) * g[k] * g[k];
        z[k] -= step * am[k] / (std::sqrt(av[k]) / sq_bc2 + eps);
    }
}

// Adam's settings as the solver and re-navigating take them (solver_options, renavigate_options).
struct adam_settings {
    std::uint32_t max_iterations = 0, lr_step = 1;
    float learning_rate = 0.1f, lr_gamma = 1.0f, beta1 = 0.9f, beta2 = 0.999f, eps = 1e-8f;
    std::uint64_t time_budget_us = 0;
    std::uint64_t (*clock_us)(void* user) = nullptr;
    void* clock_user = nullptr;
    std::uint32_t patience = 0;
    float min_relative_improvement = 0.0f;
    float* energy_log = nullptr;
    std::uint32_t energy_log_capacity = 0;
};

// Refuses a learning rate, schedule or Adam parameter out of range (before any workspace is touched).
inline bool check_adam(const adam_settings& s, result& r) noexcept {
    if (!(s.learning_rate > 0.0f) || !std::isfinite(s.learning_rate) || !(s.lr_gamma > 0.0f) || s.lr_step == 0 ||
        !(s.beta1 >= 0.0f && s.beta1 < 1.0f) || !(s.beta2 >= 0.0f && s.beta2 < 1.0f) || !(s.eps > 0.0f)) {
        fail(r, status::bad_argument).text("learning rate, schedule or Adam parameters out of range");
        return false;
    }
    return true;
}

// Adam on (z_l, z_g) (in: the start, out: the best point seen, also when the budget runs out or a later
// evaluation fails), in the solver layout's z, grad, adam_m, adam_v and best parts of ws. eval(z, g, e)
// returns a result and writes the energy e and its gradient g at z (z_l then z_g, Zl + Zg floats each).
// The stop rules are solver_options' (solver.hpp).
template <class Eval>
result adam_minimise(const adam_settings& s, const solver_layout& lay, float* ws, std::uint32_t Zl, std::uint32_t Zg,
                     float* z_l, float* z_g, solver_report& report, Eval&& eval) noexcept {
    result r;
    const std::uint32_t Z = Zl + Zg;
    float* z = ws + lay.z;
    float* g = ws + lay.grad;
    float* am = ws + lay.adam_m;
    float* av = ws + lay.adam_v;
    float* best = ws + lay.best;
    for (std::uint32_t k = 0; k < Zl; ++k) z[k] = z_l[k];
    for (std::uint32_t k = 0; k < Zg; ++k) z[Zl + k] = z_g[k];
    for (std::uint32_t k = 0; k < Z; ++k) am[k] = av[k] = 0.0f, best[k] = z[k];
    const std::uint64_t start = s.clock_us ? s.clock_us(s.clock_user) : 0;
    double best_e = 0.0, ref_e = 0.0, pow1 = 1.0, pow2 = 1.0;
    std::uint32_t last_gain = 0, it = 0;
    for (;; ++it) {
        double e = 0.0;
        result er = eval(static_cast<const float*>(z), g, e);
        if (!er) {
            if (it == 0) return er;
            r = er;  // keep the best point found before the failure
            report.reason = stop_reason::error;
            break;
        }
        if (s.energy_log && it < s.energy_log_capacity) s.energy_log[it] = static_cast<float>(e);
        if (it == 0) {
            report.initial_energy = static_cast<float>(e);
            best_e = ref_e = e;
        } else if (e < best_e) {
            best_e = e;
            report.best_iteration = it;
            for (std::uint32_t k = 0; k < Z; ++k) best[k] = z[k];
        }
        if (e < ref_e * (1.0 - double(s.min_relative_improvement))) ref_e = e, last_gain = it;
        if (it >= s.max_iterations) {
            report.reason = stop_reason::iterations;
            break;
        }
        if (s.clock_us && s.time_budget_us > 0 && s.clock_us(s.clock_user) - start >= s.time_budget_us) {
            report.reason = stop_reason::time_budget;
            break;
        }
        if (s.patience > 0 && it - last_gain >= s.patience) {
            report.reason = stop_reason::converged;
            break;
        }
        adam_step(it, s.learning_rate, s.lr_step, s.lr_gamma, s.beta1, s.beta2, s.eps, Z, g, am, av, z, pow1, pow2);
    }
    report.iterations = it;
    report.best_energy = static_cast<float>(best_e);
    for (std::uint32_t k = 0; k < Zl; ++k) z_l[k] = best[k];
    for (std::uint32_t k = 0; k < Zg; ++k) z_g[k] = best[Zl + k];
    return r;
}

// Checks the target and the mask, and prepares the target's root-frame global rotations and
// positions in the workspace. Returns the number of observed frames (0 on error, r set).
inline std::uint32_t prepare_target(const model& m, const motion_view& tg, const std::uint8_t* observed, const solver_layout& lay,
                                    float* ws, std::uint32_t& first_observed, result& r) noexcept {
    const architecture& a = m.arch();
    const std::uint32_t J = a.num_joints;
    if (tg.joints != J) return fail(r, status::bad_argument).text("target has ").num(tg.joints).text(" joints, the model ").num(J), 0u;
    if (!tg.local_rotations || !tg.root_orientation || !tg.root_translation || !observed)
        return fail(r, status::null_argument).text("target rotations, orientation, translation and the mask are required"), 0u;
    const skeleton_view& sk = m.skeleton();
    std::uint32_t n = 0;
    first_observed = 0;
    float* times = ws + lay.times;
    for (std::uint32_t f = 0; f < tg.frames; ++f) {
        times[f] = frame_to_t(m, f);
        if (!observed[f]) continue;
        if (n == 0) first_observed = f;
        ++n;
        const float* lr = tg.local_rotations + std::size_t{f} * J * 9;
        if (!layers::all_finite(lr, 9 * J) || !layers::all_finite(tg.root_orientation + std::size_t{f} * 9, 9) ||
            !layers::all_finite(tg.root_translation + std::size_t{f} * 3, 3) ||
            (tg.positions && !layers::all_finite(tg.positions + std::size_t{f} * J * 3, 3 * J)))
            return fail(r, status::non_finite_input).text("target frame ").num(f).text(" contains NaN or infinity"), 0u;
        float* G = ws + lay.target_g + std::size_t{f} * J * 9;
        float* P = ws + lay.target_p + std::size_t{f} * J * 3;
        rot::set_identity(G);  // root-frame: the root's rotation is factored out (joint 0 = identity)
        P[0] = P[1] = P[2] = 0.0f;
        float step[3];
        for (std::uint32_t j = 1; j < J; ++j) {
            const std::size_t p = static_cast<std::size_t>(sk.parents[j]);
            rot::multiply(G + 9 * p, lr + 9 * j, G + 9 * j);
            rot::transform(G + 9 * p, sk.offsets + 3 * j, step);
            for (int k = 0; k < 3; ++k) P[3 * j + k] = P[3 * p + k] + step[k];
        }
        if (tg.positions)
            for (std::uint32_t k = 0; k < 3 * J; ++k) P[k] = tg.positions[std::size_t{f} * J * 3 + k];
    }
    if (n == 0) return fail(r, status::bad_argument).text("no observed frame"), 0u;
    return n;
}

// Energy (and gradient) at z. Target prepared by prepare_target.
inline result evaluate_energy(const model& m, const motion_view& tg, const std::uint8_t* observed, std::uint32_t n_obs,
                              std::uint32_t f0, const energy_weights& w, const solver_channels& ch, const solver_layout& lay,
                              float* ws, const float* z_l, const float* z_g, bool want_grad, double& energy, float* g_zl,
                              float* g_zg) noexcept {
    result r;
    const architecture& a = m.arch();
    const std::uint32_t J = a.num_joints, F = tg.frames;
    latent_binding b;
    r = bind(m, z_l, a.z_l_size, z_g, a.z_g_size, ws + lay.binding, lay.tape * sizeof(float), b);
    if (!r) return r;
    float* tp = ws + lay.tape;
    const status s = tape::forward(m, b, ws + lay.times, F, tp);
    if (s != status::ok) return fail(r, s).text("the decoder produced NaN or infinity"), r;
    const tape::tape_layout tl(a, F);
    if (want_grad) tape::clear_head_gradients(a, F, tp);
    const skeleton_view& sk = m.skeleton();
    const double k_rot = w.rotation / (double(n_obs) * J), k_pos = w.position / (double(n_obs) * J * 3.0);
    const double k_or = w.orientation / double(n_obs), k_tr = w.translation / (double(n_obs) * 3.0);
    double e_rot = 0.0, e_pos = 0.0, e_or = 0.0, e_tr = 0.0;
    float* fl = ws + lay.frame_local;
    float* G = ws + lay.g;
    float* Lr = ws + lay.l;
    float* Gfk = ws + lay.gfk;
    float* pos = ws + lay.pos;
    float* dG = ws + lay.dg;
    float* dL = ws + lay.dl;
    float* dGfk = ws + lay.dgfk;
    float* dP = ws + lay.dp;
    const segment_info& rs = *ch.rotations;
    for (std::uint32_t f = 0; f < F; ++f) {
        if (!observed[f]) continue;
        frame_local_head(a, tp, tl, f, fl);
        frame_joint_matrices(a, fl, rs, G);
        const float* TG = ws + lay.target_g + std::size_t{f} * J * 9;
        const float* TP = ws + lay.target_p + std::size_t{f} * J * 3;
        for (std::uint32_t k = 0; k < 9 * J; ++k) dG[k] = 0.0f;
        if (w.rotation != 0.0f)
            for (std::uint32_t j = 0; j < J; ++j)
                e_rot += rot::geodesic_loss(G + 9 * j, TG + 9 * j, static_cast<float>(k_rot), want_grad ? dG + 9 * j : nullptr);
        if (w.position != 0.0f) {
            fk::global_to_local(sk.parents, J, G, Lr);
            fk::forward_kinematics(sk.parents, sk.offsets, J, Lr, Gfk, pos);
            for (std::uint32_t k = 0; k < 3 * J; ++k) {
                const float d = pos[k] - TP[k];
                e_pos += std::fabs(d);
                dP[k] = static_cast<float>(k_pos) * sign_of(d);
            }
            if (want_grad) {
                for (std::uint32_t k = 0; k < 9 * J; ++k) dGfk[k] = 0.0f;
                fk::forward_kinematics_backward(sk.parents, sk.offsets, J, Lr, Gfk, dP, dGfk, dL);
                fk::global_to_local_backward(sk.parents, J, G, dL, dG);
            }
        }
        if (want_grad) {
            for (std::uint32_t k = a.num_joint_copies; k-- > 0;) {
                float* dd = dG + 9 * a.joint_copies[k].dst;
                float* ds = dG + 9 * a.joint_copies[k].src;
                for (int i = 0; i < 9; ++i) ds[i] += dd[i], dd[i] = 0.0f;
            }
            if (a.root_transform)
                for (int i = 0; i < 9; ++i) dG[i] = 0.0f;
            for (std::uint32_t j = 0; j < J; ++j) {
                float g6[6] = {0, 0, 0, 0, 0, 0};
                rot::matrix_from_6d_backward(fl + rs.first + 6 * j, dG + 9 * j, g6);
                for (int k = 0; k < 6; ++k) head_row(tp, tl, rs, 6 * j + k, true)[f] += g6[k];
            }
        }
        if (w.orientation != 0.0f) {
            float d6[6], R[9], dR[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
            for (int k = 0; k < 6; ++k) d6[k] = head_row(tp, tl, *ch.orientation, k, false)[f];
            rot::matrix_from_6d(d6, R);
            e_or += rot::geodesic_loss(R, tg.root_orientation + std::size_t{f} * 9, static_cast<float>(k_or),
                                       want_grad ? dR : nullptr);
            if (want_grad) {
                float g6[6] = {0, 0, 0, 0, 0, 0};
                rot::matrix_from_6d_backward(d6, dR, g6);
                for (int k = 0; k < 6; ++k) head_row(tp, tl, *ch.orientation, k, true)[f] += g6[k];
            }
        }
    }
    if (w.translation != 0.0f) {
        // The decoded root path anchored at the target's first observed frame (check_weights ensures
        // the velocity and height channels exist).
        const std::uint32_t up = sk.up_axis;
        const float dt = 1.0f / a.fps;
        float* trans = ws + lay.trans;
        float* gtr = ws + lay.dtrans;
        anchored_root_path(tp, tl, ch, F, up, dt, f0, tg.root_translation + std::size_t{f0} * 3, trans);
        for (std::uint32_t f = 0; f < F; ++f)
            for (std::uint32_t k = 0; k < 3; ++k) {
                gtr[3 * f + k] = 0.0f;
                if (!observed[f]) continue;
                const float d = trans[3 * f + k] - tg.root_translation[std::size_t{f} * 3 + k];
                e_tr += std::fabs(d);
                gtr[3 * f + k] = static_cast<float>(k_tr) * sign_of(d);
            }
        if (want_grad) anchored_root_path_backward(tp, tl, ch, F, up, dt, f0, gtr);
    }
    double e_prior = 0.0;
    const std::uint32_t Z = a.z_l_size + a.z_g_size;
    if (w.prior != 0.0f) {
        for (std::uint32_t k = 0; k < a.z_l_size; ++k) e_prior += double(z_l[k]) * z_l[k];
        for (std::uint32_t k = 0; k < a.z_g_size; ++k) e_prior += double(z_g[k]) * z_g[k];
        e_prior *= 0.5 * w.prior / Z;
    }
    energy = k_rot * e_rot + k_pos * e_pos + k_or * e_or + k_tr * e_tr + e_prior;
    if (want_grad) {
        for (std::uint32_t k = 0; k < a.z_l_size; ++k) g_zl[k] = 0.0f;
        for (std::uint32_t k = 0; k < a.z_g_size; ++k) g_zg[k] = 0.0f;
        tape::backward(m, F, tp, g_zl, g_zg);
        if (w.prior != 0.0f) {
            const float kp = w.prior / static_cast<float>(Z);
            for (std::uint32_t k = 0; k < a.z_l_size; ++k) g_zl[k] += kp * z_l[k];
            for (std::uint32_t k = 0; k < a.z_g_size; ++k) g_zg[k] += kp * z_g[k];
        }
    }
    if (!std::isfinite(energy)) return fail(r, status::non_finite_output).text("energy is not finite"), r;
    return r;
}

inline bool check_weights(const energy_weights& w, const solver_channels& ch, result& r) noexcept {
    const float ws[5] = {w.rotation, w.position, w.orientation, w.translation, w.prior};
    for (float x : ws)
        if (!(x >= 0.0f) || !std::isfinite(x)) return fail(r, status::bad_argument).text("energy weights must be finite and >= 0"), false;
    if (!ch.rotations) return fail(r, status::bad_argument).text("the model has no joint rotation channels"), false;
    if (w.orientation != 0.0f && !ch.orientation)
        return fail(r, status::bad_argument).text("orientation weight > 0 but the model predicts no root orientation"), false;
    if (w.translation != 0.0f && (!ch.velocity || !ch.height))
        return fail(r, status::bad_argument).text("translation weight > 0 but the model predicts no root velocity and height"), false;
    return true;
}
}  // namespace detail

inline std::size_t solver_workspace_size_bytes(const model& m, std::uint32_t frames) noexcept {
    result r;
    detail::solver_channels ch;
    if (!detail::check_solver_model(m, frames, r, ch)) return 0;
    return detail::solver_layout(m.arch(), frames).total * sizeof(float) + cache_line_bytes;
}

namespace detail {
// The aligned workspace base, or null with r saying how many bytes are needed.
inline float* solver_workspace(const model& m, std::uint32_t frames, const solver_layout& lay, void* workspace,
                               std::size_t bytes, const char* what, result& r) noexcept {
    float* ws = solver_base(workspace, bytes, lay.total);
    if (!ws)
        fail(r, workspace ? status::buffer_too_small : status::null_argument)
            .text(what).text(" workspace needs ").num(solver_workspace_size_bytes(m, frames)).text(" bytes");
    return ws;
}
}  // namespace detail

inline result latent_energy(const model& m, const motion_view& target, const std::uint8_t* observed,
                            const energy_weights& weights, const float* z_l, const float* z_g, void* workspace,
                            std::size_t workspace_bytes, float& energy, float* grad_z_l, float* grad_z_g) noexcept {
    result r;
    detail::solver_channels ch;
    if (!detail::check_solver_model(m, target.frames, r, ch) || !detail::check_weights(weights, ch, r)) return r;
    const architecture& a = m.arch();
    if ((a.z_l_size && !z_l) || (a.z_g_size && !z_g)) return detail::fail(r, status::null_argument).text("latent pointer is null"), r;
    const bool want_grad = grad_z_l != nullptr || grad_z_g != nullptr;
    if (want_grad && ((a.z_l_size && !grad_z_l) || (a.z_g_size && !grad_z_g)))
        return detail::fail(r, status::null_argument).text("pass both gradient pointers or neither"), r;
    const detail::solver_layout lay(a, target.frames);
    float* ws = detail::solver_workspace(m, target.frames, lay, workspace, workspace_bytes, "solver", r);
    if (!ws) return r;
    std::uint32_t f0 = 0;
    const std::uint32_t n = detail::prepare_target(m, target, observed, lay, ws, f0, r);
    if (n == 0) return r;
    double e = 0.0;
    r = detail::evaluate_energy(m, target, observed, n, f0, weights, ch, lay, ws, z_l, z_g, want_grad, e, grad_z_l, grad_z_g);
    energy = static_cast<float>(e);
    return r;
}

inline result solve_latents(const model& m, const motion_view& target, const std::uint8_t* observed,
                            const solver_options& opt, float* z_l, float* z_g, void* workspace,
                            std::size_t workspace_bytes, solver_report& report) noexcept {
    result r;
    report = solver_report{};
    report.reason = stop_reason::error;
    detail::solver_channels ch;
    if (!detail::check_solver_model(m, target.frames, r, ch) || !detail::check_weights(opt.weights, ch, r)) return r;
    const architecture& a = m.arch();
    if ((a.z_l_size && !z_l) || (a.z_g_size && !z_g)) return detail::fail(r, status::null_argument).text("latent pointer is null"), r;
    detail::adam_settings as;
    as.max_iterations = opt.max_iterations, as.lr_step = opt.lr_step, as.learning_rate = opt.learning_rate;
    as.lr_gamma = opt.lr_gamma, as.beta1 = opt.beta1, as.beta2 = opt.beta2, as.eps = opt.adam_eps;
    as.time_budget_us = opt.time_budget_us, as.clock_us = opt.clock_us, as.clock_user = opt.clock_user;
    as.patience = opt.patience, as.min_relative_improvement = opt.min_relative_improvement;
    as.energy_log = opt.energy_log, as.energy_log_capacity = opt.energy_log_capacity;
    if (!detail::check_adam(as, r)) return r;
    const detail::solver_layout lay(a, target.frames);
    float* ws = detail::solver_workspace(m, target.frames, lay, workspace, workspace_bytes, "solver", r);
    if (!ws) return r;
    std::uint32_t f0 = 0;
    const std::uint32_t n = detail::prepare_target(m, target, observed, lay, ws, f0, r);
    if (n == 0) return r;

    const std::uint32_t Zl = a.z_l_size;
    return detail::adam_minimise(as, lay, ws, Zl, a.z_g_size, z_l, z_g, report, [&](const float* zz, float* gg, double& e) noexcept {
        return detail::evaluate_energy(m, target, observed, n, f0, opt.weights, ch, lay, ws, zz, zz + Zl, true, e, gg, gg + Zl);
    });
}

inline std::size_t decode_window_size_bytes(const model& m, std::uint32_t frames) noexcept {
    return solver_workspace_size_bytes(m, frames);
}

inline result decode_window(const model& m, const float* z_l, const float* z_g, std::uint32_t anchor_frame,
                            const float anchor[3], void* workspace, std::size_t workspace_bytes, motion_span& out) noexcept {
    result r;
    detail::solver_channels ch;
    if (!detail::check_solver_model(m, out.frames, r, ch)) return r;
    const architecture& a = m.arch();
    const std::uint32_t J = a.num_joints, F = out.frames;
    if (out.joints != J) return detail::fail(r, status::bad_argument).text("output has ").num(out.joints).text(" joints, the model ").num(J), r;
    if (!out.local_rotations || !out.root_orientation || !out.root_translation || !anchor)
        return detail::fail(r, status::null_argument).text("output rotations, orientation, translation and the anchor are required"), r;
    if (anchor_frame >= F) return detail::fail(r, status::bad_argument).text("anchor frame outside the window"), r;
    if (!layers::all_finite(anchor, 3)) return detail::fail(r, status::non_finite_input).text("anchor is not finite"), r;
    if (!ch.rotations) return detail::fail(r, status::bad_argument).text("the model has no joint rotation channels"), r;
    const detail::solver_layout lay(a, F);
    float* ws = detail::solver_workspace(m, F, lay, workspace, workspace_bytes, "decode", r);
    if (!ws) return r;
    latent_binding b;
    r = bind(m, z_l, a.z_l_size, z_g, a.z_g_size, ws + lay.binding, lay.tape * sizeof(float), b);
    if (!r) return r;
    float* times = ws + lay.times;
    for (std::uint32_t f = 0; f < F; ++f) times[f] = frame_to_t(m, f);
    float* tp = ws + lay.tape;
    const status s = tape::forward(m, b, times, F, tp);
    if (s != status::ok) return detail::fail(r, s).text("the decoder produced NaN or infinity"), r;
    const tape::tape_layout tl(a, F);
    const skeleton_view& sk = m.skeleton();
    float* fl = ws + lay.frame_local;
    float* G = ws + lay.g;
    float* Gfk = ws + lay.gfk;
    for (std::uint32_t f = 0; f < F; ++f) {
        detail::frame_local_head(a, tp, tl, f, fl);
        detail::frame_joint_matrices(a, fl, *ch.rotations, G);
        float* lr = out.local_rotations + std::size_t{f} * J * 9;
        fk::global_to_local(sk.parents, J, G, lr);
        if (out.positions) fk::forward_kinematics(sk.parents, sk.offsets, J, lr, Gfk, out.positions + std::size_t{f} * J * 3);
        float* R = out.root_orientation + std::size_t{f} * 9;
        if (ch.orientation) {
            float d6[6];
            for (int k = 0; k < 6; ++k) d6[k] = detail::head_row(tp, tl, *ch.orientation, k, false)[f];
            rot::matrix_from_6d(d6, R);
        } else {
            rot::set_identity(R);
        }
    }
    detail::anchored_root_path(tp, tl, ch, F, sk.up_axis, 1.0f / a.fps, anchor_frame, anchor, out.root_translation);
    return r;
}

}  // namespace nemf
