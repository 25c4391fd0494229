// Test shorthands over nemf::decode_job and nemf::fixed::decode_job: one call per job shape the tests
// use often (heads or frames; one clip or one binding per frame), so that the tests read as before.
#pragma once

#include <cstddef>
#include <cstdint>

#include "nemf/field.hpp"
#include "nemf/fixed_point.hpp"

namespace nemf_test {

inline nemf::status run_job(const nemf::latent_binding* bindings, std::size_t binding_count, const float* t,
                            std::size_t count, void* ws, std::size_t ws_bytes, const nemf::frame_outputs& out,
                            const nemf::decode_options& options = {}) {
    nemf::decode_job job;
    job.bindings = bindings;
    job.binding_count = binding_count;
    job.t = t;
    job.count = count;
    job.options = options;
    job.workspace = ws;
    job.workspace_bytes = ws_bytes;
    job.outputs = out;
    return job.run();
}
inline nemf::frame_outputs heads_out(float* local, float* global) {
    nemf::frame_outputs o;
    o.local_head = local;
    o.global_head = global;
    return o;
}
// Heads of one frame, of `count` frames of one clip, of one frame of each of `count` characters.
inline nemf::status heads_one(const nemf::latent_binding& b, float t, void* ws, std::size_t bytes, float* local,
                              float* global) {
    return run_job(&b, 1, &t, 1, ws, bytes, heads_out(local, global));
}
inline nemf::status heads_clip(const nemf::latent_binding& b, const float* t, std::size_t count, void* ws,
                               std::size_t bytes, float* local, float* global, const nemf::decode_options& opt = {}) {
    return run_job(&b, 1, t, count, ws, bytes, heads_out(local, global), opt);
}
inline nemf::status heads_characters(const nemf::latent_binding* b, const float* t, std::size_t count, void* ws,
                                     std::size_t bytes, float* local, float* global,
                                     const nemf::decode_options& opt = {}) {
    return run_job(b, count, t, count, ws, bytes, heads_out(local, global), opt);
}
// Poses of `count` frames of one clip, and of one frame of each of `count` characters.
inline nemf::status frames_clip(const nemf::latent_binding& b, const float* t, std::size_t count, void* ws,
                                std::size_t bytes, const nemf::frame_outputs& out, const nemf::decode_options& opt = {}) {
    return run_job(&b, 1, t, count, ws, bytes, out, opt);
}
inline nemf::status frames_characters(const nemf::latent_binding* b, const float* t, std::size_t count, void* ws,
                                      std::size_t bytes, const nemf::frame_outputs& out,
                                      const nemf::decode_options& opt = {}) {
    return run_job(b, count, t, count, ws, bytes, out, opt);
}

// The integer decoder: heads of `count` frames of one clip (count 1: one frame).
inline nemf::status fixed_heads_clip(const nemf::fixed::binding& b, const std::int32_t* t, std::size_t count, void* ws,
                                     std::size_t bytes, std::int32_t* local, std::int32_t* global) {
    nemf::fixed::decode_job job;
    job.bindings = &b;
    job.t = t;
    job.count = count;
    job.workspace = ws;
    job.workspace_bytes = bytes;
    job.outputs.local_head = local;
    job.outputs.global_head = global;
    return job.run();
}
inline nemf::status fixed_heads_one(const nemf::fixed::binding& b, std::int32_t t, void* ws, std::size_t bytes,
                                    std::int32_t* local, std::int32_t* global) {
    return fixed_heads_clip(b, &t, 1, ws, bytes, local, global);
}

}  // namespace nemf_test
