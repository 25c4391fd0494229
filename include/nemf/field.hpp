// nemf: the neural motion field decoder f(t; z) (reference §1).
//
// Decoding has two steps:
//   1. bind(model, z_l, z_g, memory) folds the latents into per-sequence constants
//      c_i = W_zl,i z_l + W_zg,i z_g + b_i for every block (reference §1.6), written into caller
//      memory of binding_size_bytes(model) bytes. Do it once per clip / character.
//   2. decode_frame(binding, t, workspace, outputs) evaluates one frame at any real t: the training
//      window is t in [-1, 1); fractional frames, any frame rate and times outside the window work
//      too (the network extrapolates). It allocates nothing, throws nothing and touches only the
//      model, the binding, the workspace (workspace_size_bytes(model) bytes) and the outputs.
// A model is shared read-only by all threads; each thread owns its workspace. A binding is
// read-only during decode, so threads may share one binding too.
//
// Output conventions (reference §1.5): rotation matrices act on column vectors; joint rotations
// are root-frame global rotations (the root's rotation removed), local rotations are relative to
// the parent (L_j = inverse(G_parent) G_j), positions are metres with the root at the origin in the
// skeleton's body frame (SMPL: y up, +z facing). The root orientation is the world rotation of the
// root when the model predicts one. Quaternions are unit, w >= 0, fields set by name.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>

#include <glm/gtc/quaternion.hpp>
#include <glm/mat3x3.hpp>
#include <glm/vec3.hpp>

#include "nemf/blob.hpp"
#include "nemf/error.hpp"
#include "nemf/layers.hpp"
#include "nemf/rotations.hpp"
#include "nemf/skeleton.hpp"

namespace nemf {

// Network input t of a (possibly fractional) frame index k of the training window:
// t = k / clip_length * 2 - 1 (reference §1.2). Frame 0 is t = -1.
inline float frame_to_t(const model& m, double frame) noexcept {
    return static_cast<float>(frame / static_cast<double>(m.arch().clip_length) * 2.0 - 1.0);
}

// Network input t of a time in seconds after the window's first frame, at the model's fps.
inline float seconds_to_t(const model& m, double seconds) noexcept {
    return frame_to_t(m, seconds * static_cast<double>(m.arch().fps));
}

// Bytes of caller memory a binding needs (one hidden-wide constant per block). 0 if invalid.
inline std::size_t binding_size_bytes(const model& m) noexcept {
    if (!m.valid()) return 0;
    return std::size_t{m.arch().num_layers} * m.arch().hidden * sizeof(float);
}

// The per-sequence constants of one latent, in caller memory. It remembers the model it was made
// for (ACL's is_bound_to lesson): decoding with another model is refused. The model object must
// stay at the same address while the binding is used.
class latent_binding {
public:
    bool is_bound_to(const model& m) const noexcept { return model_ == &m; }
    const model* bound_model() const noexcept { return model_; }
    // c_i for block i (hidden floats).
    const float* layer_constants(std::uint32_t i) const noexcept {
        return constants_ + std::size_t{i} * model_->arch().hidden;
    }

private:
    friend result bind(const model&, const float*, std::size_t, const float*, std::size_t, void*, std::size_t,
                       latent_binding&) noexcept;
    const model* model_ = nullptr;
    const float* constants_ = nullptr;
};

// Folds z_l (z_l_size floats) and z_g (z_g_size floats) into `memory`. A single-motion model takes
// no latents (pass null, 0). Fails on wrong sizes, NaN/inf latents, or too little/misaligned memory.
inline result bind(const model& m, const float* z_l, std::size_t z_l_count, const float* z_g, std::size_t z_g_count,
                   void* memory, std::size_t memory_bytes, latent_binding& out) noexcept {
    using detail::fail;
    result r;
    out = latent_binding{};
    if (!m.valid()) return fail(r, status::invalid_model).text("model was not created successfully"), r;
    const architecture& a = m.arch();
    if (z_l_count != a.z_l_size)
        return fail(r, status::bad_latent_size).text("z_l has ").num(z_l_count).text(" values, the model needs ").num(a.z_l_size), r;
    if (z_g_count != a.z_g_size)
        return fail(r, status::bad_latent_size).text("z_g has ").num(z_g_count).text(" values, the model needs ").num(a.z_g_size), r;
    if ((z_l_count && !z_l) || (z_g_count && !z_g)) return fail(r, status::null_argument).text("latent pointer is null"), r;
    if (!layers::all_finite(z_l, a.z_l_size) || !layers::all_finite(z_g, a.z_g_size))
        return fail(r, status::non_finite_input).text("latent contains NaN or infinity"), r;
    if (memory == nullptr) return fail(r, status::null_argument).text("binding memory is null"), r;
    if (reinterpret_cast<std::uintptr_t>(memory) % alignof(float) != 0)
        return fail(r, status::misaligned_buffer).text("binding memory must be float-aligned"), r;
    if (memory_bytes < binding_size_bytes(m))
        return fail(r, status::buffer_too_small).text("binding memory holds ").num(memory_bytes).text(" bytes, needs ").num(binding_size_bytes(m)), r;

    float* c = static_cast<float*>(memory);
    for (std::uint32_t i = 0; i < a.num_layers; ++i) {
        const layer_info& l = a.layers[i];
        float* ci = c + std::size_t{i} * a.hidden;
        for (std::uint32_t o = 0; o < a.hidden; ++o) ci[o] = l.bias[o];
        if (l.col_z_l != layer_info::no_column)
            layers::dense_accumulate(l.weight, a.hidden, l.in_features, l.col_z_l, z_l, a.z_l_size, ci);
        if (l.col_z_g != layer_info::no_column)
            layers::dense_accumulate(l.weight, a.hidden, l.in_features, l.col_z_g, z_g, a.z_g_size, ci);
    }
    out.model_ = &m;
    out.constants_ = c;
    return r;
}

namespace detail {
constexpr std::size_t round_floats(std::size_t n) noexcept { return (n + 15) / 16 * 16; }  // 64-byte steps

// Float offsets of the workspace parts (after aligning the base to 64 bytes).
struct workspace_layout {
    std::size_t pe, h0, h1, local, global, joint_g, joint_l, fk_g, pos, total;
    explicit workspace_layout(const architecture& a) noexcept {
        const std::size_t j9 = round_floats(9 * std::size_t{a.num_joints});
        pe = 0;
        h0 = pe + round_floats(a.pe_width());
        h1 = h0 + round_floats(a.hidden);
        local = h1 + round_floats(a.hidden);
        global = local + round_floats(a.local_out);
        joint_g = global + round_floats(a.global_out);
        joint_l = joint_g + j9;
        fk_g = joint_l + j9;
        pos = fk_g + j9;
        total = pos + round_floats(3 * std::size_t{a.num_joints});
    }
};

inline float* align_workspace(void* workspace, std::size_t bytes, std::size_t floats_needed) noexcept {
    if (workspace == nullptr) return nullptr;
    const auto addr = reinterpret_cast<std::uintptr_t>(workspace);
    const std::size_t pad = (64 - addr % 64) % 64;
    if (bytes < pad || (bytes - pad) / sizeof(float) < floats_needed) return nullptr;
    return reinterpret_cast<float*>(static_cast<unsigned char*>(workspace) + pad);
}
}  // namespace detail

// Bytes of workspace one decode_frame call needs (any alignment; 64 bytes of slack included).
inline std::size_t workspace_size_bytes(const model& m) noexcept {
    if (!m.valid()) return 0;
    return detail::workspace_layout(m.arch()).total * sizeof(float) + 64;
}

// Raw network evaluation at t: the local head (local_out floats) and the global head (global_out
// floats). Either output may be null; with `global` null the global blocks are skipped entirely.
inline status decode_heads(const latent_binding& b, float t, void* workspace, std::size_t workspace_bytes,
                           float* local, float* global) noexcept {
    const model* m = b.bound_model();
    if (m == nullptr || !m->valid()) return status::binding_mismatch;
    const architecture& a = m->arch();
    const detail::workspace_layout lay(a);
    float* ws = detail::align_workspace(workspace, workspace_bytes, lay.total);
    if (ws == nullptr) return workspace == nullptr ? status::null_argument : status::buffer_too_small;
    if (!std::isfinite(t)) return status::non_finite_input;
    if (global != nullptr && !a.has_global_head()) return status::bad_argument;

    float* pe = ws + lay.pe;
    layers::positional_encoding(t, a.pe_bandwidth, pe);
    const std::uint32_t pe_w = a.pe_width();
    const std::uint32_t last = (global != nullptr) ? a.num_layers - 1 : a.local_head_layer;
    float* h_prev = ws + lay.h0;
    float* h = ws + lay.h1;
    for (std::uint32_t i = 0; i <= last; ++i) {
        const layer_info& l = a.layers[i];
        const float* c = b.layer_constants(i);
        for (std::uint32_t o = 0; o < a.hidden; ++o) h[o] = c[o];
        if (l.col_h != layer_info::no_column)
            layers::dense_accumulate(l.weight, a.hidden, l.in_features, l.col_h, h_prev, a.hidden, h);
        if (l.col_pe != layer_info::no_column)
            layers::dense_accumulate(l.weight, a.hidden, l.in_features, l.col_pe, pe, pe_w, h);
        if (l.layer_norm) layers::layer_norm(h, a.hidden, l.ln_weight, l.ln_bias, a.layer_norm_eps);
        if (l.relu) layers::relu(h, a.hidden);
        if (i == a.local_head_layer && local != nullptr) {
            for (std::uint32_t o = 0; o < a.local_out; ++o) local[o] = m->local_head_bias()[o];
            layers::dense_accumulate(m->local_head_weight(), a.local_out, a.hidden, 0, h, a.hidden, local);
            if (!layers::all_finite(local, a.local_out)) return status::non_finite_output;
        }
        float* tmp = h_prev;
        h_prev = h;
        h = tmp;
    }
    if (global != nullptr) {
        for (std::uint32_t o = 0; o < a.global_out; ++o) global[o] = m->global_head_bias()[o];
        layers::dense_accumulate(m->global_head_weight(), a.global_out, a.hidden, 0, h_prev, a.hidden, global);
        if (!layers::all_finite(global, a.global_out)) return status::non_finite_output;
    }
    return status::ok;
}

// What decode_frame writes. Every pointer is optional (null = not wanted); arrays hold one entry
// per joint (arch().num_joints).
struct frame_outputs {
    float* local_head = nullptr;              // local_out raw channels
    float* global_head = nullptr;             // global_out raw channels (needs a global head)
    glm::mat3* joint_rotations = nullptr;     // root-frame global rotations, after root := I and joint copies
    glm::mat3* local_rotations = nullptr;     // parent-relative rotations (needs a skeleton)
    glm::quat* local_quaternions = nullptr;   // the same as unit quaternions, w >= 0 (needs a skeleton)
    glm::vec3* positions = nullptr;           // metres, root at origin, body frame (needs a skeleton)
    glm::mat3* root_orientation = nullptr;    // world root rotation (needs a root_orientation_6d segment)
};

// Decodes one frame at network input t (see frame_to_t / seconds_to_t) and post-processes it as the
// reference's Architecture.decode (§1.5): 6D -> matrix (rows), root := identity when the model has
// root_transform, joint copies (the SMPL hands), global -> local, forward kinematics.
inline status decode_frame(const latent_binding& b, float t, void* workspace, std::size_t workspace_bytes,
                           const frame_outputs& out) noexcept {
    const model* m = b.bound_model();
    if (m == nullptr || !m->valid()) return status::binding_mismatch;
    const architecture& a = m->arch();
    const detail::workspace_layout lay(a);
    float* ws = detail::align_workspace(workspace, workspace_bytes, lay.total);
    if (ws == nullptr) return workspace == nullptr ? status::null_argument : status::buffer_too_small;
    const bool needs_skeleton = out.local_rotations || out.local_quaternions || out.positions;
    if (needs_skeleton && !m->has_skeleton()) return status::bad_argument;
    const segment_info* root_seg = a.find_segment(channel_meaning::root_orientation_6d);
    if (out.root_orientation && root_seg == nullptr) return status::bad_argument;
    if (out.global_head && !a.has_global_head()) return status::bad_argument;

    float* local = ws + lay.local;
    const bool root_in_global = root_seg && out.root_orientation && root_seg->head == head_id::global;
    float* global = (out.global_head || root_in_global) ? ws + lay.global : nullptr;
    const status s = decode_heads(b, t, workspace, workspace_bytes, local, global);
    if (s != status::ok) return s;
    if (out.local_head)
        for (std::uint32_t i = 0; i < a.local_out; ++i) out.local_head[i] = local[i];
    if (out.global_head)
        for (std::uint32_t i = 0; i < a.global_out; ++i) out.global_head[i] = global[i];
    if (out.root_orientation) {
        const float* head = root_seg->head == head_id::global ? global : local;
        float r[9];
        rot::matrix_from_6d(head + root_seg->first, r);
        if (!layers::all_finite(r, 9)) return status::non_finite_output;
        *out.root_orientation = rot::to_glm(r);
    }

    const std::uint32_t joints = a.num_joints;
    const segment_info* rot_seg = a.find_segment(channel_meaning::joint_rotations_6d);
    NEMF_ASSERT(rot_seg != nullptr);  // model::create guarantees exactly one
    float* g = ws + lay.joint_g;
    for (std::uint32_t j = 0; j < joints; ++j) rot::matrix_from_6d(local + rot_seg->first + 6 * j, g + 9 * j);
    if (a.root_transform) rot::set_identity(g);
    for (std::uint32_t k = 0; k < a.num_joint_copies; ++k)
        rot::copy(g + 9 * a.joint_copies[k].src, g + 9 * a.joint_copies[k].dst);
    // Finite but overflowing head values (a corrupt or hostile model) would give NaN here.
    if (!layers::all_finite(g, 9 * joints)) return status::non_finite_output;
    if (out.joint_rotations)
        for (std::uint32_t j = 0; j < joints; ++j) out.joint_rotations[j] = rot::to_glm(g + 9 * j);
    if (!needs_skeleton) return status::ok;

    const skeleton_view& sk = m->skeleton();
    float* l = ws + lay.joint_l;
    fk::global_to_local(sk.parents, joints, g, l);
    for (std::uint32_t j = 0; j < joints; ++j) {
        if (out.local_rotations) out.local_rotations[j] = rot::to_glm(l + 9 * j);
        if (out.local_quaternions) out.local_quaternions[j] = matrix_to_quat(rot::to_glm(l + 9 * j));
    }
    if (out.positions) {
        float* p = ws + lay.pos;
        fk::forward_kinematics(sk.parents, sk.offsets, joints, l, ws + lay.fk_g, p);
        if (!layers::all_finite(p, 3 * joints)) return status::non_finite_output;
        for (std::uint32_t j = 0; j < joints; ++j) out.positions[j] = glm::vec3(p[3 * j], p[3 * j + 1], p[3 * j + 2]);
    }
    return status::ok;
}

}  // namespace nemf
