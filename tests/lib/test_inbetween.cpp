// Tests of include/nemf/inbetween.hpp: observation masks, the SLERP and inertialization baselines and
// honour_constraints, on synthetic motion whose exact answer is known (ground truth built here with
// Rodrigues' formula, independently of the header's quaternion code).
#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "nemf/inbetween.hpp"

namespace {

constexpr double kPi = 3.14159265358979323846;

// A 6-joint skeleton: 0 -> 1 -> 2 -> 3, 1 -> 4 -> 5.
const std::int32_t kParents[6] = {-1, 0, 1, 2, 1, 4};
const float kOffsets[18] = {0, 0, 0, 0, 0.2f, 0, 0, 0.3f, 0, 0, 0.25f, 0, 0.1f, 0.1f, 0, 0.3f, 0, 0};
constexpr std::uint32_t kJ = 6;

// Row-major 3x3 helpers in double.
void rodrigues(const double* axis_angle, double* R) {
    const double th = std::sqrt(axis_angle[0] * axis_angle[0] + axis_angle[1] * axis_angle[1] + axis_angle[2] * axis_angle[2]);
    for (int i = 0; i < 9; ++i) R[i] = (i % 4 == 0) ? 1.0 : 0.0;
    if (th < 1e-15) return;
    const double x = axis_angle[0] / th, y = axis_angle[1] / th, z = axis_angle[2] / th;
    const double K[9] = {0, -z, y, z, 0, -x, -y, x, 0};
    double K2[9];
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) K2[3 * r + c] = K[3 * r] * K[c] + K[3 * r + 1] * K[3 + c] + K[3 * r + 2] * K[6 + c];
    for (int i = 0; i < 9; ++i) R[i] += std::sin(th) * K[i] + (1.0 - std::cos(th)) * K2[i];
}
void mul(const double* a, const double* b, double* out) {
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) out[3 * r + c] = a[3 * r] * b[c] + a[3 * r + 1] * b[3 + c] + a[3 * r + 2] * b[6 + c];
}
// Angle (radians) between two rotation matrices, robust for small angles: M = A^T B,
// atan2(|vee(M - M^T)| / 2, (trace M - 1) / 2).
double angle_between(const float* A, const float* B) {
    double M[9];
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) {
            double s = 0;
            for (int k = 0; k < 3; ++k) s += double(A[3 * k + r]) * double(B[3 * k + c]);
            M[3 * r + c] = s;
        }
    const double vx = M[7] - M[5], vy = M[2] - M[6], vz = M[3] - M[1];
    return std::atan2(0.5 * std::sqrt(vx * vx + vy * vy + vz * vz), 0.5 * (M[0] + M[4] + M[8] - 1.0));
}

struct motion {
    std::uint32_t frames = 0;
    std::vector<float> local, root, trans, pos;
    motion(std::uint32_t f = 0) : frames(f), local(f * kJ * 9), root(f * 9), trans(f * 3), pos(f * kJ * 3) {}
    nemf::motion_view view(bool with_positions = true) const {
        nemf::motion_view v;
        v.frames = frames;
        v.joints = kJ;
        v.local_rotations = local.data();
        v.root_orientation = root.data();
        v.root_translation = trans.data();
        v.positions = with_positions ? pos.data() : nullptr;
        return v;
    }
    nemf::motion_span span(bool with_positions = true) {
        nemf::motion_span s;
        s.frames = frames;
        s.joints = kJ;
        s.local_rotations = local.data();
        s.root_orientation = root.data();
        s.root_translation = trans.data();
        s.positions = with_positions ? pos.data() : nullptr;
        return s;
    }
    // FK positions in double (independent of the header), then world = R_root pos + trans.
    void fk() {
        for (std::uint32_t f = 0; f < frames; ++f) {
            double G[kJ][9], P[kJ][3];
            for (std::uint32_t j = 0; j < kJ; ++j) {
                double L[9];
                for (int c = 0; c < 9; ++c) L[c] = local[(f * kJ + j) * 9 + c];
                if (j == 0) {
                    for (int c = 0; c < 9; ++c) G[0][c] = L[c];
                    P[0][0] = P[0][1] = P[0][2] = 0;
                } else {
                    const int p = kParents[j];
                    mul(G[p], L, G[j]);
                    for (int r = 0; r < 3; ++r)
                        P[j][r] = P[p][r] + G[p][3 * r] * kOffsets[3 * j] + G[p][3 * r + 1] * kOffsets[3 * j + 1] +
                                  G[p][3 * r + 2] * kOffsets[3 * j + 2];
                }
                for (int c = 0; c < 3; ++c) pos[(f * kJ + j) * 3 + c] = float(P[j][c]);
            }
        }
    }
    std::vector<double> world() const {
        std::vector<double> w(frames * kJ * 3);
        for (std::uint32_t f = 0; f < frames; ++f)
            for (std::uint32_t j = 0; j < kJ; ++j)
                for (int r = 0; r < 3; ++r) {
                    double s = trans[f * 3 + r];
                    for (int k = 0; k < 3; ++k) s += double(root[f * 9 + 3 * r + k]) * pos[(f * kJ + j) * 3 + k];
                    w[(f * kJ + j) * 3 + r] = s;
                }
        return w;
    }
};

// Constant angular velocity per joint (rotation exp(w f) R0, world-side) and a linear root path:
// SLERP between any two frames less than pi apart reproduces every frame in between exactly.
motion constant_velocity_motion(std::uint32_t frames) {
    motion m(frames);
    for (std::uint32_t f = 0; f < frames; ++f) {
        for (std::uint32_t j = 0; j <= kJ; ++j) {
            const double w[3] = {0.011 * (j + 1), -0.007 * j, 0.013 - 0.002 * j};  // rad / frame
            const double r0[3] = {0.3 * j, 0.5 - 0.1 * j, -0.2};
            double A[9], B[9], R[9], aa[3];
            for (int k = 0; k < 3; ++k) aa[k] = w[k] * f;
            rodrigues(aa, A);
            rodrigues(r0, B);
            mul(A, B, R);
            float* dst = j < kJ ? &m.local[(f * kJ + j) * 9] : &m.root[f * 9];
            for (int c = 0; c < 9; ++c) dst[c] = float(j == 0 ? (c % 4 == 0 ? 1.0 : 0.0) : R[c]);
        }
        m.trans[f * 3 + 0] = 0.02f * float(f) + 1.0f;
        m.trans[f * 3 + 1] = 0.9f - 0.001f * float(f);
        m.trans[f * 3 + 2] = -0.013f * float(f);
    }
    m.fk();
    return m;
}

// A smooth, non-trivial motion: joints swing sinusoidally, the root turns and walks along a curve.
motion swinging_motion(std::uint32_t frames, double phase = 0.0, double extra = 0.0) {
    motion m(frames);
    for (std::uint32_t f = 0; f < frames; ++f) {
        const double t = double(f) / 30.0;
        for (std::uint32_t j = 1; j <= kJ; ++j) {
            const double s = std::sin(2.0 * kPi * 0.9 * t + 0.7 * j + phase);
            const double aa[3] = {0.5 * s + extra, 0.2 * std::cos(2.0 * kPi * 0.5 * t + j) + 0.3 * extra, 0.1 * j};
            double R[9];
            rodrigues(aa, R);
            float* dst = j < kJ ? &m.local[(f * kJ + j) * 9] : &m.root[f * 9];
            for (int c = 0; c < 9; ++c) dst[c] = float(R[c]);
        }
        for (int c = 0; c < 9; ++c) m.local[f * kJ * 9 + c] = (c % 4 == 0) ? 1.0f : 0.0f;
        const double yaw[3] = {0.0, 0.4 * t + 0.5 * extra, 0.0};
        double Y[9], Rr[9], T[9];
        rodrigues(yaw, Y);
        for (int c = 0; c < 9; ++c) Rr[c] = m.root[f * 9 + c];
        mul(Y, Rr, T);
        for (int c = 0; c < 9; ++c) m.root[f * 9 + c] = float(T[c]);
        m.trans[f * 3 + 0] = float(1.2 * std::sin(0.4 * t) + extra);
        m.trans[f * 3 + 1] = float(0.95 + 0.03 * std::sin(2.0 * kPi * 1.8 * t));
        m.trans[f * 3 + 2] = float(1.2 * (1.0 - std::cos(0.4 * t)) - 0.5 * extra);
    }
    m.fk();
    return m;
}

// Largest rotation (degrees) and position (metres) differences over the observed frames.
void observed_error(const motion& a, const motion& b, const std::vector<std::uint8_t>& obs, double& deg, double& metres) {
    deg = 0, metres = 0;
    for (std::uint32_t f = 0; f < a.frames; ++f) {
        if (!obs[f]) continue;
        for (std::uint32_t j = 0; j < kJ; ++j) {
            deg = std::fmax(deg, angle_between(&a.local[(f * kJ + j) * 9], &b.local[(f * kJ + j) * 9]) * 180.0 / kPi);
            for (int c = 0; c < 3; ++c)
                metres = std::fmax(metres, std::fabs(double(a.pos[(f * kJ + j) * 3 + c]) - b.pos[(f * kJ + j) * 3 + c]));
        }
        deg = std::fmax(deg, angle_between(&a.root[f * 9], &b.root[f * 9]) * 180.0 / kPi);
        for (int c = 0; c < 3; ++c) metres = std::fmax(metres, std::fabs(double(a.trans[f * 3 + c]) - b.trans[f * 3 + c]));
    }
}

// Largest world joint speed (m/frame) of the step f -> f+1 over joints.
double step_speed(const std::vector<double>& w, std::uint32_t f) {
    double m = 0;
    for (std::uint32_t j = 0; j < kJ; ++j) {
        double d2 = 0;
        for (int c = 0; c < 3; ++c) {
            const double d = w[((f + 1) * kJ + j) * 3 + c] - w[(f * kJ + j) * 3 + c];
            d2 += d * d;
        }
        m = std::fmax(m, std::sqrt(d2));
    }
    return m;
}
double max_speed(const std::vector<double>& w, std::uint32_t frames) {
    double m = 0;
    for (std::uint32_t f = 0; f + 1 < frames; ++f) m = std::fmax(m, step_speed(w, f));
    return m;
}
// Largest speed over the steps that cross an observed/hidden border.
double transition_speed(const std::vector<double>& w, const std::vector<std::uint8_t>& obs) {
    double m = 0;
    for (std::uint32_t f = 0; f + 1 < obs.size(); ++f)
        if ((obs[f] != 0) != (obs[f + 1] != 0)) m = std::fmax(m, step_speed(w, f));
    return m;
}

std::vector<std::uint8_t> gap(std::uint32_t frames, std::uint32_t n) {
    std::vector<std::uint8_t> o(frames);
    REQUIRE(nemf::gap_mask(frames, n, o.data()).ok());
    return o;
}
std::vector<std::uint8_t> every(std::uint32_t frames, std::uint32_t k) {
    std::vector<std::uint8_t> o(frames);
    REQUIRE(nemf::keyframe_mask(frames, k, o.data()).ok());
    return o;
}

}  // namespace

TEST_CASE("masks: gap hides e..e+N-1 with e = (W - N) // 2; keyframes observe 0, K, 2K, ... and the last frame") {
    for (std::uint32_t n : {10u, 20u, 30u}) {
        const std::vector<std::uint8_t> o = gap(128, n);
        const std::uint32_t e = (128 - n) / 2;
        for (std::uint32_t f = 0; f < 128; ++f) CHECK((o[f] == 0) == (f >= e && f < e + n));
        CHECK(nemf::count_observed(o.data(), 128) == 128 - n);
    }
    // Reference 7.3: gap 30 observes 0-48 and 79-127.
    const std::vector<std::uint8_t> g30 = gap(128, 30);
    CHECK(g30[48] == 1);
    CHECK(g30[49] == 0);
    CHECK(g30[78] == 0);
    CHECK(g30[79] == 1);
    const std::vector<std::uint8_t> k20 = every(128, 20);
    std::vector<std::uint32_t> keys;
    for (std::uint32_t f = 0; f < 128; ++f)
        if (k20[f]) keys.push_back(f);
    CHECK(keys == std::vector<std::uint32_t>{0, 20, 40, 60, 80, 100, 120, 127});
    const std::vector<std::uint8_t> k1 = every(5, 1);
    CHECK(nemf::count_observed(k1.data(), 5) == 5);

    std::uint8_t buf[8];
    CHECK(nemf::gap_mask(8, 0, buf).code == nemf::status::bad_argument);
    CHECK(nemf::gap_mask(8, 8, buf).code == nemf::status::bad_argument);
    CHECK(nemf::gap_mask(8, 2, nullptr).code == nemf::status::null_argument);
    CHECK(nemf::keyframe_mask(8, 0, buf).code == nemf::status::bad_argument);
    CHECK(nemf::keyframe_mask(0, 3, buf).code == nemf::status::bad_argument);
    CHECK(nemf::gap_mask(8, 8, buf).message[0] != '\0');
}

TEST_CASE("SLERP is exact on constant angular velocity and linear root motion") {
    const motion gt = constant_velocity_motion(128);
    for (const std::vector<std::uint8_t>& obs : {gap(128, 30), gap(128, 10), every(128, 20), every(128, 5)}) {
        motion target = gt;
        for (std::uint32_t f = 0; f < 128; ++f)  // hidden frames of the target are never read
            if (!obs[f]) target.local[f * kJ * 9 + 10] = target.trans[f * 3] = std::numeric_limits<float>::quiet_NaN();
        motion out(128);
        nemf::motion_span s = out.span();
        const nemf::result r = nemf::slerp_inbetween(target.view(), obs.data(), s, kParents, kOffsets);
        REQUIRE_MESSAGE(r.ok(), r.message);
        double max_deg = 0, max_m = 0;
        for (std::uint32_t f = 0; f < 128; ++f) {
            for (std::uint32_t j = 0; j < kJ; ++j) {
                max_deg = std::fmax(max_deg, angle_between(&out.local[(f * kJ + j) * 9], &gt.local[(f * kJ + j) * 9]) * 180 / kPi);
                for (int c = 0; c < 3; ++c)
                    max_m = std::fmax(max_m, std::fabs(double(out.pos[(f * kJ + j) * 3 + c]) - gt.pos[(f * kJ + j) * 3 + c]));
            }
            max_deg = std::fmax(max_deg, angle_between(&out.root[f * 9], &gt.root[f * 9]) * 180 / kPi);
            for (int c = 0; c < 3; ++c) max_m = std::fmax(max_m, std::fabs(double(out.trans[f * 3 + c]) - gt.trans[f * 3 + c]));
        }
        CHECK(max_deg < 1e-3);
        CHECK(max_m < 1e-5);
    }
}

TEST_CASE("SLERP holds the first / last observed frame outside the observed range and is a true slerp midway") {
    motion gt = constant_velocity_motion(20);
    std::vector<std::uint8_t> obs(20, 0);
    obs[5] = obs[15] = 1;
    motion out(20);
    nemf::motion_span s = out.span(false);
    REQUIRE(nemf::slerp_inbetween(gt.view(false), obs.data(), s).ok());
    for (std::uint32_t f = 0; f < 5; ++f)
        for (int c = 0; c < 9; ++c) CHECK(out.local[(f * kJ + 2) * 9 + c] == gt.local[(5 * kJ + 2) * 9 + c]);
    for (std::uint32_t f = 16; f < 20; ++f)
        for (int c = 0; c < 3; ++c) CHECK(out.trans[f * 3 + c] == gt.trans[15 * 3 + c]);
    // Midway (u = 0.5): the angle to both ends is half the angle between them.
    const double whole = angle_between(&gt.local[(5 * kJ + 3) * 9], &gt.local[(15 * kJ + 3) * 9]);
    CHECK(angle_between(&out.local[(10 * kJ + 3) * 9], &gt.local[(5 * kJ + 3) * 9]) == doctest::Approx(whole / 2).epsilon(1e-4));
    CHECK(angle_between(&out.local[(10 * kJ + 3) * 9], &gt.local[(15 * kJ + 3) * 9]) == doctest::Approx(whole / 2).epsilon(1e-4));
}

TEST_CASE("every method keeps observed frames equal to the input and has no velocity spike at the transitions") {
    const motion gt = swinging_motion(128);
    const std::vector<double> w_in = gt.world();
    const double input_max = max_speed(w_in, 128);
    for (const std::vector<std::uint8_t>& obs : {gap(128, 30), gap(128, 20), every(128, 10), every(128, 20)}) {
        for (int method = 0; method < 2; ++method) {
            motion out(128);
            nemf::motion_span s = out.span();
            const nemf::result r = method == 0 ? nemf::slerp_inbetween(gt.view(), obs.data(), s, kParents, kOffsets)
                                               : nemf::inertialize_inbetween(gt.view(), obs.data(), s, kParents, kOffsets);
            REQUIRE_MESSAGE(r.ok(), r.message);
            double deg, metres;
            observed_error(out, gt, obs, deg, metres);
            CHECK(deg <= 0.01);
            CHECK(metres <= 1e-4);
            CHECK(transition_speed(out.world(), obs) <= input_max);
        }
    }
}

TEST_CASE("inertial offset: Bollo's quintic meets its boundary conditions and never overshoots") {
    using nemf::inertial_offset;
    const double t1 = 30.0;
    for (double x0 : {0.1, 1.0, 3.0})
        for (double v0 : {0.0, -0.01, -0.05}) {
            const double h = 1e-5;
            CHECK(inertial_offset(x0, v0, t1, 0.0) == doctest::Approx(x0));
            CHECK((inertial_offset(x0, v0, t1, h) - inertial_offset(x0, v0, t1, 0.0)) / h == doctest::Approx(v0).epsilon(1e-3));
            const double t_end = std::fmin(t1, v0 < 0 ? -5 * x0 / v0 : t1);
            CHECK(std::fabs(inertial_offset(x0, v0, t1, t_end)) < 1e-12);
            CHECK(std::fabs(inertial_offset(x0, v0, t1, t_end - 1e-3)) < 1e-9 * x0 + 1e-12);  // flat at the end
            double prev = x0;
            for (double t = 0.25; t <= t1; t += 0.25) {  // monotone decay to 0: no overshoot
                const double x = inertial_offset(x0, v0, t1, t);
                CHECK(x <= prev + 1e-12);
                CHECK(x >= -1e-12);
                prev = x;
            }
        }
    // A velocity away from the target is dropped (v0 clamped to 0).
    CHECK(inertial_offset(1.0, 0.3, t1, 5.0) == doctest::Approx(inertial_offset(1.0, 0.0, t1, 5.0)));
    CHECK(inertial_offset(0.0, -1.0, t1, 5.0) == 0.0);
}

TEST_CASE("inertialization continues the input's velocity into the gap and lands on the next observed pose") {
    // Root moving at 2 cm per frame towards where it is at the end of the gap: the first generated
    // step keeps that velocity (up to the quintic's initial acceleration), the last one is slow.
    const motion gt = constant_velocity_motion(128);
    const std::vector<std::uint8_t> obs = gap(128, 30);
    motion out(128);
    nemf::motion_span s = out.span();
    REQUIRE(nemf::inertialize_inbetween(gt.view(), obs.data(), s, kParents, kOffsets).ok());
    const std::uint32_t a = 48, b = 79;  // last observed before the gap, first after
    auto step = [&](std::uint32_t f) {
        double d2 = 0;
        for (int c = 0; c < 3; ++c) {
            const double d = double(out.trans[(f + 1) * 3 + c]) - out.trans[f * 3 + c];
            d2 += d * d;
        }
        return std::sqrt(d2);
    };
    const double v_in = step(a - 1);
    CHECK(step(a) / v_in == doctest::Approx(1.0).epsilon(0.25));
    CHECK(step(b - 1) < 0.05 * v_in);
    // Every generated frame moves monotonically from the pose at a to the pose at b (no overshoot).
    for (std::uint32_t f = a; f < b; ++f) CHECK(out.trans[(f + 1) * 3] >= out.trans[f * 3] - 1e-6f);
    // Rotations approach q_b: the angle to the next observed pose shrinks frame by frame.
    for (std::uint32_t j = 1; j < kJ; ++j) {
        double prev = 1e9;
        for (std::uint32_t f = a; f <= b; ++f) {
            const double ang = angle_between(&out.local[(f * kJ + j) * 9], &gt.local[(b * kJ + j) * 9]);
            CHECK(ang <= prev + 1e-6);
            prev = ang;
        }
        CHECK(prev < 1e-5);
    }
}

TEST_CASE("honour_constraints: observed frames become the target, hidden frames stay continuous") {
    const motion gt = swinging_motion(128);
    const std::vector<double> w_in = gt.world();
    const double input_max = max_speed(w_in, 128);
    for (const std::vector<std::uint8_t>& obs : {gap(128, 30), every(128, 20), every(128, 5)}) {
        // A "generated" motion that is off everywhere: other phase, a rotation and a root offset.
        motion gen = swinging_motion(128, 0.3, 0.5);
        motion spliced = gen;  // the naive splice: observed frames replaced, hidden ones untouched
        for (std::uint32_t f = 0; f < 128; ++f)
            if (obs[f]) {
                for (int c = 0; c < int(kJ) * 9; ++c) spliced.local[f * kJ * 9 + c] = gt.local[f * kJ * 9 + c];
                for (int c = 0; c < int(kJ) * 3; ++c) spliced.pos[f * kJ * 3 + c] = gt.pos[f * kJ * 3 + c];
                for (int c = 0; c < 9; ++c) spliced.root[f * 9 + c] = gt.root[f * 9 + c];
                for (int c = 0; c < 3; ++c) spliced.trans[f * 3 + c] = gt.trans[f * 3 + c];
            }
        const double before = transition_speed(spliced.world(), obs);
        // A spike is a step faster than anything in the input or in the generated motion itself.
        const double limit = std::fmax(input_max, max_speed(gen.world(), 128));
        for (bool target_positions : {true, false}) {
            motion out = gen;
            nemf::motion_span s = out.span();
            const nemf::result r = nemf::honour_constraints(gt.view(target_positions), obs.data(), s, kParents, kOffsets);
            REQUIRE_MESSAGE(r.ok(), r.message);
            double deg, metres;
            observed_error(out, gt, obs, deg, metres);
            CHECK(deg <= 0.01);
            CHECK(metres <= 1e-4);
            const double after = transition_speed(out.world(), obs);
            MESSAGE("transition step ", after, " m/frame (raw motion ", before, "), input max ", input_max, ", limit ", limit);
            CHECK(after <= limit);
            CHECK(before > 2.0 * limit);  // the check above can fail: the raw motion jumps at its borders
        }
        // Hidden frames keep the generated motion's shape: with an exact motion nothing changes.
        motion same = gt;
        nemf::motion_span s2 = same.span();
        REQUIRE(nemf::honour_constraints(gt.view(), obs.data(), s2, kParents, kOffsets).ok());
        double max_deg = 0;
        for (std::size_t i = 0; i < gt.local.size() / 9; ++i)
            max_deg = std::fmax(max_deg, angle_between(&same.local[i * 9], &gt.local[i * 9]) * 180 / kPi);
        CHECK(max_deg < 1e-3);
    }
}

TEST_CASE("honour_constraints blends the border residuals linearly across a gap") {
    // Translation only: the motion is the target plus d_a at the left border and d_b at the right.
    motion gt = constant_velocity_motion(40);
    motion gen = gt;
    std::vector<std::uint8_t> obs(40, 1);
    for (std::uint32_t f = 10; f < 30; ++f) obs[f] = 0;
    for (std::uint32_t f = 0; f < 40; ++f) {
        const float d = f < 10 ? 0.5f : (f >= 30 ? -0.3f : 0.1f);
        gen.trans[f * 3] += d;
    }
    nemf::motion_span s = gen.span(false);
    REQUIRE(nemf::honour_constraints(gt.view(false), obs.data(), s).ok());
    for (std::uint32_t f = 10; f < 30; ++f) {
        const double u = (double(f) - 9.0) / 21.0;
        const double expect = double(gt.trans[f * 3]) + 0.1 + (1 - u) * -0.5 + u * 0.3;
        CHECK(double(gen.trans[f * 3]) == doctest::Approx(expect).epsilon(1e-5));
    }
}

TEST_CASE("motion_positions is forward kinematics") {
    motion m = swinging_motion(4);
    motion c = m;
    for (float& v : c.pos) v = 0;
    nemf::motion_span s = c.span();
    REQUIRE(nemf::motion_positions(kParents, kOffsets, s).ok());
    for (std::size_t i = 0; i < m.pos.size(); ++i) CHECK(c.pos[i] == doctest::Approx(m.pos[i]).epsilon(1e-5));
    const std::int32_t bad[6] = {-1, 0, 5, 2, 1, 4};
    CHECK(nemf::motion_positions(bad, kOffsets, s).code == nemf::status::bad_skeleton);
}

TEST_CASE("bad input is rejected with a message, never read out of bounds") {
    const motion gt = swinging_motion(16);
    std::vector<std::uint8_t> obs(16, 1);
    obs[7] = obs[8] = 0;
    auto run_all = [&](const nemf::motion_view& t, const std::uint8_t* o, nemf::motion_span& sp, const std::int32_t* p,
                       const float* off, nemf::status expect) {
        for (int method = 0; method < 3; ++method) {
            const nemf::result r = method == 0   ? nemf::slerp_inbetween(t, o, sp, p, off)
                                   : method == 1 ? nemf::inertialize_inbetween(t, o, sp, p, off)
                                                 : nemf::honour_constraints(t, o, sp, p, off);
            CHECK_MESSAGE(r.code == expect, "method ", method, ": ", r.message);
            CHECK(r.message[0] != '\0');
        }
    };
    motion out = gt;
    nemf::motion_span s = out.span();
    run_all(gt.view(), nullptr, s, kParents, kOffsets, nemf::status::null_argument);
    const std::vector<std::uint8_t> none(16, 0);
    run_all(gt.view(), none.data(), s, kParents, kOffsets, nemf::status::bad_argument);
    nemf::motion_span wrong = s;
    wrong.frames = 15;
    run_all(gt.view(), obs.data(), wrong, kParents, kOffsets, nemf::status::bad_argument);
    wrong = s;
    wrong.joints = 5;
    run_all(gt.view(), obs.data(), wrong, kParents, kOffsets, nemf::status::bad_argument);
    wrong = s;
    wrong.root_translation = nullptr;
    run_all(gt.view(), obs.data(), wrong, kParents, kOffsets, nemf::status::null_argument);
    run_all(gt.view(), obs.data(), s, nullptr, kOffsets, nemf::status::null_argument);  // positions wanted, no skeleton
    const std::int32_t cyclic[6] = {-1, 0, 3, 2, 1, 4};
    run_all(gt.view(), obs.data(), s, cyclic, kOffsets, nemf::status::bad_skeleton);
    nemf::motion_view empty = gt.view();
    empty.frames = 0;
    nemf::motion_span empty_out = s;
    empty_out.frames = 0;
    run_all(empty, obs.data(), empty_out, kParents, kOffsets, nemf::status::bad_argument);
    nemf::motion_view no_rot = gt.view();
    no_rot.local_rotations = nullptr;
    run_all(no_rot, obs.data(), s, kParents, kOffsets, nemf::status::null_argument);

    motion nan = gt;
    nan.trans[3 * 3 + 1] = std::numeric_limits<float>::quiet_NaN();  // observed frame 3
    run_all(nan.view(), obs.data(), s, kParents, kOffsets, nemf::status::non_finite_input);
    nan = gt;
    nan.pos[(2 * kJ + 1) * 3] = std::numeric_limits<float>::infinity();
    run_all(nan.view(), obs.data(), s, kParents, kOffsets, nemf::status::non_finite_input);
    motion skew = gt;
    skew.local[(4 * kJ + 2) * 9 + 0] = 3.0f;  // not a rotation
    run_all(skew.view(), obs.data(), s, kParents, kOffsets, nemf::status::bad_argument);
    motion flip = gt;
    for (int c = 0; c < 9; ++c) flip.root[9 + c] = -flip.root[9 + c];  // det -1
    run_all(flip.view(), obs.data(), s, kParents, kOffsets, nemf::status::bad_argument);
    float bad_off[18];
    for (int i = 0; i < 18; ++i) bad_off[i] = kOffsets[i];
    bad_off[4] = std::numeric_limits<float>::quiet_NaN();
    run_all(gt.view(), obs.data(), s, kParents, bad_off, nemf::status::bad_skeleton);

    // honour_constraints also validates the motion it is given (all frames).
    motion gen = gt;
    gen.local[(7 * kJ + 3) * 9 + 4] = std::numeric_limits<float>::quiet_NaN();
    nemf::motion_span gs = gen.span();
    nemf::result r = nemf::honour_constraints(gt.view(), obs.data(), gs, kParents, kOffsets);
    CHECK(r.code == nemf::status::non_finite_input);
    CHECK(std::string(r.message).find("motion frame 7") != std::string::npos);
    // A NaN in a hidden frame of the target is fine: hidden frames are never read.
    motion hidden_nan = gt;
    hidden_nan.local[(7 * kJ + 3) * 9 + 4] = std::numeric_limits<float>::quiet_NaN();
    motion ok_out = gt;
    nemf::motion_span os = ok_out.span();
    CHECK(nemf::slerp_inbetween(hidden_nan.view(), obs.data(), os, kParents, kOffsets).ok());
    CHECK(nemf::honour_constraints(hidden_nan.view(), obs.data(), os, kParents, kOffsets).ok());
    // Without output positions the skeleton is optional.
    nemf::motion_span no_pos = ok_out.span(false);
    CHECK(nemf::inertialize_inbetween(gt.view(), obs.data(), no_pos).ok());
    // A message names the problem.
    r = nemf::slerp_inbetween(skew.view(), obs.data(), os, kParents, kOffsets);
    CHECK(std::string(r.message).find("joint 2") != std::string::npos);
}

TEST_CASE("the in-betweening functions are noexcept") {
    nemf::motion_view v;
    nemf::motion_span s;
    const std::uint8_t* o = nullptr;
    static_assert(noexcept(nemf::slerp_inbetween(v, o, s)), "noexcept");
    static_assert(noexcept(nemf::inertialize_inbetween(v, o, s)), "noexcept");
    static_assert(noexcept(nemf::honour_constraints(v, o, s)), "noexcept");
    static_assert(noexcept(nemf::gap_mask(1, 1, nullptr)), "noexcept");
    CHECK(nemf::slerp_inbetween(v, o, s).code == nemf::status::null_argument);
}

// ---- lock_feet: a one-legged skeleton whose ankle slides on the floor during the hidden frames ----
namespace {
// 0 root -> 1 hip -> 2 knee -> 3 ankle -> 4 toe (y up, metres).
const std::int32_t kLegParents[5] = {-1, 0, 1, 2, 3};
const float kLegOffsets[15] = {0, 0, 0, 0.1f, 0, 0, 0, -0.4f, 0, 0, -0.4f, 0, 0, -0.05f, 0.12f};

struct leg_motion {
    std::uint32_t frames;
    std::vector<float> local, root, trans, pos;
    explicit leg_motion(std::uint32_t f) : frames(f), local(f * 5 * 9), root(f * 9), trans(f * 3), pos(f * 5 * 3) {}
    nemf::motion_span span() {
        nemf::motion_span s;
        s.frames = frames;
        s.joints = 5;
        s.local_rotations = local.data();
        s.root_orientation = root.data();
        s.root_translation = trans.data();
        s.positions = pos.data();
        return s;
    }
    // World position and root-frame rotation of joint j (double FK, independent of the header).
    void joint(std::uint32_t f, int j, double* w, double* G) const {
        double g[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1}, p[3] = {0, 0, 0};
        for (int k = 1; k <= j; ++k) {
            double step[3], o[3] = {kLegOffsets[3 * k], kLegOffsets[3 * k + 1], kLegOffsets[3 * k + 2]}, L[9], t[9];
            for (int r = 0; r < 3; ++r) step[r] = g[3 * r] * o[0] + g[3 * r + 1] * o[1] + g[3 * r + 2] * o[2];
            for (int c = 0; c < 3; ++c) p[c] += step[c];
            for (int i = 0; i < 9; ++i) L[i] = local[(f * 5 + k) * 9 + i];
            mul(g, L, t);
            for (int i = 0; i < 9; ++i) g[i] = t[i];
        }
        const float* R = &root[f * 9];
        for (int r = 0; r < 3; ++r) w[r] = R[3 * r] * p[0] + R[3 * r + 1] * p[1] + R[3 * r + 2] * p[2] + trans[f * 3 + r];
        if (G)
            for (int i = 0; i < 9; ++i) G[i] = g[i];
    }
};

leg_motion sliding_leg(std::uint32_t frames, double height) {
    leg_motion m(frames);
    for (std::uint32_t f = 0; f < frames; ++f) {
        const double hip[3] = {-0.5, 0, 0}, knee[3] = {1.0, 0, 0}, ankle[3] = {-0.5, 0, 0};
        double R[9];
        for (int i = 0; i < 9; ++i) m.local[(f * 5 + 0) * 9 + i] = m.local[(f * 5 + 4) * 9 + i] = (i % 4 == 0) ? 1.0f : 0.0f;
        rodrigues(hip, R);
        for (int i = 0; i < 9; ++i) m.local[(f * 5 + 1) * 9 + i] = float(R[i]);
        rodrigues(knee, R);
        for (int i = 0; i < 9; ++i) m.local[(f * 5 + 2) * 9 + i] = float(R[i]);
        rodrigues(ankle, R);
        for (int i = 0; i < 9; ++i) m.local[(f * 5 + 3) * 9 + i] = float(R[i]);
        const double yaw[3] = {0, 0.02 * f, 0};
        rodrigues(yaw, R);
        for (int i = 0; i < 9; ++i) m.root[f * 9 + i] = float(R[i]);
        // Drifts 5 mm per frame in x and sways in z over the hidden frames 4 .. 15 (back to 0 at both ends).
        const double sway = (f >= 4 && f <= 15) ? 0.01 * std::sin(kPi * (double(f) - 4.0) / 11.0) : 0.0;
        m.trans[f * 3 + 0] = float(0.005 * f);
        m.trans[f * 3 + 1] = float(height);
        m.trans[f * 3 + 2] = float(sway);
    }
    return m;
}
}  // namespace

TEST_CASE("lock_feet holds a sliding foot in place on hidden frames, by two-bone IK") {
    const std::uint32_t F = 20;
    leg_motion m = sliding_leg(F, 0.0);
    double w[3];
    m.joint(0, 3, w, nullptr);
    // Put the ankle 3 cm above the floor.
    for (std::uint32_t f = 0; f < F; ++f) m.trans[f * 3 + 1] = float(0.03 - w[1]);
    const leg_motion before = m;
    std::vector<std::uint8_t> observed(F, 1), scratch(F);
    for (std::uint32_t f = 5; f < 15; ++f) observed[f] = 0;
    const nemf::foot_joints foot{1, 2, 3, 4};
    nemf::motion_span s = m.span();
    const nemf::result r = nemf::lock_feet(observed.data(), kLegParents, kLegOffsets, &foot, 1, nemf::foot_lock_settings{},
                                           scratch.data(), s);
    REQUIRE_MESSAGE(r.ok(), r.message);
    double a4[3], a15[3];
    m.joint(4, 3, a4, nullptr);
    m.joint(15, 3, a15, nullptr);
    double sway_before = 0.0, worst_line = 0.0, worst_orient = 0.0;
    for (std::uint32_t f = 0; f < F; ++f) {
        if (observed[f]) {
            CHECK(std::vector<float>(m.local.begin() + f * 45, m.local.begin() + f * 45 + 45) ==
                  std::vector<float>(before.local.begin() + f * 45, before.local.begin() + f * 45 + 45));
            continue;
        }
        double wa[3], wb[3], Ga[9], Gb[9];
        m.joint(f, 3, wa, Ga);
        before.joint(f, 3, wb, Gb);
        sway_before = std::max(sway_before, std::fabs(wb[2]));
        // Held on the line between the observed contact frames 4 and 15, at its own height.
        const double u = (double(f) - 4.0) / 11.0;
        worst_line = std::max(worst_line, std::fabs(wa[0] - ((1 - u) * a4[0] + u * a15[0])));
        worst_line = std::max(worst_line, std::fabs(wa[2] - ((1 - u) * a4[2] + u * a15[2])));
        CHECK(wa[1] == doctest::Approx(wb[1]).epsilon(1e-4));
        // The foot keeps its root-frame orientation.
        double d = 0.0;
        for (int i = 0; i < 9; ++i) d = std::max(d, std::fabs(Ga[i] - Gb[i]));
        worst_orient = std::max(worst_orient, d);
        // Hip and knee stay rotations.
        for (int j = 1; j <= 3; ++j) {
            const float* L = &m.local[(f * 5 + j) * 9];
            const double det = L[0] * (L[4] * L[8] - L[5] * L[7]) - L[1] * (L[3] * L[8] - L[5] * L[6]) + L[2] * (L[3] * L[7] - L[4] * L[6]);
            CHECK(det == doctest::Approx(1.0).epsilon(1e-5));
        }
    }
    MESSAGE("ankle sway before " << sway_before << " m, off the line after " << worst_line << " m");
    CHECK(sway_before > 0.005);
    CHECK(worst_line < 1e-4);
    CHECK(worst_orient < 1e-5);
}

TEST_CASE("lock_feet leaves feet off the floor alone and refuses a broken chain") {
    const std::uint32_t F = 12;
    leg_motion m = sliding_leg(F, 1.5);  // far above the floor
    const leg_motion before = m;
    std::vector<std::uint8_t> observed(F, 0), scratch(F);
    observed[0] = observed[F - 1] = 1;
    nemf::foot_joints foot{1, 2, 3, 4};
    nemf::motion_span s = m.span();
    REQUIRE(nemf::lock_feet(observed.data(), kLegParents, kLegOffsets, &foot, 1, nemf::foot_lock_settings{}, scratch.data(), s).ok());
    CHECK(m.local == before.local);
    foot.knee = 3;  // not the hip's child
    CHECK(nemf::lock_feet(observed.data(), kLegParents, kLegOffsets, &foot, 1, nemf::foot_lock_settings{}, scratch.data(), s).code ==
          nemf::status::bad_argument);
    CHECK(nemf::lock_feet(observed.data(), kLegParents, kLegOffsets, &foot, 1, nemf::foot_lock_settings{}, nullptr, s).code ==
          nemf::status::null_argument);
}

TEST_CASE("lock_feet counts contact heights from floor_height") {
    const std::uint32_t F = 20;
    leg_motion low = sliding_leg(F, 0.0);
    double w[3];
    low.joint(0, 3, w, nullptr);
    for (std::uint32_t f = 0; f < F; ++f) low.trans[f * 3 + 1] = float(0.03 - w[1]);  // ankle 3 cm above 0
    leg_motion high = low;
    for (std::uint32_t f = 0; f < F; ++f) high.trans[f * 3 + 1] += 0.5f;  // the same motion on a floor at 0.5 m
    const leg_motion before = high;
    std::vector<std::uint8_t> observed(F, 1), scratch(F);
    for (std::uint32_t f = 5; f < 15; ++f) observed[f] = 0;
    const nemf::foot_joints foot{1, 2, 3, 4};
    nemf::motion_span sl = low.span(), sh = high.span();
    REQUIRE(nemf::lock_feet(observed.data(), kLegParents, kLegOffsets, &foot, 1, nemf::foot_lock_settings{}, scratch.data(), sl).ok());
    REQUIRE(nemf::lock_feet(observed.data(), kLegParents, kLegOffsets, &foot, 1, nemf::foot_lock_settings{}, scratch.data(), sh).ok());
    CHECK(high.local == before.local);  // 0.5 m above a floor at 0: no contact
    nemf::foot_lock_settings st;
    st.floor_height = 0.5f;
    REQUIRE(nemf::lock_feet(observed.data(), kLegParents, kLegOffsets, &foot, 1, st, scratch.data(), sh).ok());
    CHECK(high.local != before.local);
    double worst = 0.0;
    for (std::size_t i = 0; i < low.local.size(); ++i) worst = std::max(worst, double(std::fabs(high.local[i] - low.local[i])));
    MESSAGE("floor at 0.5 m against floor at 0: local rotations differ by at most " << worst);
    CHECK(worst < 1e-4);
    st.floor_height = std::numeric_limits<float>::quiet_NaN();
    CHECK(nemf::lock_feet(observed.data(), kLegParents, kLegOffsets, &foot, 1, st, scratch.data(), sh).code == nemf::status::bad_argument);
}
