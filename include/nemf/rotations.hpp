// nemf: rotation representations and conversions.
//
// Conventions, everywhere in nemf:
// * Rotation matrices act on column vectors (v' = R v); composition is parent * child.
// * rows-6D: the first two ROWS of R, row-major: [R00 R01 R02 R10 R11 R12] (PyTorch3D, the NeMF
//   code). Not the columns of Zhou et al.'s paper.
// * Quaternions at our boundaries are w-first (w, x, y, z) with w >= 0. GLM's glm::quat is used as
//   a type only; its fields are always set by name (.w .x .y .z), never through the 4-scalar
//   constructor whose argument order depends on GLM configuration macros.
// * The raw kernels work on row-major float[9] (m[3*r + c]) so that firmware builds pay nothing
//   for GLM; glm::mat3 (column-major, m[col][row]) appears only at the API edge.
#pragma once

#include <cmath>

#include <glm/gtc/quaternion.hpp>
#include <glm/mat3x3.hpp>
#include <glm/vec3.hpp>

namespace nemf {
namespace rot {

// 6D (rows) -> row-major 3x3, exactly as rotation_6d_to_matrix of the authors' code (src/rotations.py):
// Gram-Schmidt on the first row then the second, each normalised with max(|v|, 1e-12) (F.normalize's
// eps), third row = b1 x b2.
inline void matrix_from_6d(const float* d6, float* m) noexcept {
    constexpr float eps = 1e-12f;
    const float a1x = d6[0], a1y = d6[1], a1z = d6[2];
    const float a2x = d6[3], a2y = d6[4], a2z = d6[5];
    float n1 = std::sqrt(a1x * a1x + a1y * a1y + a1z * a1z);
    n1 = n1 > eps ? n1 : eps;
    const float b1x = a1x / n1, b1y = a1y / n1, b1z = a1z / n1;
    const float d = b1x * a2x + b1y * a2y + b1z * a2z;
    const float ux = a2x - d * b1x, uy = a2y - d * b1y, uz = a2z - d * b1z;
    float n2 = std::sqrt(ux * ux + uy * uy + uz * uz);
    n2 = n2 > eps ? n2 : eps;
    const float b2x = ux / n2, b2y = uy / n2, b2z = uz / n2;
    m[0] = b1x, m[1] = b1y, m[2] = b1z;
    m[3] = b2x, m[4] = b2y, m[5] = b2z;
    m[6] = b1y * b2z - b1z * b2y;
    m[7] = b1z * b2x - b1x * b2z;
    m[8] = b1x * b2y - b1y * b2x;
}

// Reverse mode of matrix_from_6d: adds dE/dd6 (6 floats) to g6, given dE/dm (row-major 9) at d6.
// Recomputes the forward Gram-Schmidt; the max(|v|, eps) floors pass the gradient as a constant scale.
inline void matrix_from_6d_backward(const float* d6, const float* dm, float* g6) noexcept {
    constexpr float eps = 1e-12f;
    const float a1[3] = {d6[0], d6[1], d6[2]}, a2[3] = {d6[3], d6[4], d6[5]};
    float n1 = std::sqrt(a1[0] * a1[0] + a1[1] * a1[1] + a1[2] * a1[2]);
    const bool floor1 = !(n1 > eps);
    n1 = floor1 ? eps : n1;
    const float b1[3] = {a1[0] / n1, a1[1] / n1, a1[2] / n1};
    const float d = b1[0] * a2[0] + b1[1] * a2[1] + b1[2] * a2[2];
    const float u[3] = {a2[0] - d * b1[0], a2[1] - d * b1[1], a2[2] - d * b1[2]};
    float n2 = std::sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
    const bool floor2 = !(n2 > eps);
    n2 = floor2 ? eps : n2;
    const float b2[3] = {u[0] / n2, u[1] / n2, u[2] / n2};
    // b3 = b1 x b2: dE/db1 += b2 x g3, dE/db2 += g3 x b1.
    const float* g3 = dm + 6;
    float gb1[3] = {dm[0] + (b2[1] * g3[2] - b2[2] * g3[1]), dm[1] + (b2[2] * g3[0] - b2[0] * g3[2]),
                    dm[2] + (b2[0] * g3[1] - b2[1] * g3[0])};
    const float gb2[3] = {dm[3] + (g3[1] * b1[2] - g3[2] * b1[1]), dm[4] + (g3[2] * b1[0] - g3[0] * b1[2]),
                          dm[5] + (g3[0] * b1[1] - g3[1] * b1[0])};
    // b2 = u / max(|u|, eps).
    float gu[3];
    const float b2g = b2[0] * gb2[0] + b2[1] * gb2[1] + b2[2] * gb2[2];
    for (int k = 0; k < 3; ++k) gu[k] = floor2 ? gb2[k] / n2 : (gb2[k] - b2[k] * b2g) / n2;
    // u = a2 - (b1 . a2) b1.
    const float b1gu = b1[0] * gu[0] + b1[1] * gu[1] + b1[2] * gu[2];
    for (int k = 0; k < 3; ++k) {
        g6[3 + k] += gu[k] - b1[k] * b1gu;
        gb1[k] -= d * gu[k] + b1gu * a2[k];
    }
    // b1 = a1 / max(|a1|, eps).
    const float b1g = b1[0] * gb1[0] + b1[1] * gb1[1] + b1[2] * gb1[2];
    for (int k = 0; k < 3; ++k) g6[k] += floor1 ? gb1[k] / n1 : (gb1[k] - b1[k] * b1g) / n1;
}

// The geodesic loss of the authors' code (src/nemf/losses.py) on row-major matrices: theta = acos(c)
// with c = (trace(A B^T) - 1) / 2 clamped to [-1 + 1e-7, 1 - 1e-7] (so identical rotations give 4.88e-4 rad).
// When ga is non-null, adds scale * dtheta/dA to it (zero where the clamp is active, as in PyTorch).
inline float geodesic_loss(const float* a, const float* b, float scale, float* ga) noexcept {
    float tr = 0.0f;
    for (int i = 0; i < 9; ++i) tr += a[i] * b[i];
    const float c = (tr - 1.0f) * 0.5f;
    constexpr float hi = 1.0f - 1e-7f, lo = -1.0f + 1e-7f;
    const float cc = c > hi ? hi : (c < lo ? lo : c);
    if (ga != nullptr && c < hi && c > lo) {
        const float k = scale * -0.5f / std::sqrt(1.0f - cc * cc);  // dacos/dc * dc/dtr
        for (int i = 0; i < 9; ++i) ga[i] += k * b[i];
    }
    return std::acos(cc);
}

inline void set_identity(float* m) noexcept {
    for (int i = 0; i < 9; ++i) m[i] = (i % 4 == 0) ? 1.0f : 0.0f;
}

inline void copy(const float* a, float* out) noexcept {
    for (int i = 0; i < 9; ++i) out[i] = a[i];
}

// out = a * b (row-major). out must not alias a or b.
inline void multiply(const float* a, const float* b, float* out) noexcept {
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c)
            out[3 * r + c] = a[3 * r] * b[c] + a[3 * r + 1] * b[3 + c] + a[3 * r + 2] * b[6 + c];
}

// out = a * v.
inline void transform(const float* a, const float* v, float* out) noexcept {
    for (int r = 0; r < 3; ++r) out[r] = a[3 * r] * v[0] + a[3 * r + 1] * v[1] + a[3 * r + 2] * v[2];
}

// General 3x3 inverse (the authors' code uses torch.linalg.inv, not a transpose). A singular matrix
// (impossible for Gram-Schmidt output) yields the transpose instead of dividing by zero.
inline void inverse(const float* a, float* out) noexcept {
    const float c00 = a[4] * a[8] - a[5] * a[7];
    const float c01 = a[5] * a[6] - a[3] * a[8];
    const float c02 = a[3] * a[7] - a[4] * a[6];
    const float det = a[0] * c00 + a[1] * c01 + a[2] * c02;
    if (!(std::fabs(det) > 1e-30f)) {
        for (int r = 0; r < 3; ++r)
            for (int c = 0; c < 3; ++c) out[3 * r + c] = a[3 * c + r];
        return;
    }
    const float inv = 1.0f / det;
    out[0] = c00 * inv;
    out[1] = (a[2] * a[7] - a[1] * a[8]) * inv;
    out[2] = (a[1] * a[5] - a[2] * a[4]) * inv;
    out[3] = c01 * inv;
    out[4] = (a[0] * a[8] - a[2] * a[6]) * inv;
    out[5] = (a[2] * a[3] - a[0] * a[5]) * inv;
    out[6] = c02 * inv;
    out[7] = (a[1] * a[6] - a[0] * a[7]) * inv;
    out[8] = (a[0] * a[4] - a[1] * a[3]) * inv;
}

// Quaternions on raw arrays, w-first (w, x, y, z), in the arithmetic of T (float or double): the one
// implementation behind matrix_to_quat / quat_to_matrix, the in-betweening baselines and the tools.

// Row-major rotation matrix -> unit quaternion with w >= 0 (Shepperd's method: the largest of
// trace, m00, m11, m22 picks the branch, so it is stable for every angle).
template <class T>
inline void quat_from_matrix(const T* m, T* q) noexcept {
    const T tr = m[0] + m[4] + m[8];
    T w, x, y, z;
    if (tr > T(0)) {
        const T s = std::sqrt(tr + T(1)) * T(2);
        w = T(0.25) * s, x = (m[7] - m[5]) / s, y = (m[2] - m[6]) / s, z = (m[3] - m[1]) / s;
    } else if (m[0] > m[4] && m[0] > m[8]) {
        const T s = std::sqrt(T(1) + m[0] - m[4] - m[8]) * T(2);
        w = (m[7] - m[5]) / s, x = T(0.25) * s, y = (m[1] + m[3]) / s, z = (m[2] + m[6]) / s;
    } else if (m[4] > m[8]) {
        const T s = std::sqrt(T(1) + m[4] - m[0] - m[8]) * T(2);
        w = (m[2] - m[6]) / s, x = (m[1] + m[3]) / s, y = T(0.25) * s, z = (m[5] + m[7]) / s;
    } else {
        const T s = std::sqrt(T(1) + m[8] - m[0] - m[4]) * T(2);
        w = (m[3] - m[1]) / s, x = (m[2] + m[6]) / s, y = (m[5] + m[7]) / s, z = T(0.25) * s;
    }
    const T n = std::sqrt(w * w + x * x + y * y + z * z) * (w < T(0) ? T(-1) : T(1));
    q[0] = w / n, q[1] = x / n, q[2] = y / n, q[3] = z / n;
}

// Unit quaternion -> row-major rotation matrix, computed in T and stored as Out.
template <class T, class Out>
inline void matrix_from_quat(const T* q, Out* m) noexcept {
    const T w = q[0], x = q[1], y = q[2], z = q[3];
    m[0] = static_cast<Out>(T(1) - T(2) * (y * y + z * z));
    m[1] = static_cast<Out>(T(2) * (x * y - w * z));
    m[2] = static_cast<Out>(T(2) * (x * z + w * y));
    m[3] = static_cast<Out>(T(2) * (x * y + w * z));
    m[4] = static_cast<Out>(T(1) - T(2) * (x * x + z * z));
    m[5] = static_cast<Out>(T(2) * (y * z - w * x));
    m[6] = static_cast<Out>(T(2) * (x * z - w * y));
    m[7] = static_cast<Out>(T(2) * (y * z + w * x));
    m[8] = static_cast<Out>(T(1) - T(2) * (x * x + y * y));
}

// Dot product above which quat_slerp interpolates linearly (then normalises): the quaternions are less
// than acos(0.9999) = 0.81 degrees apart on the unit sphere (1.62 degrees of rotation), where sin(theta)
// is small to divide by and the normalised lerp is within 1e-7 rad of the slerp. The Python twins
// (nemf_tools.motion, nemf_tools.train) use the same threshold.
constexpr double slerp_linear_above = 0.9999;

// Shortest-arc spherical interpolation of unit quaternions (double), u in [0, 1]: b is negated when
// a . b < 0, the result is normalised. out may alias neither input.
inline void quat_slerp(const double* a, const double* b_in, double u, double* out) noexcept {
    double b[4] = {b_in[0], b_in[1], b_in[2], b_in[3]};
    double d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3];
    if (d < 0.0) {
        for (double& v : b) v = -v;
        d = -d;
    }
    double wa = 1.0 - u, wb = u;
    if (!(d > slerp_linear_above)) {
        const double th = std::acos(d), s = std::sin(th);
        wa = std::sin((1.0 - u) * th) / s;
        wb = std::sin(u * th) / s;
    }
    for (int k = 0; k < 4; ++k) out[k] = wa * a[k] + wb * b[k];
    const double n = std::sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2] + out[3] * out[3]);
    for (int k = 0; k < 4; ++k) out[k] /= n;
}

inline glm::mat3 to_glm(const float* m) noexcept {
    glm::mat3 g;
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) g[c][r] = m[3 * r + c];
    return g;
}

inline void from_glm(const glm::mat3& g, float* m) noexcept {
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) m[3 * r + c] = g[c][r];
}

}  // namespace rot

// rows-6D -> rotation matrix (acts on column vectors).
inline glm::mat3 rotation_6d_to_matrix(const float* d6) noexcept {
    float m[9];
    rot::matrix_from_6d(d6, m);
    return rot::to_glm(m);
}

// Rotation matrix -> rows-6D [R00 R01 R02 R10 R11 R12].
inline void matrix_to_rotation_6d(const glm::mat3& r, float* d6) noexcept {
    for (int c = 0; c < 3; ++c) {
        d6[c] = r[c][0];
        d6[3 + c] = r[c][1];
    }
}

// Rotation matrix -> unit quaternion with w >= 0 (rot::quat_from_matrix in float).
inline glm::quat matrix_to_quat(const glm::mat3& g) noexcept {
    float m[9], wxyz[4];
    rot::from_glm(g, m);
    rot::quat_from_matrix(m, wxyz);
    glm::quat q;
    q.w = wxyz[0];
    q.x = wxyz[1];
    q.y = wxyz[2];
    q.z = wxyz[3];
    return q;
}

// Unit quaternion -> rotation matrix (rot::matrix_from_quat in float).
inline glm::mat3 quat_to_matrix(const glm::quat& q) noexcept {
    const float wxyz[4] = {q.w, q.x, q.y, q.z};
    float m[9];
    rot::matrix_from_quat(wxyz, m);
    return rot::to_glm(m);
}

// Writes q as w-first (w, x, y, z).
inline void quat_to_wxyz(const glm::quat& q, float* wxyz) noexcept {
    wxyz[0] = q.w;
    wxyz[1] = q.x;
    wxyz[2] = q.y;
    wxyz[3] = q.z;
}

// Angle in radians between two rotations, acos((trace(A B^T) - 1) / 2) clamped to [-1, 1].
inline float geodesic_angle(const glm::mat3& a, const glm::mat3& b) noexcept {
    float tr = 0.0f;
    for (int c = 0; c < 3; ++c)
        for (int r = 0; r < 3; ++r) tr += a[c][r] * b[c][r];
    float cosine = (tr - 1.0f) * 0.5f;
    cosine = cosine > 1.0f ? 1.0f : (cosine < -1.0f ? -1.0f : cosine);
    return std::acos(cosine);
}

}  // namespace nemf
