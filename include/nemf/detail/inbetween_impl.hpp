// nemf: the implementation of include/nemf/inbetween.hpp (masks, the SLERP and inertialization
// baselines, honour_constraints, blend_motions, motion_positions); included at its end. The rotation
// arithmetic runs in double on w-first unit quaternions (nemf/rotations.hpp), FK positions come from
// fk::joint_pose (nemf/skeleton.hpp).
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>

#include "nemf/error.hpp"
#include "nemf/inbetween.hpp"
#include "nemf/rotations.hpp"
#include "nemf/skeleton.hpp"

namespace nemf {
namespace inbetween_detail {

inline bool finite(float v) noexcept { return v == v && v - v == 0.0f; }
inline bool all_finite(const float* p, std::size_t n) noexcept {
    for (std::size_t i = 0; i < n; ++i)
        if (!finite(p[i])) return false;
    return true;
}

// Row-major float[9] -> unit quaternion (w, x, y, z), w >= 0, in double (rot::quat_from_matrix).
inline void quat_from_matrix(const float* mf, double* q) noexcept {
    double m[9];
    for (int i = 0; i < 9; ++i) m[i] = static_cast<double>(mf[i]);
    rot::quat_from_matrix(m, q);
}
inline void matrix_from_quat(const double* q, float* m) noexcept { rot::matrix_from_quat(q, m); }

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

using rot::quat_slerp;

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

// Positions of one frame, root-relative: fk::joint_pose (double) of every joint, stored as float.
inline void frame_positions(const std::int32_t* parents, const float* offsets, std::uint32_t J, const float* local,
                            float* pos) noexcept {
    double g[9], p[3];
    for (std::uint32_t j = 0; j < J; ++j) {
        fk::joint_pose(parents, offsets, local, j, g, p);
        for (std::size_t k = 0; k < 3; ++k) pos[3 * std::size_t{j} + k] = static_cast<float>(p[k]);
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

// Common validation of (target, observed, out, skeleton). `check_out_values`: whether out's frames must
// hold valid rotations on entry (honour_constraints and blend_motions read them).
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

inline result slerp_inbetween(const motion_view& target, const std::uint8_t* observed, motion_span& out,
                              const std::int32_t* parents, const float* offsets) noexcept {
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

inline result inertialize_inbetween(const motion_view& target, const std::uint8_t* observed, motion_span& out,
                                    const std::int32_t* parents, const float* offsets) noexcept {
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

inline result honour_constraints(const motion_view& target, const std::uint8_t* observed, motion_span& motion,
                                 const std::int32_t* parents, const float* offsets) noexcept {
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

inline result blend_motions(const motion_view& other, const std::uint8_t* observed, float weight, motion_span& motion,
                            const std::int32_t* parents, const float* offsets) noexcept {
    using namespace inbetween_detail;
    result r;
    if (!check_inputs(r, other, observed, motion, parents, offsets, true)) return r;
    if (!(weight >= 0.0f && weight <= 1.0f)) {
        detail::fail(r, status::bad_argument).text("the blend weight must be in [0, 1]");
        return r;
    }
    const std::uint32_t F = motion.frames, J = motion.joints;
    double qa[4], qb[4], q[4];
    for (std::uint32_t f = 0; f < F; ++f) {
        if (observed[f]) continue;
        for (std::uint32_t j = 0; j <= J; ++j) {
            float* m = j < J ? motion.local_rotations + (std::size_t{f} * J + j) * 9 : motion.root_orientation + std::size_t{f} * 9;
            const float* o = j < J ? other.local_rotations + (std::size_t{f} * J + j) * 9 : other.root_orientation + std::size_t{f} * 9;
            quat_from_matrix(m, qa);
            quat_from_matrix(o, qb);
            quat_slerp(qa, qb, weight, q);
            matrix_from_quat(q, m);
        }
        for (std::size_t k = 0; k < 3; ++k) {
            float& p = motion.root_translation[std::size_t{f} * 3 + k];
            p = static_cast<float>((1.0 - weight) * double(p) + weight * double(other.root_translation[std::size_t{f} * 3 + k]));
        }
        if (motion.positions)
            frame_positions(parents, offsets, J, motion.local_rotations + std::size_t{f} * J * 9,
                            motion.positions + std::size_t{f} * J * 3);
    }
    return r;
}

}  // namespace nemf
