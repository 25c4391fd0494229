// nemf tools: the tool side of in-betweening: a W-frame window cut from a prepared CMU
// clip, the methods (slerp, inertialization, nemf, direct) behind one call, the window as a BVH, and the
// LaFAN1 benchmark metrics (Harvey et al. 2020) plus foot skating (the authors' src/evaluation.py) on hidden frames.
// Tool code: it allocates, never throws, does no file I/O.
//
// Conventions: a motion_window is frame-major float memory at the model's fps, in the layout of
// nemf::motion_view (include/nemf/inbetween.hpp): local rotations row-major 3x3, parent-relative, joint 0
// the identity; root orientation world; root translation world metres; positions root-relative FK over
// the clip's own skeleton (prepare_cmu's subset, metres). World positions are R_root pos + trans, y up.
#pragma once

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "motion/aligned_bytes.hpp"
#include "motion/motion_prep.hpp"
#include "motion/reconstruct.hpp"
#include "nemf/inbetween.hpp"
#include "nemf/nemf.hpp"
#include "nemf/solver.hpp"

namespace nemf {
namespace motion {

struct motion_window {
    double fps = 0.0;
    std::uint32_t frames = 0, joints = 0;
    long long first_frame = 0;  // in the prepared clip
    std::vector<float> local_rot, root_rot, trans, pos;

    void resize(std::uint32_t f, std::uint32_t j) {
        frames = f, joints = j;
        local_rot.assign(std::size_t{f} * j * 9, 0.0f);
        root_rot.assign(std::size_t{f} * 9, 0.0f);
        trans.assign(std::size_t{f} * 3, 0.0f);
        pos.assign(std::size_t{f} * j * 3, 0.0f);
    }
    motion_view view(bool with_positions = true) const {
        motion_view v;
        v.frames = frames, v.joints = joints;
        v.local_rotations = local_rot.data(), v.root_orientation = root_rot.data(), v.root_translation = trans.data();
        v.positions = with_positions ? pos.data() : nullptr;
        return v;
    }
    motion_span span(bool with_positions = true) {
        motion_span s;
        s.frames = frames, s.joints = joints;
        s.local_rotations = local_rot.data(), s.root_orientation = root_rot.data(), s.root_translation = trans.data();
        s.positions = with_positions ? pos.data() : nullptr;
        return s;
    }
};

// The clip's skeleton as the core functions take it (parents int32, offsets float metres).
struct fk_skeleton {
    std::vector<std::int32_t> parents;
    std::vector<float> offsets;
};
inline fk_skeleton fk_skeleton_of(const skeleton& s) {
    fk_skeleton k;
    for (int p : s.parents) k.parents.push_back(p);
    for (double o : s.offsets) k.offsets.push_back(static_cast<float>(o));
    for (int c = 0; c < 3 && !k.offsets.empty(); ++c) k.offsets[static_cast<std::size_t>(c)] = 0.0f;
    return k;
}

// Frames [first, first + W) of a prepared clip (features rotmat / pos / trans, poses' root rotation).
inline prep_result cut_window(const prepared_clip& in, long long first, std::uint32_t W, motion_window& out) {
    const motion_features& f = in.features;
    const feature_array* rot = f.find("rotmat");
    const feature_array* pos = f.find("pos");
    const feature_array* tr = f.find("trans");
    if (!rot || !pos || !tr) return prep_fail("features lack rotmat/pos/trans");
    if (W < 2) return prep_fail("a window needs at least 2 frames");
    if (first < 0 || static_cast<unsigned long long>(first) + W > f.frames)
        return prep_fail("the clip has " + std::to_string(f.frames) + " frames at " + std::to_string(int(f.fps)) +
                         " fps; a " + std::to_string(W) + "-frame window from frame " + std::to_string(first) +
                         " needs " + std::to_string(first + W));
    const std::uint32_t J = static_cast<std::uint32_t>(in.poses.joints());
    out.resize(W, J);
    out.fps = f.fps;
    out.first_frame = first;
    for (std::uint32_t t = 0; t < W; ++t) {
        const std::size_t r = static_cast<std::size_t>(first) + t;
        for (std::size_t i = 0; i < std::size_t{J} * 9; ++i) out.local_rot[t * J * 9 + i] = float(rot->data[r * J * 9 + i]);
        for (std::size_t i = 0; i < std::size_t{J} * 3; ++i) out.pos[t * J * 3 + i] = float(pos->data[r * J * 3 + i]);
        for (int i = 0; i < 9; ++i) out.root_rot[t * 9 + i] = float(in.poses.rot(r, 0)[i]);
        for (int i = 0; i < 3; ++i) out.trans[t * 3 + i] = float(tr->data[r * 3 + i]);
    }
    return prep_result();
}

// the authors' src/datasets/amass.py features of a window (as prepare_cmu computes them for a clip): the window becomes a
// pose sequence over `skel` (root: its world rotation and translation; other joints: their local
// rotation and OFFSET) and goes through compute_features with the options of skel's map. Used to encode a SLERP in-between (as the authors' src/application.py does).
inline prep_result features_of_window(const skeleton& skel, const motion_window& w, motion_features& out) {
    if (skel.size() != w.joints) return prep_fail("skeleton and window joint counts differ");
    pose_sequence s;
    s.skel = skel;
    s.fps = w.fps;
    s.frames = w.frames;
    const std::size_t J = w.joints;
    s.rotations.assign(w.frames * J * 9, 0.0);
    s.translations.assign(w.frames * J * 3, 0.0);
    for (std::size_t f = 0; f < w.frames; ++f)
        for (std::size_t j = 0; j < J; ++j) {
            const float* R = j == 0 ? &w.root_rot[f * 9] : &w.local_rot[(f * J + j) * 9];
            for (int c = 0; c < 9; ++c) s.rot(f, j)[c] = R[c];
            for (int c = 0; c < 3; ++c) s.trans(f, j)[c] = j == 0 ? double(w.trans[f * 3 + c]) : skel.offsets[3 * j + c];
        }
    return compute_features(s, out, skeleton_features(skel));
}

enum class inbetween_method { slerp, inertialization, nemf, direct };
inline const char* method_name(inbetween_method m) {
    return m == inbetween_method::slerp             ? "slerp"
           : m == inbetween_method::inertialization ? "inertialization"
           : m == inbetween_method::direct          ? "direct"
                                                    : "nemf";
}
inline bool parse_method(const std::string& s, inbetween_method& m) {
    if (s == "slerp") m = inbetween_method::slerp;
    else if (s == "inertialization") m = inbetween_method::inertialization;
    else if (s == "nemf") m = inbetween_method::nemf;
    else if (s == "direct") m = inbetween_method::direct;
    else return false;
    return true;
}

struct inbetween_settings {
    inbetween_method method = inbetween_method::nemf;
    solver_options solver;  // max_iterations = --iters; 0: the encoders' initialisation only (no solve)
    bool lock_feet = false;  // nemf::lock_feet on the hidden frames after the method (any method)
    float slerp_blend = 0.0f;  // nemf, direct: weight of the SLERP in-between mixed into the hidden frames (0: none)
    // nemf: start the solver from the in-betweening encoders' z (nemf::direct_latents) when the model has
    // LENM / GENM (weights_format.md §13); false, or a model without them: the plain encoders on the SLERP
    // in-between's features.
    bool warm_start = true;
    bool mirror_average = false;  // nemf, direct: also in-between the window's mirror image and average it in (twice the cost)
    // nemf, direct: in-between this many views of the window shifted in time by 0, +s, -s, +2s, -2s, ... frames
    // (s = time_shift_frames) and average them (run_inbetween); 1: the window alone.
    std::uint32_t time_shift_views = 1;
    std::uint32_t time_shift_frames = 16;
    // nemf, benchmarks only (inbetween_eval --methods oracle): z from the plain encoders of the WHOLE target
    // window, hidden frames included, instead of its SLERP in-between: what the decoder with honour_constraints
    // reaches from the z of the true motion, a reference no in-betweener has. max_iterations > 0 refines
    // that z by solving on every frame of the target (all observed), not only the mask's.
    bool oracle = false;
};

// The skeleton map's legs (hip, knee, ankle, toe) for nemf::lock_feet, the CMU subset's on a skeleton no map
// prepared; false when the skeleton lacks them.
inline bool cmu_feet(const skeleton& skel, std::vector<foot_joints>& out) {
    out.clear();
    std::vector<std::array<std::string, 4>> legs = skel.feet;
    if (legs.empty()) legs = {{"LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase"}, {"RightUpLeg", "RightLeg", "RightFoot", "RightToeBase"}};
    for (const auto& leg : legs) {
        const int h = skel.find(leg[0]), k = skel.find(leg[1]), a = skel.find(leg[2]), t = skel.find(leg[3]);
        if (h <= 0 || k < 0 || a < 0 || t < 0) return false;
        out.push_back(foot_joints{std::uint32_t(h), std::uint32_t(k), std::uint32_t(a), std::uint32_t(t)});
    }
    return true;
}

// nemf::lock_feet with the CMU legs, y up, the authors' src/evaluation.py's contact heights.
// The floor of a window: the 5th percentile (lower nearest rank) of the toes' world heights over its observed
// frames (all frames when none is observed), the rule of the features' floor estimate (feature_options), so
// that the contact heights of foot locking count from the capture's floor, not from 0 (CMU floors lie
// between -1 and 6 cm, Bandai Namco's toes about 5 cm above 0).
inline double window_floor_height(const motion_window& w, const fk_skeleton& k, const std::vector<foot_joints>& feet,
                                  const std::vector<std::uint8_t>& observed, std::uint32_t up) {
    const bool any = std::find(observed.begin(), observed.end(), std::uint8_t{1}) != observed.end();
    motion_window c = w;
    motion_span sp = c.span();
    if (!motion_positions(k.parents.data(), k.offsets.data(), sp)) return 0.0;
    std::vector<double> h;
    for (std::uint32_t f = 0; f < w.frames; ++f) {
        if (any && !observed[f]) continue;
        const float* R = &c.root_rot[std::size_t{f} * 9];
        for (const foot_joints& ft : feet) {
            const float* p = &c.pos[(std::size_t{f} * w.joints + ft.toe) * 3];
            h.push_back(double(R[3 * up]) * p[0] + double(R[3 * up + 1]) * p[1] + double(R[3 * up + 2]) * p[2] +
                        double(c.trans[std::size_t{f} * 3 + up]));
        }
    }
    return h.empty() ? 0.0 : floor_percentile(h);
}

// Foot locking (nemf::lock_feet) of the map's legs on the hidden frames of `w`, contact heights above
// window_floor_height.
inline prep_result lock_cmu_feet(const skeleton& skel, const std::vector<std::uint8_t>& observed, motion_window& w) {
    std::vector<foot_joints> feet;
    if (!cmu_feet(skel, feet)) return prep_fail("the skeleton lacks the skeleton map's leg joints (hip, knee, ankle, toe)");
    const fk_skeleton k = fk_skeleton_of(skel);
    foot_lock_settings st;
    st.up_axis = static_cast<std::uint32_t>(skel.up_axis);
    st.floor_height = static_cast<float>(window_floor_height(w, k, feet, observed, st.up_axis));
    std::vector<std::uint8_t> scratch(w.frames);
    motion_span span = w.span();
    const result r = lock_feet(observed.data(), k.parents.data(), k.offsets.data(), feet.data(),
                               static_cast<std::uint32_t>(feet.size()), st, scratch.data(), span);
    if (!r) return prep_fail(std::string("lock_feet: ") + r.message);
    return prep_result();
}

struct inbetween_outcome {
    motion_window motion;       // the in-betweened window (observed frames = the target)
    double total_ms = 0.0;      // the whole method (nemf: SLERP + features + encode + solve + decode + constraints)
    double solve_ms = 0.0;      // solve_latents alone (nemf)
    double direct_ms = 0.0;     // nemf::direct_latents alone, all views (direct, and nemf when warm-started)
    bool warm_started = false;  // nemf: the solver started from direct_latents' z
    solver_report report;       // nemf
    std::vector<float> energy;  // per iteration (nemf)
    std::vector<float> z_l, z_g;
};

namespace impl {
// The solver's and the window decoder's workspaces, shared by the views of one in-between.
struct inbetween_scratch {
    aligned_bytes solver, decode;
};
inline double ms_since(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}
}  // namespace impl

// blend_motions is the library call nemf::blend_motions (nemf/inbetween.hpp), also named nemf::motion::blend_motions.
using nemf::blend_motions;

// The left-right mirror image of a window (motion_prep's mirror_poses on its arrays: joint j takes its
// partner's local rotation conjugated by M = diag(-1, 1, 1), the root orientation is conjugated, the root
// translation mirrored); positions are FK of the result over `skel`. Mirroring twice gives the window back.
inline prep_result mirror_window(const motion_window& in, const skeleton& skel, motion_window& out) {
    std::vector<std::pair<std::string, std::string>> pairs;
    prep_result r = mirror_pairs_of(skel, pairs);
    if (!r) return r;
    std::vector<std::size_t> partner;
    r = mirror_partners(skel, pairs, partner);
    if (!r) return r;
    if (partner.size() != in.joints) return prep_fail("mirror_window: the skeleton and the window have different joints");
    out = in;
    const std::size_t J = in.joints;
    for (std::size_t f = 0; f < in.frames; ++f) {
        for (std::size_t j = 0; j < J; ++j)
            mirror_rotation(&in.local_rot[(f * J + partner[j]) * 9], &out.local_rot[(f * J + j) * 9]);
        mirror_rotation(&in.root_rot[f * 9], &out.root_rot[f * 9]);
        mirror_vector(&in.trans[f * 3], &out.trans[f * 3]);
    }
    const fk_skeleton k = fk_skeleton_of(skel);
    motion_span sp = out.span();
    const result fr = motion_positions(k.parents.data(), k.offsets.data(), sp);
    if (!fr) return prep_fail(std::string("mirror_window: ") + fr.message);
    return prep_result();
}

// The window's poses as motion.hpp's pose_view takes them (w-first unit quaternions, joint 0 the root's world
// orientation, root translation in metres), in `q` / `t`.
inline nemf::pose_view window_poses(const motion_window& w, const fk_skeleton& k, std::vector<glm::quat>& q,
                                    std::vector<glm::vec3>& t) {
    const std::size_t J = w.joints;
    q.assign(std::size_t{w.frames} * J, glm::quat());
    t.assign(w.frames, glm::vec3(0.0f));
    for (std::size_t f = 0; f < w.frames; ++f) {
        for (std::size_t j = 0; j < J; ++j) {
            const float* R = j == 0 ? &w.root_rot[f * 9] : &w.local_rot[(f * J + j) * 9];
            float wxyz[4];
            rot::quat_from_matrix(R, wxyz);
            glm::quat& g = q[f * J + j];
            g.w = wxyz[0];
            g.x = wxyz[1];
            g.y = wxyz[2];
            g.z = wxyz[3];
        }
        t[f] = glm::vec3(w.trans[f * 3], w.trans[f * 3 + 1], w.trans[f * 3 + 2]);
    }
    nemf::pose_view v;
    v.frames = w.frames;
    v.joints = w.joints;
    v.local_rotations = q.data();
    v.root_translations = t.data();
    v.offsets = k.offsets.data();
    return v;
}

// nemf::direct_latents on the window's observed frames (the clip's own bone offsets): out.z_l / out.z_g.
inline prep_result direct_z(const model& m, const motion_window& target, const std::vector<std::uint8_t>& observed,
                            const fk_skeleton& k, inbetween_outcome& out) {
    if (!m.has_inbetween_encoders())
        return prep_fail("the model has no in-betweening encoders (LENM, GENM; weights_format.md section 13): "
                         "make them with nemf_tools.direct");
    std::vector<glm::quat> q;
    std::vector<glm::vec3> t;
    const nemf::pose_view v = window_poses(target, k, q, t);
    aligned_bytes ws;
    ws.resize(direct_latents_workspace_size_bytes(m));
    out.z_l.assign(m.arch().z_l_size, 0.0f);
    out.z_g.assign(m.arch().z_g_size, 0.0f);
    const auto t0 = std::chrono::steady_clock::now();
    const result r = direct_latents(m, v, observed.data(), out.z_l.data(), out.z_l.size(), out.z_g.data(), out.z_g.size(),
                                    ws.data, ws.size);
    out.direct_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    if (!r) return prep_fail(std::string("direct_latents: ") + r.message);
    return prep_result();
}

namespace impl {
inline prep_result run_inbetween_with(const model& m, const skeleton& skel, const motion_window& target,
                                      const std::vector<std::uint8_t>& observed, const inbetween_settings& settings,
                                      inbetween_outcome& out, inbetween_scratch& scratch);

inline void copy_window_frame(const motion_window& from, std::uint32_t f, motion_window& to, std::uint32_t g) {
    const std::size_t J = from.joints;
    std::copy_n(&from.local_rot[f * J * 9], J * 9, &to.local_rot[g * J * 9]);
    std::copy_n(&from.root_rot[std::size_t{f} * 9], 9, &to.root_rot[std::size_t{g} * 9]);
    std::copy_n(&from.trans[std::size_t{f} * 3], 3, &to.trans[std::size_t{g} * 3]);
    std::copy_n(&from.pos[f * J * 3], J * 3, &to.pos[g * J * 3]);
}

// The time-shift ensemble (inbetween_settings::time_shift_views). View k sees the window moved by s_k
// frames (s = 0, +S, -S, +2S, ...): its frame i is the window's frame i + s_k; frames past either end of
// the window repeat the end frame and are hidden (the model's window is as long as the input's, so a shift
// leaves part of it without data, as the training padded short clips). Each view is in-betweened on its
// own (with the mirror average when set), so the model places the hidden frames at another phase of its
// window and the views' errors are partly independent (as the mirror image's are). Every hidden run (a
// maximal stretch of hidden frames) is averaged over the views that contain it together with its bordering
// observed frames: the weights are constant along a run, and at its borders every view equals the input
// (honour_constraints), so the average stays continuous. Views that contain no run are not solved.
inline prep_result run_time_shifted(const model& m, const skeleton& skel, const motion_window& target,
                                    const std::vector<std::uint8_t>& observed, const inbetween_settings& settings,
                                    inbetween_outcome& out, inbetween_scratch& scratch) {
    const auto t0 = std::chrono::steady_clock::now();
    const long long W = target.frames, S = settings.time_shift_frames;
    if (S < 1 || S >= W) return prep_fail("the time shift must be 1 to the window's frames - 1");
    // Hidden runs [a, b] and the frames a view must contain to average a run: its borders.
    struct run {
        long long a, b, lo, hi;
        std::uint32_t views;
    };
    std::vector<run> runs;
    for (long long f = 0; f < W; ++f)
        if (!observed[std::size_t(f)] && (f == 0 || observed[std::size_t(f - 1)])) {
            long long b = f;
            while (b + 1 < W && !observed[std::size_t(b + 1)]) ++b;
            runs.push_back({f, b, std::max(f - 1, 0LL), std::min(b + 1, W - 1), 1});
        }
    inbetween_settings one = settings;
    one.time_shift_views = 1;
    one.lock_feet = false;
    prep_result pr = run_inbetween_with(m, skel, target, observed, one, out, scratch);  // view 0: the window itself
    if (!pr) return pr;
    const fk_skeleton k = fk_skeleton_of(skel);
    for (std::uint32_t v = 1; v < settings.time_shift_views; ++v) {
        const long long s = (v % 2 ? 1 : -1) * S * ((v + 1) / 2);
        if (s >= W || -s >= W) break;
        const long long first = std::max(0LL, s), end = std::min(W, W + s);  // window frames the view holds
        bool useful = false;
        for (const run& r : runs) useful = useful || (r.lo >= first && r.hi < end);
        if (!useful) continue;
        motion_window view;
        view.resize(target.frames, target.joints);
        view.fps = target.fps;
        view.first_frame = target.first_frame + s;
        std::vector<std::uint8_t> vo(target.frames, 0);
        for (long long i = 0; i < W; ++i) {
            const long long f = std::min(std::max(i + s, 0LL), W - 1);
            copy_window_frame(target, std::uint32_t(f), view, std::uint32_t(i));
            vo[std::size_t(i)] = f == i + s ? observed[std::size_t(f)] : 0;
        }
        inbetween_outcome vr;
        pr = run_inbetween_with(m, skel, view, vo, one, vr, scratch);
        if (!pr) return prep_fail("time-shifted view " + std::to_string(s) + ": " + pr.message);
        out.solve_ms += vr.solve_ms;
        out.direct_ms += vr.direct_ms;
        motion_window mapped = out.motion;
        for (long long f = first; f < end; ++f) copy_window_frame(vr.motion, std::uint32_t(f - s), mapped, std::uint32_t(f));
        // Runs with the same number of views so far take this one at the same weight: one blend per count.
        for (std::uint32_t c = 1; c <= v; ++c) {
            std::vector<std::uint8_t> keep(target.frames, 1);
            bool any = false;
            for (const run& r : runs)
                if (r.views == c && r.lo >= first && r.hi < end) {
                    for (long long f = r.a; f <= r.b; ++f) keep[std::size_t(f)] = 0;
                    any = true;
                }
            if (!any) continue;
            motion_span span = out.motion.span();
            const result br = blend_motions(mapped.view(false), keep.data(), 1.0f / float(c + 1), span, k.parents.data(),
                                            k.offsets.data());
            if (!br) return prep_fail(std::string("blend_motions: ") + br.message);
        }
        for (run& r : runs)
            if (r.lo >= first && r.hi < end) ++r.views;
    }
    if (settings.lock_feet) {
        pr = lock_cmu_feet(skel, observed, out.motion);
        if (!pr) return pr;
    }
    out.total_ms = ms_since(t0);
    return prep_result();
}

inline prep_result run_inbetween_with(const model& m, const skeleton& skel, const motion_window& target,
                                      const std::vector<std::uint8_t>& observed, const inbetween_settings& settings,
                                      inbetween_outcome& out, inbetween_scratch& scratch) {
    out = inbetween_outcome();
    if (observed.size() != target.frames) return prep_fail("the mask has a different length than the window");
    const fk_skeleton k = fk_skeleton_of(skel);
    if (k.parents.size() != target.joints) return prep_fail("the skeleton has a different joint count than the window");
    out.motion.resize(target.frames, target.joints);
    out.motion.fps = target.fps;
    out.motion.first_frame = target.first_frame;
    motion_span span = out.motion.span();
    const auto t0 = std::chrono::steady_clock::now();
    if (settings.method == inbetween_method::slerp || settings.method == inbetween_method::inertialization) {
        const result r = settings.method == inbetween_method::slerp
                             ? slerp_inbetween(target.view(), observed.data(), span, k.parents.data(), k.offsets.data())
                             : inertialize_inbetween(target.view(), observed.data(), span, k.parents.data(), k.offsets.data());
        if (!r) return prep_fail(std::string(method_name(settings.method)) + ": " + r.message);
        if (settings.lock_feet) {
            const prep_result lr = lock_cmu_feet(skel, observed, out.motion);
            if (!lr) return lr;
        }
        out.total_ms = impl::ms_since(t0);
        return prep_result();
    }
    // direct is nemf with the in-betweening encoders' z and no iterations (the same views, SLERP blend and
    // foot locking when set).
    const bool direct = settings.method == inbetween_method::direct;
    if (direct && !m.has_inbetween_encoders())
        return prep_fail("the model has no in-betweening encoders (LENM, GENM; weights_format.md section 13): "
                         "make them with nemf_tools.direct");
    // nemf
    if (settings.time_shift_views > 1) return run_time_shifted(m, skel, target, observed, settings, out, scratch);
    if (settings.mirror_average) {
        // The window and its mirror image, each in-betweened on its own; the second is mirrored back and the
        // two are averaged on the hidden frames (blend_motions, weight 1/2). Their errors are partly
        // independent (README: In-betweening). Solving both from the inertialization in-between as well
        // (four views) added less than 1 %.
        inbetween_settings one = settings;
        one.mirror_average = one.lock_feet = false;
        motion_window mt, back;
        inbetween_outcome om;
        prep_result pr = mirror_window(target, skel, mt);
        if (pr) pr = run_inbetween_with(m, skel, target, observed, one, out, scratch);
        if (pr) pr = run_inbetween_with(m, skel, mt, observed, one, om, scratch);
        if (pr) pr = mirror_window(om.motion, skel, back);
        if (!pr) return pr;
        motion_span span2 = out.motion.span();
        const result br = blend_motions(back.view(false), observed.data(), 0.5f, span2, k.parents.data(), k.offsets.data());
        if (!br) return prep_fail(std::string("blend_motions: ") + br.message);
        if (settings.lock_feet) {
            const prep_result lr = lock_cmu_feet(skel, observed, out.motion);
            if (!lr) return lr;
        }
        out.solve_ms += om.solve_ms;
        out.direct_ms += om.direct_ms;
        out.total_ms = impl::ms_since(t0);
        return prep_result();
    }
    const architecture& a = m.arch();
    if (!m.has_skeleton() || m.skeleton().num_joints != target.joints)
        return prep_fail("the model's skeleton does not have the window's " + std::to_string(target.joints) + " joints");
    for (std::uint32_t j = 0; j < target.joints; ++j)
        if (skel.names[j] != m.skeleton().joint_name(j))
            return prep_fail("joint " + std::to_string(j) + " is '" + skel.names[j] + "' in the clip, '" +
                             m.skeleton().joint_name(j) + "' in the model");
    if (target.frames > a.clip_length) return prep_fail("the window is longer than the model's clip length");
    motion_window init;
    init.resize(target.frames, target.joints);
    init.fps = target.fps;
    motion_span is = init.span();
    result r = slerp_inbetween(target.view(), observed.data(), is, k.parents.data(), k.offsets.data());
    if (!r) return prep_fail(std::string("slerp initialisation: ") + r.message);
    prep_result pr;
    if (!direct && settings.oracle) {
        motion_features f;
        pr = features_of_window(skel, target, f);
        if (!pr) return pr;
        pr = encode_window(m, f, 0, out.z_l, out.z_g);
        if (!pr) return pr;
    } else if (direct || (settings.warm_start && m.has_inbetween_encoders())) {  // direct, or the solver starts from its z
        pr = direct_z(m, target, observed, k, out);
        if (!pr) return pr;
        out.warm_started = !direct;
    } else {
        motion_features f;
        pr = features_of_window(skel, init, f);
        if (!pr) return pr;
        pr = encode_window(m, f, 0, out.z_l, out.z_g);
        if (!pr) return pr;
    }
    solver_options opt = settings.solver;
    if (direct) opt.max_iterations = 0;
    out.energy.assign(opt.max_iterations, 0.0f);
    opt.energy_log = out.energy.empty() ? nullptr : out.energy.data();
    opt.energy_log_capacity = static_cast<std::uint32_t>(out.energy.size());
    aligned_bytes& ws = scratch.solver;
    if (opt.max_iterations > 0) {
        ws.resize(solver_workspace_size_bytes(m, target.frames));
        if (ws.size == 0) return prep_fail("the model cannot be solved over this window (solver_workspace_size_bytes is 0)");
        const auto ts = std::chrono::steady_clock::now();
        std::vector<std::uint8_t> all;  // the oracle solves on every frame of the target
        if (settings.oracle) all.assign(observed.size(), std::uint8_t{1});
        r = solve_latents(m, target.view(false), settings.oracle ? all.data() : observed.data(), opt, out.z_l.data(),
                          out.z_g.data(), ws.data, ws.size, out.report);
        out.solve_ms = impl::ms_since(ts);
        if (!r) return prep_fail(std::string("solve_latents: ") + r.message);
        out.energy.resize(std::min<std::size_t>(out.energy.size(), out.report.iterations));
    }
    std::uint32_t anchor_frame = 0;
    while (anchor_frame < target.frames && !observed[anchor_frame]) ++anchor_frame;
    if (anchor_frame == target.frames) return prep_fail("no frame is observed");
    const float* anchor = &target.trans[std::size_t{anchor_frame} * 3];
    aligned_bytes& dw = scratch.decode;
    dw.resize(decode_window_size_bytes(m, target.frames));
    if (dw.size == 0) return prep_fail("decode_window_size_bytes is 0 for this model and window");
    r = decode_window(m, out.z_l.data(), out.z_g.data(), anchor_frame, anchor, dw.data, dw.size, span);
    if (!r) return prep_fail(std::string("decode_window: ") + r.message);
    r = honour_constraints(target.view(), observed.data(), span, k.parents.data(), k.offsets.data());
    if (!r) return prep_fail(std::string("honour_constraints: ") + r.message);
    if (settings.slerp_blend > 0.0f) {
        r = blend_motions(init.view(false), observed.data(), settings.slerp_blend, span, k.parents.data(), k.offsets.data());
        if (!r) return prep_fail(std::string("blend_motions: ") + r.message);
    }
    if (settings.lock_feet) {
        const prep_result lr = lock_cmu_feet(skel, observed, out.motion);
        if (!lr) return lr;
    }
    out.total_ms = impl::ms_since(t0);
    return prep_result();
}

}  // namespace impl

// Runs one method on `target` (window at the model's fps, positions over `skel`) with mask `observed`.
// direct: nemf::direct_latents (the in-betweening encoders LENM / GENM on the observed frames) -> decode_window
// -> honour_constraints, no iterations, for each view (mirror image, time shifts) as nemf's, then the views'
// average, the SLERP blend and lock_feet when set; an error when the model lacks LENM / GENM.
// nemf: SLERP in-between -> its features -> encoders (z = mu; with settings.warm_start and a model with
// LENM / GENM: direct_latents' z instead) -> solve_latents on the observed frames
// (target positions left to the solver's FK over the model's skeleton, so bone-length differences between
// the clip and the model do not pull on the rotations) -> decode_window (horizontal root anchored at the
// first observed frame's target) -> honour_constraints. Output positions are FK over `skel`.
inline prep_result run_inbetween(const model& m, const skeleton& skel, const motion_window& target,
                                 const std::vector<std::uint8_t>& observed, const inbetween_settings& settings,
                                 inbetween_outcome& out) {
    impl::inbetween_scratch scratch;
    return impl::run_inbetween_with(m, skel, target, observed, settings, out, scratch);
}

// The window as a reconstruction (for reconstruction_to_bvh): frames at w.fps.
inline reconstruction window_as_reconstruction(const motion_window& w) {
    reconstruction rec;
    rec.fps = w.fps;
    rec.frames = w.frames;
    rec.joints = w.joints;
    rec.window_starts = {w.first_frame};
    rec.window_frames = w.frames;
    rec.local_rot.assign(w.local_rot.begin(), w.local_rot.end());
    rec.root_rot.assign(w.root_rot.begin(), w.root_rot.end());
    rec.pos.assign(w.pos.begin(), w.pos.end());
    rec.trans.assign(w.trans.begin(), w.trans.end());
    rec.root_vel.assign(std::size_t{w.frames} * 3, 0.0);
    return rec;
}

// ---------------------------------------------------------------------------------------------
// Metrics. LaFAN1 (Harvey et al. 2020, the benchmark code released with the dataset):
// * L2P: per frame, the L2 norm over all joints and coordinates of the difference of global (world)
//   positions, each coordinate divided by the per-joint-coordinate std of a reference set; mean over
//   the evaluated frames. Positions are first canonicalised as LaFAN1 prepares its windows: the root's
//   mean horizontal position over the window moved to 0, then a rotation about the up axis (y) that
//   turns the root's forward (body z axis, projected) at the reference frame to +z; the ground truth's
//   transform is applied to both motions. Reference frame = the last observed frame before the first
//   hidden one (LaFAN1's last seed frame), 0 when frame 0 is hidden.
// * L2Q: per frame, the L2 norm over all joints of the difference of global quaternions (w-first:
//   world root orientation times the root-frame FK rotation); the ground truth's quaternions are made
//   continuous in time (w >= 0 at the first frame, then each frame's sign chosen nearest the previous)
//   and every predicted quaternion takes the sign nearest the ground truth's (sign-invariant distance).
// * NPSS: over the global quaternion channels (J x 4) of the evaluated sequence, the real part of the
//   DFT (numpy's fft, all N bins), squared, normalised per channel to sum 1; the L1 distance of the
//   cumulative sums (EMD) per channel, averaged with the ground truth's total power as weights
//   (npss_sums accumulates over windows for a power-weighted pooled value, as the batch in LaFAN1).
// * Evaluated frames: L2P, L2Q, position errors on the hidden frames; NPSS on the hidden frames in
//   order (gap mode) or on the whole window (keyframe mode); foot skating as the authors' src/evaluation.py: hidden
//   frames for gaps, all frames for keyframes.
struct position_normaliser {
    std::vector<double> mean, std;  // J x 3
};

struct npss_sums {
    double weighted_emd = 0.0, power = 0.0;
    void add(const npss_sums& o) { weighted_emd += o.weighted_emd, power += o.power; }
    double value() const { return power > 0.0 ? weighted_emd / power : 0.0; }
};

struct inbetween_metrics {
    std::size_t hidden_frames = 0;
    double l2p = 0.0, l2q = 0.0, npss = 0.0;
    npss_sums npss_parts;
    double global_position_cm = 0.0;   // mean over hidden frames and joints of |world position error|
    double local_position_cm = 0.0;    // the same on root-relative FK positions (the paper's MPE)
    double foot_skating_cm = 0.0, foot_skating_gt_cm = 0.0;
    std::size_t foot_skating_frames = 0;
    double observed_max_rotation_deg = 0.0, observed_max_position_mm = 0.0;  // observed frames vs target
};

// Reference frame of a mask (see above).
inline std::uint32_t reference_frame(const std::vector<std::uint8_t>& observed) {
    std::uint32_t f = 0;
    while (f < observed.size() && observed[f]) ++f;  // first hidden frame
    return f == 0 ? 0u : f - 1;
}

namespace impl {
inline void mat_mul(const double* a, const double* b, double* out) { m3::mul(a, b, out); }

// Angle between two rotations in degrees, accurate for small angles (acos of the trace is not):
// M = A^T B, atan2(|vee(M - M^T)| / 2, (trace M - 1) / 2).
inline double angle_deg(const double* A, const double* B) {
    double M[9];
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) M[3 * r + c] = A[r] * B[c] + A[3 + r] * B[3 + c] + A[6 + r] * B[6 + c];
    const double vx = M[7] - M[5], vy = M[2] - M[6], vz = M[3] - M[1];
    return std::atan2(0.5 * std::sqrt(vx * vx + vy * vy + vz * vz), 0.5 * (M[0] + M[4] + M[8] - 1.0)) * 180.0 /
           3.14159265358979323846;
}

// World rotation matrices (J x 9 per frame) of a window: R_root * root-frame FK rotation.
inline void world_rotations(const motion_window& w, const std::vector<int>& parents, std::vector<double>& out) {
    const std::size_t J = w.joints;
    out.assign(w.frames * J * 9, 0.0);
    std::vector<double> G(J * 9);
    double L[9], R[9];
    for (std::size_t f = 0; f < w.frames; ++f) {
        for (std::size_t j = 0; j < J; ++j) {
            for (int c = 0; c < 9; ++c) L[c] = w.local_rot[(f * J + j) * 9 + c];
            if (j == 0)
                for (int c = 0; c < 9; ++c) G[c] = L[c];
            else
                mat_mul(&G[9 * static_cast<std::size_t>(parents[j])], L, &G[9 * j]);
        }
        for (int c = 0; c < 9; ++c) R[c] = w.root_rot[f * 9 + c];
        for (std::size_t j = 0; j < J; ++j) mat_mul(R, &G[9 * j], &out[(f * J + j) * 9]);
    }
}
inline void world_positions(const motion_window& w, std::vector<double>& out) {
    const std::size_t J = w.joints;
    out.assign(w.frames * J * 3, 0.0);
    for (std::size_t f = 0; f < w.frames; ++f)
        for (std::size_t j = 0; j < J; ++j)
            for (int r = 0; r < 3; ++r) {
                double s = w.trans[f * 3 + r];
                for (int c = 0; c < 3; ++c) s += double(w.root_rot[f * 9 + 3 * r + c]) * double(w.pos[(f * J + j) * 3 + c]);
                out[(f * J + j) * 3 + r] = s;
            }
}
// LaFAN1-style canonical transform from the ground truth: x' = Y (x - c), c the root's mean
// horizontal position (y component 0), Y the rotation about y that turns the root's forward at `ref` to +z.
struct canonical_transform {
    double c[3] = {0, 0, 0};
    double Y[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    void apply(const double* x, double* out) const {
        const double d[3] = {x[0] - c[0], x[1] - c[1], x[2] - c[2]};
        m3::apply(Y, d, out);
    }
};
inline canonical_transform canonical_of(const motion_window& gt, std::uint32_t ref) {
    canonical_transform t;
    for (std::size_t f = 0; f < gt.frames; ++f) {
        t.c[0] += gt.trans[f * 3] / double(gt.frames);
        t.c[2] += gt.trans[f * 3 + 2] / double(gt.frames);
    }
    const float* R = &gt.root_rot[std::size_t{ref} * 9];
    const double fx = R[2], fz = R[8];  // body z axis in the world, horizontal part
    const double yaw = std::atan2(fx, fz);  // rotate by -yaw about y
    const double cy = std::cos(-yaw), sy = std::sin(-yaw);
    const double Y[9] = {cy, 0, sy, 0, 1, 0, -sy, 0, cy};
    for (int k = 0; k < 9; ++k) t.Y[k] = Y[k];
    return t;
}
inline void canonical_positions(const motion_window& w, const canonical_transform& t, std::vector<double>& out) {
    std::vector<double> wp;
    world_positions(w, wp);
    out.assign(wp.size(), 0.0);
    for (std::size_t i = 0; i < wp.size() / 3; ++i) t.apply(&wp[3 * i], &out[3 * i]);
}
}  // namespace impl

// Per-joint-coordinate mean and std (population) of canonicalised world positions over windows.
inline prep_result normaliser_from_windows(const std::vector<const motion_window*>& windows, std::uint32_t ref,
                                           position_normaliser& out) {
    out = position_normaliser();
    if (windows.empty()) return prep_fail("no windows for the position statistics");
    const std::size_t n = std::size_t{windows[0]->joints} * 3;
    std::vector<double> sum(n, 0.0), sq(n, 0.0);
    double count = 0.0;
    std::vector<double> p;
    for (const motion_window* w : windows) {
        if (std::size_t{w->joints} * 3 != n) return prep_fail("windows with different joint counts");
        impl::canonical_positions(*w, impl::canonical_of(*w, std::min(ref, w->frames - 1)), p);
        for (std::size_t i = 0; i < p.size(); ++i) {
            sum[i % n] += p[i];
            sq[i % n] += p[i] * p[i];
        }
        count += double(w->frames);
    }
    out.mean.resize(n);
    out.std.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
        out.mean[i] = sum[i] / count;
        const double var = sq[i] / count - out.mean[i] * out.mean[i];
        out.std[i] = var > 1e-12 ? std::sqrt(var) : 1.0;
    }
    return prep_result();
}

// NPSS parts of one sequence pair: T frames x D channels, frame-major.
inline npss_sums npss_of(const std::vector<double>& gt, const std::vector<double>& pred, std::size_t T, std::size_t D) {
    npss_sums s;
    if (T == 0 || D == 0) return s;
    std::vector<double> pg(T), pp(T), cosines(T * T);
    for (std::size_t k = 0; k < T; ++k)
        for (std::size_t t = 0; t < T; ++t)
            cosines[k * T + t] = std::cos(2.0 * 3.14159265358979323846 * double((k * t) % T) / double(T));
    for (std::size_t d = 0; d < D; ++d) {
        double tg = 0, tp = 0;
        for (std::size_t k = 0; k < T; ++k) {
            double cg = 0, cp = 0;
            for (std::size_t t = 0; t < T; ++t) {
                cg += gt[t * D + d] * cosines[k * T + t];
                cp += pred[t * D + d] * cosines[k * T + t];
            }
            pg[k] = cg * cg, pp[k] = cp * cp;
            tg += pg[k], tp += pp[k];
        }
        if (!(tg > 0.0)) continue;  // weight 0
        double cdf_g = 0, cdf_p = 0, emd = 0;
        for (std::size_t k = 0; k < T; ++k) {
            cdf_g += pg[k] / tg;
            cdf_p += tp > 0.0 ? pp[k] / tp : 0.0;
            emd += std::fabs(cdf_p - cdf_g);
        }
        s.weighted_emd += tg * emd;
        s.power += tg;
    }
    return s;
}

// Foot skating (the authors' src/evaluation.py, y up, the recon_metrics definition) of world positions over the frames
// flagged in `use`, velocities by estimate_linear_velocity over the whole window.
inline double foot_skating_on(const std::vector<double>& world, std::size_t frames, std::size_t J, const std::vector<int>& feet,
                              double floor, double fps, const std::vector<std::uint8_t>& use, std::size_t& used) {
    const double thr[4] = {0.08, 0.08, 0.04, 0.04};
    std::vector<double> v;
    linear_velocity(world, frames, J * 3, 1.0 / fps, v);
    double sum = 0.0;
    used = 0;
    for (std::size_t f = 0; f < frames; ++f) {
        if (!use[f]) continue;
        ++used;
        for (std::size_t k = 0; k < feet.size(); ++k) {
            const std::size_t j = static_cast<std::size_t>(feet[k]);
            const double* vv = &v[(f * J + j) * 3];
            const double disp = std::sqrt(vv[0] * vv[0] + vv[2] * vv[2]) / fps;
            const double h = world[(f * J + j) * 3 + 1] - floor;
            if (h < thr[k]) sum += disp * (2.0 - std::pow(2.0, std::min(std::max(h / thr[k], 0.0), 1.0))) * 100.0;
        }
    }
    return used ? sum / double(used * feet.size()) : 0.0;
}

// Metrics of `pred` against the ground truth `gt` (same window) under `observed`; `gap_mode` selects
// the frames of NPSS and foot skating (see above). `skel` names the feet and gives the parents.
inline prep_result inbetween_metrics_of(const motion_window& gt, const motion_window& pred,
                                        const std::vector<std::uint8_t>& observed, bool gap_mode,
                                        const position_normaliser& norm, const skeleton& skel, double floor_height,
                                        inbetween_metrics& out) {
    out = inbetween_metrics();
    const std::size_t T = gt.frames, J = gt.joints;
    if (pred.frames != T || pred.joints != J || observed.size() != T || skel.size() != J)
        return prep_fail("metrics: window, prediction, mask and skeleton sizes differ");
    if (norm.std.size() != J * 3) return prep_fail("metrics: the position statistics have another joint count");
    std::vector<std::uint8_t> hidden(T);
    for (std::size_t f = 0; f < T; ++f) hidden[f] = observed[f] ? 0 : 1;
    const std::uint32_t ref = reference_frame(observed);
    const impl::canonical_transform ct = impl::canonical_of(gt, ref);
    std::vector<double> pg, pp, wg, wp, rg, rp;
    impl::canonical_positions(gt, ct, pg);
    impl::canonical_positions(pred, ct, pp);
    impl::world_positions(gt, wg);
    impl::world_positions(pred, wp);
    impl::world_rotations(gt, skel.parents, rg);
    impl::world_rotations(pred, skel.parents, rp);
    // Quaternions: gt continuous in time, pred signed nearest gt.
    std::vector<double> qg(T * J * 4), qp(T * J * 4);
    for (std::size_t f = 0; f < T; ++f)
        for (std::size_t j = 0; j < J; ++j) {
            double* a = &qg[(f * J + j) * 4];
            double* b = &qp[(f * J + j) * 4];
            rot::quat_from_matrix(&rg[(f * J + j) * 9], a);
            rot::quat_from_matrix(&rp[(f * J + j) * 9], b);
            if (f > 0) {
                const double* prev = &qg[((f - 1) * J + j) * 4];
                if (a[0] * prev[0] + a[1] * prev[1] + a[2] * prev[2] + a[3] * prev[3] < 0.0)
                    for (int c = 0; c < 4; ++c) a[c] = -a[c];
            }
            if (a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] < 0.0)
                for (int c = 0; c < 4; ++c) b[c] = -b[c];
        }
    double l2p = 0, l2q = 0, gpe = 0, lpe = 0;
    std::size_t nh = 0;
    for (std::size_t f = 0; f < T; ++f) {
        if (!hidden[f]) {
            for (std::size_t j = 0; j < J; ++j) {
                out.observed_max_rotation_deg = std::max(
                    out.observed_max_rotation_deg, impl::angle_deg(&rg[(f * J + j) * 9], &rp[(f * J + j) * 9]));
                for (int c = 0; c < 3; ++c)
                    out.observed_max_position_mm =
                        std::max(out.observed_max_position_mm, 1000.0 * std::fabs(wg[(f * J + j) * 3 + c] - wp[(f * J + j) * 3 + c]));
            }
            continue;
        }
        ++nh;
        double sp = 0, sq = 0;
        for (std::size_t j = 0; j < J; ++j) {
            double dg = 0, dl = 0;
            for (int c = 0; c < 3; ++c) {
                const std::size_t i = (f * J + j) * 3 + static_cast<std::size_t>(c);
                const double d = (pp[i] - pg[i]) / norm.std[j * 3 + static_cast<std::size_t>(c)];
                sp += d * d;
                dg += (wp[i] - wg[i]) * (wp[i] - wg[i]);
                const double e = double(pred.pos[i]) - double(gt.pos[i]);
                dl += e * e;
            }
            gpe += std::sqrt(dg);
            lpe += std::sqrt(dl);
            for (int c = 0; c < 4; ++c) {
                const double d = qp[(f * J + j) * 4 + static_cast<std::size_t>(c)] - qg[(f * J + j) * 4 + static_cast<std::size_t>(c)];
                sq += d * d;
            }
        }
        l2p += std::sqrt(sp);
        l2q += std::sqrt(sq);
    }
    out.hidden_frames = nh;
    if (nh) {
        out.l2p = l2p / double(nh);
        out.l2q = l2q / double(nh);
        out.global_position_cm = 100.0 * gpe / double(nh * J);
        out.local_position_cm = 100.0 * lpe / double(nh * J);
    }
    // NPSS sequence.
    std::vector<double> sg, sp;
    std::size_t n = 0;
    for (std::size_t f = 0; f < T; ++f) {
        if (gap_mode && !hidden[f]) continue;
        sg.insert(sg.end(), qg.begin() + long(f * J * 4), qg.begin() + long((f + 1) * J * 4));
        sp.insert(sp.end(), qp.begin() + long(f * J * 4), qp.begin() + long((f + 1) * J * 4));
        ++n;
    }
    out.npss_parts = npss_of(sg, sp, n, J * 4);
    out.npss = out.npss_parts.value();
    // Foot skating.
    std::vector<int> feet;
    const prep_result fr = skating_feet(skel, feet);
    if (!fr) return fr;
    std::vector<std::uint8_t> use = gap_mode ? hidden : std::vector<std::uint8_t>(T, 1);
    out.foot_skating_cm = foot_skating_on(wp, T, J, feet, floor_height, gt.fps, use, out.foot_skating_frames);
    std::size_t dummy = 0;
    out.foot_skating_gt_cm = foot_skating_on(wg, T, J, feet, floor_height, gt.fps, use, dummy);
    return prep_result();
}

// Windows of W frames over a prepared clip at stride `stride` (the last one aligned to the end;
// none when the clip is shorter than W).
inline std::vector<long long> evaluation_window_starts(std::size_t T, std::uint32_t W, std::uint32_t stride) {
    if (T < W) return {};
    return window_starts(T, W, stride);
}

}  // namespace motion
}  // namespace nemf
