// nemf: the implementation of nemf::lock_feet (include/nemf/inbetween.hpp): contact detection, the
// pinned ankle path and two-bone IK of hip and knee, in double; joint poses from fk::joint_pose.
// Included at the end of nemf/inbetween.hpp.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>

#include "nemf/detail/inbetween_impl.hpp"
#include "nemf/error.hpp"
#include "nemf/inbetween.hpp"
#include "nemf/skeleton.hpp"

namespace nemf {
namespace inbetween_detail {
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
// World position of joint j at frame f.
inline void world_joint(const motion_span& m, const std::int32_t* parents, const float* offsets, std::uint32_t f,
                        std::uint32_t j, double* w) noexcept {
    double G[9], p[3], R[9], q[3];
    fk::joint_pose(parents, offsets, m.local_rotations + std::size_t{f} * m.joints * 9, j, G, p);
    for (int i = 0; i < 9; ++i) R[i] = m.root_orientation[std::size_t{f} * 9 + i];
    mapply(R, p, q);
    for (int c = 0; c < 3; ++c) w[c] = q[c] + m.root_translation[std::size_t{f} * 3 + c];
}
// Two-bone IK of frame f: moves the ankle to the root-frame target by the hip and knee, the ankle's
// root-frame rotation unchanged. Bend at the knee to the target distance (law of cosines), then swing
// the leg at the hip onto the target direction.
inline bool two_bone_ik(const motion_span& m, const std::int32_t* parents, const float* offsets, std::uint32_t f,
                        const foot_joints& ft, const double* target) noexcept {
    float* local = m.local_rotations + std::size_t{f} * m.joints * 9;
    double Gp[9], pp[3], Gh[9], ph[3], Gk[9], pk[3], Ga[9], pa[3];
    fk::joint_pose(parents, offsets, local, static_cast<std::uint32_t>(parents[ft.hip]), Gp, pp);
    fk::joint_pose(parents, offsets, local, ft.hip, Gh, ph);
    fk::joint_pose(parents, offsets, local, ft.knee, Gk, pk);
    fk::joint_pose(parents, offsets, local, ft.ankle, Ga, pa);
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

inline result lock_feet(const std::uint8_t* observed, const std::int32_t* parents, const float* offsets,
                        const foot_joints* feet, std::uint32_t num_feet, const foot_lock_settings& st,
                        std::uint8_t* scratch, motion_span& motion) noexcept {
    using namespace inbetween_detail;
    result r;
    if (!observed || !parents || !offsets || (num_feet && !feet) || !scratch || !motion.local_rotations ||
        !motion.root_orientation || !motion.root_translation)
        return detail::fail(r, status::null_argument).text("lock_feet needs the mask, the skeleton, the feet and the motion"), r;
    if (st.up_axis > 2 || !(st.max_speed >= 0.0f) || !(st.ankle_height >= 0.0f) || !(st.toe_height >= 0.0f) ||
        !std::isfinite(st.floor_height))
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
            world_joint(motion, parents, offsets, f, ft.ankle, ankle);
            world_joint(motion, parents, offsets, f, ft.toe, toe);
            if (!(ankle[up] - st.floor_height < st.ankle_height || toe[up] - st.floor_height < st.toe_height)) continue;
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
