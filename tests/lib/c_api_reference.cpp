// The C++ API's reference results for the C API test (c_api_reference.h). Uses nemf.hpp only, never nemf.h's
// functions, and owns its memory with std::vector.
#include "c_api_reference.h"

#include <cstring>
#include <vector>

#include "nemf/nemf.hpp"

namespace {
nemf::model g_model;

struct alignas(64) line {
    unsigned char bytes[64];
};
std::vector<line> lines(std::size_t bytes) { return std::vector<line>((bytes + 63) / 64 + 1); }

// GLM's layouts -> nemf.h's, written element by element by name.
void put_mat(const glm::mat3& m, float* p) {
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) p[3 * r + c] = m[c][r];
}
void put_quat(const glm::quat& q, float* p) {
    p[0] = q.w;
    p[1] = q.x;
    p[2] = q.y;
    p[3] = q.z;
}
}  // namespace

extern "C" int ref_model_load(const void* blob, size_t bytes) {
    return nemf::model::create(blob, bytes, g_model).ok() ? 0 : 1;
}

extern "C" int ref_decode(const float* z_l, const float* z_g, size_t characters, const float* t, size_t count,
                          size_t frames_per_pass, int dynamic_int8, int one_frame, const ref_outputs* o) {
    const nemf::architecture& a = g_model.arch();
    const std::size_t J = a.num_joints;
    std::vector<std::vector<float>> mem(characters, std::vector<float>(nemf::binding_size_bytes(g_model) / 4 + 1));
    std::vector<nemf::latent_binding> b(characters);
    for (std::size_t c = 0; c < characters; ++c)
        if (!nemf::bind(g_model, z_l + c * a.z_l_size, a.z_l_size, z_g + c * a.z_g_size, a.z_g_size, mem[c].data(),
                        mem[c].size() * 4, b[c]))
            return 1;
    std::vector<float> lh(count * a.local_out), gh(count * a.global_out);
    std::vector<glm::mat3> jr(count * J), lr(count * J), root(count);
    std::vector<glm::quat> q(count * J);
    std::vector<glm::vec3> pos(count * J);
    nemf::frame_outputs out;
    out.local_head = o->local_head ? lh.data() : nullptr;
    out.global_head = o->global_head ? gh.data() : nullptr;
    out.joint_rotations = o->joint_rotations ? jr.data() : nullptr;
    out.local_rotations = o->local_rotations ? lr.data() : nullptr;
    out.local_quaternions = o->local_quaternions ? q.data() : nullptr;
    out.positions = o->positions ? pos.data() : nullptr;
    out.root_orientation = o->root_orientation ? root.data() : nullptr;
    if (one_frame) {
        std::vector<line> ws = lines(nemf::workspace_size_bytes(g_model));
        for (std::size_t f = 0; f < count; ++f)
            if (nemf::decode_frame(b[characters == 1 ? 0 : f], t[f], ws.data(), nemf::workspace_size_bytes(g_model),
                                   nemf::frame_outputs_at(out, a, f)) != nemf::status::ok)
                return 2;
    } else {
        const std::size_t bytes = frames_per_pass == 1 ? nemf::workspace_size_bytes(g_model)
                                                       : nemf::batch_workspace_size_bytes(g_model, frames_per_pass);
        std::vector<line> ws = lines(bytes);
        nemf::decode_job job;
        job.bindings = b.data();
        job.binding_count = characters;
        job.t = t;
        job.count = count;
        job.options.activations =
            dynamic_int8 ? nemf::activation_arithmetic::dynamic_int8 : nemf::activation_arithmetic::float32;
        // An odd offset: the C API's workspace need not be aligned either.
        job.workspace = ws.data()->bytes + 8;
        job.workspace_bytes = bytes;
        job.outputs = out;
        if (job.run() != nemf::status::ok) return 2;
    }
    if (o->local_head) std::memcpy(o->local_head, lh.data(), lh.size() * 4);
    if (o->global_head) std::memcpy(o->global_head, gh.data(), gh.size() * 4);
    for (std::size_t i = 0; i < count * J; ++i) {
        if (o->joint_rotations) put_mat(jr[i], o->joint_rotations + 9 * i);
        if (o->local_rotations) put_mat(lr[i], o->local_rotations + 9 * i);
        if (o->local_quaternions) put_quat(q[i], o->local_quaternions + 4 * i);
        if (o->positions) {
            o->positions[3 * i] = pos[i].x;
            o->positions[3 * i + 1] = pos[i].y;
            o->positions[3 * i + 2] = pos[i].z;
        }
    }
    for (std::size_t f = 0; f < count; ++f)
        if (o->root_orientation) put_mat(root[f], o->root_orientation + 9 * f);
    return 0;
}

extern "C" int ref_encode(int global, const float* features, size_t count, float* mu) {
    const nemf::encoder_id id = global ? nemf::encoder_id::global : nemf::encoder_id::local;
    const std::size_t bytes = nemf::encoder_workspace_size_bytes(g_model, id);
    std::vector<line> ws = lines(bytes);
    return nemf::encode(g_model, id, features, count, ws.data(), bytes, mu) == nemf::status::ok ? 0 : 1;
}

extern "C" int ref_decode_window(const float* z_l, const float* z_g, uint32_t frames, uint32_t anchor_frame,
                                 const float* anchor, float* lr, float* ro, float* rt, float* pos) {
    const std::size_t bytes = nemf::decode_window_size_bytes(g_model, frames);
    std::vector<line> ws = lines(bytes);
    nemf::motion_span out{frames, g_model.arch().num_joints, lr, ro, rt, pos};
    return nemf::decode_window(g_model, z_l, z_g, anchor_frame, anchor, ws.data(), bytes, out).ok() ? 0 : 1;
}

extern "C" int ref_slerp(uint32_t frames, const uint8_t* observed, const float* lr, const float* ro, const float* rt,
                         const float* pos, float* olr, float* oro, float* ort, float* opos) {
    const nemf::motion_view target{frames, g_model.arch().num_joints, lr, ro, rt, pos};
    nemf::motion_span out{frames, g_model.arch().num_joints, olr, oro, ort, opos};
    return nemf::slerp_inbetween(target, observed, out, g_model.skeleton().parents, g_model.skeleton().offsets).ok()
               ? 0
               : 1;
}

extern "C" int ref_solve(uint32_t frames, const uint8_t* observed, const float* lr, const float* ro, const float* rt,
                         const float* pos, uint32_t max_iterations, float* z_l, float* z_g, float* energies,
                         uint32_t* iterations) {
    const nemf::motion_view target{frames, g_model.arch().num_joints, lr, ro, rt, pos};
    nemf::solver_options opt;
    opt.max_iterations = max_iterations;
    const std::size_t bytes = nemf::solver_workspace_size_bytes(g_model, frames);
    std::vector<line> ws = lines(bytes);
    nemf::solver_report rep;
    if (!nemf::solve_latents(g_model, target, observed, opt, z_l, z_g, ws.data(), bytes, rep)) return 1;
    energies[0] = rep.initial_energy;
    energies[1] = rep.best_energy;
    *iterations = rep.iterations;
    return 0;
}
