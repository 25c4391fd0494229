// Tests of include/nemf/skeleton.hpp: forward kinematics and global <-> local rotations.
#include <doctest/doctest.h>

#include <cmath>
#include <random>
#include <vector>

#include "nemf/skeleton.hpp"

namespace {
// A 4-joint chain with a branch: 0 -> 1 -> 2, 0 -> 3.
const std::int32_t parents[4] = {-1, 0, 1, 0};
const float offsets[12] = {5, 5, 5, 0, 1, 0, 0, 1, 0, 1, 0, 0};
const char names[4 * 32] = {};

nemf::skeleton_view chain() {
    nemf::skeleton_view s;
    s.num_joints = 4;
    s.parents = parents;
    s.offsets = offsets;
    s.names = names;
    return s;
}
glm::mat3 rot_z(float a) {
    const float d6[6] = {std::cos(a), -std::sin(a), 0, std::sin(a), std::cos(a), 0};
    return nemf::rotation_6d_to_matrix(d6);
}
}  // namespace

TEST_CASE("FK with identity rotations sums the offsets; the root offset is ignored") {
    std::vector<glm::mat3> local(4, glm::mat3(1.0f)), global(4);
    std::vector<glm::vec3> pos(4);
    REQUIRE(nemf::forward_kinematics(chain(), local.data(), global.data(), pos.data()) == nemf::status::ok);
    CHECK(pos[0] == glm::vec3(0, 0, 0));
    CHECK(pos[1] == glm::vec3(0, 1, 0));
    CHECK(pos[2] == glm::vec3(0, 2, 0));
    CHECK(pos[3] == glm::vec3(1, 0, 0));
}

TEST_CASE("FK composes parent * child and rotates children's offsets by the parent") {
    std::vector<glm::mat3> local(4, glm::mat3(1.0f)), global(4);
    local[1] = rot_z(1.57079632679f);  // joint 1 turns: its child's offset (0,1,0) becomes (-1,0,0)
    std::vector<glm::vec3> pos(4);
    REQUIRE(nemf::forward_kinematics(chain(), local.data(), global.data(), pos.data()) == nemf::status::ok);
    CHECK(pos[1].y == doctest::Approx(1.0f));
    CHECK(pos[2].x == doctest::Approx(-1.0f));
    CHECK(pos[2].y == doctest::Approx(1.0f));
    CHECK(pos[3].x == doctest::Approx(1.0f));
    CHECK(nemf::forward_kinematics(chain(), nullptr, global.data(), pos.data()) == nemf::status::null_argument);
}

TEST_CASE("global_to_local inverts FK's rotation composition") {
    std::mt19937 rng(2);
    std::uniform_real_distribution<float> angle(-3.0f, 3.0f);
    float local[36], global[36], back[36], pos[12];
    for (int j = 0; j < 4; ++j) nemf::rot::from_glm(rot_z(angle(rng)), local + 9 * j);
    nemf::fk::forward_kinematics(parents, offsets, 4, local, global, pos);
    nemf::fk::global_to_local(parents, 4, global, back);
    for (int i = 0; i < 36; ++i) CHECK(back[i] == doctest::Approx(local[i]).epsilon(1e-5).scale(1.0));
}

TEST_CASE("root trajectory: forward Euler with the previous velocity, up axis from the height") {
    const float v[12] = {1, 5, 0, 2, 5, 0, 3, 5, 0, 4, 5, 0};  // y is up here: its velocity is ignored
    const float h[4] = {0.9f, 1.0f, 1.1f, 1.2f};
    const float origin[3] = {10, 0, -2};
    float p[12];
    REQUIRE(nemf::integrate_root_trajectory(v, h, 4, 1, 0.5f, origin, p) == nemf::status::ok);
    CHECK(p[0] == 10.0f);
    CHECK(p[2] == -2.0f);
    CHECK(p[1] == doctest::Approx(0.9f));
    CHECK(p[3] == doctest::Approx(10.5f));   // 10 + 1 * 0.5
    CHECK(p[6] == doctest::Approx(11.5f));   // + 2 * 0.5
    CHECK(p[9] == doctest::Approx(13.0f));   // + 3 * 0.5: the last velocity is unused
    CHECK(p[10] == doctest::Approx(1.2f));
    CHECK(p[11] == -2.0f);
    CHECK(nemf::integrate_root_trajectory(v, h, 4, 3, 0.5f, origin, p) == nemf::status::bad_argument);
}

// Reverse mode (used by the latent solver) against central differences: E = <Cp, positions> + <Cg,
// global> of forward kinematics, and E = <C, local> of global_to_local, at random rotations.
TEST_CASE("forward_kinematics_backward and global_to_local_backward match finite differences") {
    std::mt19937 rng(12);
    std::normal_distribution<float> n;
    auto random_rot = [&](float* m) {
        float q[4], len = 0.0f;
        for (float& x : q) x = n(rng), len += x * x;
        len = std::sqrt(len);
        for (float& x : q) x /= len;
        const float w = q[0], x = q[1], y = q[2], z = q[3];
        const float r[9] = {1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)};
        for (int i = 0; i < 9; ++i) m[i] = r[i];
    };
    float L[36], Cp[12], Cg[36];
    for (int j = 0; j < 4; ++j) random_rot(L + 9 * j);
    for (float& x : Cp) x = n(rng);
    for (float& x : Cg) x = n(rng);
    auto fk_loss = [&](const float* loc) {
        float G[36], P[12];
        nemf::fk::forward_kinematics(parents, offsets, 4, loc, G, P);
        double e = 0.0;
        for (int i = 0; i < 12; ++i) e += double(Cp[i]) * P[i];
        for (int i = 0; i < 36; ++i) e += double(Cg[i]) * G[i];
        return e;
    };
    float G[36], P[12], dP[12], dG[36], dL[36];
    nemf::fk::forward_kinematics(parents, offsets, 4, L, G, P);
    for (int i = 0; i < 12; ++i) dP[i] = Cp[i];
    for (int i = 0; i < 36; ++i) dG[i] = Cg[i];
    nemf::fk::forward_kinematics_backward(parents, offsets, 4, L, G, dP, dG, dL);
    for (int i = 0; i < 36; ++i) {
        float p[36], m[36];
        for (int k = 0; k < 36; ++k) p[k] = m[k] = L[k];
        p[i] += 1e-3f, m[i] -= 1e-3f;
        const double fd = (fk_loss(p) - fk_loss(m)) / 2e-3;
        CHECK(dL[i] == doctest::Approx(fd).epsilon(1e-2).scale(1.0));
    }
    // global_to_local uses a general inverse: perturb freely (off the rotation manifold too).
    float C[36], dGl[36] = {};
    for (float& x : C) x = n(rng);
    auto g2l_loss = [&](const float* glob) {
        float loc[36];
        nemf::fk::global_to_local(parents, 4, glob, loc);
        double e = 0.0;
        for (int i = 0; i < 36; ++i) e += double(C[i]) * loc[i];
        return e;
    };
    nemf::fk::global_to_local_backward(parents, 4, G, C, dGl);
    for (int i = 0; i < 36; ++i) {
        float p[36], m[36];
        for (int k = 0; k < 36; ++k) p[k] = m[k] = G[k];
        p[i] += 1e-3f, m[i] -= 1e-3f;
        const double fd = (g2l_loss(p) - g2l_loss(m)) / 2e-3;
        CHECK(dGl[i] == doctest::Approx(fd).epsilon(1e-2).scale(1.0));
    }
}

TEST_CASE("joint_pose equals forward_kinematics joint by joint (joint 0 taken as the identity)") {
    std::mt19937 rng(5);
    std::normal_distribution<float> n;
    float local[4 * 9], global[4 * 9], pos[4 * 3];
    for (int j = 0; j < 4; ++j) {
        float d6[6];
        for (float& v : d6) v = n(rng);
        nemf::rot::matrix_from_6d(d6, local + 9 * j);
    }
    nemf::rot::set_identity(local);  // joint_pose is root-frame FK
    nemf::fk::forward_kinematics(parents, offsets, 4, local, global, pos);
    for (std::uint32_t j = 0; j < 4; ++j) {
        float gf[9], pf[3];
        double gd[9], pd[3];
        nemf::fk::joint_pose(parents, offsets, local, j, gf, pf);
        nemf::fk::joint_pose(parents, offsets, local, j, gd, pd);
        for (int i = 0; i < 9; ++i) {
            CHECK(std::fabs(gf[i] - global[9 * j + i]) < 1e-6f);  // the same fk_step recurrence in float
            CHECK(std::fabs(gd[i] - global[9 * j + i]) < 1e-5);
        }
        for (int k = 0; k < 3; ++k) {
            CHECK(std::fabs(pf[k] - pos[3 * j + k]) < 1e-6f);
            CHECK(std::fabs(pd[k] - pos[3 * j + k]) < 1e-5);
        }
    }
}
