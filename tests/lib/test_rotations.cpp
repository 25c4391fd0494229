// Tests of include/nemf/rotations.hpp: the rows-6D convention, quaternions (w-first), GLM storage.
#include <doctest/doctest.h>

#include <cmath>
#include <random>

#include <glm/gtc/quaternion.hpp>

#include "nemf/rotations.hpp"

namespace {
glm::mat3 random_rotation(std::mt19937& rng) {
    std::normal_distribution<float> n;
    glm::quat q;
    q.w = n(rng), q.x = n(rng), q.y = n(rng), q.z = n(rng);
    const float len = std::sqrt(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z);
    q.w /= len, q.x /= len, q.y /= len, q.z /= len;
    return nemf::quat_to_matrix(q);
}
float max_diff(const glm::mat3& a, const glm::mat3& b) {
    float d = 0;
    for (int c = 0; c < 3; ++c)
        for (int r = 0; r < 3; ++r) d = std::fmax(d, std::fabs(a[c][r] - b[c][r]));
    return d;
}
}  // namespace

TEST_CASE("6D holds the first two rows") {
    // R = rotation by 90 degrees about z: x -> y. Rows: (0,-1,0), (1,0,0), (0,0,1).
    const float d6[6] = {0, -1, 0, 1, 0, 0};
    const glm::mat3 r = nemf::rotation_6d_to_matrix(d6);
    const glm::vec3 y = r * glm::vec3(1, 0, 0);
    CHECK(y.x == doctest::Approx(0.0f));
    CHECK(y.y == doctest::Approx(1.0f));
    CHECK(r[2][2] == doctest::Approx(1.0f));
    float back[6];
    nemf::matrix_to_rotation_6d(r, back);
    for (int i = 0; i < 6; ++i) CHECK(back[i] == doctest::Approx(d6[i]));
}

TEST_CASE("Gram-Schmidt of arbitrary 6D gives a proper rotation, and round-trips") {
    std::mt19937 rng(3);
    std::normal_distribution<float> n;
    for (int k = 0; k < 200; ++k) {
        float d6[6];
        for (float& v : d6) v = 3.0f * n(rng);
        const glm::mat3 r = nemf::rotation_6d_to_matrix(d6);
        const glm::mat3 rrt = r * glm::transpose(r);
        CHECK(max_diff(rrt, glm::mat3(1.0f)) < 1e-5f);
        CHECK(glm::determinant(r) == doctest::Approx(1.0f).epsilon(1e-5));
    }
    // A proper rotation survives matrix -> 6D -> matrix.
    for (int k = 0; k < 200; ++k) {
        const glm::mat3 r = random_rotation(rng);
        float e6[6];
        nemf::matrix_to_rotation_6d(r, e6);
        CHECK(max_diff(nemf::rotation_6d_to_matrix(e6), r) < 1e-6f);
    }
    const float zero[6] = {0, 0, 0, 0, 0, 0};
    const glm::mat3 z = nemf::rotation_6d_to_matrix(zero);  // eps guard: no NaN
    CHECK(std::isfinite(z[0][0]));
}

TEST_CASE("quaternions are w-first, unit, w >= 0, and agree with GLM") {
    std::mt19937 rng(5);
    for (int k = 0; k < 500; ++k) {
        const glm::mat3 r = random_rotation(rng);
        const glm::quat q = nemf::matrix_to_quat(r);
        CHECK(q.w >= 0.0f);
        CHECK(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z == doctest::Approx(1.0f).epsilon(1e-5));
        CHECK(max_diff(nemf::quat_to_matrix(q), r) < 2e-6f);
        CHECK(max_diff(glm::mat3_cast(q), r) < 2e-6f);  // GLM's own conversion, whatever its storage order
        float wxyz[4];
        nemf::quat_to_wxyz(q, wxyz);
        CHECK(wxyz[0] == q.w);
        CHECK(wxyz[3] == q.z);
    }
    // 180-degree turns take the non-trace branches.
    const float flips[3][6] = {{1, 0, 0, 0, -1, 0}, {-1, 0, 0, 0, 1, 0}, {-1, 0, 0, 0, -1, 0}};
    for (const auto& f : flips) {
        const glm::mat3 r = nemf::rotation_6d_to_matrix(f);
        CHECK(max_diff(nemf::quat_to_matrix(nemf::matrix_to_quat(r)), r) < 1e-6f);
    }
}

TEST_CASE("inverse is a general inverse and geodesic angle measures rotations") {
    std::mt19937 rng(9);
    const glm::mat3 a = random_rotation(rng);
    float m[9], inv[9], prod[9];
    nemf::rot::from_glm(a * 2.0f, m);
    nemf::rot::inverse(m, inv);
    nemf::rot::multiply(m, inv, prod);
    CHECK(max_diff(nemf::rot::to_glm(prod), glm::mat3(1.0f)) < 1e-6f);
    const float d6[6] = {1, 0, 0, 0, std::cos(0.5f), -std::sin(0.5f)};  // 0.5 rad about x
    CHECK(nemf::geodesic_angle(nemf::rotation_6d_to_matrix(d6), glm::mat3(1.0f)) == doctest::Approx(0.5f).epsilon(1e-4));
}

// Reverse mode (used by the latent solver): each against central differences in double of a random
// linear functional E = <C, f(x)>.
namespace {
double loss_6d(const double* d6, const float* C) {
    float in[6], m[9];
    for (int k = 0; k < 6; ++k) in[k] = static_cast<float>(d6[k]);
    nemf::rot::matrix_from_6d(in, m);
    double e = 0.0;
    for (int i = 0; i < 9; ++i) e += double(C[i]) * m[i];
    return e;
}
}  // namespace

TEST_CASE("matrix_from_6d_backward matches finite differences") {
    std::mt19937 rng(4);
    std::normal_distribution<float> n;
    for (int trial = 0; trial < 50; ++trial) {
        float d6[6], C[9], g[6] = {0, 0, 0, 0, 0, 0};
        for (float& x : d6) x = n(rng);
        for (float& x : C) x = n(rng);
        nemf::rot::matrix_from_6d_backward(d6, C, g);
        for (int k = 0; k < 6; ++k) {
            double p[6], q[6];
            for (int i = 0; i < 6; ++i) p[i] = q[i] = d6[i];
            const double h = 1e-2;
            p[k] += h, q[k] -= h;
            const double fd = (loss_6d(p, C) - loss_6d(q, C)) / (2 * h);
            CHECK(g[k] == doctest::Approx(fd).epsilon(2e-2).scale(1.0));
        }
    }
}

TEST_CASE("geodesic_loss: the reference's clamp and its gradient") {
    float I[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1}, g[9] = {};
    CHECK(nemf::rot::geodesic_loss(I, I, 1.0f, g) == doctest::Approx(4.8828e-4).epsilon(1e-3));
    for (float x : g) CHECK(x == 0.0f);  // clamped: no gradient, as torch.clamp
    std::mt19937 rng(8);
    for (int trial = 0; trial < 20; ++trial) {
        const glm::mat3 a = random_rotation(rng), b = random_rotation(rng);
        float A[9], B[9], gA[9] = {};
        nemf::rot::from_glm(a, A);
        nemf::rot::from_glm(b, B);
        const float theta = nemf::rot::geodesic_loss(A, B, 2.0f, gA);
        CHECK(theta == doctest::Approx(nemf::geodesic_angle(a, b)).epsilon(1e-4));
        for (int i = 0; i < 9; ++i) {
            float P[9], M[9];
            for (int k = 0; k < 9; ++k) P[k] = M[k] = A[k];
            P[i] += 1e-3f, M[i] -= 1e-3f;
            const double fd = 2.0 * (nemf::rot::geodesic_loss(P, B, 0.0f, nullptr) - nemf::rot::geodesic_loss(M, B, 0.0f, nullptr)) / 2e-3;
            CHECK(gA[i] == doctest::Approx(fd).epsilon(2e-2).scale(1.0));
        }
    }
}

TEST_CASE("raw-array quaternions: float and double agree, round-trip, w >= 0") {
    std::mt19937 rng(11);
    for (int i = 0; i < 200; ++i) {
        float m[9];
        nemf::rot::from_glm(random_rotation(rng), m);
        double md[9], qd[4], back[9];
        for (int k = 0; k < 9; ++k) md[k] = m[k];
        float qf[4];
        nemf::rot::quat_from_matrix(m, qf);
        nemf::rot::quat_from_matrix(md, qd);
        CHECK(qd[0] >= 0.0);
        for (int k = 0; k < 4; ++k) CHECK(std::fabs(qf[k] - qd[k]) < 1e-6);
        nemf::rot::matrix_from_quat(qd, back);
        for (int k = 0; k < 9; ++k) CHECK(std::fabs(back[k] - md[k]) < 1e-6);
        const glm::quat g = nemf::matrix_to_quat(nemf::rot::to_glm(m));  // the GLM edge is the float path
        CHECK(std::fabs(g.w - qf[0]) < 1e-7f);
        CHECK(std::fabs(g.x - qf[1]) < 1e-7f);
        CHECK(std::fabs(g.y - qf[2]) < 1e-7f);
        CHECK(std::fabs(g.z - qf[3]) < 1e-7f);
    }
}

TEST_CASE("quat_slerp: shortest arc, exact ends, constant speed, linear above the threshold") {
    auto about_z = [](double angle, double* q) {
        q[0] = std::cos(0.5 * angle), q[1] = 0.0, q[2] = 0.0, q[3] = std::sin(0.5 * angle);
    };
    double a[4], b[4], out[4], want[4];
    about_z(0.0, a);
    about_z(2.0, b);
    for (double u : {0.0, 0.25, 0.5, 1.0}) {
        nemf::rot::quat_slerp(a, b, u, out);
        about_z(2.0 * u, want);
        for (int k = 0; k < 4; ++k) CHECK(std::fabs(out[k] - want[k]) < 1e-12);
    }
    // b and -b are the same rotation: the result takes the short way either way.
    const double nb[4] = {-b[0], -b[1], -b[2], -b[3]};
    nemf::rot::quat_slerp(a, nb, 0.5, out);
    about_z(1.0, want);
    for (int k = 0; k < 4; ++k) CHECK(std::fabs(out[k] - want[k]) < 1e-12);
    // Below the threshold's arc the normalised lerp is used and stays within 1e-7 rad of the slerp.
    const double tiny = 0.9 * 2.0 * std::acos(nemf::rot::slerp_linear_above);  // rotation angle
    about_z(tiny, b);
    CHECK(a[0] * b[0] + a[3] * b[3] > nemf::rot::slerp_linear_above);
    nemf::rot::quat_slerp(a, b, 0.3, out);
    CHECK(std::fabs(2.0 * std::atan2(out[3], out[0]) - 0.3 * tiny) < 1e-7);
}
