// nemf: the neural motion field decoder f(t; z) (He et al., NeurIPS 2022: the generative NeMF decoder; the
// authors' code: src/nemf/neural_motion.py, Architecture.decode in src/nemf/generative.py).
//
// Three objects, all in caller memory:
//   model           the validated blob (blob.hpp), read-only and shared by every thread;
//   latent_binding  bind(model, z_l, z_g, memory): the latents folded into one constant vector per
//                   block, once per clip or character (binding_size_bytes bytes);
//   workspace       scratch of one decode call (workspace_size_bytes / batch_workspace_size_bytes),
//                   one per thread.
// One call shape decodes: a decode_job {bindings, times, outputs, workspace, options} with validate()
// and run(), for one frame, many frames of one clip (one binding) or one frame of each of many
// characters (one binding per frame). decode_frame is the one-frame shorthand of the same job.
// Decoding allocates nothing, throws nothing and touches only the model, the bindings, the workspace
// and the outputs. A binding is read-only while decoding, so threads may share one; the library
// starts no threads (split a job with decode_job::frames and give each thread its own workspace).
//
// Output conventions: rotation matrices act on column vectors and are built from rows-6D channels;
// joint rotations are root-frame global rotations (the root's rotation removed), local rotations are
// parent-relative (L_j = inverse(G_parent) G_j), positions are metres with the root at the origin in
// the skeleton's body frame (the shipped models: y up, +z facing). The root orientation is the root's
// world rotation when the model predicts one. Quaternions are unit with w >= 0 (glm::quat fields set
// by name; w first in every array nemf writes).
#pragma once

#include <cstddef>
#include <cstdint>

#include <glm/gtc/quaternion.hpp>
#include <glm/mat3x3.hpp>
#include <glm/vec3.hpp>

#include "nemf/blob.hpp"
#include "nemf/error.hpp"

namespace nemf {

// Network input t of a (possibly fractional) frame index of the training window:
// t = frame / clip_length * 2 - 1 (frame 0 is t = -1; the window is t in [-1, 1), and times outside
// it extrapolate).
inline float frame_to_t(const model& m, double frame) noexcept;
// Network input t of a time in seconds after the window's first frame, at the model's fps.
inline float seconds_to_t(const model& m, double seconds) noexcept;

// Bytes of caller memory one binding needs (one hidden-wide constant per block). 0 if m is invalid.
inline std::size_t binding_size_bytes(const model& m) noexcept;

// The per-sequence constants c_i = W_zl,i z_l + W_zg,i z_g + b_i of one latent, in caller memory. It
// remembers its model: decoding with another model is refused. The model object must stay at the
// same address while the binding is used.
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

// Folds z_l (z_l_count floats) and z_g (z_g_count floats) into `memory`. A single-motion model takes no
// latents (pass null, 0). Fails on wrong sizes, NaN or infinite latents, or memory that is null, not
// 4-byte aligned or smaller than binding_size_bytes(m).
inline result bind(const model& m, const float* z_l, std::size_t z_l_count, const float* z_g, std::size_t z_g_count,
                   void* memory, std::size_t memory_bytes, latent_binding& out) noexcept;

// How a decode multiplies activations by int8 weight matrices.
enum class activation_arithmetic : std::uint8_t {
    // Float activations (int8 weights are converted to float in registers).
    float32 = 0,
    // Dynamic quantization, as "int8" means in ONNX Runtime's and TFLite's integer kernels: every
    // block's inputs are quantized per frame to 8 bits and multiplied by the int8 rows exactly in int32,
    // then scaled to float; bias, LayerNorm and ReLU stay float. Faster batched on AVX-512 VNNI, with a
    // larger error (docs/precision.md). Weights of other types are multiplied as in float32. A frame's
    // result does not depend on the other frames of the call. Needs a workspace of at least
    // batch_workspace_size_bytes(m, 16), even for one frame.
    dynamic_int8 = 1,
};
struct decode_options {
    activation_arithmetic activations = activation_arithmetic::float32;
};

// What a decode writes. Every pointer is optional (null: not wanted). Arrays hold `count` frames one
// after the other (frame-major): num_joints entries per frame for the joint arrays, local_out /
// global_out floats per frame for the heads, one matrix per frame for the root.
struct frame_outputs {
    float* local_head = nullptr;              // local_out raw channels
    float* global_head = nullptr;             // global_out raw channels (needs a global head)
    glm::mat3* joint_rotations = nullptr;     // root-frame global rotations, after root := I and joint copies
    glm::mat3* local_rotations = nullptr;     // parent-relative rotations (needs a skeleton)
    glm::quat* local_quaternions = nullptr;   // the same as unit quaternions, w >= 0 (needs a skeleton)
    glm::vec3* positions = nullptr;           // metres, root at origin, body frame (needs a skeleton)
    glm::mat3* root_orientation = nullptr;    // world root rotation (needs a root_orientation_6d segment)
};
// The outputs of frame `first` onwards of a frame-major batch.
inline frame_outputs frame_outputs_at(const frame_outputs& out, const architecture& a, std::size_t first) noexcept;

// Bytes of workspace a one-frame decode needs (any alignment; 64 bytes of slack included).
inline std::size_t workspace_size_bytes(const model& m) noexcept;
// Bytes of workspace with which a decode evaluates `frames` frames per pass (rounded up to a multiple
// of 16, at most 128). Any workspace of at least workspace_size_bytes(m) works for any count: a job
// goes through its frames in passes of as many as the workspace holds, and each weight row is read
// once per pass. 0 if m is invalid.
inline std::size_t batch_workspace_size_bytes(const model& m, std::size_t frames) noexcept;

// One decode (ozz's SamplingJob): frame f is evaluated at t[f] with bindings[0] (binding_count 1: the
// frames of one clip) or bindings[f] (binding_count == count: one frame of each of many characters,
// all bound to one model), and post-processed as the authors' decode: rows-6D -> matrix, root := I when
// the model has root_transform, joint copies, global -> local, forward kinematics. Only what
// `outputs` asks for is computed (with no global output the global blocks are skipped).
//
// Numerics: a frame's outputs do not depend on the other frames of its job but for one choice, the
// size of the pass it falls in (a job runs in passes of as many frames as the workspace holds, the
// last one shorter). With float32
// activations a pass of 1 to 16 frames (1 to 6 with the scalar kernels: kernels::row_major_batch_frames)
// multiplies with per-row dot products, a block of frames at a time (each weight row read once per
// block), and gives every frame decode_frame's bits; a pass of more frames puts the frames in the
// vector lanes, whose order of summation differs in the last bits (tests/lib/test_kernels.cpp tests
// the first bitwise and bounds the second). So small jobs (a few characters per tick) cost no more
// per frame than decode_frame calls, and with SIMD kernels less (docs/speed.md).
struct decode_job {
    // Inputs.
    const latent_binding* bindings = nullptr;
    std::size_t binding_count = 1;            // 1, or count
    const float* t = nullptr;                 // count network inputs (frame_to_t, seconds_to_t); finite
    std::size_t count = 0;
    decode_options options;
    // Scratch: at least workspace_size_bytes(model) bytes, any alignment.
    void* workspace = nullptr;
    std::size_t workspace_bytes = 0;
    // Outputs.
    frame_outputs outputs;

    // ok when run() can decode: bindings bound to one valid model, times finite, the workspace large
    // enough, every requested output available in the model (else null_argument, binding_mismatch,
    // non_finite_input, buffer_too_small or bad_argument). Reads no output.
    status validate() const noexcept;
    // validate(), then the decode. On an error status the outputs are unspecified.
    status run() const noexcept;
    // The same job restricted to frames [first, first + n) (bindings, t and outputs offset; the
    // workspace kept): for splitting a job over threads, each with its own workspace.
    decode_job frames(std::size_t first, std::size_t n) const noexcept;
};

// One frame at t: decode_job{&binding, 1, &t, 1, {}, workspace, workspace_bytes, outputs}.run(), built
// without the batched passes (the code a one-frame caller links stays small on microcontrollers).
inline status decode_frame(const latent_binding& binding, float t, void* workspace, std::size_t workspace_bytes,
                           const frame_outputs& outputs) noexcept;

}  // namespace nemf

#include "nemf/detail/field_impl.hpp"
