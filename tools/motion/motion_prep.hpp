// nemf tools: motion preparation for training and evaluation (the authors' src/datasets/amass.py), in double precision.
// nemf_tools.motion is the Python twin; tests/tools/python/test_motion.py and the motion_features
// CTest entries check that both give the same features. See tools/motion/README.md.
//
// Pipeline (prepare_cmu() runs all of it):
//   bvh_clip --to_pose_sequence--> local rotations (Euler channels in file order) + translations
//            --drop_frames(1)-----> without the T-pose frame 0
//            --resample(30)-------> slerp of local rotations, linear translations, at t = i / 30 s
//            --select_joints------> the documented subset; constant joints folded exactly
//            --scale(0.0254/0.45)-> metres
//            --compute_features---> the authors' src/datasets/amass.py features; normalisation_stats(): the authors' src/datasets/amass.py
//
// Matrices are row-major double[9] acting on column vectors; global = parent * local.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <string>
#include <utility>
#include <vector>

#include "motion/bvh.hpp"
#include "nemf/rotations.hpp"
#include "nemf/skeleton.hpp"

namespace nemf {
namespace motion {

// ---------------------------------------------------------------------------------------------
// Small 3x3 helpers (row-major double[9]).
namespace m3 {
inline void identity(double* m) noexcept {
    for (int i = 0; i < 9; ++i) m[i] = (i % 4 == 0) ? 1.0 : 0.0;
}
inline void mul(const double* a, const double* b, double* out) noexcept {  // out must not alias
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) out[3 * r + c] = a[3 * r] * b[c] + a[3 * r + 1] * b[3 + c] + a[3 * r + 2] * b[6 + c];
}
inline void apply(const double* a, const double* v, double* out) noexcept {
    for (int r = 0; r < 3; ++r) out[r] = a[3 * r] * v[0] + a[3 * r + 1] * v[1] + a[3 * r + 2] * v[2];
}
// Rotation by `deg` degrees about axis 0 (x), 1 (y) or 2 (z).
inline void axis_rotation(int axis, double deg, double* m) noexcept {
    const double a = deg * (3.14159265358979323846 / 180.0);
    const double c = std::cos(a), s = std::sin(a);
    identity(m);
    const int i = (axis + 1) % 3, j = (axis + 2) % 3;
    m[3 * i + i] = c;
    m[3 * i + j] = -s;
    m[3 * j + i] = s;
    m[3 * j + j] = c;
}
}  // namespace m3

// ---------------------------------------------------------------------------------------------
struct skeleton {
    std::vector<std::string> names;
    std::vector<int> parents;     // parents[j] < j, parents[0] = -1
    std::vector<double> offsets;  // J x 3 (the BVH OFFSETs, or folded offsets after select_joints)
    // From the skeleton map prepare() used (empty on a skeleton no map prepared, which the tools read
    // with the CMU map's joints): the legs [hip, knee, ankle, toe] (left, right) and the mirror pairs.
    std::vector<std::array<std::string, 4>> feet;
    bool has_mirror = false;
    std::vector<std::pair<std::string, std::string>> mirror_pairs;
    std::vector<std::string> contacts;  // the map's 8 contact joints (empty: CMU's, feature_options' default)
    int up_axis = 1;
    std::size_t size() const noexcept { return names.size(); }
    int find(const std::string& n) const noexcept {
        for (std::size_t j = 0; j < names.size(); ++j)
            if (names[j] == n) return static_cast<int>(j);
        return -1;
    }
};

// Local transforms per frame and joint: rotation (parent-relative) and translation (the OFFSET,
// or the position channels where the joint has them; missing position axes keep the OFFSET's).
struct pose_sequence {
    skeleton skel;
    double fps = 0.0;
    std::size_t frames = 0;
    std::vector<double> rotations;     // frames x J x 9
    std::vector<double> translations;  // frames x J x 3
    std::size_t joints() const noexcept { return skel.size(); }
    const double* rot(std::size_t f, std::size_t j) const noexcept { return rotations.data() + (f * joints() + j) * 9; }
    double* rot(std::size_t f, std::size_t j) noexcept { return rotations.data() + (f * joints() + j) * 9; }
    const double* trans(std::size_t f, std::size_t j) const noexcept { return translations.data() + (f * joints() + j) * 3; }
    double* trans(std::size_t f, std::size_t j) noexcept { return translations.data() + (f * joints() + j) * 3; }
};

struct prep_result {
    bool ok = true;
    std::string message;
    explicit operator bool() const noexcept { return ok; }
};
inline prep_result prep_fail(const std::string& m) {
    prep_result r;
    r.ok = false;
    r.message = m;
    return r;
}

// Frame rate of a BVH frame time, snapped to the nearest integer when within 0.1% of it
// (CMU's ".0083333" is a truncated 1/120).
inline double frame_rate(double frame_time) noexcept {
    if (!(frame_time > 0.0)) return 0.0;
    const double f = 1.0 / frame_time, r = std::round(f);
    return (r > 0.0 && std::fabs(f - r) < 1e-3 * r) ? r : f;
}

// Euler channels -> local rotation matrices: channels c1 c2 c3 in file order give
// R = R_c1(a1) * R_c2(a2) * R_c3(a3) (degrees), the usual BVH reading.
inline prep_result to_pose_sequence(const bvh_clip& clip, pose_sequence& out) {
    out = pose_sequence();
    const std::size_t J = clip.joints.size();
    if (J == 0) return prep_fail("no joints");
    for (std::size_t j = 0; j < J; ++j) {
        const bvh_joint& jt = clip.joints[j];
        if ((j == 0) != (jt.parent < 0)) return prep_fail("a clip with one ROOT, first, is needed");
        out.skel.names.push_back(jt.name);
        out.skel.parents.push_back(jt.parent);
        out.skel.offsets.insert(out.skel.offsets.end(), jt.offset, jt.offset + 3);
    }
    out.fps = frame_rate(clip.frame_time);
    if (!(out.fps > 0.0)) return prep_fail("frame time must be positive");
    out.frames = clip.num_frames;
    out.rotations.resize(out.frames * J * 9);
    out.translations.resize(out.frames * J * 3);
    double a[9], b[9];
    for (std::size_t f = 0; f < out.frames; ++f) {
        const double* row = clip.frame(f);
        for (std::size_t j = 0; j < J; ++j) {
            const bvh_joint& jt = clip.joints[j];
            double* R = out.rot(f, j);
            double* T = out.trans(f, j);
            m3::identity(R);
            for (int k = 0; k < 3; ++k) T[k] = jt.offset[k];
            for (std::size_t c = 0; c < jt.channels.size(); ++c) {
                const double v = row[jt.first_channel + c];
                const channel ch = jt.channels[c];
                if (is_rotation(ch)) {
                    m3::axis_rotation(channel_axis(ch), v, a);
                    m3::mul(R, a, b);
                    for (int k = 0; k < 9; ++k) R[k] = b[k];
                } else {
                    T[channel_axis(ch)] = v;
                }
            }
        }
    }
    return prep_result();
}

// Keeps frames [first, frames).
inline void drop_frames(pose_sequence& s, std::size_t first) {
    if (first >= s.frames) first = s.frames;
    const std::size_t J = s.joints();
    s.rotations.erase(s.rotations.begin(), s.rotations.begin() + static_cast<std::ptrdiff_t>(first * J * 9));
    s.translations.erase(s.translations.begin(), s.translations.begin() + static_cast<std::ptrdiff_t>(first * J * 3));
    s.frames -= first;
}

// Resamples at t_i = i / fps (seconds from the first frame), i = 0 .. floor(duration * fps + 1e-9),
// duration = (frames - 1) / s.fps. Source position x = i * s.fps / fps, k = floor(x), u = x - k:
// rotations slerp (shortest arc, via w-first quaternions) between frames k and k+1, translations
// interpolate linearly; u = 0 copies frame k exactly.
inline prep_result resample(const pose_sequence& in, double fps, pose_sequence& out) {
    if (!(fps > 0.0) || !(in.fps > 0.0)) return prep_fail("frame rates must be positive");
    if (in.frames == 0) return prep_fail("no frames to resample");
    const std::size_t J = in.joints();
    const double duration = static_cast<double>(in.frames - 1) / in.fps;
    const std::size_t n = static_cast<std::size_t>(std::floor(duration * fps + 1e-9)) + 1;
    out.skel = in.skel;
    out.fps = fps;
    out.frames = n;
    out.rotations.assign(n * J * 9, 0.0);
    out.translations.assign(n * J * 3, 0.0);
    double qa[4], qb[4], q[4];
    for (std::size_t i = 0; i < n; ++i) {
        const double x = static_cast<double>(i) * in.fps / fps;
        std::size_t k = static_cast<std::size_t>(std::floor(x));
        double u = x - static_cast<double>(k);
        if (k >= in.frames - 1) k = in.frames - 1, u = 0.0;
        for (std::size_t j = 0; j < J; ++j) {
            double* R = out.rot(i, j);
            double* T = out.trans(i, j);
            if (u == 0.0) {
                for (int c = 0; c < 9; ++c) R[c] = in.rot(k, j)[c];
                for (int c = 0; c < 3; ++c) T[c] = in.trans(k, j)[c];
                continue;
            }
            rot::quat_from_matrix(in.rot(k, j), qa);
            rot::quat_from_matrix(in.rot(k + 1, j), qb);
            rot::quat_slerp(qa, qb, u, q);
            rot::matrix_from_quat(q, R);
            for (int c = 0; c < 3; ++c) T[c] = (1.0 - u) * in.trans(k, j)[c] + u * in.trans(k + 1, j)[c];
        }
    }
    return prep_result();
}

// The CMU (cgspeed MotionBuilder-friendly) subset: the 19 joints of the shipped model plus LowerBack
// and Neck, which are animated zero-offset joints whose children have offsets (folding them would
// move those children). Dropped: LHipJoint, RHipJoint, LeftShoulder, RightShoulder (zero offset,
// never animated in cmu_mb: folded exactly into their children) and the hand/finger/thumb leaves.
inline std::vector<std::string> cmu_subset() {
    return {"Hips",     "LeftUpLeg",    "LeftLeg",   "LeftFoot", "LeftToeBase", "RightUpLeg",  "RightLeg",
            "RightFoot", "RightToeBase", "LowerBack", "Spine",    "Spine1",      "Neck",        "Neck1",
            "Head",     "LeftArm",      "LeftForeArm", "LeftHand", "RightArm",  "RightForeArm", "RightHand"};
}
// The eight contact joints in the reference's CONTACTS_IDX order (SMPL L_Ankle, R_Ankle, L_Foot,
// R_Foot, L_Wrist, R_Wrist, L_Knee, R_Knee).
inline std::vector<std::string> cmu_contact_joints() {
    return {"LeftFoot", "RightFoot", "LeftToeBase", "RightToeBase", "LeftHand", "RightHand", "LeftLeg", "RightLeg"};
}
// CMU lengths are in units of 0.45 inch ("units: length 0.45" in the ASF files): 0.0254/0.45 m.
constexpr double cmu_unit_to_metres = 0.0254 / 0.45;

// Keeps the named joints in the order of `keep` (a kept joint's nearest kept ancestor must come before it,
// and only the first has none: the new root), renamed to `rename` when given. A kept joint's new local
// transform is the product of the dropped joints' transforms between it and its nearest kept ancestor (for
// the new root: every joint above it), times its own: exact FK of the kept joints, per frame. Its new
// offset must then be the same in every frame (within 1e-9 of the clip's length scale): otherwise a
// dropped joint was animated and moves it, and the call fails naming the joint to keep.
inline prep_result select_joints(const pose_sequence& in, const std::vector<std::string>& keep, pose_sequence& out,
                                 const std::vector<std::string>* rename = nullptr) {
    const std::size_t J = in.joints();
    if (keep.empty()) return prep_fail("no joints to keep");
    if (rename != nullptr && rename->size() != keep.size()) return prep_fail("rename: one name per kept joint");
    std::vector<int> new_index(J, -1);
    std::vector<std::size_t> kept;
    for (const std::string& n : keep) {
        const int j = in.skel.find(n);
        if (j < 0) return prep_fail("joint '" + n + "' is not in the clip");
        if (new_index[static_cast<std::size_t>(j)] >= 0) return prep_fail("joint '" + n + "' is named twice");
        new_index[static_cast<std::size_t>(j)] = static_cast<int>(kept.size());
        kept.push_back(static_cast<std::size_t>(j));
    }
    const std::size_t K = kept.size();
    pose_sequence r;
    for (std::size_t k = 0; k < K; ++k) r.skel.names.push_back(rename != nullptr ? (*rename)[k] : in.skel.names[kept[k]]);
    r.fps = in.fps;
    r.frames = in.frames;
    r.rotations.assign(in.frames * K * 9, 0.0);
    r.translations.assign(in.frames * K * 3, 0.0);
    double scale = 0.0;
    for (double v : in.skel.offsets) scale = std::fmax(scale, std::fabs(v));
    const double tol = 1e-9 * (scale > 1.0 ? scale : 1.0);
    for (std::size_t kk = 0; kk < K; ++kk) {
        const std::size_t j = kept[kk];
        std::vector<std::size_t> path;  // dropped joints from the kept ancestor (or the clip's root) down to j's parent
        int p = in.skel.parents[j];
        while (p >= 0 && new_index[static_cast<std::size_t>(p)] < 0) {
            path.insert(path.begin(), static_cast<std::size_t>(p));
            p = in.skel.parents[static_cast<std::size_t>(p)];
        }
        if (kk > 0 && p < 0)
            return prep_fail("joint '" + in.skel.names[j] + "' has no kept ancestor: the first joint must be the root of the others");
        if (p >= 0 && new_index[static_cast<std::size_t>(p)] >= static_cast<int>(kk))
            return prep_fail("joint '" + in.skel.names[j] + "' is listed before its parent '" +
                             in.skel.names[static_cast<std::size_t>(p)] + "'");
        r.skel.parents.push_back(p < 0 ? -1 : new_index[static_cast<std::size_t>(p)]);
        for (std::size_t f = 0; f < in.frames; ++f) {
            double R[9], T[3], tmp[9], v[3];
            m3::identity(R);
            T[0] = T[1] = T[2] = 0.0;
            path.push_back(j);
            for (std::size_t d : path) {  // (R, T) = (R, T) * (R_d, T_d)
                m3::apply(R, in.trans(f, d), v);
                for (int c = 0; c < 3; ++c) T[c] += v[c];
                m3::mul(R, in.rot(f, d), tmp);
                for (int c = 0; c < 9; ++c) R[c] = tmp[c];
            }
            path.pop_back();
            for (int c = 0; c < 9; ++c) r.rot(f, kk)[c] = R[c];
            for (int c = 0; c < 3; ++c) r.trans(f, kk)[c] = T[c];
            if (kk > 0 && f > 0)
                for (int c = 0; c < 3; ++c)
                    if (std::fabs(T[c] - r.trans(0, kk)[c]) > tol) {
                        if (path.empty())
                            return prep_fail("joint '" + in.skel.names[j] + "' has position channels that change (frame " +
                                             std::to_string(f) + "): only the root may move; the map expects a fixed offset");
                        return prep_fail("joint '" + in.skel.names[j] + "' moves relative to its kept parent (frame " +
                                         std::to_string(f) + "): keep '" + in.skel.names[path.back()] + "'");
                    }
        }
        const double* o = kk == 0 ? in.skel.offsets.data() + 3 * j : r.trans(0, kk);
        r.skel.offsets.insert(r.skel.offsets.end(), o, o + 3);
    }
    r.skel.offsets[0] = r.skel.offsets[1] = r.skel.offsets[2] = 0.0;  // the root offset is not used by FK
    out = std::move(r);
    return prep_result();
}

inline void scale_lengths(pose_sequence& s, double factor) {
    for (double& v : s.skel.offsets) v *= factor;
    for (double& v : s.translations) v *= factor;
}

// World FK of a pose sequence (root translation and rotation included): positions frames x J x 3.
inline void world_positions(const pose_sequence& s, std::vector<double>& pos) {
    const std::size_t J = s.joints();
    pos.assign(s.frames * J * 3, 0.0);
    std::vector<double> G(J * 9);
    for (std::size_t f = 0; f < s.frames; ++f) {
        double* P = pos.data() + f * J * 3;
        for (std::size_t j = 0; j < J; ++j) {
            const int p = s.skel.parents[j];
            if (p < 0) {
                for (int c = 0; c < 9; ++c) G[9 * j + c] = s.rot(f, j)[c];
                for (int c = 0; c < 3; ++c) P[3 * j + c] = s.trans(f, j)[c];
                continue;
            }
            const std::size_t q = static_cast<std::size_t>(p);
            fk::fk_step(&G[9 * q], &P[3 * q], s.rot(f, j), s.trans(f, j), &G[9 * j], &P[3 * j]);
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Features (the authors' src/datasets/amass.py), one array per key, frames x per_frame values, row-major.
struct feature_array {
    std::string name;
    std::vector<std::size_t> shape;  // per-frame shape, e.g. {J, 6}
    std::vector<double> data;        // frames x prod(shape)
    std::size_t per_frame() const noexcept {
        std::size_t n = 1;
        for (std::size_t d : shape) n *= d;
        return n;
    }
};

struct motion_features {
    std::size_t frames = 0;
    double fps = 0.0;
    double floor_height = 0.0;  // the floor used for contacts (world up coordinate, metres)
    std::vector<std::string> joint_names;
    std::vector<feature_array> arrays;  // in feature_keys() order
    const feature_array* find(const std::string& n) const noexcept {
        for (const feature_array& a : arrays)
            if (a.name == n) return &a;
        return nullptr;
    }
};

// Key order of motion_features::arrays and of the files the tests exchange.
inline std::vector<std::string> feature_keys() {
    return {"root_orient", "rotmat", "rot6d", "angular", "pos", "global_xform",
            "velocity",    "trans",  "root_vel", "height", "contacts"};
}

struct feature_options {
    int up_axis = 1;                        // world up: BVH files (CMU included) are y-up
    std::vector<std::string> contact_joints = cmu_contact_joints();
    std::vector<double> contact_heights = {0.08, 0.08, 0.04, 0.04, 0.08, 0.08, 0.10, 0.10};  // metres above the floor
    double contact_speed = 0.15;            // m/s (5 mm per 30 fps frame)
    // Floor: estimated per clip (as HuMoR estimates a floor per sequence) as the 5th percentile
    // (lower nearest rank, index floor(0.05 * (n - 1)) of the sorted values) of the heights of the
    // floor joints over all frames: about where a planted toe joint sits. Or a given height.
    bool estimate_floor = true;
    std::vector<std::string> floor_joints = {"LeftToeBase", "RightToeBase"};
    double floor_height = 0.0;              // used when estimate_floor is false
};

// estimate_linear_velocity (the authors' src/datasets/amass.py): forward difference at frame 0, central in the middle, backward
// at the end; x is frames x n. One frame gives zeros.
inline void linear_velocity(const std::vector<double>& x, std::size_t frames, std::size_t n, double dt, std::vector<double>& v) {
    v.assign(frames * n, 0.0);
    if (frames < 2) return;
    for (std::size_t f = 0; f < frames; ++f) {
        const std::size_t a = f == 0 ? 0 : f - 1, b = f + 1 == frames ? f : f + 1;
        const double h = static_cast<double>(b - a) * dt;
        for (std::size_t i = 0; i < n; ++i) v[f * n + i] = (x[b * n + i] - x[a * n + i]) / h;
    }
}

inline void rotation_to_6d(const double* m, double* d6) noexcept {
    for (int c = 0; c < 6; ++c) d6[c] = m[c];  // rows-6D: [R00 R01 R02 R10 R11 R12]
}

// The floor estimate of feature_options: the 5th percentile (lower nearest rank, index floor(0.05 (n - 1)) of
// the sorted values) of floor-joint heights; sorts `heights`, which must not be empty.
inline double floor_percentile(std::vector<double>& heights) {
    std::sort(heights.begin(), heights.end());
    return heights[static_cast<std::size_t>(std::floor(0.05 * static_cast<double>(heights.size() - 1)))];
}

// s: the subset in metres, at the model's frame rate (the output of the pipeline above).
inline prep_result compute_features(const pose_sequence& s, motion_features& out, const feature_options& opt = {}) {
    const std::size_t T = s.frames, J = s.joints();
    if (T == 0 || J == 0) return prep_fail("empty sequence");
    if (opt.up_axis < 0 || opt.up_axis > 2) return prep_fail("bad up axis");
    if (opt.contact_heights.size() != opt.contact_joints.size()) return prep_fail("one contact height per contact joint");
    std::vector<std::size_t> cj;
    for (const std::string& n : opt.contact_joints) {
        const int j = s.skel.find(n);
        if (j < 0) return prep_fail("contact joint '" + n + "' is not in the skeleton");
        cj.push_back(static_cast<std::size_t>(j));
    }
    const double dt = 1.0 / s.fps;
    const std::size_t C = cj.size();
    std::vector<double> root_orient(T * 6), rotmat(T * J * 9), rot6d(T * J * 6), pos(T * J * 3), gx(T * J * 6),
        trans(T * 3), height(T * J), world(T * J * 3), contacts(T * C);
    std::vector<double> G(J * 9);
    double v[3];
    for (std::size_t f = 0; f < T; ++f) {
        const double* Rr = s.rot(f, 0);
        const double* tr = s.trans(f, 0);
        rotation_to_6d(Rr, &root_orient[f * 6]);
        for (int c = 0; c < 3; ++c) trans[f * 3 + c] = tr[c];
        double* L = &rotmat[f * J * 9];
        double* P = &pos[f * J * 3];
        for (std::size_t j = 0; j < J; ++j) {
            if (j == 0) {
                m3::identity(L);  // unified orientation: the root's local rotation is factored out
            } else {
                for (int c = 0; c < 9; ++c) L[9 * j + c] = s.rot(f, j)[c];
            }
            rotation_to_6d(L + 9 * j, &rot6d[(f * J + j) * 6]);
            const int p = s.skel.parents[j];
            if (p < 0) {
                for (int c = 0; c < 9; ++c) G[9 * j + c] = L[9 * j + c];
                P[3 * j] = P[3 * j + 1] = P[3 * j + 2] = 0.0;
            } else {
                const std::size_t q = static_cast<std::size_t>(p);
                fk::fk_step(&G[9 * q], &P[3 * q], L + 9 * j, &s.skel.offsets[3 * j], &G[9 * j], &P[3 * j]);
            }
            rotation_to_6d(&G[9 * j], &gx[(f * J + j) * 6]);
            m3::apply(Rr, P + 3 * j, v);  // world = R_root * pos + trans
            for (int c = 0; c < 3; ++c) world[(f * J + j) * 3 + c] = v[c] + tr[c];
            height[f * J + j] = world[(f * J + j) * 3 + static_cast<std::size_t>(opt.up_axis)];
        }
    }
    // angular (estimate_angular_velocity): dR by the same differences, W = dR * R^T.
    double floor = opt.floor_height;
    if (opt.estimate_floor) {
        std::vector<double> hs;
        for (const std::string& n : opt.floor_joints) {
            const int j = s.skel.find(n);
            if (j < 0) return prep_fail("floor joint '" + n + "' is not in the skeleton");
            for (std::size_t f = 0; f < T; ++f) hs.push_back(height[f * J + static_cast<std::size_t>(j)]);
        }
        if (hs.empty()) return prep_fail("no floor joints");
        floor = floor_percentile(hs);
    }
    std::vector<double> dR, angular(T * J * 3), velocity, root_vel, world_vel;
    linear_velocity(rotmat, T, J * 9, dt, dR);
    for (std::size_t i = 0; i < T * J; ++i) {
        const double* D = &dR[i * 9];
        const double* R = &rotmat[i * 9];
        double W[9];
        for (int r = 0; r < 3; ++r)
            for (int c = 0; c < 3; ++c) W[3 * r + c] = D[3 * r] * R[3 * c] + D[3 * r + 1] * R[3 * c + 1] + D[3 * r + 2] * R[3 * c + 2];
        angular[i * 3 + 0] = (W[7] - W[5]) / 2.0;
        angular[i * 3 + 1] = (W[2] - W[6]) / 2.0;
        angular[i * 3 + 2] = (W[3] - W[1]) / 2.0;
    }
    linear_velocity(pos, T, J * 3, dt, velocity);
    linear_velocity(trans, T, 3, dt, root_vel);
    linear_velocity(world, T, J * 3, dt, world_vel);
    for (std::size_t f = 0; f < T; ++f)
        for (std::size_t k = 0; k < C; ++k) {
            const std::size_t j = cj[k];
            const double* wv = &world_vel[(f * J + j) * 3];
            const double speed = std::sqrt(wv[0] * wv[0] + wv[1] * wv[1] + wv[2] * wv[2]);
            const double h = height[f * J + j] - floor;
            contacts[f * C + k] = (speed < opt.contact_speed && h < opt.contact_heights[k]) ? 1.0 : 0.0;
        }

    out = motion_features();
    out.frames = T;
    out.fps = s.fps;
    out.floor_height = floor;
    out.joint_names = s.skel.names;
    auto add = [&out](const char* name, std::vector<std::size_t> shape, std::vector<double>& data) {
        feature_array a;
        a.name = name;
        a.shape = std::move(shape);
        a.data.swap(data);
        out.arrays.push_back(std::move(a));
    };
    add("root_orient", {6}, root_orient);
    add("rotmat", {J, 3, 3}, rotmat);
    add("rot6d", {J, 6}, rot6d);
    add("angular", {J, 3}, angular);
    add("pos", {J, 3}, pos);
    add("global_xform", {J, 6}, gx);
    add("velocity", {J, 3}, velocity);
    add("trans", {3}, trans);
    add("root_vel", {3}, root_vel);
    add("height", {J}, height);
    add("contacts", {C}, contacts);
    return prep_result();
}

// Normalisation statistics (the authors' src/datasets/amass.py): per key, per channel, mean and population std over
// every frame of every clip; a std of exactly 0 becomes 1. Accumulated in double, two passes.
struct feature_stats {
    std::vector<feature_array> mean, std;  // data: one frame's worth (prod(shape) values)
};

inline prep_result normalisation_stats(const std::vector<const motion_features*>& clips, feature_stats& out) {
    out = feature_stats();
    if (clips.empty()) return prep_fail("no clips");
    for (const feature_array& a0 : clips[0]->arrays) {
        const std::size_t n = a0.per_frame();
        std::vector<double> sum(n, 0.0), sq(n, 0.0);
        double count = 0.0;
        for (const motion_features* c : clips) {
            const feature_array* a = c->find(a0.name);
            if (!a || a->per_frame() != n) return prep_fail("clips with different feature shapes");
            for (std::size_t i = 0; i < a->data.size(); ++i) sum[i % n] += a->data[i];
            count += static_cast<double>(a->data.size() / n);
        }
        for (double& x : sum) x /= count;
        for (const motion_features* c : clips) {
            const feature_array* a = c->find(a0.name);
            for (std::size_t i = 0; i < a->data.size(); ++i) {
                const double d = a->data[i] - sum[i % n];
                sq[i % n] += d * d;
            }
        }
        for (double& x : sq) {
            x = std::sqrt(x / count);
            if (x == 0.0) x = 1.0;
        }
        feature_array m, s;
        m.name = s.name = a0.name;
        m.shape = s.shape = a0.shape;
        m.data = std::move(sum);
        s.data = std::move(sq);
        out.mean.push_back(std::move(m));
        out.std.push_back(std::move(s));
    }
    return prep_result();
}

// A skeleton map (weights_format.md §11; models/maps/*.json; motion/skeleton_map_json.hpp reads one): the
// model's joints and the source BVH joints they read, the unit, up axis, contacts, legs and mirror.
struct skeleton_map {
    std::string name;
    double unit_to_metres = 1.0;
    int up_axis = 1;
    std::vector<std::string> model, source;              // model joint i reads source joint i
    std::vector<std::string> contacts;                   // 8 model joints, the reference's CONTACTS_IDX order
    std::vector<std::array<std::string, 4>> feet;        // [hip, knee, ankle, toe] left, right
    bool has_mirror = false;                             // mirror plane x = 0 of the world and every joint frame
    std::vector<std::pair<std::string, std::string>> mirror_pairs;
    std::vector<std::string> untwist;

    // The features' options: contacts, up axis, the toes as floor joints.
    feature_options features() const {
        feature_options o;
        o.up_axis = up_axis;
        o.contact_joints = contacts;
        if (feet.size() == 2) o.floor_joints = {feet[0][3], feet[1][3]};
        return o;
    }
};

// The CMU cgspeed map, as models/maps/cmu_cgspeed.json says (a test compares the two): what the tools use
// for a model without a SMAP section whose joints are these.
inline skeleton_map cmu_map() {
    skeleton_map m;
    m.name = "cmu-cgspeed";
    m.unit_to_metres = cmu_unit_to_metres;
    m.up_axis = 1;
    m.model = cmu_subset();
    m.source = m.model;
    m.contacts = cmu_contact_joints();
    m.feet = {{"LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase"}, {"RightUpLeg", "RightLeg", "RightFoot", "RightToeBase"}};
    m.has_mirror = true;
    m.mirror_pairs = {{"LeftUpLeg", "RightUpLeg"}, {"LeftLeg", "RightLeg"},         {"LeftFoot", "RightFoot"},
                      {"LeftToeBase", "RightToeBase"}, {"LeftArm", "RightArm"}, {"LeftForeArm", "RightForeArm"},
                      {"LeftHand", "RightHand"}};
    m.untwist = {"LeftFoot", "RightFoot", "LeftHand", "RightHand"};
    return m;
}

// The foot-skating joints (the authors' src/evaluation.py order: left ankle, right ankle, left toe, right
// toe) as indices into `skel`, from its map's legs (the CMU names on a skeleton no map prepared).
inline prep_result skating_feet(const skeleton& skel, std::vector<int>& out) {
    std::vector<std::string> names = {"LeftFoot", "RightFoot", "LeftToeBase", "RightToeBase"};
    if (skel.feet.size() == 2) names = {skel.feet[0][2], skel.feet[1][2], skel.feet[0][3], skel.feet[1][3]};
    out.clear();
    for (const std::string& n : names) {
        const int j = skel.find(n);
        if (j < 0) return prep_fail("no foot joint '" + n + "'");
        out.push_back(j);
    }
    return prep_result();
}

// What happens to a clip's frame 0 (--first-frame): auto_detect drops it only when first_frame_is_rest().
enum class first_frame { auto_detect, motion, rest };
inline bool parse_first_frame(const std::string& s, first_frame& out) {
    if (s == "auto") out = first_frame::auto_detect;
    else if (s == "motion") out = first_frame::motion;
    else if (s == "rest") out = first_frame::rest;
    else return false;
    return true;
}

// The auto rule (nemf_tools.motion.first_frame_is_rest is the same): frame 0 is a rest pose written before
// the motion (the CMU conversions' T-pose) when every rotation channel of frame 0 is a whole number of
// degrees, the root's rotation channels are all 0, and some joint's local rotation differs from frame 1's
// by at least 10 degrees. Captured frames have fractional angles; a hand-set rest pose does not. All 78
// cmu_mb clips qualify and none of the 712 Bandai Namco clips does (tests/tools/python/test_motion.py).
inline bool first_frame_is_rest(const bvh_clip& clip) {
    if (clip.num_frames < 2 || clip.joints.empty()) return false;
    const double* f0 = clip.frame(0);
    for (const bvh_joint& jt : clip.joints)
        for (std::size_t c = 0; c < jt.channels.size(); ++c)
            if (is_rotation(jt.channels[c])) {
                const double v = f0[jt.first_channel + c];
                if (v != std::round(v) || (jt.parent < 0 && v != 0.0)) return false;
            }
    pose_sequence s;
    if (!to_pose_sequence(clip, s)) return false;
    double worst = 0.0;
    for (std::size_t j = 0; j < s.joints(); ++j) {
        const double* A = s.rot(0, j);
        const double* B = s.rot(1, j);
        double tr = 0.0;
        for (int k = 0; k < 9; ++k) tr += A[k] * B[k];  // trace(A^T B)
        double c = (tr - 1.0) * 0.5;
        c = c > 1.0 ? 1.0 : (c < -1.0 ? -1.0 : c);
        worst = std::fmax(worst, std::acos(c) * (180.0 / 3.14159265358979323846));
    }
    return worst >= 10.0;
}

// A prepared clip: the map's joints (model names), metres, at fps, and its features.
struct prepared_clip {
    pose_sequence poses;  // subset, metres, at fps
    motion_features features;
    bool dropped_first_frame = false;  // frame 0 was removed as a rest pose
};

// The whole pipeline: Euler -> matrices, frame 0 dropped per `ff`, resample to `fps`, the map's joints
// (renamed to the model's), metres, features. `opt`: feature options other than the map's (tests).
inline prep_result prepare(const bvh_clip& clip, const skeleton_map& map, prepared_clip& out, double fps = 30.0,
                           first_frame ff = first_frame::auto_detect, const feature_options* opt = nullptr) {
    pose_sequence raw, rs;
    prep_result r = to_pose_sequence(clip, raw);
    if (!r) return r;
    const bool drop = ff == first_frame::rest || (ff == first_frame::auto_detect && first_frame_is_rest(clip));
    if (raw.frames < (drop ? 3u : 2u))
        return prep_fail(drop ? "need the rest-pose frame and at least two more" : "need at least two frames");
    if (drop) drop_frames(raw, 1);
    out.dropped_first_frame = drop;
    if (!(r = resample(raw, fps, rs))) return r;
    if (!(r = select_joints(rs, map.source, out.poses, &map.model))) return r;
    scale_lengths(out.poses, map.unit_to_metres);
    out.poses.skel.feet = map.feet;
    out.poses.skel.has_mirror = map.has_mirror;
    out.poses.skel.mirror_pairs = map.mirror_pairs;
    out.poses.skel.contacts = map.contacts;
    out.poses.skel.up_axis = map.up_axis;
    return compute_features(out.poses, out.features, opt != nullptr ? *opt : map.features());
}

// prepare() with the CMU map.
inline prep_result prepare_cmu(const bvh_clip& clip, prepared_clip& out, double fps = 30.0,
                               const feature_options& opt = {}) {
    return prepare(clip, cmu_map(), out, fps, first_frame::auto_detect, &opt);
}

// ---------------------------------------------------------------------------------------------
// Left-right mirror image (nemf_tools.motion's mirror_poses, the training tool's --mirror and
// `nemf reconstruct --mirror-average`): the plane x = 0 of the world and of every body frame is flipped,
// M = diag(-1, 1, 1); joint j takes its partner's rotation conjugated by M (R'_j = M R_p(j) M, still a
// rotation) and translation M t_p(j). The offsets stay the clip's own, so features computed from the
// result are those of a consistent motion on this skeleton (exactly the mirror image when the skeleton is
// symmetric). The pairs must map the hierarchy onto itself.
inline std::vector<std::pair<std::string, std::string>> cmu_mirror_pairs() {
    return {{"LeftUpLeg", "RightUpLeg"}, {"LeftLeg", "RightLeg"},         {"LeftFoot", "RightFoot"},
            {"LeftToeBase", "RightToeBase"}, {"LeftArm", "RightArm"}, {"LeftForeArm", "RightForeArm"},
            {"LeftHand", "RightHand"}};
}

// partner[j] = the joint j mirrors onto (itself when unpaired); fails when a name is missing or the
// pairing does not preserve the hierarchy.
inline prep_result mirror_partners(const skeleton& skel, const std::vector<std::pair<std::string, std::string>>& pairs,
                                   std::vector<std::size_t>& partner) {
    const std::size_t J = skel.size();
    partner.resize(J);
    for (std::size_t j = 0; j < J; ++j) partner[j] = j;
    for (const auto& pr : pairs) {
        const int a = skel.find(pr.first), b = skel.find(pr.second);
        if (a < 0 || b < 0) return prep_fail("mirror: the skeleton lacks " + (a < 0 ? pr.first : pr.second));
        partner[static_cast<std::size_t>(a)] = static_cast<std::size_t>(b);
        partner[static_cast<std::size_t>(b)] = static_cast<std::size_t>(a);
    }
    for (std::size_t j = 0; j < J; ++j) {
        const int pj = skel.parents[j], pp = skel.parents[partner[j]];
        if ((pj < 0) != (pp < 0) || (pj >= 0 && static_cast<std::size_t>(pp) != partner[static_cast<std::size_t>(pj)]))
            return prep_fail("mirror: the pairs do not preserve the hierarchy at joint " + skel.names[j]);
    }
    return prep_result();
}

// M R M and M v for M = diag(-1, 1, 1): a row-major rotation and a vector as the mirror image sees them
// (the entries with exactly one index 0 change sign; v's x does).
template <class T>
inline void mirror_rotation(const T* R, T* out) noexcept {
    for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) out[a * 3 + b] = ((a == 0) != (b == 0)) ? -R[a * 3 + b] : R[a * 3 + b];
}
template <class T>
inline void mirror_vector(const T* v, T* out) noexcept {
    out[0] = -v[0], out[1] = v[1], out[2] = v[2];
}

// The skeleton's mirror pairs (skeleton_map), the CMU pairs for a skeleton no map prepared; fails when the
// map has no mirror.
inline prep_result mirror_pairs_of(const skeleton& skel, std::vector<std::pair<std::string, std::string>>& pairs) {
    if (skel.feet.empty() && !skel.has_mirror) {
        pairs = cmu_mirror_pairs();
        return prep_result();
    }
    if (!skel.has_mirror) return prep_fail("the skeleton map has no mirror plane (its \"mirror\" is null)");
    pairs = skel.mirror_pairs;
    return prep_result();
}

inline prep_result mirror_poses(const pose_sequence& in, pose_sequence& out) {
    std::vector<std::pair<std::string, std::string>> pairs;
    prep_result r = mirror_pairs_of(in.skel, pairs);
    if (!r) return r;
    std::vector<std::size_t> partner;
    r = mirror_partners(in.skel, pairs, partner);
    if (!r) return r;
    out = in;
    const std::size_t J = in.joints();
    for (std::size_t f = 0; f < in.frames; ++f)
        for (std::size_t j = 0; j < J; ++j) {
            mirror_rotation(in.rot(f, partner[j]), out.rot(f, j));
            mirror_vector(in.trans(f, partner[j]), out.trans(f, j));
        }
    return prep_result();
}

// The feature options of the map a skeleton was prepared with (its contacts, up axis and toes as floor
// joints; a skeleton no map prepared gets feature_options' CMU defaults).
inline feature_options skeleton_features(const skeleton& skel) {
    feature_options o;
    if (skel.contacts.empty()) return o;
    o.up_axis = skel.up_axis;
    o.contact_joints = skel.contacts;
    if (skel.feet.size() == 2) o.floor_joints = {skel.feet[0][3], skel.feet[1][3]};
    return o;
}

// The mirror image of a prepared clip: mirror_poses, then its features (the floor estimated again; a
// mirror in x leaves the heights as they are).
inline prep_result mirror_prepared(const prepared_clip& in, prepared_clip& out) {
    prep_result r = mirror_poses(in.poses, out.poses);
    if (!r) return r;
    return compute_features(out.poses, out.features, skeleton_features(in.poses.skel));
}

// Text exchange format used by the cross-language tests: per array a line "name frames d1 d2 ..."
// then the values, one frame per line, 17 significant digits.
inline void features_to_text(const motion_features& f, const feature_stats* stats, std::string& out) {
    auto put = [&out](const std::string& name, std::size_t frames, const feature_array& a) {
        out += name + " " + std::to_string(frames);
        for (std::size_t d : a.shape) out += " " + std::to_string(d);
        out += "\n";
        const std::size_t n = a.per_frame();
        for (std::size_t i = 0; i < a.data.size(); ++i) {
            impl::put_number(out, a.data[i], 17);
            out += (i % n == n - 1) ? "\n" : " ";
        }
    };
    for (const feature_array& a : f.arrays) put(a.name, f.frames, a);
    if (stats) {
        for (const feature_array& a : stats->mean) put("mean/" + a.name, 1, a);
        for (const feature_array& a : stats->std) put("std/" + a.name, 1, a);
    }
}

}  // namespace motion
}  // namespace nemf
