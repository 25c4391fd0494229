// nemf: in-betweening — motion windows, observation masks, the classic baselines (SLERP,
// inertialization) and the constraint step that makes any method's output honour its observed frames.
//
// Conventions at this boundary: a motion window is frame-major caller memory at the model's frame
// rate; rotation matrices are row-major float[9] acting on column vectors (v' = R v); local joint
// rotations are parent-relative, G_j = G_parent(j) L_j, with joint 0's local rotation the identity
// (the root's world rotation lives in root_orientation, as in reference §5.3's unified orientation);
// positions are root-relative forward-kinematics positions (root at the origin, root orientation
// removed), metres; root_translation is the root's world position in metres.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>

#include "nemf/error.hpp"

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
// Every function below allocates nothing, throws nothing and validates its input, answering a
// `result` that names what was wrong. Internally the rotation arithmetic runs in double on w-first
// unit quaternions (w >= 0 after conversion; shortest arcs throughout).
//
// Output positions: when `out.positions` is set, the caller must pass the skeleton (`parents`,
// `offsets`: parents[0] = -1, 0 <= parents[j] < j, offsets joints x 3 metres, the convention of
// fk::forward_kinematics) and positions are forward kinematics of the output's local rotations;
// on observed frames they are copied from target.positions when the target has them. With
// out.positions null the skeleton may be null too.
namespace inbetween_detail {

constexpr double pi = 3.14159265358979323846;

inline bool finite(float v) noexcept { return v == v && v - v == 0.0f; }
inline bool all_finite(const float* p, std::size_t n) noexcept {
    for (std::size_t i = 0; i < n; ++i)
        if (!finite(p[i])) return false;
    return true;
}

// Row-major float[9] -> unit quaternion (w, x, y, z), w >= 0 (Shepperd's method, in double).
inline void quat_from_matrix(const float* mf, double* q) noexcept {
    double m[9];
    for (int i = 0; i < 9; ++i) m[i] = static_cast<double>(mf[i]);
    const double tr = m[0] + m[4] + m[8];
    double w, x, y, z;
    if (tr > 0.0) {
        const double s = 2.0 * std::sqrt(tr + 1.0);
        w = 0.25 * s, x = (m[7] - m[5]) / s, y = (m[2] - m[6]) / s, z = (m[3] - m[1]) / s;
    } else if (m[0] > m[4] && m[0] > m[8]) {
        const double s = 2.0 * std::sqrt(1.0 + m[0] - m[4] - m[8]);
        w = (m[7] - m[5]) / s, x = 0.25 * s, y = (m[1] + m[3]) / s, z = (m[2] + m[6]) / s;
    } else if (m[4] > m[8]) {
        const double s = 2.0 * std::sqrt(1.0 + m[4] - m[0] - m[8]);
        w = (m[2] - m[6]) / s, x = (m[1] + m[3]) / s, y = 0.25 * s, z = (m[5] + m[7]) / s;
    } else {
        const double s = 2.0 * std::sqrt(1.0 + m[8] - m[0] - m[4]);
        w = (m[3] - m[1]) / s, x = (m[2] + m[6]) / s, y = (m[5] + m[7]) / s, z = 0.25 * s;
    }
    const double n = std::sqrt(w * w + x * x + y * y + z * z) * (w < 0.0 ? -1.0 : 1.0);
    q[0] = w / n, q[1] = x / n, q[2] = y / n, q[3] = z / n;
}

inline void matrix_from_quat(const double* q, float* m) noexcept {
    const double w = q[0], x = q[1], y = q[2], z = q[3];
    m[0] = static_cast<float>(1 - 2 * (y * y + z * z));
    m[1] = static_cast<float>(2 * (x * y - w * z));
    m[2] = static_cast<float>(2 * (x * z + w * y));
    m[3] = static_cast<float>(2 * (x * y + w * z));
    m[4] = static_cast<float>(1 - 2 * (x * x + z * z));
    m[5] = static_cast<float>(2 * (y * z - w * x));
    m[6] = static_cast<float>(2 * (x * z - w * y));
    m[7] = static_cast<float>(2 * (y * z + w * x));
    m[8] = static_cast<float>(1 - 2 * (x * x + y * y));
}

// Hamilton product: matrix(a * b) = matrix(a) matrix(b). out may alias neither.
inline void quat_mul(const double* a, const double* b, double* out) noexcept {
    out[0] = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3];
    out[1] = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2];
    out[2] = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1];
    out[3] = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0];
}
// a * conj(b): the rotation that takes b to a (left offset).
inline void quat_mul_conj(const double* a, const double* b, double* out) noexcept {
    const double bc[4] = {b[0], -b[1], -b[2], -b[3]};
    quat_mul(a, bc, out);
}
inline void quat_normalise(double* q) noexcept {
    const double n = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    for (int k = 0; k < 4; ++k) q[k] /= n;
}

// Shortest-arc slerp; normalised lerp when the arc is below ~0.8 degrees (sin(theta) tiny).
inline void quat_slerp(const double* a, const double* b_in, double u, double* out) noexcept {
    double b[4] = {b_in[0], b_in[1], b_in[2], b_in[3]};
    double d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3];
    if (d < 0.0) {
        for (double& v : b) v = -v;
        d = -d;
    }
    double wa = 1.0 - u, wb = u;
    if (d < 0.99999) {
        const double th = std::acos(d), s = std::sin(th);
        wa = std::sin((1.0 - u) * th) / s;
        wb = std::sin(u * th) / s;
    }
    for (int k = 0; k < 4; ++k) out[k] = wa * a[k] + wb * b[k];
    quat_normalise(out);
}

// Unit quaternion <-> rotation vector (axis * angle, angle in [0, pi]).
inline void quat_to_rotvec(const double* q_in, double* v) noexcept {
    double q[4] = {q_in[0], q_in[1], q_in[2], q_in[3]};
    if (q[0] < 0.0)
        for (double& c : q) c = -c;
    const double s = std::sqrt(q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    const double angle = 2.0 * std::atan2(s, q[0]);
    const double k = s > 1e-12 ? angle / s : 2.0;  // small angles: v ~ 2 (x, y, z)
    v[0] = k * q[1], v[1] = k * q[2], v[2] = k * q[3];
}
inline void quat_from_rotvec(const double* v, double* q) noexcept {
    const double angle = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    const double h = 0.5 * angle;
    const double k = angle > 1e-12 ? std::sin(h) / angle : 0.5;
    q[0] = std::cos(h), q[1] = k * v[0], q[2] = k * v[1], q[3] = k * v[2];
}

// Bollo's quintic (GDC 2016/2018, "Inertialization"): the offset x(t) with x(0) = x0, x'(0) = v0 and
// x(t1) = x'(t1) = x''(t1) = 0, x0 >= 0; v0 is clamped to <= 0 (the offset never grows), t1 is
// shortened to -5 x0 / v0 when that is smaller (no overshoot through zero), and the initial
// acceleration a0 = (-8 v0 t1 - 20 x0) / t1^2 is the value that also makes the jerk vanish at t1.
// x(t) = 0 for t >= t1.
inline double inertial_offset(double x0, double v0, double t1, double t) noexcept {
    if (!(x0 > 0.0) || !(t1 > 0.0)) return 0.0;
    if (v0 > 0.0) v0 = 0.0;
    if (v0 < 0.0) {
        const double t_stop = -5.0 * x0 / v0;
        if (t_stop < t1) t1 = t_stop;
    }
    if (t >= t1) return 0.0;
    const double t1_2 = t1 * t1, t1_3 = t1_2 * t1;
    const double a0 = (-8.0 * v0 * t1 - 20.0 * x0) / t1_2;
    const double A = -(a0 * t1_2 + 6.0 * v0 * t1 + 12.0 * x0) / (2.0 * t1_3 * t1_2);
    const double B = (3.0 * a0 * t1_2 + 16.0 * v0 * t1 + 30.0 * x0) / (2.0 * t1_2 * t1_2);
    const double C = -(3.0 * a0 * t1_2 + 12.0 * v0 * t1 + 20.0 * x0) / (2.0 * t1_3);
    return (((((A * t + B) * t + C) * t + 0.5 * a0) * t + v0) * t) + x0;
}

// 3x3 row-major: out = a v (double accumulation).
inline void apply(const float* a, const double* v, double* out) noexcept {
    for (int r = 0; r < 3; ++r)
        out[r] = static_cast<double>(a[3 * r]) * v[0] + static_cast<double>(a[3 * r + 1]) * v[1] +
                 static_cast<double>(a[3 * r + 2]) * v[2];
}

// Positions of one frame by forward kinematics without scratch memory: p_j = p_parent +
// L_0 L_a1 ... L_parent offset_j, the rotations applied to the offset from the parent upwards.
inline void frame_positions(const std::int32_t* parents, const float* offsets, std::uint32_t J, const float* local,
                            float* pos) noexcept {
    pos[0] = pos[1] = pos[2] = 0.0f;
    for (std::uint32_t j = 1; j < J; ++j) {
        double v[3] = {offsets[3 * j], offsets[3 * j + 1], offsets[3 * j + 2]}, w[3];
        for (std::int32_t a = parents[j]; a >= 0; a = parents[a]) {
            apply(local + 9 * static_cast<std::uint32_t>(a), v, w);
            v[0] = w[0], v[1] = w[1], v[2] = w[2];
        }
        const std::uint32_t p = static_cast<std::uint32_t>(parents[j]);
        for (std::size_t k = 0; k < 3; ++k) pos[3 * j + k] = pos[3 * p + k] + static_cast<float>(v[k]);
    }
}

// A rotation matrix within `tol` of orthonormal with determinant +1 (|R R^T - I|_max, |det - 1|).
inline bool is_rotation(const float* m, double tol) noexcept {
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) {
            double d = 0.0;
            for (int k = 0; k < 3; ++k) d += static_cast<double>(m[3 * r + k]) * static_cast<double>(m[3 * c + k]);
            if (std::fabs(d - (r == c ? 1.0 : 0.0)) > tol) return false;
        }
    const double det = double(m[0]) * (double(m[4]) * m[8] - double(m[5]) * m[7]) -
                       double(m[1]) * (double(m[3]) * m[8] - double(m[5]) * m[6]) +
                       double(m[2]) * (double(m[3]) * m[7] - double(m[4]) * m[6]);
    return std::fabs(det - 1.0) <= tol;
}

constexpr double rotation_tolerance = 1e-3;

// Checks one motion window's pointers, sizes and (on the frames flagged in `frames_to_check`, or all
// frames when it is null) its values. `what` names it in messages.
inline bool check_motion(result& r, const char* what, std::uint32_t frames, std::uint32_t joints, const float* local,
                         const float* root, const float* trans, const float* pos, const std::uint8_t* frames_to_check) noexcept {
    if (frames == 0 || joints == 0) {
        detail::fail(r, status::bad_argument).text(what).text(" has no frames or no joints");
        return false;
    }
    if (!local || !root || !trans) {
        detail::fail(r, status::null_argument).text(what).text(" lacks local_rotations, root_orientation or root_translation");
        return false;
    }
    for (std::uint32_t f = 0; f < frames; ++f) {
        if (frames_to_check && !frames_to_check[f]) continue;
        const std::size_t F = f;
        if (!all_finite(local + F * joints * 9, std::size_t{joints} * 9) || !all_finite(root + F * 9, 9) ||
            !all_finite(trans + F * 3, 3) || (pos && !all_finite(pos + F * joints * 3, std::size_t{joints} * 3))) {
            detail::fail(r, status::non_finite_input).text(what).text(" frame ").num(f).text(" holds NaN or infinity");
            return false;
        }
        for (std::uint32_t j = 0; j <= joints; ++j) {
            const float* m = j < joints ? local + (F * joints + j) * 9 : root + F * 9;
            if (!is_rotation(m, rotation_tolerance)) {
                detail::message_writer w = detail::fail(r, status::bad_argument);
                w.text(what).text(" frame ").num(f);
                if (j < joints)
                    w.text(": local rotation of joint ").num(j).text(" is not a rotation matrix");
                else
                    w.text(": root orientation is not a rotation matrix");
                return false;
            }
        }
    }
    return true;
}

// Common validation of (target, observed, out, skeleton). `out_frames_to_check`: which of out's
// frames must hold valid values on entry (null: none; honour_constraints checks all of them).
inline bool check_inputs(result& r, const motion_view& target, const std::uint8_t* observed, const motion_span& out,
                         const std::int32_t* parents, const float* offsets, bool check_out_values) noexcept {
    if (!observed) {
        detail::fail(r, status::null_argument).text("the observation mask is null");
        return false;
    }
    if (target.frames == 0 || target.joints == 0) {
        detail::fail(r, status::bad_argument).text("the target has no frames or no joints");
        return false;
    }
    std::uint32_t n = 0;
    for (std::uint32_t f = 0; f < target.frames; ++f) n += observed[f] ? 1u : 0u;
    if (n == 0) {
        detail::fail(r, status::bad_argument).text("no frame is observed (the mask is all zero)");
        return false;
    }
    if (out.frames != target.frames || out.joints != target.joints) {
        detail::fail(r, status::bad_argument)
            .text("the output has ").num(out.frames).text(" frames x ").num(out.joints).text(" joints, the target ")
            .num(target.frames).text(" x ").num(target.joints);
        return false;
    }
    if (!check_motion(r, "target", target.frames, target.joints, target.local_rotations, target.root_orientation,
                      target.root_translation, target.positions, observed))
        return false;
    if (!out.local_rotations || !out.root_orientation || !out.root_translation) {
        detail::fail(r, status::null_argument).text("the output lacks local_rotations, root_orientation or root_translation");
        return false;
    }
    if (check_out_values && !check_motion(r, "motion", out.frames, out.joints, out.local_rotations, out.root_orientation,
                                          out.root_translation, nullptr, nullptr))
        return false;
    if (out.positions) {
        if (!parents || !offsets) {
            detail::fail(r, status::null_argument)
                .text("output positions are wanted: pass parents and offsets (or set the output's positions to null)");
            return false;
        }
        if (parents[0] != -1) {
            detail::fail(r, status::bad_skeleton).text("parents[0] must be -1");
            return false;
        }
        for (std::uint32_t j = 1; j < target.joints; ++j)
            if (parents[j] < 0 || static_cast<std::uint32_t>(parents[j]) >= j) {
                detail::fail(r, status::bad_skeleton).text("parents[").num(j).text("] = ").snum(parents[j])
                    .text(": must be in 0 .. j-1");
                return false;
            }
        if (!all_finite(offsets, std::size_t{target.joints} * 3)) {
            detail::fail(r, status::bad_skeleton).text("the skeleton offsets hold NaN or infinity");
            return false;
        }
    }
    return true;
}

// Observed frames bordering f: prev (<= f) and next (>= f), -1 where there is none.
inline void bordering(const std::uint8_t* observed, std::uint32_t frames, std::uint32_t f, long& prev, long& next) noexcept {
    prev = -1, next = -1;
    for (long k = static_cast<long>(f); k >= 0; --k)
        if (observed[k]) {
            prev = k;
            break;
        }
    for (std::uint32_t k = f; k < frames; ++k)
        if (observed[k]) {
            next = static_cast<long>(k);
            break;
        }
}

inline void copy_frame(const motion_view& src, std::uint32_t from, const motion_span& dst, std::uint32_t to) noexcept {
    const std::size_t J = src.joints;
    for (std::size_t i = 0; i < J * 9; ++i) dst.local_rotations[to * J * 9 + i] = src.local_rotations[from * J * 9 + i];
    for (std::size_t i = 0; i < 9; ++i) dst.root_orientation[std::size_t{to} * 9 + i] = src.root_orientation[std::size_t{from} * 9 + i];
    for (std::size_t i = 0; i < 3; ++i) dst.root_translation[std::size_t{to} * 3 + i] = src.root_translation[std::size_t{from} * 3 + i];
}

// Output positions: on observed frames the target's (when it has them), elsewhere FK.
inline void fill_positions(const motion_view& target, const std::uint8_t* observed, const std::int32_t* parents,
                           const float* offsets, const motion_span& out) noexcept {
    if (!out.positions) return;
    const std::size_t J = out.joints;
    for (std::uint32_t f = 0; f < out.frames; ++f) {
        float* p = out.positions + f * J * 3;
        if (observed[f] && target.positions) {
            for (std::size_t i = 0; i < J * 3; ++i) p[i] = target.positions[f * J * 3 + i];
        } else {
            frame_positions(parents, offsets, out.joints, out.local_rotations + f * J * 9, p);
        }
    }
}

}  // namespace inbetween_detail

// `--gap N`: frames e .. e+N-1 hidden, e = (frames - N) / 2 (integer division, reference §7.3), every
// other frame observed. 1 <= gap < frames.
inline result gap_mask(std::uint32_t frames, std::uint32_t gap, std::uint8_t* observed) noexcept {
    result r;
    if (!observed) {
        detail::fail(r, status::null_argument).text("the mask pointer is null");
        return r;
    }
    if (gap < 1 || gap >= frames) {
        detail::fail(r, status::bad_argument).text("gap ").num(gap).text(" must be between 1 and frames - 1 = ")
            .snum(static_cast<std::int64_t>(frames) - 1);
        return r;
    }
    const std::uint32_t e = (frames - gap) / 2;
    for (std::uint32_t f = 0; f < frames; ++f) observed[f] = (f >= e && f < e + gap) ? 0 : 1;
    return r;
}

// `--every K`: frames 0, K, 2K, ... observed, and the last frame (reference §7.3). K >= 1.
inline result keyframe_mask(std::uint32_t frames, std::uint32_t every, std::uint8_t* observed) noexcept {
    result r;
    if (!observed) {
        detail::fail(r, status::null_argument).text("the mask pointer is null");
        return r;
    }
    if (frames == 0 || every < 1) {
        detail::fail(r, status::bad_argument).text("keyframe interval ").num(every).text(" must be >= 1 and frames >= 1");
        return r;
    }
    for (std::uint32_t f = 0; f < frames; ++f) observed[f] = (f % every == 0 || f + 1 == frames) ? 1 : 0;
    return r;
}

inline std::uint32_t count_observed(const std::uint8_t* observed, std::uint32_t frames) noexcept {
    std::uint32_t n = 0;
    for (std::uint32_t f = 0; observed && f < frames; ++f) n += observed[f] ? 1u : 0u;
    return n;
}

// SLERP baseline (reference §7.3's initialisation): observed frames are copied from the target; a
// hidden frame f between observed frames a < f < b gets, with u = (f - a) / (b - a), the shortest-arc
// slerp of every joint's local rotation and of the root orientation (w-first quaternions) and the
// linear interpolation of the root translation. Hidden frames before the first observed frame hold
// that frame; after the last, hold the last. `out` must not overlap the target.
inline result slerp_inbetween(const motion_view& target, const std::uint8_t* observed, motion_span& out,
                              const std::int32_t* parents = nullptr, const float* offsets = nullptr) noexcept {
    using namespace inbetween_detail;
    result r;
    if (!check_inputs(r, target, observed, out, parents, offsets, false)) return r;
    const std::uint32_t F = target.frames, J = target.joints;
    for (std::uint32_t f = 0; f < F; ++f) {
        long a, b;
        bordering(observed, F, f, a, b);
        if (a == static_cast<long>(f) || b < 0 || a < 0) {
            copy_frame(target, static_cast<std::uint32_t>(a == static_cast<long>(f) || b < 0 ? a : b), out, f);
            continue;
        }
        const double u = static_cast<double>(static_cast<long>(f) - a) / static_cast<double>(b - a);
        const std::size_t A = static_cast<std::size_t>(a), B = static_cast<std::size_t>(b);
        double qa[4], qb[4], q[4];
        for (std::uint32_t j = 0; j < J; ++j) {
            quat_from_matrix(target.local_rotations + (A * J + j) * 9, qa);
            quat_from_matrix(target.local_rotations + (B * J + j) * 9, qb);
            quat_slerp(qa, qb, u, q);
            matrix_from_quat(q, out.local_rotations + (std::size_t{f} * J + j) * 9);
        }
        quat_from_matrix(target.root_orientation + A * 9, qa);
        quat_from_matrix(target.root_orientation + B * 9, qb);
        quat_slerp(qa, qb, u, q);
        matrix_from_quat(q, out.root_orientation + std::size_t{f} * 9);
        for (std::size_t k = 0; k < 3; ++k)
            out.root_translation[std::size_t{f} * 3 + k] = static_cast<float>(
                (1.0 - u) * target.root_translation[A * 3 + k] + u * target.root_translation[B * 3 + k]);
    }
    fill_positions(target, observed, parents, offsets, out);
    return r;
}

// Inertialization baseline (Bollo-style). Observed frames are copied. Across each run of hidden frames
// between observed frames a and b the output starts from the pose at a and transitions, by a decaying
// offset, to the pose at b held: frame f = a + t (t in frames, t1 = b - a) is
//   rotation q(f) = exp(n x(t)) q_b     (every joint's local rotation and the root orientation),
//   translation p(f) = p_b + d x(t),
// where the offset at a is q_a q_b^-1 = exp(n x0) (axis n, angle x0) or p_a - p_b = d x0 (|d| = 1),
// and its initial rate v0 is the output's velocity at a (q_a q_{a-1}^-1 as a rotation vector, or
// p_a - p_{a-1}, per frame; 0 at frame 0) projected on n or d — the held target has no velocity.
// x(t) is inbetween_detail::inertial_offset (Bollo's quintic: x(t1) = x'(t1) = x''(t1) = 0, v0 <= 0,
// t1 shortened against overshoot). So the output is continuous with the input's pose and velocity
// along the offset at a and reaches b with zero offset velocity. Frames outside the first / last
// observed frame hold that frame. `out` must not overlap the target.
inline result inertialize_inbetween(const motion_view& target, const std::uint8_t* observed, motion_span& out,
                                    const std::int32_t* parents = nullptr, const float* offsets = nullptr) noexcept {
    using namespace inbetween_detail;
    result r;
    if (!check_inputs(r, target, observed, out, parents, offsets, false)) return r;
    const std::uint32_t F = target.frames, J = target.joints;
    // Rotation step: q(f) from q_prev (output at a-1), q_a, q_b at offset time t over t1.
    auto rotation = [](const double* q_prev, const double* q_a, const double* q_b, double t, double t1, double* q) {
        double off[4], x0v[3], vel_q[4], vel[3];
        quat_mul_conj(q_a, q_b, off);
        quat_to_rotvec(off, x0v);
        const double x0 = std::sqrt(x0v[0] * x0v[0] + x0v[1] * x0v[1] + x0v[2] * x0v[2]);
        if (!(x0 > 1e-12)) {
            for (int k = 0; k < 4; ++k) q[k] = q_b[k];
            return;
        }
        const double n[3] = {x0v[0] / x0, x0v[1] / x0, x0v[2] / x0};
        quat_mul_conj(q_a, q_prev, vel_q);
        quat_to_rotvec(vel_q, vel);
        const double v0 = vel[0] * n[0] + vel[1] * n[1] + vel[2] * n[2];
        const double x = inertial_offset(x0, v0, t1, t);
        const double xv[3] = {n[0] * x, n[1] * x, n[2] * x};
        double e[4];
        quat_from_rotvec(xv, e);
        quat_mul(e, q_b, q);
        quat_normalise(q);
    };
    for (std::uint32_t f = 0; f < F; ++f) {
        long a, b;
        bordering(observed, F, f, a, b);
        if (a == static_cast<long>(f) || b < 0 || a < 0) {
            copy_frame(target, static_cast<std::uint32_t>(a == static_cast<long>(f) || b < 0 ? a : b), out, f);
            continue;
        }
        const std::size_t A = static_cast<std::size_t>(a), B = static_cast<std::size_t>(b), P = A > 0 ? A - 1 : A;
        const double t = static_cast<double>(static_cast<long>(f) - a), t1 = static_cast<double>(b - a);
        double qp[4], qa[4], qb[4], q[4];
        for (std::uint32_t j = 0; j < J; ++j) {
            quat_from_matrix(out.local_rotations + (P * J + j) * 9, qp);  // frames < f are final already
            quat_from_matrix(out.local_rotations + (A * J + j) * 9, qa);
            quat_from_matrix(target.local_rotations + (B * J + j) * 9, qb);
            rotation(qp, qa, qb, t, t1, q);
            matrix_from_quat(q, out.local_rotations + (std::size_t{f} * J + j) * 9);
        }
        quat_from_matrix(out.root_orientation + P * 9, qp);
        quat_from_matrix(out.root_orientation + A * 9, qa);
        quat_from_matrix(target.root_orientation + B * 9, qb);
        rotation(qp, qa, qb, t, t1, q);
        matrix_from_quat(q, out.root_orientation + std::size_t{f} * 9);
        double d[3], v[3], x0 = 0.0;
        for (std::size_t k = 0; k < 3; ++k) {
            d[k] = double(out.root_translation[A * 3 + k]) - double(target.root_translation[B * 3 + k]);
            v[k] = double(out.root_translation[A * 3 + k]) - double(out.root_translation[P * 3 + k]);
            x0 += d[k] * d[k];
        }
        x0 = std::sqrt(x0);
        double x = 0.0;
        if (x0 > 1e-12) {
            for (double& c : d) c /= x0;
            x = inertial_offset(x0, v[0] * d[0] + v[1] * d[1] + v[2] * d[2], t1, t);
        }
        for (std::size_t k = 0; k < 3; ++k)
            out.root_translation[std::size_t{f} * 3 + k] = static_cast<float>(double(target.root_translation[B * 3 + k]) + d[k] * x);
    }
    fill_positions(target, observed, parents, offsets, out);
    return r;
}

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
                                 const std::int32_t* parents = nullptr, const float* offsets = nullptr) noexcept {
    using namespace inbetween_detail;
    result r;
    if (!check_inputs(r, target, observed, motion, parents, offsets, true)) return r;
    const std::uint32_t F = target.frames, J = target.joints;
    // Hidden frames first: they read the motion at observed frames, which are replaced afterwards.
    for (std::uint32_t f = 0; f < F; ++f) {
        if (observed[f]) continue;
        long a, b;
        bordering(observed, F, f, a, b);
        const std::size_t A = static_cast<std::size_t>(a >= 0 ? a : b), B = static_cast<std::size_t>(b >= 0 ? b : a);
        const double u = (a >= 0 && b >= 0) ? static_cast<double>(static_cast<long>(f) - a) / static_cast<double>(b - a) : 0.0;
        double qt[4], qm[4], ra[4], rb[4], rr[4], q[4], out_q[4];
        auto blend = [&](const float* tgt_a, const float* mot_a, const float* tgt_b, const float* mot_b, float* m) {
            quat_from_matrix(tgt_a, qt);
            quat_from_matrix(mot_a, qm);
            quat_mul_conj(qt, qm, ra);
            quat_from_matrix(tgt_b, qt);
            quat_from_matrix(mot_b, qm);
            quat_mul_conj(qt, qm, rb);
            quat_slerp(ra, rb, u, rr);
            quat_from_matrix(m, q);
            quat_mul(rr, q, out_q);
            quat_normalise(out_q);
            matrix_from_quat(out_q, m);
        };
        for (std::uint32_t j = 0; j < J; ++j)
            blend(target.local_rotations + (A * J + j) * 9, motion.local_rotations + (A * J + j) * 9,
                  target.local_rotations + (B * J + j) * 9, motion.local_rotations + (B * J + j) * 9,
                  motion.local_rotations + (std::size_t{f} * J + j) * 9);
        blend(target.root_orientation + A * 9, motion.root_orientation + A * 9, target.root_orientation + B * 9,
              motion.root_orientation + B * 9, motion.root_orientation + std::size_t{f} * 9);
        for (std::size_t k = 0; k < 3; ++k) {
            const double da = double(target.root_translation[A * 3 + k]) - double(motion.root_translation[A * 3 + k]);
            const double db = double(target.root_translation[B * 3 + k]) - double(motion.root_translation[B * 3 + k]);
            float& p = motion.root_translation[std::size_t{f} * 3 + k];
            p = static_cast<float>(double(p) + (1.0 - u) * da + u * db);
        }
    }
    for (std::uint32_t f = 0; f < F; ++f)
        if (observed[f]) copy_frame(target, f, motion, f);
    fill_positions(target, observed, parents, offsets, motion);
    return r;
}

// Recomputes out.positions (all frames) by forward kinematics of out.local_rotations.
inline result motion_positions(const std::int32_t* parents, const float* offsets, motion_span& out) noexcept {
    result r;
    if (!parents || !offsets || !out.positions || !out.local_rotations) {
        detail::fail(r, status::null_argument).text("motion_positions needs parents, offsets, local rotations and positions");
        return r;
    }
    if (out.joints == 0 || parents[0] != -1) {
        detail::fail(r, status::bad_skeleton).text("parents[0] must be -1");
        return r;
    }
    for (std::uint32_t j = 1; j < out.joints; ++j)
        if (parents[j] < 0 || static_cast<std::uint32_t>(parents[j]) >= j) {
            detail::fail(r, status::bad_skeleton).text("parents[").num(j).text("] must be in 0 .. j-1");
            return r;
        }
    for (std::uint32_t f = 0; f < out.frames; ++f)
        inbetween_detail::frame_positions(parents, offsets, out.joints, out.local_rotations + std::size_t{f} * out.joints * 9,
                                          out.positions + std::size_t{f} * out.joints * 3);
    return r;
}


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
// Observed frames are never changed. Heights are the world positions' up coordinate (floor at 0).
struct foot_joints {
    std::uint32_t hip = 0, knee = 0, ankle = 0, toe = 0;  // toe: only read (contact test)
};
struct foot_lock_settings {
    std::uint32_t up_axis = 1;
    float ankle_height = 0.08f;  // metres (reference §8.2's contact heights)
    float toe_height = 0.04f;
    float max_speed = 0.02f;     // metres per frame, horizontal
    std::uint32_t release_frames = 4;
};

namespace inbetween_detail {
constexpr std::uint32_t max_chain = 64;

inline void vsub(const double* a, const double* b, double* o) noexcept { o[0] = a[0] - b[0], o[1] = a[1] - b[1], o[2] = a[2] - b[2]; }
inline double vdot(const double* a, const double* b) noexcept { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
inline void vcross(const double* a, const double* b, double* o) noexcept {
    o[0] = a[1] * b[2] - a[2] * b[1], o[1] = a[2] * b[0] - a[0] * b[2], o[2] = a[0] * b[1] - a[1] * b[0];
}
inline double vnorm(const double* a) noexcept { return std::sqrt(vdot(a, a)); }
inline double clamp1(double x) noexcept { return x > 1.0 ? 1.0 : (x < -1.0 ? -1.0 : x); }
// Row-major 3x3 in double.
inline void mmul(const double* a, const double* b, double* o) noexcept {
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) o[3 * r + c] = a[3 * r] * b[c] + a[3 * r + 1] * b[3 + c] + a[3 * r + 2] * b[6 + c];
}
inline void mtmul(const double* a, const double* b, double* o) noexcept {  // a^T b
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) o[3 * r + c] = a[r] * b[c] + a[3 + r] * b[3 + c] + a[6 + r] * b[6 + c];
}
inline void mapply(const double* a, const double* v, double* o) noexcept {
    for (int r = 0; r < 3; ++r) o[r] = a[3 * r] * v[0] + a[3 * r + 1] * v[1] + a[3 * r + 2] * v[2];
}
inline void axis_angle(const double* axis, double angle, double* m) noexcept {  // Rodrigues, unit axis
    const double c = std::cos(angle), s = std::sin(angle), t = 1.0 - c, x = axis[0], y = axis[1], z = axis[2];
    const double r[9] = {t * x * x + c, t * x * y - s * z, t * x * z + s * y, t * x * y + s * z, t * y * y + c,
                         t * y * z - s * x, t * x * z - s * y, t * y * z + s * x, t * z * z + c};
    for (int i = 0; i < 9; ++i) m[i] = r[i];
}
// Rotation taking unit-free direction u to v (shortest arc); identity when either is ~0.
inline void rotation_between(const double* u, const double* v, double* m) noexcept {
    double ax[3];
    vcross(u, v, ax);
    const double nu = vnorm(u), nv = vnorm(v), na = vnorm(ax);
    for (int i = 0; i < 9; ++i) m[i] = (i % 4 == 0) ? 1.0 : 0.0;
    if (nu < 1e-12 || nv < 1e-12 || na < 1e-12) return;
    for (double& x : ax) x /= na;
    axis_angle(ax, std::atan2(na, vdot(u, v)), m);
}
// Root-frame global rotation and position of joint j of one frame (walks the ancestor path).
inline bool chain_pose(const std::int32_t* parents, const float* offsets, const float* local, std::uint32_t j, double* G,
                       double* p) noexcept {
    std::uint32_t path[max_chain];
    std::uint32_t n = 0;
    for (std::int64_t k = j; k > 0; k = parents[k]) {
        if (n == max_chain) return false;
        path[n++] = static_cast<std::uint32_t>(k);
    }
    for (int i = 0; i < 9; ++i) G[i] = (i % 4 == 0) ? 1.0 : 0.0;  // joint 0: identity (root-frame)
    p[0] = p[1] = p[2] = 0.0;
    while (n-- > 0) {
        const std::uint32_t k = path[n];
        double o[3] = {offsets[3 * k], offsets[3 * k + 1], offsets[3 * k + 2]}, step[3], L[9], T[9];
        mapply(G, o, step);
        for (int c = 0; c < 3; ++c) p[c] += step[c];
        for (int i = 0; i < 9; ++i) L[i] = local[9 * k + i];
        mmul(G, L, T);
        for (int i = 0; i < 9; ++i) G[i] = T[i];
    }
    return true;
}
// World position of joint j at frame f.
inline bool world_joint(const motion_span& m, const std::int32_t* parents, const float* offsets, std::uint32_t f,
                        std::uint32_t j, double* w) noexcept {
    double G[9], p[3], R[9], q[3];
    if (!chain_pose(parents, offsets, m.local_rotations + std::size_t{f} * m.joints * 9, j, G, p)) return false;
    for (int i = 0; i < 9; ++i) R[i] = m.root_orientation[std::size_t{f} * 9 + i];
    mapply(R, p, q);
    for (int c = 0; c < 3; ++c) w[c] = q[c] + m.root_translation[std::size_t{f} * 3 + c];
    return true;
}
// Two-bone IK of frame f: moves the ankle to the root-frame target by the hip and knee, the ankle's
// root-frame rotation unchanged. Bend at the knee to the target distance (law of cosines), then swing
// the leg at the hip onto the target direction.
inline bool two_bone_ik(const motion_span& m, const std::int32_t* parents, const float* offsets, std::uint32_t f,
                        const foot_joints& ft, const double* target) noexcept {
    float* local = m.local_rotations + std::size_t{f} * m.joints * 9;
    double Gp[9], pp[3], Gh[9], ph[3], Gk[9], pk[3], Ga[9], pa[3];
    if (!chain_pose(parents, offsets, local, static_cast<std::uint32_t>(parents[ft.hip]), Gp, pp) ||
        !chain_pose(parents, offsets, local, ft.hip, Gh, ph) || !chain_pose(parents, offsets, local, ft.knee, Gk, pk) ||
        !chain_pose(parents, offsets, local, ft.ankle, Ga, pa))
        return false;
    double ab[3], cb[3], ba[3], at[3];
    vsub(pk, ph, ab);
    vsub(pa, pk, cb);
    vsub(ph, pk, ba);
    vsub(target, ph, at);
    const double lab = vnorm(ab), lcb = vnorm(cb);
    if (lab < 1e-9 || lcb < 1e-9) return false;
    const double eps = 1e-4 * (lab + lcb);
    double lat = vnorm(at);
    const double lo = std::fabs(lab - lcb) + eps, hi = lab + lcb - eps;
    lat = lat < lo ? lo : (lat > hi ? hi : lat);
    const double knee0 = std::acos(clamp1(vdot(ba, cb) / (lab * lcb)));  // angle at the knee between b->a and b->c
    const double knee1 = std::acos(clamp1((lab * lab + lcb * lcb - lat * lat) / (2.0 * lab * lcb)));
    double axis[3];
    vcross(ba, cb, axis);
    double na = vnorm(axis);
    if (na < 1e-9) {  // straight leg: bend about the thigh's own x axis
        axis[0] = Gh[0], axis[1] = Gh[3], axis[2] = Gh[6];
        na = vnorm(axis);
    }
    for (double& x : axis) x /= na;
    double R1[9], Gk1[9], Gh2[9], Gk2[9], R2[9], oa[3], c1[3], ac1[3];
    axis_angle(axis, knee1 - knee0, R1);  // about (b->a) x (b->c): opens the knee angle by knee1 - knee0
    mmul(R1, Gk, Gk1);
    for (int c = 0; c < 3; ++c) oa[c] = offsets[3 * ft.ankle + c];
    mapply(Gk1, oa, c1);
    for (int c = 0; c < 3; ++c) c1[c] += pk[c];
    vsub(c1, ph, ac1);
    rotation_between(ac1, at, R2);
    mmul(R2, Gh, Gh2);
    mmul(R2, Gk1, Gk2);
    double Lh[9], Lk[9], La[9];
    mtmul(Gp, Gh2, Lh);
    mtmul(Gh2, Gk2, Lk);
    mtmul(Gk2, Ga, La);
    for (int i = 0; i < 9; ++i) {
        local[9 * ft.hip + i] = static_cast<float>(Lh[i]);
        local[9 * ft.knee + i] = static_cast<float>(Lk[i]);
        local[9 * ft.ankle + i] = static_cast<float>(La[i]);
    }
    return true;
}
// two_bone_ik towards a world-space ankle target of frame f: target_root = R_root^T (target - translation).
inline bool ankle_to_world(const motion_span& m, const std::int32_t* parents, const float* offsets, std::uint32_t f,
                           const foot_joints& ft, const double* target_world) noexcept {
    const float* R = m.root_orientation + std::size_t{f} * 9;
    double d[3], tr[3];
    for (int c = 0; c < 3; ++c) d[c] = target_world[c] - m.root_translation[std::size_t{f} * 3 + c];
    for (int r = 0; r < 3; ++r) tr[r] = R[r] * d[0] + R[3 + r] * d[1] + R[6 + r] * d[2];
    return two_bone_ik(m, parents, offsets, f, ft, tr);
}
}  // namespace inbetween_detail

// Locks the feet of the hidden frames of `motion` (see foot_lock_settings). Needs the skeleton
// (parents, offsets); positions are recomputed when motion.positions is set. The foot joints must
// form chains hip -> knee -> ankle -> toe (each the parent of the next).
// `scratch` holds motion.frames bytes of caller memory (the contact flags of one foot).
inline result lock_feet(const std::uint8_t* observed, const std::int32_t* parents, const float* offsets,
                        const foot_joints* feet, std::uint32_t num_feet, const foot_lock_settings& st,
                        std::uint8_t* scratch, motion_span& motion) noexcept {
    using namespace inbetween_detail;
    result r;
    if (!observed || !parents || !offsets || (num_feet && !feet) || !scratch || !motion.local_rotations ||
        !motion.root_orientation || !motion.root_translation)
        return detail::fail(r, status::null_argument).text("lock_feet needs the mask, the skeleton, the feet and the motion"), r;
    if (st.up_axis > 2 || !(st.max_speed >= 0.0f) || !(st.ankle_height >= 0.0f) || !(st.toe_height >= 0.0f))
        return detail::fail(r, status::bad_argument).text("lock_feet settings out of range"), r;
    const std::uint32_t J = motion.joints, F = motion.frames;
    for (std::uint32_t i = 0; i < num_feet; ++i) {
        const foot_joints& ft = feet[i];
        if (ft.toe >= J || ft.hip == 0 || parents[ft.toe] != std::int32_t(ft.ankle) || parents[ft.ankle] != std::int32_t(ft.knee) ||
            parents[ft.knee] != std::int32_t(ft.hip))
            return detail::fail(r, status::bad_argument).text("foot ").num(i).text(" is not a hip -> knee -> ankle -> toe chain"), r;
    }
    const std::uint32_t up = st.up_axis, h0 = (up + 1) % 3, h1 = (up + 2) % 3;
    for (std::uint32_t i = 0; i < num_feet; ++i) {
        const foot_joints& ft = feet[i];
        // Contact flags of this foot on the motion as it is (locking one leg never moves the other).
        std::uint8_t* contact = scratch;
        for (std::uint32_t f = 0; f < F; ++f) {
            double ankle[3], toe[3], prev[3], next[3];
            contact[f] = 0;
            if (!world_joint(motion, parents, offsets, f, ft.ankle, ankle) || !world_joint(motion, parents, offsets, f, ft.toe, toe))
                return detail::fail(r, status::bad_argument).text("skeleton deeper than 64 joints"), r;
            if (!(ankle[up] < st.ankle_height || toe[up] < st.toe_height)) continue;
            const std::uint32_t fa = f > 0 ? f - 1 : f, fb = f + 1 < F ? f + 1 : f;
            if (fa == fb) {
                contact[f] = 1;
                continue;
            }
            world_joint(motion, parents, offsets, fa, ft.ankle, prev);
            world_joint(motion, parents, offsets, fb, ft.ankle, next);
            const double dx = next[h0] - prev[h0], dz = next[h1] - prev[h1];
            contact[f] = std::sqrt(dx * dx + dz * dz) / double(fb - fa) < st.max_speed ? 1 : 0;
        }
        std::uint32_t f = 0;
        while (f < F) {
            double a[3];
            if (observed[f] || !contact[f]) {
                ++f;
                continue;
            }
            world_joint(motion, parents, offsets, f, ft.ankle, a);
            std::uint32_t g = f + 1;  // a run of hidden contact frames [f, g)
            while (g < F && !observed[g] && contact[g]) ++g;
            double start[3], end[3];
            for (int c = 0; c < 3; ++c) start[c] = a[c];
            if (f > 0 && observed[f - 1] && contact[f - 1]) world_joint(motion, parents, offsets, f - 1, ft.ankle, start);
            for (int c = 0; c < 3; ++c) end[c] = start[c];
            bool end_fixed = false;
            if (g < F && observed[g] && contact[g]) {
                world_joint(motion, parents, offsets, g, ft.ankle, end);
                end_fixed = true;
            }
            double last_pin[3] = {start[0], start[1], start[2]};
            for (std::uint32_t k = f; k < g; ++k) {
                const double u = end_fixed ? double(k - f + 1) / double(g - f + 1) : 0.0;
                double cur[3], tw[3];
                world_joint(motion, parents, offsets, k, ft.ankle, cur);
                tw[up] = cur[up];
                tw[h0] = (1.0 - u) * start[h0] + u * end[h0];
                tw[h1] = (1.0 - u) * start[h1] + u * end[h1];
                last_pin[h0] = tw[h0], last_pin[h1] = tw[h1];
                ankle_to_world(motion, parents, offsets, k, ft, tw);
            }
            // Release: back to the motion's own path over release_frames hidden frames.
            std::uint32_t k = g;
            for (std::uint32_t q = 0; q < st.release_frames && k < F && !observed[k]; ++q, ++k) {
                if (contact[k]) break;
                double cur[3], tw[3];
                world_joint(motion, parents, offsets, k, ft.ankle, cur);
                const double u = double(q + 1) / double(st.release_frames + 1);
                tw[up] = cur[up];
                tw[h0] = (1.0 - u) * last_pin[h0] + u * cur[h0];
                tw[h1] = (1.0 - u) * last_pin[h1] + u * cur[h1];
                ankle_to_world(motion, parents, offsets, k, ft, tw);
            }
            f = k > g ? k : g;
        }
    }
    if (motion.positions) return motion_positions(parents, offsets, motion);
    return r;
}

}  // namespace nemf
