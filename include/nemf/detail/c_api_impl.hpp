// nemf: the implementation of the C API (nemf/nemf.h). Not a public header: include it in exactly one C++17
// translation unit (the CMake target nemf::c does; without CMake, a .cpp holding only this #include). It
// defines the extern "C" functions, so a second inclusion in the same program is a duplicate-symbol error.
//
// Every function is noexcept, allocates nothing and checks the C-level arguments (null handles, handle magic,
// capacities in floats, sizes, finiteness) itself with a message naming the argument, before calling the C++
// API, whose results and messages it passes on. Outputs are converted in place from GLM's layouts (column-major
// mat3, quaternion fields x y z w) to nemf.h's (row-major float[9], w x y z).
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <new>

#include "nemf/nemf.h"
#include "nemf/nemf.hpp"

// A handle as the library lays it out in caller memory. `magic` tells a created handle from memory that
// never went through nemf_model_create / nemf_bind (or whose creation failed).
struct nemf_model {
    std::uint64_t magic;
    nemf::model model;
};
struct nemf_binding {
    std::uint64_t magic;
    const nemf_model* owner;
    nemf::latent_binding binding;
};

namespace nemf {
namespace detail {
namespace c_api {

constexpr std::uint64_t model_magic = 0x4C444F4D464D454Eull;    // "NEMFMODL"
constexpr std::uint64_t binding_magic = 0x444E4942464D454Eull;  // "NEMFBIND"
constexpr std::size_t handle_alignment = cache_line_bytes;

static_assert(NEMF_MESSAGE_CAPACITY == result::message_capacity, "nemf_error holds a nemf::result message");
static_assert(sizeof(glm::vec3) == 3 * sizeof(float) && alignof(glm::vec3) <= alignof(float),
              "float[3] arrays are decoded as glm::vec3");
static_assert(sizeof(glm::mat3) == 9 * sizeof(float) && alignof(glm::mat3) <= alignof(float),
              "float[9] arrays are decoded as glm::mat3");
static_assert(sizeof(glm::quat) == 4 * sizeof(float) && alignof(glm::quat) <= alignof(float),
              "float[4] arrays are decoded as glm::quat");
static_assert(alignof(nemf_model) <= handle_alignment && alignof(nemf_binding) <= handle_alignment, "handle alignment");

#define NEMF_C_SAME_CODE(c, s) static_assert(static_cast<std::uint32_t>(c) == static_cast<std::uint32_t>(status::s), #s)
NEMF_C_SAME_CODE(NEMF_OK, ok);
NEMF_C_SAME_CODE(NEMF_NULL_ARGUMENT, null_argument);
NEMF_C_SAME_CODE(NEMF_MISALIGNED_BUFFER, misaligned_buffer);
NEMF_C_SAME_CODE(NEMF_TRUNCATED, truncated);
NEMF_C_SAME_CODE(NEMF_BAD_MAGIC, bad_magic);
NEMF_C_SAME_CODE(NEMF_UNSUPPORTED_ENDIANNESS, unsupported_endianness);
NEMF_C_SAME_CODE(NEMF_UNSUPPORTED_VERSION, unsupported_version);
NEMF_C_SAME_CODE(NEMF_BAD_HEADER, bad_header);
NEMF_C_SAME_CODE(NEMF_CHECKSUM_MISMATCH, checksum_mismatch);
NEMF_C_SAME_CODE(NEMF_BAD_SECTION_TABLE, bad_section_table);
NEMF_C_SAME_CODE(NEMF_MISSING_SECTION, missing_section);
NEMF_C_SAME_CODE(NEMF_BAD_ARCHITECTURE, bad_architecture);
NEMF_C_SAME_CODE(NEMF_BAD_TENSOR_TABLE, bad_tensor_table);
NEMF_C_SAME_CODE(NEMF_MISSING_TENSOR, missing_tensor);
NEMF_C_SAME_CODE(NEMF_BAD_TENSOR, bad_tensor);
NEMF_C_SAME_CODE(NEMF_SHAPE_MISMATCH, shape_mismatch);
NEMF_C_SAME_CODE(NEMF_UNSUPPORTED_DTYPE, unsupported_dtype);
NEMF_C_SAME_CODE(NEMF_BAD_SKELETON, bad_skeleton);
NEMF_C_SAME_CODE(NEMF_NON_FINITE_WEIGHTS, non_finite_weights);
NEMF_C_SAME_CODE(NEMF_INVALID_MODEL, invalid_model);
NEMF_C_SAME_CODE(NEMF_BUFFER_TOO_SMALL, buffer_too_small);
NEMF_C_SAME_CODE(NEMF_BAD_LATENT_SIZE, bad_latent_size);
NEMF_C_SAME_CODE(NEMF_BINDING_MISMATCH, binding_mismatch);
NEMF_C_SAME_CODE(NEMF_NON_FINITE_INPUT, non_finite_input);
NEMF_C_SAME_CODE(NEMF_NON_FINITE_OUTPUT, non_finite_output);
NEMF_C_SAME_CODE(NEMF_BAD_ARGUMENT, bad_argument);
NEMF_C_SAME_CODE(NEMF_BAD_ENCODER, bad_encoder);
NEMF_C_SAME_CODE(NEMF_BAD_FIXED_POINT, bad_fixed_point);
NEMF_C_SAME_CODE(NEMF_BAD_PRIOR, bad_prior);
#undef NEMF_C_SAME_CODE

// Copies r into err (when given) and returns its code.
inline nemf_status finish(nemf_error* err, const result& r) noexcept {
    if (err) {
        err->code = static_cast<nemf_status>(r.code);
        for (std::size_t i = 0; i < result::message_capacity; ++i) err->message[i] = r.message[i];
        err->message[result::message_capacity - 1] = '\0';
    }
    return static_cast<nemf_status>(r.code);
}
inline nemf_status ok(nemf_error* err) noexcept { return finish(err, result{}); }
inline nemf_status fail(nemf_error* err, status s, const char* what, const char* text) noexcept {
    result r;
    detail::fail(r, s).text(what).text(": ").text(text);
    return finish(err, r);
}
inline nemf_status too_small(nemf_error* err, const char* what, const char* name, std::size_t have,
                             std::size_t need) noexcept {
    result r;
    detail::fail(r, status::buffer_too_small).text(what).text(": ").text(name).text(" holds ").num(have)
        .text(", needs ").num(need);
    return finish(err, r);
}
inline nemf_status wrong_size(nemf_error* err, status s, const char* what, const char* name, std::size_t have,
                              std::size_t need) noexcept {
    result r;
    detail::fail(r, s).text(what).text(": ").text(name).text(" is ").num(have).text(", the model's is ").num(need);
    return finish(err, r);
}
// A status from an API that answers a bare status, with a message saying what it means there.
inline nemf_status from_status(nemf_error* err, status s, const char* what) noexcept {
    if (s == status::ok) return ok(err);
    const char* text = status_name(s);
    switch (s) {
        case status::null_argument: text = "a required pointer is null"; break;
        case status::buffer_too_small: text = "the workspace is smaller than the size query's answer"; break;
        case status::binding_mismatch: text = "the bindings are not all bound to one valid model"; break;
        case status::non_finite_input: text = "an input is NaN or infinite"; break;
        case status::non_finite_output: text = "the network produced NaN or infinity (weights out of range)"; break;
        case status::bad_argument: text = "an argument is out of range, or an output the model lacks was asked for"; break;
        case status::invalid_model: text = "the model is not valid"; break;
        default: break;
    }
    result r;
    detail::fail(r, s).text(what).text(": ").text(text).text(" (").text(status_name(s)).text(")");
    return finish(err, r);
}

// The model inside a handle, or null with err filled.
inline const model* get_model(const nemf_model* h, const char* what, nemf_error* err) noexcept {
    if (h == nullptr) {
        fail(err, status::null_argument, what, "the model handle is null");
        return nullptr;
    }
    if (h->magic != model_magic || !h->model.valid()) {
        fail(err, status::invalid_model, what, "the model handle was not made by a successful nemf_model_create");
        return nullptr;
    }
    return &h->model;
}
inline bool good_binding(const nemf_binding* b) noexcept {
    return b->magic == binding_magic && b->owner != nullptr && b->owner->magic == model_magic &&
           b->binding.is_bound_to(b->owner->model);
}

// need = count * per, false when that overflows size_t.
inline bool checked_product(std::size_t count, std::size_t per, std::size_t& need) noexcept {
    if (per != 0 && count > static_cast<std::size_t>(-1) / per) return false;
    need = count * per;
    return true;
}

// Checks the output capacities of a `count`-frame decode and turns them into C++ outputs.
inline bool outputs_for(const model& m, const nemf_frame_outputs* o, std::size_t count, frame_outputs& out,
                        const char* what, nemf_error* err) noexcept {
    out = frame_outputs{};
    if (o == nullptr) {
        fail(err, status::null_argument, what, "the outputs are null");
        return false;
    }
    const architecture& a = m.arch();
    const std::size_t joints = a.num_joints;
    struct field {
        const float* p;
        std::size_t have, per;
        const char* name;
    };
    const field fields[] = {
        {o->local_head, o->local_head_floats, a.local_out, "local_head_floats"},
        {o->global_head, o->global_head_floats, a.global_out, "global_head_floats"},
        {o->joint_rotations, o->joint_rotations_floats, joints * 9, "joint_rotations_floats"},
        {o->local_rotations, o->local_rotations_floats, joints * 9, "local_rotations_floats"},
        {o->local_quaternions, o->local_quaternions_floats, joints * 4, "local_quaternions_floats"},
        {o->positions, o->positions_floats, joints * 3, "positions_floats"},
        {o->root_orientation, o->root_orientation_floats, 9, "root_orientation_floats"},
    };
    for (const field& f : fields) {
        if (f.p == nullptr) continue;
        std::size_t need = 0;
        if (!checked_product(count, f.per, need) || f.have < need) {
            too_small(err, what, f.name, f.have, need);
            return false;
        }
    }
    if (o->global_head && !a.has_global_head()) {
        fail(err, status::bad_argument, what, "global_head asked for, but the model has no global head");
        return false;
    }
    if ((o->local_rotations || o->local_quaternions || o->positions) && !m.has_skeleton()) {
        fail(err, status::bad_argument, what, "local rotations, quaternions or positions need a skeleton; the model has none");
        return false;
    }
    if (o->root_orientation && a.find_segment(channel_meaning::root_orientation_6d) == nullptr) {
        fail(err, status::bad_argument, what, "root_orientation asked for, but the model predicts none");
        return false;
    }
    out.local_head = o->local_head;
    out.global_head = o->global_head;
    out.joint_rotations = reinterpret_cast<glm::mat3*>(o->joint_rotations);
    out.local_rotations = reinterpret_cast<glm::mat3*>(o->local_rotations);
    out.local_quaternions = reinterpret_cast<glm::quat*>(o->local_quaternions);
    out.positions = reinterpret_cast<glm::vec3*>(o->positions);
    out.root_orientation = reinterpret_cast<glm::mat3*>(o->root_orientation);
    return true;
}

// GLM's column-major matrices and x y z w quaternions -> nemf.h's row-major float[9] and w x y z, in place.
inline void to_c_layout(const frame_outputs& out, std::size_t count, std::size_t joints) noexcept {
    auto transpose = [](glm::mat3* mats, std::size_t n) {
        for (std::size_t i = 0; i < n; ++i) {
            const glm::mat3 m = mats[i];
            float* p = reinterpret_cast<float*>(mats + i);
            for (int r = 0; r < 3; ++r)
                for (int c = 0; c < 3; ++c) p[3 * r + c] = m[c][r];
        }
    };
    if (out.joint_rotations) transpose(out.joint_rotations, count * joints);
    if (out.local_rotations) transpose(out.local_rotations, count * joints);
    if (out.root_orientation) transpose(out.root_orientation, count);
    if (out.local_quaternions)
        for (std::size_t i = 0; i < count * joints; ++i) {
            const glm::quat q = out.local_quaternions[i];
            float* p = reinterpret_cast<float*>(out.local_quaternions + i);
            p[0] = q.w;
            p[1] = q.x;
            p[2] = q.y;
            p[3] = q.z;
        }
}

// Bytes at the end of a decode workspace that hold the C++ bindings of a many-character decode.
inline bool binding_region(std::size_t binding_count, std::size_t& bytes) noexcept {
    if (binding_count <= 1) {
        bytes = 0;
        return true;
    }
    if (!checked_product(binding_count, sizeof(latent_binding), bytes)) return false;
    if (bytes > static_cast<std::size_t>(-1) - alignof(latent_binding)) return false;
    bytes += alignof(latent_binding) - 1;
    return true;
}

inline bool check_latent(const float* z, std::size_t count, std::size_t need, const char* name, const char* what,
                         nemf_error* err) noexcept {
    if (count != need) {
        wrong_size(err, status::bad_latent_size, what, name, count, need);
        return false;
    }
    if (need != 0 && z == nullptr) {
        fail(err, status::null_argument, what, name);
        return false;
    }
    return true;
}

inline bool motion_view_of(const nemf_motion* mo, const model& m, bool writable, motion_span& span, const char* what,
                           const char* name, nemf_error* err) noexcept {
    if (mo == nullptr || mo->local_rotations == nullptr || mo->root_orientation == nullptr ||
        mo->root_translation == nullptr) {
        result r;
        detail::fail(r, status::null_argument).text(what).text(": ").text(name)
            .text(" or its local_rotations, root_orientation or root_translation is null");
        finish(err, r);
        return false;
    }
    if (mo->joints != m.arch().num_joints) {
        wrong_size(err, status::bad_argument, what, writable ? "out->joints" : "target->joints", mo->joints,
                   m.arch().num_joints);
        return false;
    }
    if (mo->frames == 0) {
        fail(err, status::bad_argument, what, "the motion window has no frames");
        return false;
    }
    span.frames = mo->frames;
    span.joints = mo->joints;
    span.local_rotations = mo->local_rotations;
    span.root_orientation = mo->root_orientation;
    span.root_translation = mo->root_translation;
    span.positions = mo->positions;
    return true;
}

}  // namespace c_api
}  // namespace detail
}  // namespace nemf

extern "C" {

const char* nemf_status_name(nemf_status code) NEMF_NOEXCEPT {
    return nemf::status_name(static_cast<nemf::status>(static_cast<std::uint32_t>(code)));
}

nemf_status nemf_model_memory_size(size_t* bytes, nemf_error* err) NEMF_NOEXCEPT {
    nemf_error scratch;  // err may be null: the checks below fill this instead
    if (err == nullptr) err = &scratch;
    using namespace nemf::detail::c_api;
    if (bytes == nullptr) return fail(err, nemf::status::null_argument, "nemf_model_memory_size", "bytes is null");
    *bytes = sizeof(nemf_model) + handle_alignment - 1;
    return ok(err);
}

nemf_status nemf_model_create(void* mem, size_t mem_bytes, const void* blob, size_t blob_bytes, nemf_model** out,
                              nemf_error* err) NEMF_NOEXCEPT {
    nemf_error scratch;  // err may be null: the checks below fill this instead
    if (err == nullptr) err = &scratch;
    using namespace nemf::detail::c_api;
    const char* what = "nemf_model_create";
    if (out == nullptr) return fail(err, nemf::status::null_argument, what, "out is null");
    *out = nullptr;
    if (mem == nullptr) return fail(err, nemf::status::null_argument, what, "mem is null");
    const std::size_t need = sizeof(nemf_model) + handle_alignment - 1;
    if (mem_bytes < need) return too_small(err, what, "mem_bytes", mem_bytes, need);
    auto* h = new (nemf::align_up(mem, handle_alignment)) nemf_model{0, nemf::model{}};
    const nemf::result r = nemf::model::create(blob, blob_bytes, h->model);
    if (!r) return finish(err, r);
    h->magic = model_magic;
    *out = h;
    return ok(err);
}

nemf_status nemf_model_get_info(const nemf_model* model, nemf_model_info* info, nemf_error* err) NEMF_NOEXCEPT {
    nemf_error scratch;  // err may be null: the checks below fill this instead
    if (err == nullptr) err = &scratch;
    using namespace nemf::detail::c_api;
    const nemf::model* m = get_model(model, "nemf_model_get_info", err);
    if (m == nullptr) return err->code;
    if (info == nullptr) return fail(err, nemf::status::null_argument, "nemf_model_get_info", "info is null");
    const nemf::architecture& a = m->arch();
    const nemf::encoder_program& le = m->encoder(nemf::encoder_id::local);
    const nemf::encoder_program& ge = m->encoder(nemf::encoder_id::global);
    *info = nemf_model_info{};
    info->num_joints = a.num_joints;
    info->z_l_size = a.z_l_size;
    info->z_g_size = a.z_g_size;
    info->local_out = a.local_out;
    info->global_out = a.global_out;
    info->clip_length = a.clip_length;
    info->fps = a.fps;
    info->has_skeleton = m->has_skeleton() ? 1 : 0;
    info->has_global_head = a.has_global_head() ? 1 : 0;
    info->has_root_orientation = a.find_segment(nemf::channel_meaning::root_orientation_6d) ? 1 : 0;
    info->has_local_encoder = le.present ? 1 : 0;
    info->has_global_encoder = ge.present ? 1 : 0;
    info->local_encoder_inputs = le.present ? le.input_channels * le.input_frames : 0u;
    info->global_encoder_inputs = ge.present ? ge.input_channels * ge.input_frames : 0u;
    return ok(err);
}

}  // extern "C"

namespace nemf {
namespace detail {
namespace c_api {
inline nemf_status to_t(const nemf_model* model, double x, float* t, bool seconds, nemf_error* err) noexcept {
    nemf_error scratch;  // err may be null: the checks below fill this instead
    if (err == nullptr) err = &scratch;
    const char* what = seconds ? "nemf_seconds_to_t" : "nemf_frame_to_t";
    const nemf::model* m = get_model(model, what, err);
    if (m == nullptr) return err->code;
    if (t == nullptr) return fail(err, status::null_argument, what, "t is null");
    if (!std::isfinite(x)) return fail(err, status::non_finite_input, what, seconds ? "seconds is NaN or infinite"
                                                                                     : "frame is NaN or infinite");
    *t = seconds ? seconds_to_t(*m, x) : frame_to_t(*m, x);
    return ok(err);
}
// The checks and the conversion around one decode (nemf_decode_frame or nemf_decode).
inline nemf_status decode(const nemf_binding* const* bindings, size_t binding_count, const float* t, size_t count,
                          int activations, void* workspace, size_t workspace_bytes, const nemf_frame_outputs* o,
                          bool one_frame, nemf_error* err) noexcept {
    nemf_error scratch;  // err may be null: the checks below fill this instead
    if (err == nullptr) err = &scratch;
    const char* what = one_frame ? "nemf_decode_frame" : "nemf_decode";
    if (bindings == nullptr) return fail(err, status::null_argument, what, "bindings is null");
    if (binding_count != 1 && binding_count != count) {
        result r;
        detail::fail(r, status::bad_argument).text(what).text(": binding_count is ").num(binding_count)
            .text(", must be 1 or count (").num(count).text(")");
        return finish(err, r);
    }
    if (binding_count == 0) return ok(err);  // no frames: nothing to read or write
    const nemf_model* owner = nullptr;
    for (std::size_t i = 0; i < binding_count; ++i) {
        result r;
        if (bindings[i] == nullptr) {
            detail::fail(r, status::null_argument).text(what).text(": bindings[").num(i).text("] is null");
            return finish(err, r);
        }
        if (!good_binding(bindings[i])) {
            detail::fail(r, status::binding_mismatch).text(what).text(": bindings[").num(i)
                .text("] was not made by a successful nemf_bind");
            return finish(err, r);
        }
        if (i == 0) owner = bindings[0]->owner;
        if (bindings[i]->owner != owner) {
            detail::fail(r, status::binding_mismatch).text(what).text(": bindings[").num(i)
                .text("] is bound to another model than bindings[0]");
            return finish(err, r);
        }
    }
    const model& m = owner->model;
    if (count != 0 && t == nullptr) return fail(err, status::null_argument, what, "t is null");
    for (std::size_t f = 0; f < count; ++f)
        if (!std::isfinite(t[f])) {
            result r;
            detail::fail(r, status::non_finite_input).text(what).text(": t[").num(f).text("] is NaN or infinite");
            return finish(err, r);
        }
    if (activations != NEMF_ACTIVATIONS_FLOAT32 && activations != NEMF_ACTIVATIONS_DYNAMIC_INT8)
        return fail(err, status::bad_argument, what, "activations is neither NEMF_ACTIVATIONS_FLOAT32 nor _DYNAMIC_INT8");
    frame_outputs out;
    if (!outputs_for(m, o, count, out, what, err)) return err->code;
    if (workspace == nullptr) return fail(err, status::null_argument, what, "workspace is null");
    std::size_t region = 0;
    if (!binding_region(binding_count, region))
        return fail(err, status::bad_argument, what, "binding_count is too large");
    if (workspace_bytes < region) return too_small(err, what, "workspace_bytes", workspace_bytes, region);
    decode_job job;
    job.t = t;
    job.count = count;
    job.binding_count = binding_count;
    job.options.activations = activations == NEMF_ACTIVATIONS_DYNAMIC_INT8 ? activation_arithmetic::dynamic_int8
                                                                           : activation_arithmetic::float32;
    job.workspace = workspace;
    job.workspace_bytes = workspace_bytes - region;
    job.outputs = out;
    const latent_binding* first = &bindings[0]->binding;
    if (binding_count > 1) {
        // decode_job reads the bindings as one array: copy them into the workspace's tail.
        void* tail = static_cast<unsigned char*>(workspace) + job.workspace_bytes;
        auto* arr = static_cast<latent_binding*>(align_up(tail, alignof(latent_binding)));
        for (std::size_t i = 0; i < binding_count; ++i) new (arr + i) latent_binding(bindings[i]->binding);
        first = arr;
    }
    job.bindings = first;
    status s = job.validate();
    if (s == status::ok)
        s = one_frame ? decode_frame(*first, t[0], job.workspace, job.workspace_bytes, out) : job.run();
    if (s != status::ok) return from_status(err, s, what);
    to_c_layout(out, count, m.arch().num_joints);
    return ok(err);
}
}  // namespace c_api
}  // namespace detail
}  // namespace nemf

extern "C" {

nemf_status nemf_frame_to_t(const nemf_model* model, double frame, float* t, nemf_error* err) NEMF_NOEXCEPT {
    nemf_error scratch;  // err may be null: the checks below fill this instead
    if (err == nullptr) err = &scratch;
    return nemf::detail::c_api::to_t(model, frame, t, false, err);
}
nemf_status nemf_seconds_to_t(const nemf_model* model, double seconds, float* t, nemf_error* err) NEMF_NOEXCEPT {
    nemf_error scratch;  // err may be null: the checks below fill this instead
    if (err == nullptr) err = &scratch;
    return nemf::detail::c_api::to_t(model, seconds, t, true, err);
}

nemf_status nemf_binding_memory_size(const nemf_model* model, size_t* bytes, nemf_error* err) NEMF_NOEXCEPT {
    nemf_error scratch;  // err may be null: the checks below fill this instead
    if (err == nullptr) err = &scratch;
    using namespace nemf::detail::c_api;
    const nemf::model* m = get_model(model, "nemf_binding_memory_size", err);
    if (m == nullptr) return err->code;
    if (bytes == nullptr) return fail(err, nemf::status::null_argument, "nemf_binding_memory_size", "bytes is null");
    *bytes = handle_alignment - 1 + nemf::round_up(sizeof(nemf_binding), handle_alignment) + nemf::binding_size_bytes(*m);
    return ok(err);
}

nemf_status nemf_bind(const nemf_model* model, const float* z_l, size_t z_l_count, const float* z_g, size_t z_g_count,
                      void* mem, size_t mem_bytes, nemf_binding** out, nemf_error* err) NEMF_NOEXCEPT {
    nemf_error scratch;  // err may be null: the checks below fill this instead
    if (err == nullptr) err = &scratch;
    using namespace nemf::detail::c_api;
    const char* what = "nemf_bind";
    if (out == nullptr) return fail(err, nemf::status::null_argument, what, "out is null");
    *out = nullptr;
    const nemf::model* m = get_model(model, what, err);
    if (m == nullptr) return err->code;
    if (mem == nullptr) return fail(err, nemf::status::null_argument, what, "mem is null");
    const std::size_t head = nemf::round_up(sizeof(nemf_binding), handle_alignment);
    const std::size_t need = handle_alignment - 1 + head + nemf::binding_size_bytes(*m);
    if (mem_bytes < need) return too_small(err, what, "mem_bytes", mem_bytes, need);
    unsigned char* base = static_cast<unsigned char*>(nemf::align_up(mem, handle_alignment));
    auto* h = new (base) nemf_binding{0, model, nemf::latent_binding{}};
    const std::size_t constants_bytes = mem_bytes - static_cast<std::size_t>(base - static_cast<unsigned char*>(mem)) - head;
    const nemf::result r = nemf::bind(*m, z_l, z_l_count, z_g, z_g_count, base + head, constants_bytes, h->binding);
    if (!r) return finish(err, r);
    h->magic = binding_magic;
    *out = h;
    return ok(err);
}

nemf_status nemf_decode_workspace_size(const nemf_model* model, size_t frames_per_pass, size_t binding_count,
                                       size_t* bytes, nemf_error* err) NEMF_NOEXCEPT {
    nemf_error scratch;  // err may be null: the checks below fill this instead
    if (err == nullptr) err = &scratch;
    using namespace nemf::detail::c_api;
    const char* what = "nemf_decode_workspace_size";
    const nemf::model* m = get_model(model, what, err);
    if (m == nullptr) return err->code;
    if (bytes == nullptr) return fail(err, nemf::status::null_argument, what, "bytes is null");
    if (frames_per_pass == 0) return fail(err, nemf::status::bad_argument, what, "frames_per_pass is 0");
    if (binding_count == 0) return fail(err, nemf::status::bad_argument, what, "binding_count is 0");
    std::size_t region = 0;
    if (!binding_region(binding_count, region)) return fail(err, nemf::status::bad_argument, what, "binding_count is too large");
    const std::size_t base =
        frames_per_pass == 1 ? nemf::workspace_size_bytes(*m) : nemf::batch_workspace_size_bytes(*m, frames_per_pass);
    *bytes = base + region;
    return ok(err);
}

nemf_status nemf_decode_frame(const nemf_binding* binding, float t, void* workspace, size_t workspace_bytes,
                              const nemf_frame_outputs* out, nemf_error* err) NEMF_NOEXCEPT {
    nemf_error scratch;  // err may be null: the checks below fill this instead
    if (err == nullptr) err = &scratch;
    const nemf_binding* one[1] = {binding};
    if (binding == nullptr)
        return nemf::detail::c_api::fail(err, nemf::status::null_argument, "nemf_decode_frame", "binding is null");
    return nemf::detail::c_api::decode(one, 1, &t, 1, NEMF_ACTIVATIONS_FLOAT32, workspace, workspace_bytes, out, true,
                                       err);
}

nemf_status nemf_decode(const nemf_binding* const* bindings, size_t binding_count, const float* t, size_t count,
                        int activations, void* workspace, size_t workspace_bytes, const nemf_frame_outputs* out,
                        nemf_error* err) NEMF_NOEXCEPT {
    nemf_error scratch;  // err may be null: the checks below fill this instead
    if (err == nullptr) err = &scratch;
    return nemf::detail::c_api::decode(bindings, binding_count, t, count, activations, workspace, workspace_bytes, out,
                                       false, err);
}

nemf_status nemf_encoder_workspace_size(const nemf_model* model, int encoder, size_t* bytes, nemf_error* err) NEMF_NOEXCEPT {
    nemf_error scratch;  // err may be null: the checks below fill this instead
    if (err == nullptr) err = &scratch;
    using namespace nemf::detail::c_api;
    const char* what = "nemf_encoder_workspace_size";
    const nemf::model* m = get_model(model, what, err);
    if (m == nullptr) return err->code;
    if (bytes == nullptr) return fail(err, nemf::status::null_argument, what, "bytes is null");
    if (encoder != NEMF_ENCODER_LOCAL && encoder != NEMF_ENCODER_GLOBAL)
        return fail(err, nemf::status::bad_argument, what, "encoder is neither NEMF_ENCODER_LOCAL nor NEMF_ENCODER_GLOBAL");
    const auto id = encoder == NEMF_ENCODER_LOCAL ? nemf::encoder_id::local : nemf::encoder_id::global;
    if (!m->encoder(id).present) return fail(err, nemf::status::bad_argument, what, "the model lacks this encoder");
    *bytes = nemf::encoder_workspace_size_bytes(*m, id);
    return ok(err);
}

nemf_status nemf_encode(const nemf_model* model, int encoder, const float* features, size_t feature_count,
                        void* workspace, size_t workspace_bytes, float* mu, size_t mu_count, nemf_error* err) NEMF_NOEXCEPT {
    nemf_error scratch;  // err may be null: the checks below fill this instead
    if (err == nullptr) err = &scratch;
    using namespace nemf::detail::c_api;
    const char* what = "nemf_encode";
    const nemf::model* m = get_model(model, what, err);
    if (m == nullptr) return err->code;
    if (encoder != NEMF_ENCODER_LOCAL && encoder != NEMF_ENCODER_GLOBAL)
        return fail(err, nemf::status::bad_argument, what, "encoder is neither NEMF_ENCODER_LOCAL nor NEMF_ENCODER_GLOBAL");
    const auto id = encoder == NEMF_ENCODER_LOCAL ? nemf::encoder_id::local : nemf::encoder_id::global;
    const nemf::encoder_program& p = m->encoder(id);
    if (!p.present) return fail(err, nemf::status::bad_argument, what, "the model lacks this encoder");
    if (features == nullptr) return fail(err, nemf::status::null_argument, what, "features is null");
    if (mu == nullptr) return fail(err, nemf::status::null_argument, what, "mu is null");
    if (workspace == nullptr) return fail(err, nemf::status::null_argument, what, "workspace is null");
    const std::size_t inputs = std::size_t{p.input_channels} * p.input_frames;
    if (feature_count != inputs) return wrong_size(err, nemf::status::bad_argument, what, "feature_count", feature_count, inputs);
    if (mu_count != p.output_size) return wrong_size(err, nemf::status::bad_argument, what, "mu_count", mu_count, p.output_size);
    const std::size_t need = nemf::encoder_workspace_size_bytes(*m, id);
    if (workspace_bytes < need) return too_small(err, what, "workspace_bytes", workspace_bytes, need);
    for (std::size_t i = 0; i < feature_count; ++i)
        if (!std::isfinite(features[i])) {
            nemf::result r;
            nemf::detail::fail(r, nemf::status::non_finite_input).text(what).text(": features[").num(i)
                .text("] is NaN or infinite");
            return finish(err, r);
        }
    const nemf::status s = nemf::encode(*m, id, features, feature_count, workspace, workspace_bytes, mu);
    return from_status(err, s, what);
}

nemf_status nemf_gap_mask(uint32_t frames, uint32_t gap, uint8_t* observed, size_t observed_bytes, nemf_error* err) NEMF_NOEXCEPT {
    nemf_error scratch;  // err may be null: the checks below fill this instead
    if (err == nullptr) err = &scratch;
    using namespace nemf::detail::c_api;
    if (observed == nullptr) return fail(err, nemf::status::null_argument, "nemf_gap_mask", "observed is null");
    if (observed_bytes < frames) return too_small(err, "nemf_gap_mask", "observed_bytes", observed_bytes, frames);
    return finish(err, nemf::gap_mask(frames, gap, observed));
}

nemf_status nemf_slerp_inbetween(const nemf_model* model, const nemf_motion* target, const uint8_t* observed,
                                 nemf_motion* out, nemf_error* err) NEMF_NOEXCEPT {
    nemf_error scratch;  // err may be null: the checks below fill this instead
    if (err == nullptr) err = &scratch;
    using namespace nemf::detail::c_api;
    const char* what = "nemf_slerp_inbetween";
    const nemf::model* m = get_model(model, what, err);
    if (m == nullptr) return err->code;
    nemf::motion_span tg, o;
    if (!motion_view_of(target, *m, false, tg, what, "target", err)) return err->code;
    if (!motion_view_of(out, *m, true, o, what, "out", err)) return err->code;
    if (o.frames != tg.frames) {
        nemf::result r;
        nemf::detail::fail(r, nemf::status::bad_argument).text(what).text(": out->frames is ").num(o.frames)
            .text(", target->frames is ").num(tg.frames);
        return finish(err, r);
    }
    if (observed == nullptr) return fail(err, nemf::status::null_argument, what, "observed is null");
    if (o.positions && !m->has_skeleton())
        return fail(err, nemf::status::bad_argument, what, "out->positions needs a skeleton; the model has none");
    const std::int32_t* parents = m->has_skeleton() ? m->skeleton().parents : nullptr;
    const float* offsets = m->has_skeleton() ? m->skeleton().offsets : nullptr;
    return finish(err, nemf::slerp_inbetween(nemf::as_view(tg), observed, o, parents, offsets));
}

nemf_status nemf_solver_defaults(nemf_solver_options* options, nemf_error* err) NEMF_NOEXCEPT {
    nemf_error scratch;  // err may be null: the checks below fill this instead
    if (err == nullptr) err = &scratch;
    using namespace nemf::detail::c_api;
    if (options == nullptr) return fail(err, nemf::status::null_argument, "nemf_solver_defaults", "options is null");
    const nemf::solver_options d{};
    *options = nemf_solver_options{};
    options->w_rotation = d.weights.rotation;
    options->w_position = d.weights.position;
    options->w_orientation = d.weights.orientation;
    options->w_translation = d.weights.translation;
    options->w_prior = d.weights.prior;
    options->max_iterations = d.max_iterations;
    options->learning_rate = d.learning_rate;
    options->lr_step = d.lr_step;
    options->lr_gamma = d.lr_gamma;
    options->beta1 = d.beta1;
    options->beta2 = d.beta2;
    options->adam_eps = d.adam_eps;
    options->time_budget_us = d.time_budget_us;
    options->clock_us = d.clock_us;
    options->clock_user = d.clock_user;
    options->patience = d.patience;
    options->min_relative_improvement = d.min_relative_improvement;
    return ok(err);
}

nemf_status nemf_solver_workspace_size(const nemf_model* model, uint32_t frames, size_t* bytes, nemf_error* err) NEMF_NOEXCEPT {
    nemf_error scratch;  // err may be null: the checks below fill this instead
    if (err == nullptr) err = &scratch;
    using namespace nemf::detail::c_api;
    const char* what = "nemf_solver_workspace_size";
    const nemf::model* m = get_model(model, what, err);
    if (m == nullptr) return err->code;
    if (bytes == nullptr) return fail(err, nemf::status::null_argument, what, "bytes is null");
    const std::size_t n = nemf::solver_workspace_size_bytes(*m, frames);
    if (n == 0)
        return fail(err, nemf::status::bad_argument, what,
                    "frames is outside 1 .. clip_length, or the model has no skeleton or global head");
    *bytes = n;
    return ok(err);
}

nemf_status nemf_solve_latents(const nemf_model* model, const nemf_motion* target, const uint8_t* observed,
                               const nemf_solver_options* options, float* z_l, size_t z_l_count, float* z_g,
                               size_t z_g_count, void* workspace, size_t workspace_bytes, nemf_solver_report* report,
                               nemf_error* err) NEMF_NOEXCEPT {
    nemf_error scratch;  // err may be null: the checks below fill this instead
    if (err == nullptr) err = &scratch;
    using namespace nemf::detail::c_api;
    const char* what = "nemf_solve_latents";
    const nemf::model* m = get_model(model, what, err);
    if (m == nullptr) return err->code;
    nemf::motion_span tg;
    if (!motion_view_of(target, *m, false, tg, what, "target", err)) return err->code;
    if (observed == nullptr) return fail(err, nemf::status::null_argument, what, "observed is null");
    if (options == nullptr) return fail(err, nemf::status::null_argument, what, "options is null");
    if (report == nullptr) return fail(err, nemf::status::null_argument, what, "report is null");
    if (!check_latent(z_l, z_l_count, m->arch().z_l_size, "z_l_count", what, err)) return err->code;
    if (!check_latent(z_g, z_g_count, m->arch().z_g_size, "z_g_count", what, err)) return err->code;
    if (workspace == nullptr) return fail(err, nemf::status::null_argument, what, "workspace is null");
    nemf::solver_options opt;
    opt.weights.rotation = options->w_rotation;
    opt.weights.position = options->w_position;
    opt.weights.orientation = options->w_orientation;
    opt.weights.translation = options->w_translation;
    opt.weights.prior = options->w_prior;
    opt.max_iterations = options->max_iterations;
    opt.learning_rate = options->learning_rate;
    opt.lr_step = options->lr_step;
    opt.lr_gamma = options->lr_gamma;
    opt.beta1 = options->beta1;
    opt.beta2 = options->beta2;
    opt.adam_eps = options->adam_eps;
    opt.time_budget_us = options->time_budget_us;
    opt.clock_us = options->clock_us;
    opt.clock_user = options->clock_user;
    opt.patience = options->patience;
    opt.min_relative_improvement = options->min_relative_improvement;
    nemf::solver_report rep;
    const nemf::result r =
        nemf::solve_latents(*m, nemf::as_view(tg), observed, opt, z_l, z_g, workspace, workspace_bytes, rep);
    report->iterations = rep.iterations;
    report->best_iteration = rep.best_iteration;
    report->initial_energy = rep.initial_energy;
    report->best_energy = rep.best_energy;
    report->reason = static_cast<int>(rep.reason);
    return finish(err, r);
}

nemf_status nemf_decode_window(const nemf_model* model, const float* z_l, size_t z_l_count, const float* z_g,
                               size_t z_g_count, uint32_t anchor_frame, const float anchor[3], void* workspace,
                               size_t workspace_bytes, nemf_motion* out, nemf_error* err) NEMF_NOEXCEPT {
    nemf_error scratch;  // err may be null: the checks below fill this instead
    if (err == nullptr) err = &scratch;
    using namespace nemf::detail::c_api;
    const char* what = "nemf_decode_window";
    const nemf::model* m = get_model(model, what, err);
    if (m == nullptr) return err->code;
    nemf::motion_span o;
    if (!motion_view_of(out, *m, true, o, what, "out", err)) return err->code;
    if (!check_latent(z_l, z_l_count, m->arch().z_l_size, "z_l_count", what, err)) return err->code;
    if (!check_latent(z_g, z_g_count, m->arch().z_g_size, "z_g_count", what, err)) return err->code;
    if (anchor == nullptr) return fail(err, nemf::status::null_argument, what, "anchor is null");
    if (workspace == nullptr) return fail(err, nemf::status::null_argument, what, "workspace is null");
    return finish(err, nemf::decode_window(*m, z_l, z_g, anchor_frame, anchor, workspace, workspace_bytes, o));
}

}  // extern "C"
