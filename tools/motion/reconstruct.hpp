// nemf tools: clips of any length through a windowed model, and the BVH / metric
// side of `nemf reconstruct`. Tool code: it allocates, but never throws or does file I/O.
//
// Windows: the prepared clip (model fps, T frames) is split into W-frame windows (W = the encoders'
// input_frames, 128) starting at 0, stride, 2*stride, ... with the last one aligned to the clip end
// (start T - W). A clip shorter than W gets one window padded by repeating its last frame
// (`reconstruction::padded_frames` says how many). Each window is encoded (local + global, z = mu),
// bound and decoded at the requested output times that fall inside it, and overlapping windows are
// blended with normalised weights: a window's weight is sin^2(pi (u + 0.5) / W) at window frame u
// (a raised cosine, zero-slope near both window edges), held at 1 over the first half of the first
// window and the last half of the last window. Rotations (local joint rotations, root orientation)
// blend as w-first quaternions aligned in sign to the highest-weight window's, then normalised;
// positions, root velocity and height blend linearly. Root translation integrates the blended root
// velocity (nemf::integrate_root_trajectory, up axis y, dt = 1/F) from the input's first root position
// (horizontal); the height is the decoder's.
#pragma once

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "motion/bvh.hpp"
#include "motion/motion_prep.hpp"
#include "nemf/nemf.hpp"
#include "nemf/solver.hpp"

namespace nemf {
namespace motion {

// ---------------------------------------------------------------------------------------------
// Encoder input of one window (the authors' src/datasets/amass.py features, the layout the training tool uses): local
// per frame and joint [pos 3, velocity 3, global_xform 6, angular 3]; global per frame root_orient 6,
// then (global_channels 9) the root velocity in the heading frame: root_vel rotated about y by minus
// the yaw of the root's forward axis (body +z: world column 2 of R, R's rows 0, 1 from the rows-6D and
// row 2 their cross product; a forward axis within 1e-6 of vertical counts as yaw 0), as
// nemf_tools.train's heading_velocity. Computed in double from the double features, then stored as
// float. Frame index start + t is clamped to the clip (edge frames repeat when the window runs past it).
// The encoder input the tools feed comes from the library's float twin (nemf::encoder_features, through
// encode_window below); this double version stays for the cross-checks (tests/tools/test_motion_front.cpp).
inline prep_result window_features(const motion_features& f, long long start, std::uint32_t frames, std::uint32_t J,
                                   std::vector<float>& local, std::vector<float>& global,
                                   std::uint32_t global_channels = 6) {
    const feature_array* p = f.find("pos");
    const feature_array* v = f.find("velocity");
    const feature_array* gx = f.find("global_xform");
    const feature_array* an = f.find("angular");
    const feature_array* ro = f.find("root_orient");
    const feature_array* rv = f.find("root_vel");
    if (!p || !v || !gx || !an || !ro || !rv)
        return prep_fail("features lack pos/velocity/global_xform/angular/root_orient/root_vel");
    if (f.frames == 0) return prep_fail("no frames");
    if (p->per_frame() != std::size_t{J} * 3) return prep_fail("features have a different joint count than the model");
    if (global_channels != 6 && global_channels != 9) return prep_fail("the global encoder input must be 6 or 9 channels");
    local.assign(std::size_t{frames} * J * 15, 0.0f);
    global.assign(std::size_t{frames} * global_channels, 0.0f);
    for (std::uint32_t t = 0; t < frames; ++t) {
        long long fr = start + t;
        if (fr < 0) fr = 0;
        if (fr >= static_cast<long long>(f.frames)) fr = static_cast<long long>(f.frames) - 1;
        const std::size_t r = static_cast<std::size_t>(fr);
        for (std::uint32_t j = 0; j < J; ++j) {
            float* o = local.data() + (std::size_t{t} * J + j) * 15;
            for (int k = 0; k < 3; ++k) o[k] = float(p->data[(r * J + j) * 3 + k]);
            for (int k = 0; k < 3; ++k) o[3 + k] = float(v->data[(r * J + j) * 3 + k]);
            for (int k = 0; k < 6; ++k) o[6 + k] = float(gx->data[(r * J + j) * 6 + k]);
            for (int k = 0; k < 3; ++k) o[12 + k] = float(an->data[(r * J + j) * 3 + k]);
        }
        float* g = global.data() + std::size_t{t} * global_channels;
        const double* six = &ro->data[r * 6];
        for (int k = 0; k < 6; ++k) g[k] = float(six[k]);
        if (global_channels == 9) {
            const double fx = six[2], fz = six[0] * six[4] - six[1] * six[3];
            const double n = std::sqrt(fx * fx + fz * fz);
            const double c = n > 1e-6 ? fz / n : 1.0, s = n > 1e-6 ? fx / n : 0.0;
            const double* vel = &rv->data[r * 3];
            g[6] = float(c * vel[0] - s * vel[2]);
            g[7] = float(vel[1]);
            g[8] = float(s * vel[0] + c * vel[2]);
        }
    }
    return prep_result();
}

// The clip of features `f` as library poses (nemf::pose_view, include/nemf/motion.hpp): the local
// rotations of joints 1.. from `rotmat`, joint 0's from `root_orient` (rows-6D, row 2 = row 0 x row 1),
// root translations from `trans`, and the skeleton the features were computed on, recovered from frame
// 0's FK: offset_j = G_parent^T (pos_j - pos_parent), G from `global_xform` (the parents are the model's).
struct feature_poses {
    std::vector<glm::quat> rotations;
    std::vector<glm::vec3> translations;
    std::vector<float> offsets;
    pose_view view() const {
        pose_view v;
        v.frames = static_cast<std::uint32_t>(translations.size());
        v.joints = static_cast<std::uint32_t>(offsets.size() / 3);
        v.local_rotations = rotations.data();
        v.root_translations = translations.data();
        v.offsets = offsets.data();
        return v;
    }
};

inline prep_result poses_of_features(const model& m, const motion_features& f, feature_poses& out) {
    const feature_array* rm = f.find("rotmat");
    const feature_array* ro = f.find("root_orient");
    const feature_array* tr = f.find("trans");
    const feature_array* p = f.find("pos");
    const feature_array* gx = f.find("global_xform");
    if (!rm || !ro || !tr || !p || !gx) return prep_fail("features lack rotmat/root_orient/trans/pos/global_xform");
    if (!m.has_skeleton()) return prep_fail("the model has no skeleton");
    const std::size_t J = m.arch().num_joints, T = f.frames;
    if (T == 0) return prep_fail("no frames");
    if (T > 0xffffffffu) return prep_fail("too many frames");
    if (p->per_frame() != J * 3 || rm->per_frame() != J * 9) return prep_fail("features have a different joint count than the model");
    out.rotations.assign(T * J, glm::quat());
    out.translations.assign(T, glm::vec3(0.0f));
    out.offsets.assign(J * 3, 0.0f);
    double q[4], R[9];
    for (std::size_t t = 0; t < T; ++t) {
        const double* six = &ro->data[t * 6];
        for (int k = 0; k < 6; ++k) R[k] = six[k];
        R[6] = six[1] * six[5] - six[2] * six[4];
        R[7] = six[2] * six[3] - six[0] * six[5];
        R[8] = six[0] * six[4] - six[1] * six[3];
        for (std::size_t j = 0; j < J; ++j) {
            rot::quat_from_matrix(j == 0 ? R : &rm->data[(t * J + j) * 9], q);
            glm::quat& o = out.rotations[t * J + j];  // w-first members (no four-argument constructor)
            o.w = float(q[0]);
            o.x = float(q[1]);
            o.y = float(q[2]);
            o.z = float(q[3]);
        }
        out.translations[t] = glm::vec3(float(tr->data[t * 3]), float(tr->data[t * 3 + 1]), float(tr->data[t * 3 + 2]));
    }
    const std::int32_t* parents = m.skeleton().parents;
    for (std::size_t j = 1; j < J; ++j) {
        const std::size_t a = static_cast<std::size_t>(parents[j]);
        const double* g = &gx->data[a * 6];
        const double G[9] = {g[0], g[1], g[2], g[3], g[4], g[5], g[1] * g[5] - g[2] * g[4], g[2] * g[3] - g[0] * g[5],
                             g[0] * g[4] - g[1] * g[3]};
        double d[3];
        for (int k = 0; k < 3; ++k) d[k] = p->data[j * 3 + k] - p->data[a * 3 + k];
        for (int k = 0; k < 3; ++k) out.offsets[j * 3 + k] = float(G[k] * d[0] + G[3 + k] * d[1] + G[6 + k] * d[2]);
    }
    return prep_result();
}

// Encodes the window of `f` starting at frame `start` into z_l, z_g (z = mu) through the library's front
// end (nemf::encode_window, include/nemf/motion.hpp: float features from the poses of f on the skeleton f
// was computed on). A start past the clip's end encodes its last frame repeated, as window_features does.
// window_frames > 0: the window covers only frames start .. start + window_frames - 1 of f and repeats the
// last of them (nemf::encode_window's window_frames: f's features cut to those frames).
inline prep_result encode_window(const model& m, const motion_features& f, long long start, std::vector<float>& z_l,
                                 std::vector<float>& z_g, std::uint32_t window_frames = 0) {
    if (start < 0) return prep_fail("negative window start");
    feature_poses fp;
    prep_result pr = poses_of_features(m, f, fp);
    if (!pr) return pr;
    const std::size_t T = f.frames;
    const std::uint32_t s = static_cast<std::uint32_t>(static_cast<std::size_t>(start) < T ? static_cast<std::size_t>(start) : T - 1);
    std::vector<unsigned char> ws(encode_window_workspace_size_bytes(m));
    z_l.assign(m.encoder(encoder_id::local).output_size, 0.0f);
    z_g.assign(m.encoder(encoder_id::global).output_size, 0.0f);
    const result r =
        nemf::encode_window(m, fp.view(), s, z_l.data(), z_l.size(), z_g.data(), z_g.size(), ws.data(), ws.size(), window_frames);
    if (!r) return prep_fail(r.message);
    return prep_result();
}

// Window starts over a clip of T frames (see the top of the file; nemf::window_starts).
inline std::vector<long long> window_starts(std::size_t T, std::uint32_t W, std::uint32_t stride) {
    std::vector<std::uint32_t> s(nemf::window_count(T, W, stride));
    nemf::window_starts(T, W, stride, s.data(), s.size());
    return std::vector<long long>(s.begin(), s.end());
}

// Blend weight of window frame u (0 .. W) of window `index` of `count` (nemf::window_weight).
inline double window_weight(double u, std::uint32_t W, std::size_t index, std::size_t count) noexcept {
    return nemf::window_weight(u, W, index, count);
}

struct reconstruct_options {
    double fps = 0.0;         // output frame rate (0: the model's)
    std::uint32_t stride = 64;  // window stride in model frames
    bool blend = true;        // false: hard cuts at the middle of each overlap (for tests)
    std::uint32_t refine_iterations = 0;  // > 0: latent optimisation on all frames after encoding (the authors' src/application.py)
    // Also encode and decode the clip's left-right mirror image (mirror_prepared) and average each output
    // frame with that decode mirrored back (rotations as quaternions, positions, root velocity and height
    // linearly, the same window weights): two encodes and decodes per window, no optimisation. The errors
    // of the two are partly independent, so the average is closer to the input (models/README.md).
    bool mirror_average = false;
};

struct reconstruction {
    double fps = 0.0;
    std::size_t frames = 0;          // output frames, at i / fps seconds
    std::uint32_t joints = 0;
    std::vector<long long> window_starts;  // model frames
    std::uint32_t window_frames = 0;
    std::size_t padded_frames = 0;   // > 0: the clip was shorter than a window and padded by this many
    std::vector<double> local_rot;   // frames x J x 9: parent-relative rotations (joint 0 = identity)
    std::vector<double> root_rot;    // frames x 9: world root orientation
    std::vector<double> pos;         // frames x J x 3: root frame (root at 0, orientation removed), metres
    std::vector<double> trans;       // frames x 3: world root position, metres
    std::vector<double> root_vel;    // frames x 3 (m/s), blended decoder output
    std::vector<int> skeleton_parents;       // J: the model's skeleton, on which `pos` is the FK
    std::vector<double> skeleton_offsets;    // J x 3 metres (the blob's float offsets); the MPE truth uses it too
    std::vector<double> decode_ms_per_frame;  // one entry per window: decode_job time / frames decoded
    double decode_ms_total = 0.0;
    std::size_t frames_decoded = 0;
    // World joint positions (R_root pos + trans): frames x J x 3.
    void world_positions(std::vector<double>& out) const {
        out.assign(frames * joints * 3, 0.0);
        double v[3];
        for (std::size_t f = 0; f < frames; ++f)
            for (std::uint32_t j = 0; j < joints; ++j) {
                m3::apply(&root_rot[f * 9], &pos[(f * joints + j) * 3], v);
                for (int c = 0; c < 3; ++c) out[(f * joints + j) * 3 + c] = v[c] + trans[f * 3 + c];
            }
    }
};

namespace impl {
inline void quat_accumulate(double* acc, const double* q, double w) noexcept {
    const double d = acc[0] * q[0] + acc[1] * q[1] + acc[2] * q[2] + acc[3] * q[3];
    const double s = d < 0.0 ? -w : w;
    for (int k = 0; k < 4; ++k) acc[k] += s * q[k];
}
inline void quat_normalise_to_matrix(double* acc, double* m) noexcept {
    double n = std::sqrt(acc[0] * acc[0] + acc[1] * acc[1] + acc[2] * acc[2] + acc[3] * acc[3]);
    if (!(n > 0.0)) {
        m3::identity(m);
        return;
    }
    for (int k = 0; k < 4; ++k) acc[k] /= n;
    rot::matrix_from_quat(acc, m);
}
inline void mat3_to_rowmajor(const glm::mat3& g, double* m) noexcept {  // glm is column-major: g[c][r]
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) m[3 * r + c] = static_cast<double>(g[c][r]);
}
}  // namespace impl

// The whole clip `in` (prepared at the model's fps) through the model, decoded at opt.fps over the
// input's duration (`duration_s`: the time of the input's last frame after its first; output frames
// i = 0 .. floor(duration_s * fps + 1e-9)). Needs a model with both encoders, a skeleton and a global
// head with root orientation, root velocity and root height.
// The W frames of a prepared clip starting at `start` as a solver target (nemf::motion_view
// conventions: row-major float[9], joint 0's local rotation the identity, the root's world rotation in
// root_orientation, root-relative positions from the clip's own skeleton). Frames past the clip's end
// are not observed.
struct window_target {
    std::uint32_t frames = 0, joints = 0;
    std::vector<float> local, orient, trans, pos;
    std::vector<std::uint8_t> observed;
    motion_view view() const {
        motion_view v;
        v.frames = frames;
        v.joints = joints;
        v.local_rotations = local.data();
        v.root_orientation = orient.data();
        v.root_translation = trans.data();
        v.positions = pos.data();
        return v;
    }
};

inline prep_result make_window_target(const prepared_clip& in, long long start, std::uint32_t W, window_target& t) {
    const pose_sequence& s = in.poses;
    const feature_array* p = in.features.find("pos");
    const std::size_t J = s.joints();
    if (!p || p->per_frame() != J * 3) return prep_fail("features lack root-relative positions");
    if (start < 0 || s.frames == 0) return prep_fail("bad window start");
    t = window_target();
    t.frames = W;
    t.joints = static_cast<std::uint32_t>(J);
    t.local.assign(std::size_t{W} * J * 9, 0.0f);
    t.orient.assign(std::size_t{W} * 9, 0.0f);
    t.trans.assign(std::size_t{W} * 3, 0.0f);
    t.pos.assign(std::size_t{W} * J * 3, 0.0f);
    t.observed.assign(W, 0);
    for (std::uint32_t u = 0; u < W; ++u) {
        const std::size_t f = static_cast<std::size_t>(start) + u;
        if (f >= s.frames) {  // unobserved padding: identity rotations keep the buffers finite
            for (std::size_t j = 0; j < J; ++j)
                for (int c = 0; c < 9; c += 4) t.local[(std::size_t{u} * J + j) * 9 + c] = 1.0f;
            for (int c = 0; c < 9; c += 4) t.orient[std::size_t{u} * 9 + c] = 1.0f;
            continue;
        }
        t.observed[u] = 1;
        for (std::size_t j = 0; j < J; ++j)
            for (int c = 0; c < 9; ++c)
                t.local[(std::size_t{u} * J + j) * 9 + c] = j == 0 ? (c % 4 == 0 ? 1.0f : 0.0f) : float(s.rot(f, j)[c]);
        for (int c = 0; c < 9; ++c) t.orient[std::size_t{u} * 9 + c] = float(s.rot(f, 0)[c]);
        for (int c = 0; c < 3; ++c) t.trans[std::size_t{u} * 3 + c] = float(s.trans(f, 0)[c]);
        for (std::size_t k = 0; k < J * 3; ++k) t.pos[std::size_t{u} * J * 3 + k] = float(p->data[f * J * 3 + k]);
    }
    return prep_result();
}

// Latent optimisation of one window on all its (observed) frames, the authors' src/application.py: Adam from the
// encoders' z with the energy of the authors' src/application.py (include/nemf/solver.hpp).
inline prep_result refine_window(const model& m, const prepared_clip& in, long long start, std::uint32_t iterations,
                                 std::vector<float>& z_l, std::vector<float>& z_g, solver_report* report = nullptr) {
    window_target t;
    prep_result pr = make_window_target(in, start, m.arch().clip_length, t);
    if (!pr) return pr;
    std::vector<unsigned char> ws(solver_workspace_size_bytes(m, t.frames));
    solver_options so;
    so.max_iterations = iterations;
    solver_report rep;
    const result r = solve_latents(m, t.view(), t.observed.data(), so, z_l.data(), z_g.data(), ws.data(), ws.size(), rep);
    if (!r) return prep_fail(std::string("latent optimisation: ") + r.message);
    if (report) *report = rep;
    return prep_result();
}

inline prep_result reconstruct(const model& m, const prepared_clip& in, double duration_s, const reconstruct_options& opt,
                               reconstruction& out) {
    out = reconstruction();
    const architecture& a = m.arch();
    const std::uint32_t J = a.num_joints;
    const segment_info* s_root = a.find_segment(channel_meaning::root_orientation_6d);
    const segment_info* s_vel = a.find_segment(channel_meaning::root_velocity);
    const segment_info* s_h = a.find_segment(channel_meaning::root_height);
    if (!m.has_skeleton()) return prep_fail("the model has no skeleton");
    if (!s_root || !s_vel || !s_h || s_vel->head != head_id::global || s_h->head != head_id::global)
        return prep_fail("the model's global head lacks root orientation, velocity or height");
    if (in.poses.joints() != J) return prep_fail("the prepared clip has " + std::to_string(in.poses.joints()) +
                                                 " joints, the model " + std::to_string(J));
    const motion_features& f = in.features;
    if (f.frames == 0) return prep_fail("empty clip");
    const double model_fps = static_cast<double>(a.fps);
    const double fps = opt.fps > 0.0 ? opt.fps : model_fps;
    if (!std::isfinite(fps) || !(duration_s >= 0.0) || !std::isfinite(duration_s)) return prep_fail("bad fps or duration");
    const std::uint32_t W = m.encoder(encoder_id::local).present ? m.encoder(encoder_id::local).input_frames : a.clip_length;
    const double n_out = std::floor(duration_s * fps + 1e-9) + 1.0;
    if (n_out > 1e7) return prep_fail("too many output frames");
    const std::size_t N = static_cast<std::size_t>(n_out);

    out.fps = fps;
    out.frames = N;
    out.joints = J;
    out.window_frames = W;
    out.skeleton_parents.assign(m.skeleton().parents, m.skeleton().parents + J);
    out.skeleton_offsets.assign(m.skeleton().offsets, m.skeleton().offsets + std::size_t{J} * 3);
    out.window_starts = window_starts(f.frames, W, opt.stride);
    if (f.frames < W) out.padded_frames = W - f.frames;
    const std::size_t K = out.window_starts.size();

    prepared_clip mirror;
    std::vector<std::size_t> partner;
    if (opt.mirror_average) {
        std::vector<std::pair<std::string, std::string>> pairs;
        prep_result r = mirror_pairs_of(in.poses.skel, pairs);
        if (r) r = mirror_prepared(in, mirror);
        if (r) r = mirror_partners(in.poses.skel, pairs, partner);
        if (!r) return r;
    }
    // Accumulators.
    std::vector<double> wsum(N, 0.0), wbest(N, -1.0), qacc(N * J * 4, 0.0), racc(N * 4, 0.0), pacc(N * J * 3, 0.0),
        vacc(N * 3, 0.0), hacc(N, 0.0);
    std::vector<float> z_l, z_g, binding(binding_size_bytes(m) / sizeof(float)), times;
    std::vector<std::size_t> idx;
    std::vector<double> wts;
    std::vector<glm::quat> lq;
    std::vector<glm::vec3> lp;
    std::vector<glm::mat3> rr;
    std::vector<float> gh;
    for (std::size_t k = 0; k < K; ++k) {
        const long long s0 = out.window_starts[k];
        times.clear();
        idx.clear();
        wts.clear();
        for (std::size_t i = 0; i < N; ++i) {
            const double u = nemf::window_frame(i, fps, model_fps, static_cast<std::uint32_t>(s0));
            double w;
            if (opt.blend) {
                w = window_weight(u, W, k, K);
            } else {  // hard cut halfway through each overlap (compared in clip frames: the same x for all windows)
                const double x = static_cast<double>(i) / fps * model_fps, dw = static_cast<double>(W);
                const double lo = k == 0 ? -1e300
                                         : 0.5 * (static_cast<double>(s0) + static_cast<double>(out.window_starts[k - 1]) + dw - 1);
                const double hi = k + 1 == K ? 1e300
                                             : 0.5 * (static_cast<double>(out.window_starts[k + 1]) + static_cast<double>(s0) + dw - 1);
                w = (x >= lo && x < hi) ? 1.0 : 0.0;
            }
            if (!(w > 0.0)) continue;
            times.push_back(frame_to_t(m, u));
            idx.push_back(i);
            wts.push_back(w);
        }
        if (times.empty()) continue;
        for (int pass = 0; pass < (opt.mirror_average ? 2 : 1); ++pass) {
            const bool mirrored = pass == 1;
            prep_result r = encode_window(m, mirrored ? mirror.features : f, s0, z_l, z_g);
            if (!r) return r;
            if (opt.refine_iterations > 0) {
                r = refine_window(m, mirrored ? mirror : in, s0, opt.refine_iterations, z_l, z_g);
                if (!r) return r;
            }
            latent_binding b;
            const result rb = bind(m, z_l.data(), z_l.size(), z_g.data(), z_g.size(), binding.data(),
                                   binding.size() * sizeof(float), b);
            if (!rb) return prep_fail(std::string("bind: ") + rb.message);
            const std::size_t n = times.size();
            lq.assign(n * J, glm::quat());
            lp.assign(n * J, glm::vec3(0.0f));
            rr.assign(n, glm::mat3(1.0f));
            gh.assign(n * a.global_out, 0.0f);
            std::vector<unsigned char> ws(batch_workspace_size_bytes(m, n));
            frame_outputs fo;
            fo.local_quaternions = lq.data();
            fo.positions = lp.data();
            fo.root_orientation = rr.data();
            fo.global_head = gh.data();
            const auto t0 = std::chrono::steady_clock::now();
            decode_job job;
            job.bindings = &b;
            job.t = times.data();
            job.count = n;
            job.workspace = ws.data();
            job.workspace_bytes = ws.size();
            job.outputs = fo;
            const status st = job.run();
            const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
            if (st != status::ok) return prep_fail(std::string("decode: ") + status_name(st));
            out.decode_ms_total += ms;
            out.frames_decoded += n;
            out.decode_ms_per_frame.push_back(ms / static_cast<double>(n));
            // The mirrored decode mirrored back: joint j takes its partner's outputs conjugated by
            // M = diag(-1, 1, 1): quaternion (w, x, -y, -z), position and root velocity (-x, y, z).
            const double sy = mirrored ? -1.0 : 1.0;
            for (std::size_t q = 0; q < n; ++q) {
                const std::size_t i = idx[q];
                const double w = wts[q];
                // Sign reference: the first window seen for this frame (accumulators start at 0, so the
                // first add sets the hemisphere); later windows align to the running sum.
                for (std::uint32_t j = 0; j < J; ++j) {
                    const std::size_t src = q * J + (mirrored ? partner[j] : j);
                    const glm::quat& g = lq[src];
                    const double qq[4] = {g.w, g.x, sy * g.y, sy * g.z};
                    double* acc = &qacc[(i * J + j) * 4];
                    if (wsum[i] == 0.0) {
                        for (int c = 0; c < 4; ++c) acc[c] = w * qq[c];
                    } else {
                        impl::quat_accumulate(acc, qq, w);
                    }
                    for (int c = 0; c < 3; ++c) pacc[(i * J + j) * 3 + c] += w * (c == 0 ? sy : 1.0) * lp[src][c];
                }
                double R[9], rq[4];
                impl::mat3_to_rowmajor(rr[q], R);
                rot::quat_from_matrix(R, rq);
                rq[2] *= sy;
                rq[3] *= sy;
                if (wsum[i] == 0.0) {
                    for (int c = 0; c < 4; ++c) racc[i * 4 + c] = w * rq[c];
                } else {
                    impl::quat_accumulate(&racc[i * 4], rq, w);
                }
                const float* g = gh.data() + q * a.global_out;
                for (int c = 0; c < 3; ++c) vacc[i * 3 + c] += w * (c == 0 ? sy : 1.0) * g[s_vel->first + c];
                hacc[i] += w * g[s_h->first];
                wsum[i] += w;
                if (w > wbest[i]) wbest[i] = w;
            }
        }
    }
    out.local_rot.assign(N * J * 9, 0.0);
    out.root_rot.assign(N * 9, 0.0);
    out.pos.assign(N * J * 3, 0.0);
    out.root_vel.assign(N * 3, 0.0);
    std::vector<float> vel(N * 3), height(N), traj(N * 3);
    for (std::size_t i = 0; i < N; ++i) {
        const double ws = wsum[i];
        if (!(ws > 0.0)) return prep_fail("output frame " + std::to_string(i) + " is covered by no window");
        for (std::uint32_t j = 0; j < J; ++j) {
            impl::quat_normalise_to_matrix(&qacc[(i * J + j) * 4], &out.local_rot[(i * J + j) * 9]);
            for (int c = 0; c < 3; ++c) out.pos[(i * J + j) * 3 + c] = pacc[(i * J + j) * 3 + c] / ws;
        }
        m3::identity(&out.local_rot[i * J * 9]);  // the root's local rotation is factored out
        impl::quat_normalise_to_matrix(&racc[i * 4], &out.root_rot[i * 9]);
        for (int c = 0; c < 3; ++c) {
            out.root_vel[i * 3 + c] = vacc[i * 3 + c] / ws;
            vel[i * 3 + c] = static_cast<float>(out.root_vel[i * 3 + c]);
        }
        height[i] = static_cast<float>(hacc[i] / ws);
    }
    const feature_array* tr = f.find("trans");
    if (!tr) return prep_fail("features lack trans");
    const float origin[3] = {float(tr->data[0]), float(tr->data[1]), float(tr->data[2])};
    const status st = integrate_root_trajectory(vel.data(), height.data(), static_cast<std::uint32_t>(N), 1,
                                                static_cast<float>(1.0 / fps), origin, traj.data());
    if (st != status::ok) return prep_fail(std::string("trajectory: ") + status_name(st));
    out.trans.assign(traj.begin(), traj.end());
    return prep_result();
}

// Seconds from the input's first prepared frame (frame 1 when prepare() dropped frame 0 as a rest pose,
// else frame 0) to its last, at the snapped source rate prepare() uses.
inline double duration_seconds(const bvh_clip& clip, bool dropped_first_frame) noexcept {
    const double fps = frame_rate(clip.frame_time);
    const std::size_t first = dropped_first_frame ? 1 : 0;
    if (!(fps > 0.0) || clip.num_frames < first + 1) return 0.0;
    return static_cast<double>(clip.num_frames - 1 - first) / fps;
}

// ---------------------------------------------------------------------------------------------
// Euler angles. Channels c1 c2 c3 (axes i, j, k, all different) mean R = R_i(a1) R_j(a2) R_k(a3),
// degrees (motion_prep's reading). Returns the angles with a2 in [-90, 90]; at gimbal lock a3 = 0.
inline void matrix_to_euler(const double* R, const int axes[3], double deg[3]) noexcept {
    const int i = axes[0], j = axes[1], k = axes[2];
    const bool cyclic = (j == (i + 1) % 3) && (k == (j + 1) % 3);
    const double s = cyclic ? 1.0 : -1.0;
    auto at = [R](int r, int c) { return R[3 * r + c]; };
    double sb = s * at(i, k);
    sb = sb > 1.0 ? 1.0 : (sb < -1.0 ? -1.0 : sb);
    const double b = std::asin(sb);
    double a, c;
    if (std::fabs(sb) < 1.0 - 1e-12) {
        a = std::atan2(-s * at(j, k), at(k, k));
        c = std::atan2(-s * at(i, j), at(i, i));
    } else {  // gimbal lock: only a +- c is defined; put it all in a
        a = std::atan2(s * at(k, j), at(j, j));
        c = 0.0;
    }
    const double r2d = 180.0 / 3.14159265358979323846;
    deg[0] = a * r2d, deg[1] = b * r2d, deg[2] = c * r2d;
}
inline void euler_to_matrix(const int axes[3], const double deg[3], double* R) noexcept {
    double A[9], B[9], T[9];
    m3::axis_rotation(axes[0], deg[0], A);
    m3::axis_rotation(axes[1], deg[1], B);
    m3::mul(A, B, T);
    m3::axis_rotation(axes[2], deg[2], A);
    m3::mul(T, A, R);
}

// ---------------------------------------------------------------------------------------------
// The reconstruction as a BVH with the input's hierarchy, offsets, channel layout and length unit
// (`unit_to_metres`: metres per file unit). `source_joints[j]` is the BVH joint model joint j was read from
// (the skeleton map's source names). Those joints get the decoded local rotations; every other joint its rest
// rotation (identity) and rest translation (its OFFSET). The model's root gets the integrated trajectory
// and the decoded world root orientation, relative to the rest transform of the BVH joints above it (the
// Bandai Namco files' static joint_Root; none in CMU files); prepare() keeps the file's world frame, so no
// axis change.
inline prep_result reconstruction_to_bvh(const bvh_clip& input, const std::vector<std::string>& source_joints,
                                         const reconstruction& rec, double unit_to_metres, bvh_clip& out) {
    if (input.joints.empty() || input.joints[0].parent >= 0) return prep_fail("the input has no root joint");
    if (source_joints.size() != rec.joints) return prep_fail("joint name count differs from the reconstruction");
    const std::size_t JB = input.joints.size();
    std::vector<int> model_index(JB, -1);
    for (std::size_t j = 0; j < source_joints.size(); ++j) {
        const int b = input.find(source_joints[j]);
        if (b < 0) return prep_fail("model joint '" + source_joints[j] + "' is not in the BVH");
        model_index[static_cast<std::size_t>(b)] = static_cast<int>(j);
    }
    std::size_t root_b = 0;  // the BVH joint of the model's root
    while (root_b < JB && model_index[root_b] != 0) ++root_b;
    // The rest translation of the BVH joints above the model's root (identity rotations, OFFSETs): the
    // model root's world position minus it is what its own channels hold.
    double above[3] = {0.0, 0.0, 0.0};
    for (int a = input.joints[root_b].parent; a >= 0; a = input.joints[static_cast<std::size_t>(a)].parent) {
        if (model_index[static_cast<std::size_t>(a)] >= 0) return prep_fail("a model joint lies above the model's root");
        for (int k = 0; k < 3; ++k) above[k] += input.joints[static_cast<std::size_t>(a)].offset[k];
    }
    if (rec.joints > 0) {
        bool has_pos[3] = {false, false, false};
        for (channel ch : input.joints[root_b].channels)
            if (!is_rotation(ch)) has_pos[channel_axis(ch)] = true;
        if (!has_pos[0] || !has_pos[1] || !has_pos[2])
            return prep_fail("the BVH joint of the model's root ('" + input.joints[root_b].name + "') has no position channels");
    }
    // Joints whose rotation must be written need three distinct rotation axes.
    std::vector<std::array<int, 3>> axes(JB);
    std::vector<std::array<int, 3>> cols(JB);
    for (std::size_t j = 0; j < JB; ++j) {
        int n = 0;
        for (std::size_t c = 0; c < input.joints[j].channels.size(); ++c)
            if (is_rotation(input.joints[j].channels[c])) {
                if (n < 3) {
                    axes[j][static_cast<std::size_t>(n)] = channel_axis(input.joints[j].channels[c]);
                    cols[j][static_cast<std::size_t>(n)] = static_cast<int>(c);
                }
                ++n;
            }
        const bool distinct = n == 3 && axes[j][0] != axes[j][1] && axes[j][1] != axes[j][2] && axes[j][0] != axes[j][2];
        if (model_index[j] >= 0 && !distinct)
            return prep_fail("joint '" + input.joints[j].name + "' needs three different rotation channels to be written");
    }
    out = bvh_clip();
    out.joints = input.joints;
    out.frame_time = 1.0 / rec.fps;
    out.num_frames = rec.frames;
    const std::size_t C = input.num_channels();
    out.motion.assign(rec.frames * C, 0.0);
    const double inv = 1.0 / unit_to_metres;
    for (std::size_t f = 0; f < rec.frames; ++f) {
        double* row = out.frame(f);
        for (std::size_t j = 0; j < JB; ++j) {
            const bvh_joint& jt = input.joints[j];
            const int mj = model_index[j];
            double R[9];
            m3::identity(R);
            if (j == root_b)
                for (int c = 0; c < 9; ++c) R[c] = rec.root_rot[f * 9 + c];
            else if (mj >= 0)
                for (int c = 0; c < 9; ++c) R[c] = rec.local_rot[(f * rec.joints + static_cast<std::size_t>(mj)) * 9 + c];
            double deg[3] = {0, 0, 0};
            if (model_index[j] >= 0) matrix_to_euler(R, axes[j].data(), deg);
            int rn = 0;
            for (std::size_t c = 0; c < jt.channels.size(); ++c) {
                const channel ch = jt.channels[c];
                double v;
                if (is_rotation(ch)) {
                    v = rn < 3 ? deg[rn] : 0.0;
                    ++rn;
                } else if (j == root_b) {
                    const int ax = channel_axis(ch);
                    v = rec.trans[f * 3 + static_cast<std::size_t>(ax)] * inv - above[ax];
                } else {
                    v = jt.offset[channel_axis(ch)];
                }
                row[jt.first_channel + c] = v;
            }
        }
    }
    return prep_result();
}

// ---------------------------------------------------------------------------------------------
// One latent decoded at frames i / fps, i = 0 .. frames - 1 (from the window's first frame), into a
// reconstruction (one window, no blending): `nemf sample` and `nemf interpolate`. The root path starts
// at origin (horizontal; the height is the decoder's).
inline prep_result decode_latent(const model& m, const std::vector<float>& z_l, const std::vector<float>& z_g, double fps,
                                 std::size_t frames, const double origin[3], reconstruction& out) {
    out = reconstruction();
    const architecture& a = m.arch();
    const std::uint32_t J = a.num_joints;
    const segment_info* s_vel = a.find_segment(channel_meaning::root_velocity);
    const segment_info* s_h = a.find_segment(channel_meaning::root_height);
    if (!m.has_skeleton()) return prep_fail("the model has no skeleton");
    if (!a.find_segment(channel_meaning::root_orientation_6d) || !s_vel || !s_h)
        return prep_fail("the model has no root orientation, velocity or height output");
    if (!(fps > 0.0) || !std::isfinite(fps) || frames == 0 || frames > 10000000) return prep_fail("bad fps or frame count");
    std::vector<float> binding(binding_size_bytes(m) / sizeof(float));
    latent_binding b;
    const result rb = bind(m, z_l.data(), z_l.size(), z_g.data(), z_g.size(), binding.data(), binding.size() * sizeof(float), b);
    if (!rb) return prep_fail(std::string("bind: ") + rb.message);
    // Root velocity and height: the global head's (generative models) or the local head's (single-motion models).
    std::vector<float> times(frames), gh(frames * a.global_out), lh(frames * a.local_out), vel(frames * 3), height(frames),
        traj(frames * 3);
    for (std::size_t i = 0; i < frames; ++i) times[i] = seconds_to_t(m, static_cast<double>(i) / fps);
    std::vector<glm::mat3> lr(frames * J), rr(frames);
    std::vector<glm::vec3> lp(frames * J);
    std::vector<unsigned char> ws(batch_workspace_size_bytes(m, frames < 128 ? frames : 128));
    frame_outputs fo;
    fo.local_rotations = lr.data();
    fo.positions = lp.data();
    fo.root_orientation = rr.data();
    fo.global_head = a.global_out ? gh.data() : nullptr;
    fo.local_head = lh.data();
    const auto t0 = std::chrono::steady_clock::now();
    decode_job job;
    job.bindings = &b;
    job.t = times.data();
    job.count = frames;
    job.workspace = ws.data();
    job.workspace_bytes = ws.size();
    job.outputs = fo;
    const status st = job.run();
    const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    if (st != status::ok) return prep_fail(std::string("decode: ") + status_name(st));
    out.fps = fps;
    out.frames = frames;
    out.joints = J;
    out.window_starts = {0};
    out.window_frames = a.clip_length;
    out.decode_ms_total = ms;
    out.frames_decoded = frames;
    out.decode_ms_per_frame = {ms / static_cast<double>(frames)};
    out.local_rot.assign(frames * J * 9, 0.0);
    out.root_rot.assign(frames * 9, 0.0);
    out.pos.assign(frames * J * 3, 0.0);
    out.root_vel.assign(frames * 3, 0.0);
    for (std::size_t i = 0; i < frames; ++i) {
        for (std::uint32_t j = 0; j < J; ++j) {
            impl::mat3_to_rowmajor(lr[i * J + j], &out.local_rot[(i * J + j) * 9]);
            for (int c = 0; c < 3; ++c) out.pos[(i * J + j) * 3 + c] = lp[i * J + j][c];
        }
        m3::identity(&out.local_rot[i * J * 9]);
        impl::mat3_to_rowmajor(rr[i], &out.root_rot[i * 9]);
        const float* gv = s_vel->head == head_id::global ? gh.data() + i * a.global_out : lh.data() + i * a.local_out;
        const float* gz = s_h->head == head_id::global ? gh.data() + i * a.global_out : lh.data() + i * a.local_out;
        for (int c = 0; c < 3; ++c) {
            vel[i * 3 + c] = gv[s_vel->first + c];
            out.root_vel[i * 3 + c] = gv[s_vel->first + c];
        }
        height[i] = gz[s_h->first];
    }
    const float o[3] = {float(origin[0]), float(origin[1]), float(origin[2])};
    const status si = integrate_root_trajectory(vel.data(), height.data(), static_cast<std::uint32_t>(frames), 1,
                                                static_cast<float>(1.0 / fps), o, traj.data());
    if (si != status::ok) return prep_fail(std::string("trajectory: ") + status_name(si));
    out.trans.assign(traj.begin(), traj.end());
    return prep_result();
}

// The model's own skeleton as a BVH hierarchy with the map's source joint names, in the map's length unit
// (offsets / unit_to_metres; no frames): root channels Xposition Yposition Zposition Zrotation Yrotation
// Xrotation, other joints Zrotation Yrotation Xrotation (CMU's order); leaves get an End Site a quarter of
// their own offset further on. `names` are the joint names written.
inline prep_result model_skeleton_bvh(const model& m, const skeleton_map& map, bvh_clip& out, std::vector<std::string>& names) {
    out = bvh_clip();
    names.clear();
    if (!m.has_skeleton()) return prep_fail("the model has no skeleton");
    const skeleton_view& s = m.skeleton();
    if (map.source.size() != s.num_joints) return prep_fail("the skeleton map does not have the model's joints");
    std::size_t col = 0;
    for (std::uint32_t j = 0; j < s.num_joints; ++j) {
        bvh_joint jt;
        jt.name = map.source[j];
        for (char& c : jt.name)
            if (c == ' ' || c == '\t' || c == '{' || c == '}') c = '_';
        if (jt.name.empty()) jt.name = "joint" + std::to_string(j);
        jt.parent = s.parents[j];
        for (int k = 0; k < 3; ++k)
            jt.offset[k] = j == 0 ? 0.0 : static_cast<double>(s.offsets[3 * j + k]) / map.unit_to_metres;
        if (j == 0) jt.channels = {channel::x_position, channel::y_position, channel::z_position};
        jt.channels.push_back(channel::z_rotation);
        jt.channels.push_back(channel::y_rotation);
        jt.channels.push_back(channel::x_rotation);
        jt.first_channel = col;
        col += jt.channels.size();
        names.push_back(jt.name);
        out.joints.push_back(jt);
    }
    for (std::size_t j = 0; j < out.joints.size(); ++j) {
        bool leaf = true;
        for (const bvh_joint& o : out.joints)
            if (o.parent == static_cast<int>(j)) leaf = false;
        if (leaf) {
            out.joints[j].has_end_site = true;
            for (int k = 0; k < 3; ++k) out.joints[j].end_site[k] = 0.25 * out.joints[j].offset[k];
        }
    }
    return prep_result();
}

// ---------------------------------------------------------------------------------------------
// Root-relative, root-orientation-free FK: positions (frames x J x 3) of the local rotations `local_rot`
// (frames x J x 9, row-major; joint 0's is used as given, identity in the features' `rotmat`) on
// `offsets` (J x 3): G_j = G_parent R_j, p_j = p_parent + G_parent offset_j, p_0 = 0 (nemf_tools.train's
// fk_positions).
inline void fk_root_relative(const double* local_rot, std::size_t frames, const std::vector<int>& parents,
                             const std::vector<double>& offsets, std::vector<double>& pos) {
    const std::size_t J = parents.size();
    pos.assign(frames * J * 3, 0.0);
    std::vector<double> G(J * 9);
    for (std::size_t t = 0; t < frames; ++t)
        for (std::size_t j = 0; j < J; ++j) {
            const double* R = local_rot + (t * J + j) * 9;
            const int a = parents[j];
            if (a < 0) {
                for (int k = 0; k < 9; ++k) G[j * 9 + k] = R[k];
                continue;
            }
            const std::size_t pa = static_cast<std::size_t>(a);
            fk::fk_step(&G[pa * 9], &pos[(t * J + pa) * 3], R, &offsets[j * 3], &G[j * 9], &pos[(t * J + j) * 3]);
        }
}

// ---------------------------------------------------------------------------------------------
// Metrics (the authors' src/evaluation.py) of a reconstruction at the model's fps against the prepared input
// (same frames). MPE (the authors' src/evaluation.py with the authors' src/datasets/amass.py: prediction and truth on ONE skeleton): root-relative,
// root-orientation-free positions; the truth is the FK of the input's true local rotations (features
// `rotmat`) on the model's skeleton (`reconstruction::skeleton_offsets`, the one `pos` comes from).
// mpe_own_skeleton_cm: the same against the input's positions on its own captured skeleton (features
// `pos`), which adds the offset differences between subjects. MRE over the local rotations of
// joints 1..J-1; MOE the root orientation; MTE the root translation; FDE the world joint positions of
// the last frame (truth: the input's own skeleton, unchanged). Foot skating (the authors' src/evaluation.py, y up): feet
// the skeleton map's ankles and toes (skating_feet: CMU's LeftFoot, RightFoot, LeftToeBase, RightToeBase); v the
// horizontal (x, z) displacement per frame of the world position (estimate_linear_velocity * dt), h
// the height above the input's estimated floor, contact h < 0.08 m (ankles) / 0.04 m (toes), skating
// s = v (2 - 2^clamp(h / thr, 0, 1)) * 100 cm on contact frames, 0 elsewhere, mean over frames x feet
// (the mask in the feet's own order: the reference's channel mix-up is not reproduced).
struct recon_metrics {
    double mpe_cm = 0, mpe_own_skeleton_cm = 0, mre_deg = 0, moe_deg = 0, mte_cm = 0, fde_cm = 0;
    double foot_skating_cm = 0, foot_skating_input_cm = 0;
    std::size_t frames = 0;
    // Per joint (the model's joint order): MPE in cm (the authors' src/evaluation.py truth) and MRE in degrees (joint 0: 0, its local
    // rotation is factored out); the overall numbers are their means (MRE over joints 1..J-1).
    std::vector<double> mpe_per_joint_cm, mre_per_joint_deg;
};

inline double geodesic_deg(const double* A, const double* B) noexcept {
    double tr = 0.0;  // trace(A^T B)
    for (int k = 0; k < 9; ++k) tr += A[k] * B[k];
    double c = (tr - 1.0) / 2.0;
    c = c > 1.0 ? 1.0 : (c < -1.0 ? -1.0 : c);
    return std::acos(c) * 180.0 / 3.14159265358979323846;
}

inline double foot_skating_cm(const std::vector<double>& world, std::size_t frames, std::size_t J,
                              const std::vector<int>& feet, const std::vector<double>& thr, double floor, double fps) {
    if (frames == 0 || feet.empty()) return 0.0;
    std::vector<double> v;
    linear_velocity(world, frames, J * 3, 1.0 / fps, v);
    double sum = 0.0;
    for (std::size_t f = 0; f < frames; ++f)
        for (std::size_t k = 0; k < feet.size(); ++k) {
            const std::size_t j = static_cast<std::size_t>(feet[k]);
            const double* vv = &v[(f * J + j) * 3];
            const double disp = std::sqrt(vv[0] * vv[0] + vv[2] * vv[2]) / fps;
            const double h = world[(f * J + j) * 3 + 1] - floor;
            if (h < thr[k]) {
                const double r = std::min(std::max(h / thr[k], 0.0), 1.0);
                sum += disp * (2.0 - std::pow(2.0, r)) * 100.0;
            }
        }
    return sum / static_cast<double>(frames * feet.size());
}

inline prep_result reconstruction_metrics(const prepared_clip& in, const reconstruction& rec, recon_metrics& out) {
    out = recon_metrics();
    const motion_features& f = in.features;
    const std::size_t J = rec.joints;
    const std::size_t T = std::min(rec.frames, f.frames);
    if (T == 0 || in.poses.joints() != J) return prep_fail("nothing to compare");
    if (std::fabs(rec.fps - f.fps) > 1e-9) return prep_fail("metrics need the reconstruction at the clip's fps");
    const feature_array* pos = f.find("pos");
    const feature_array* rot = f.find("rotmat");
    const feature_array* tr = f.find("trans");
    if (!pos || !rot || !tr) return prep_fail("features lack pos/rotmat/trans");
    if (rec.skeleton_offsets.size() != J * 3 || rec.skeleton_parents.size() != J)
        return prep_fail("the reconstruction lacks the model's skeleton");
    if (rec.skeleton_parents != in.poses.skel.parents) return prep_fail("the clip's hierarchy is not the model's");
    std::vector<double> pos_model;  // the truth of MPE: true rotations on the model's skeleton
    fk_root_relative(rot->data.data(), T, rec.skeleton_parents, rec.skeleton_offsets, pos_model);
    double pe = 0, pe_own = 0, re = 0, oe = 0, te = 0, fe = 0;
    std::vector<double> pe_j(J, 0.0), re_j(J, 0.0);
    for (std::size_t t = 0; t < T; ++t) {
        for (std::size_t j = 0; j < J; ++j) {
            double d2 = 0, o2 = 0;
            for (int c = 0; c < 3; ++c) {
                const double d = rec.pos[(t * J + j) * 3 + c] - pos_model[(t * J + j) * 3 + c];
                const double o = rec.pos[(t * J + j) * 3 + c] - pos->data[(t * J + j) * 3 + c];
                d2 += d * d;
                o2 += o * o;
            }
            const double dj = std::sqrt(d2);
            pe += dj;
            pe_j[j] += dj;
            pe_own += std::sqrt(o2);
            if (j > 0) {
                const double g = geodesic_deg(&rec.local_rot[(t * J + j) * 9], &rot->data[(t * J + j) * 9]);
                re += g;
                re_j[j] += g;
            }
        }
        oe += geodesic_deg(&rec.root_rot[t * 9], in.poses.rot(t, 0));
        double d2 = 0;
        for (int c = 0; c < 3; ++c) {
            const double d = rec.trans[t * 3 + c] - tr->data[t * 3 + c];
            d2 += d * d;
        }
        te += std::sqrt(d2);
    }
    std::vector<double> wr, wg;
    rec.world_positions(wr);
    wg.assign(f.frames * J * 3, 0.0);
    double v[3];
    for (std::size_t t = 0; t < f.frames; ++t)
        for (std::size_t j = 0; j < J; ++j) {
            m3::apply(in.poses.rot(t, 0), &pos->data[(t * J + j) * 3], v);
            for (int c = 0; c < 3; ++c) wg[(t * J + j) * 3 + c] = v[c] + tr->data[t * 3 + c];
        }
    for (std::size_t j = 0; j < J; ++j) {
        double d2 = 0;
        for (int c = 0; c < 3; ++c) {
            const double d = wr[((T - 1) * J + j) * 3 + c] - wg[((T - 1) * J + j) * 3 + c];
            d2 += d * d;
        }
        fe += std::sqrt(d2);
    }
    out.frames = T;
    out.mpe_cm = 100.0 * pe / double(T * J);
    out.mpe_own_skeleton_cm = 100.0 * pe_own / double(T * J);
    out.mre_deg = J > 1 ? re / double(T * (J - 1)) : 0.0;
    out.mpe_per_joint_cm.resize(J);
    out.mre_per_joint_deg.resize(J);
    for (std::size_t j = 0; j < J; ++j) {
        out.mpe_per_joint_cm[j] = 100.0 * pe_j[j] / double(T);
        out.mre_per_joint_deg[j] = re_j[j] / double(T);
    }
    out.moe_deg = oe / double(T);
    out.mte_cm = 100.0 * te / double(T);
    out.fde_cm = 100.0 * fe / double(J);
    const std::vector<double> thr = {0.08, 0.08, 0.04, 0.04};
    std::vector<int> feet;
    const prep_result fr = skating_feet(in.poses.skel, feet);
    if (!fr) return fr;
    out.foot_skating_cm = foot_skating_cm(wr, rec.frames, J, feet, thr, f.floor_height, rec.fps);
    out.foot_skating_input_cm = foot_skating_cm(wg, f.frames, J, feet, thr, f.floor_height, f.fps);
    return prep_result();
}

// Mean joint speed (m/s) of world positions frames x J x 3 at `fps` (forward differences), over frames
// [first, last) of the differences (frame i's speed is |p[i+1] - p[i]| * fps).
inline double mean_joint_speed(const std::vector<double>& world, std::size_t frames, std::size_t J, double fps,
                               std::size_t first = 0, std::size_t last = static_cast<std::size_t>(-1)) {
    if (frames < 2) return 0.0;
    if (last > frames - 1) last = frames - 1;
    double s = 0;
    std::size_t n = 0;
    for (std::size_t i = first; i < last; ++i)
        for (std::size_t j = 0; j < J; ++j) {
            double d2 = 0;
            for (int c = 0; c < 3; ++c) {
                const double d = world[((i + 1) * J + j) * 3 + c] - world[(i * J + j) * 3 + c];
                d2 += d * d;
            }
            s += std::sqrt(d2) * fps;
            ++n;
        }
    return n ? s / double(n) : 0.0;
}

}  // namespace motion
}  // namespace nemf
