// Poses in test memory for the motion front end (motion.hpp's pose_view): w-first unit quaternions (joint 0
// the root's world rotation), root translations in metres, optional bone offsets.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "nemf/nemf.hpp"

namespace nemf_test {

inline glm::quat wxyz(float w, float x, float y, float z) {
    glm::quat q;  // w-first by field, never through the four-argument constructor
    q.w = w;
    q.x = x;
    q.y = y;
    q.z = z;
    return q;
}

struct pose_clip {
    std::uint32_t T = 0, J = 0;
    std::vector<glm::quat> q;   // T x J
    std::vector<glm::vec3> tr;  // T
    std::vector<float> offsets;  // J x 3, or empty (the model's skeleton)
    nemf::pose_view view() const {
        nemf::pose_view v;
        v.frames = T;
        v.joints = J;
        v.local_rotations = q.data();
        v.root_translations = tr.data();
        v.offsets = offsets.empty() ? nullptr : offsets.data();
        return v;
    }
};

// A smooth walk of T frames at `fps`: joint j turns about x by 0.01 j sin(0.1 t) rad, the root walks along
// +z at 1.5 m/s, 0.9 m up, and turns about y by 0.02 t rad.
inline pose_clip turning_walk(std::uint32_t T, std::uint32_t J, float fps) {
    pose_clip c;
    c.T = T;
    c.J = J;
    c.q.resize(std::size_t{T} * J);
    c.tr.resize(T);
    for (std::uint32_t t = 0; t < T; ++t) {
        for (std::uint32_t j = 0; j < J; ++j) {
            const float ft = static_cast<float>(t), fj = static_cast<float>(j);
            const float a = j == 0 ? 0.02f * ft : 0.01f * fj * std::sin(0.1f * ft);
            c.q[std::size_t{t} * J + j] =
                j == 0 ? wxyz(std::cos(a / 2), 0, std::sin(a / 2), 0) : wxyz(std::cos(a / 2), std::sin(a / 2), 0, 0);
        }
        c.tr[t] = glm::vec3(0.0f, 0.9f, 1.5f * static_cast<float>(t) / fps);
    }
    return c;
}

}  // namespace nemf_test
