/* The C++ API's results for tests/lib/test_c_api.c, computed in tests/lib/c_api_reference.cpp with the C++
 * API only (nemf::model::create, bind, decode_frame, decode_job, encode, slerp_inbetween, solve_latents,
 * decode_window) and written in nemf.h's layouts (row-major float[9], quaternions w x y z), so that the C
 * test can compare the C API's outputs with them byte for byte. Each function returns 0 on success. */
#ifndef NEMF_TEST_C_API_REFERENCE_H
#define NEMF_TEST_C_API_REFERENCE_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct ref_outputs {
    float *local_head, *global_head, *joint_rotations, *local_rotations, *local_quaternions, *positions,
        *root_orientation;
} ref_outputs;

/* Creates the reference's own nemf::model over blob (kept alive by the caller). */
int ref_model_load(const void* blob, size_t bytes);
/* characters == 1: every frame with one binding of (z_l, z_g); characters == count: frame f with the binding
 * of z_l + f * z_l_size, z_g + f * z_g_size. one_frame: nemf::decode_frame per frame (a one-frame workspace);
 * else one decode_job with a workspace of batch_workspace_size_bytes(frames_per_pass) (or
 * workspace_size_bytes when frames_per_pass is 1). */
int ref_decode(const float* z_l, const float* z_g, size_t characters, const float* t, size_t count,
               size_t frames_per_pass, int dynamic_int8, int one_frame, const ref_outputs* out);
int ref_encode(int global, const float* features, size_t count, float* mu);
/* The motion arrays as nemf_motion's (frames x joints x 9, frames x 9, frames x 3, frames x joints x 3). */
int ref_decode_window(const float* z_l, const float* z_g, uint32_t frames, uint32_t anchor_frame, const float* anchor,
                      float* local_rotations, float* root_orientation, float* root_translation, float* positions);
int ref_slerp(uint32_t frames, const uint8_t* observed, const float* local_rotations, const float* root_orientation,
              const float* root_translation, const float* positions, float* out_local_rotations,
              float* out_root_orientation, float* out_root_translation, float* out_positions);
/* nemf::solve_latents with default options but max_iterations; energies[0..1]: initial and best. */
int ref_solve(uint32_t frames, const uint8_t* observed, const float* local_rotations, const float* root_orientation,
              const float* root_translation, const float* positions, uint32_t max_iterations, float* z_l, float* z_g,
              float* energies, uint32_t* iterations);

#ifdef __cplusplus
}
#endif

#endif
