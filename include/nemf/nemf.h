/* nemf: the C API (C99) over the C++ library: create and validate a model, bind latents, decode frames
 * (one, many, many characters), encode, and in-between by latent optimisation. docs/c_api.md has an example.
 *
 * Contract:
 * - All memory is the caller's. The library never allocates, never throws across this boundary (every
 *   function is noexcept C++ behind extern "C"), prints nothing and reads no file.
 * - Handles (nemf_model, nemf_binding) are opaque and live in caller memory too: ask nemf_model_memory_size /
 *   nemf_binding_memory_size for the bytes (any alignment: the slack is included; the handle is placed at
 *   the first suitably aligned address in the memory). Query functions were chosen over a fixed-size struct
 *   in this header because the C++ objects' sizes differ between platforms and versions: a fixed size would
 *   have to be a guess, and a guess too small breaks the ABI silently.
 * - Every function returns a nemf_status and, when `err` is not null, fills it: NEMF_OK with an empty
 *   message, or the code and a message naming what was wrong. Null handles, short buffers (by the capacities
 *   the caller states), wrong sizes, NaN or infinite inputs and handle memory that no successful create / bind
 *   filled are refused with a code, never a crash. On an error the outputs are unspecified.
 * - A model handle is a view of the blob bytes, which the caller keeps alive and unchanged. A binding
 *   remembers its model handle, which must stay at the same address while the binding is used. Models and
 *   bindings are read-only after creation and may be shared by threads; each thread needs its own workspace.
 * - Results are those of the C++ API bit for bit (tests/lib/test_c_api.c checks it), in the layouts below.
 *
 * Layouts: rotation matrices are row-major float[9] (R[3 * row + col]) acting on column vectors; quaternions
 * are float[4] w, x, y, z (unit, w >= 0); positions float[3], metres. Frame-major: frame f's values follow
 * frame f - 1's. The conventions (root frame, parent-relative local rotations, body frame) are field.hpp's.
 * The implementation is one C++ translation unit, nemf/detail/c_api_impl.hpp (CMake target nemf::c). */
#ifndef NEMF_NEMF_H
#define NEMF_NEMF_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define NEMF_C_API_VERSION 1

/* Seen from C++, the functions are noexcept: nothing is thrown across this boundary. */
#if defined(__cplusplus)
#define NEMF_NOEXCEPT noexcept
#else
#define NEMF_NOEXCEPT
#endif

/* The codes of nemf::status (error.hpp), same values. */
typedef enum nemf_status {
    NEMF_OK = 0,
    NEMF_NULL_ARGUMENT,
    NEMF_MISALIGNED_BUFFER,
    NEMF_TRUNCATED,
    NEMF_BAD_MAGIC,
    NEMF_UNSUPPORTED_ENDIANNESS,
    NEMF_UNSUPPORTED_VERSION,
    NEMF_BAD_HEADER,
    NEMF_CHECKSUM_MISMATCH,
    NEMF_BAD_SECTION_TABLE,
    NEMF_MISSING_SECTION,
    NEMF_BAD_ARCHITECTURE,
    NEMF_BAD_TENSOR_TABLE,
    NEMF_MISSING_TENSOR,
    NEMF_BAD_TENSOR,
    NEMF_SHAPE_MISMATCH,
    NEMF_UNSUPPORTED_DTYPE,
    NEMF_BAD_SKELETON,
    NEMF_NON_FINITE_WEIGHTS,
    NEMF_INVALID_MODEL,     /* the handle was never created successfully */
    NEMF_BUFFER_TOO_SMALL,  /* caller memory (handle, workspace, output) too small */
    NEMF_BAD_LATENT_SIZE,
    NEMF_BINDING_MISMATCH,  /* binding of another model, or never made */
    NEMF_NON_FINITE_INPUT,  /* t, z or features NaN or infinite */
    NEMF_NON_FINITE_OUTPUT,
    NEMF_BAD_ARGUMENT,      /* another argument out of range (a size that differs from the model's) */
    NEMF_BAD_ENCODER,
    NEMF_BAD_FIXED_POINT,
    NEMF_BAD_PRIOR          /* PRIO (latent prior) section malformed */
} nemf_status;

#define NEMF_MESSAGE_CAPACITY 200
typedef struct nemf_error {
    nemf_status code;
    char message[NEMF_MESSAGE_CAPACITY]; /* NUL-terminated */
} nemf_error;

/* Stable name of a code ("buffer_too_small"); "unknown_status" for other values. Never null. */
const char* nemf_status_name(nemf_status code) NEMF_NOEXCEPT;

typedef struct nemf_model nemf_model;
typedef struct nemf_binding nemf_binding;

/* What the decoder needs to know about a model (nemf::architecture's sizes). */
typedef struct nemf_model_info {
    uint32_t num_joints, z_l_size, z_g_size, local_out, global_out, clip_length;
    float fps;
    int has_skeleton, has_global_head, has_root_orientation;
    int has_local_encoder, has_global_encoder;
    uint32_t local_encoder_inputs, global_encoder_inputs; /* floats per window (frames * channels) */
} nemf_model_info;

/* ---- Model ---------------------------------------------------------------------------------------- */
nemf_status nemf_model_memory_size(size_t* bytes, nemf_error* err) NEMF_NOEXCEPT;
/* Validates blob_bytes bytes at blob (16-byte aligned, 64 recommended) as model::create does, and on
 * success makes *out a handle inside mem. On failure *out is null. */
nemf_status nemf_model_create(void* mem, size_t mem_bytes, const void* blob, size_t blob_bytes, nemf_model** out,
                              nemf_error* err) NEMF_NOEXCEPT;
nemf_status nemf_model_get_info(const nemf_model* model, nemf_model_info* info, nemf_error* err) NEMF_NOEXCEPT;
/* Network input t of a frame index of the training window (frame_to_t) and of seconds (seconds_to_t). */
nemf_status nemf_frame_to_t(const nemf_model* model, double frame, float* t, nemf_error* err) NEMF_NOEXCEPT;
nemf_status nemf_seconds_to_t(const nemf_model* model, double seconds, float* t, nemf_error* err) NEMF_NOEXCEPT;

/* ---- Binding: the latents folded into per-clip constants (nemf::bind) ------------------------------ */
nemf_status nemf_binding_memory_size(const nemf_model* model, size_t* bytes, nemf_error* err) NEMF_NOEXCEPT;
/* z_l: z_l_count floats, z_g: z_g_count floats (the model's sizes; null, 0 for a single-motion model). */
nemf_status nemf_bind(const nemf_model* model, const float* z_l, size_t z_l_count, const float* z_g, size_t z_g_count,
                      void* mem, size_t mem_bytes, nemf_binding** out, nemf_error* err) NEMF_NOEXCEPT;

/* ---- Decode ----------------------------------------------------------------------------------------- */
/* Every pointer optional (null: not wanted); *_floats is the capacity of its array in floats, which must
 * hold every frame of the call (num_joints * 9 / 4 / 3 per frame for the joint arrays, local_out /
 * global_out per frame for the raw heads, 9 per frame for the root orientation). */
typedef struct nemf_frame_outputs {
    float* local_head;        size_t local_head_floats;
    float* global_head;       size_t global_head_floats;       /* needs a global head */
    float* joint_rotations;   size_t joint_rotations_floats;   /* root-frame global rotations */
    float* local_rotations;   size_t local_rotations_floats;   /* parent-relative (needs a skeleton) */
    float* local_quaternions; size_t local_quaternions_floats; /* the same as w, x, y, z (needs a skeleton) */
    float* positions;         size_t positions_floats;         /* root at origin, body frame (needs a skeleton) */
    float* root_orientation;  size_t root_orientation_floats;  /* world root rotation (if predicted) */
} nemf_frame_outputs;

enum { NEMF_ACTIVATIONS_FLOAT32 = 0, NEMF_ACTIVATIONS_DYNAMIC_INT8 = 1 }; /* field.hpp's activation_arithmetic */

/* Workspace bytes of a decode of binding_count bindings (1, or one per frame) evaluating frames_per_pass
 * frames per pass (1: workspace_size_bytes; more: batch_workspace_size_bytes, at most 128 per pass), any
 * alignment. A workspace of this size, passed whole, decodes as the C++ decode with the C++ size does. */
nemf_status nemf_decode_workspace_size(const nemf_model* model, size_t frames_per_pass, size_t binding_count,
                                       size_t* bytes, nemf_error* err) NEMF_NOEXCEPT;
/* One frame at t (nemf::decode_frame). */
nemf_status nemf_decode_frame(const nemf_binding* binding, float t, void* workspace, size_t workspace_bytes,
                              const nemf_frame_outputs* out, nemf_error* err) NEMF_NOEXCEPT;
/* count frames (nemf::decode_job): frame f at t[f] with bindings[0] (binding_count 1) or bindings[f]
 * (binding_count == count, all of one model). activations: NEMF_ACTIVATIONS_*. */
nemf_status nemf_decode(const nemf_binding* const* bindings, size_t binding_count, const float* t, size_t count,
                        int activations, void* workspace, size_t workspace_bytes, const nemf_frame_outputs* out,
                        nemf_error* err) NEMF_NOEXCEPT;

/* ---- Encode (encoder.hpp) ----------------------------------------------------------------------------- */
enum { NEMF_ENCODER_LOCAL = 0, NEMF_ENCODER_GLOBAL = 1 };
nemf_status nemf_encoder_workspace_size(const nemf_model* model, int encoder, size_t* bytes,
                                        nemf_error* err) NEMF_NOEXCEPT;
/* features: the window, frame-major (feature_count = frames * channels of the encoder); mu: mu_count floats
 * = z_l_size (local) or z_g_size (global). */
nemf_status nemf_encode(const nemf_model* model, int encoder, const float* features, size_t feature_count,
                        void* workspace, size_t workspace_bytes, float* mu, size_t mu_count,
                        nemf_error* err) NEMF_NOEXCEPT;

/* ---- In-betweening (inbetween.hpp, solver.hpp) ------------------------------------------------------- */
/* A motion window of `frames` frames of `joints` joints at the model's frame rate: local_rotations
 * frames * joints * 9 (parent-relative, joint 0 identity), root_orientation frames * 9, root_translation
 * frames * 3 (metres, world), positions frames * joints * 3 (root-relative FK; may be null). */
typedef struct nemf_motion {
    uint32_t frames, joints;
    float* local_rotations;
    float* root_orientation;
    float* root_translation;
    float* positions;
} nemf_motion;

/* observed[f] = 1 outside a gap of `gap` frames in the middle, 0 inside (nemf::gap_mask). */
nemf_status nemf_gap_mask(uint32_t frames, uint32_t gap, uint8_t* observed, size_t observed_bytes, nemf_error* err) NEMF_NOEXCEPT;
/* The SLERP in-between of the observed frames of target (nemf::slerp_inbetween) into out, over the model's
 * skeleton (positions when out->positions is set). target's arrays are only read. */
nemf_status nemf_slerp_inbetween(const nemf_model* model, const nemf_motion* target, const uint8_t* observed,
                                 nemf_motion* out, nemf_error* err) NEMF_NOEXCEPT;

/* nemf::solver_options without the energy log; the defaults are nemf_solver_defaults'. */
typedef struct nemf_solver_options {
    float w_rotation, w_position, w_orientation, w_translation, w_prior;
    uint32_t max_iterations;
    float learning_rate;
    uint32_t lr_step;
    float lr_gamma, beta1, beta2, adam_eps;
    uint64_t time_budget_us;
    uint64_t (*clock_us)(void* user);
    void* clock_user;
    uint32_t patience;
    float min_relative_improvement;
} nemf_solver_options;
typedef struct nemf_solver_report {
    uint32_t iterations, best_iteration;
    float initial_energy, best_energy;
    int reason; /* 0 iterations, 1 time budget, 2 converged, 3 error */
} nemf_solver_report;

nemf_status nemf_solver_defaults(nemf_solver_options* options, nemf_error* err) NEMF_NOEXCEPT;
/* Workspace of nemf_solve_latents and nemf_decode_window for a window of `frames` frames. */
nemf_status nemf_solver_workspace_size(const nemf_model* model, uint32_t frames, size_t* bytes, nemf_error* err) NEMF_NOEXCEPT;
/* Latent optimisation against the observed frames of target (nemf::solve_latents): z_l, z_g (the model's
 * sizes) in: the initialisation, out: the best latents seen. */
nemf_status nemf_solve_latents(const nemf_model* model, const nemf_motion* target, const uint8_t* observed,
                               const nemf_solver_options* options, float* z_l, size_t z_l_count, float* z_g,
                               size_t z_g_count, void* workspace, size_t workspace_bytes, nemf_solver_report* report,
                               nemf_error* err) NEMF_NOEXCEPT;
/* Decodes out->frames frames at (z_l, z_g) into a motion window (nemf::decode_window); the horizontal root
 * path passes through anchor[3] at anchor_frame. */
nemf_status nemf_decode_window(const nemf_model* model, const float* z_l, size_t z_l_count, const float* z_g,
                               size_t z_g_count, uint32_t anchor_frame, const float anchor[3], void* workspace,
                               size_t workspace_bytes, nemf_motion* out, nemf_error* err) NEMF_NOEXCEPT;

#ifdef __cplusplus
}
#endif

#endif /* NEMF_NEMF_H */
