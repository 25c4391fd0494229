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

}  // namespace nemf
