/* The C API (nemf/nemf.h) from a C99 program: the shipped model decoded (single frames, batches, many
 * characters, 8-bit dynamic activations), encoded and in-betweened through the C API, each compared byte for
 * byte (memcmp) with the C++ API's results (c_api_reference.cpp); every misuse refused with its code and a
 * message; and, where the allocator can be counted (NEMF_C_TEST_COUNT_ALLOCATIONS: glibc, no sanitizer), no
 * heap allocation inside the C API calls.
 *   test_c_api MODEL.nemf */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "nemf/nemf.h"
#include "c_api_reference.h"

#ifdef NEMF_C_TEST_COUNT_ALLOCATIONS
/* Every allocation of the process goes through these (libstdc++'s operator new calls malloc). */
static long g_allocations = 0;
extern void* __libc_malloc(size_t);
extern void* __libc_calloc(size_t, size_t);
extern void* __libc_realloc(void*, size_t);
extern void* __libc_memalign(size_t, size_t);
extern void __libc_free(void*);
void* malloc(size_t n) { ++g_allocations; return __libc_malloc(n); }
void* calloc(size_t n, size_t k) { ++g_allocations; return __libc_calloc(n, k); }
void* realloc(void* p, size_t n) { ++g_allocations; return __libc_realloc(p, n); }
void* aligned_alloc(size_t a, size_t n) { ++g_allocations; return __libc_memalign(a, n); }
int posix_memalign(void** out, size_t a, size_t n) {
    ++g_allocations;
    *out = __libc_memalign(a, n);
    return *out ? 0 : 12;
}
void free(void* p) { __libc_free(p); }
#endif

static int g_failures = 0;
static int g_checks = 0;
#define CHECK(cond)                                                                     \
    do {                                                                                \
        ++g_checks;                                                                     \
        if (!(cond)) {                                                                  \
            ++g_failures;                                                               \
            fprintf(stderr, "%s:%d: CHECK failed: %s\n", __FILE__, __LINE__, #cond);    \
        }                                                                               \
    } while (0)
#define REQUIRE(cond)                                                                   \
    do {                                                                                \
        if (!(cond)) {                                                                  \
            fprintf(stderr, "%s:%d: REQUIRE failed: %s\n", __FILE__, __LINE__, #cond);  \
            exit(1);                                                                    \
        }                                                                               \
    } while (0)

/* A call refused with `code` and a non-empty message (printed, so that the log shows each message). */
static void expect_refused(nemf_status got, const nemf_error* err, nemf_status code, const char* what) {
    ++g_checks;
    if (got != code || err->code != code || err->message[0] == '\0') {
        ++g_failures;
        fprintf(stderr, "%s: expected %s, got %s / %s: '%s'\n", what, nemf_status_name(code), nemf_status_name(got),
                nemf_status_name(err->code), err->message);
    } else {
        printf("refused as expected: %-28s %-22s %s\n", what, nemf_status_name(code), err->message);
    }
}
#define REFUSED(call, code) expect_refused((call), &err, (code), #call)

/* Caller memory: malloc'd with room to start at an offset of up to 64 bytes from a 64-byte boundary. */
static void* block(size_t bytes) {
    void* p = malloc(bytes + 128); /* room for at_offset(p, up to 64) */
    REQUIRE(p != NULL);
    return p;
}
static unsigned char* at_offset(void* p, size_t offset) {
    uintptr_t a = (uintptr_t)p;
    a = (a + 63u) / 64u * 64u;
    return (unsigned char*)(a + offset);
}
static float* floats(size_t n, unsigned char fill) {
    float* p = (float*)malloc(n * sizeof(float) + 4);
    REQUIRE(p != NULL);
    memset(p, fill, n * sizeof(float) + 4);
    return p;
}
static float lcg(uint32_t* s) { /* deterministic values in [-1, 1) */
    *s = *s * 1664525u + 1013904223u;
    return (float)((double)(*s >> 8) / 8388608.0 - 1.0);
}

static nemf_model* g_model;
static nemf_model_info g_info;

typedef struct outputs_pair {
    nemf_frame_outputs c;
    ref_outputs ref;
} outputs_pair;
/* Every output of `count` frames; the C side filled with 0xAB bytes, the reference with 0xCD, so that a value
 * either side leaves unwritten differs. */
static outputs_pair make_outputs(size_t count) {
    outputs_pair o;
    const size_t J = g_info.num_joints;
    memset(&o, 0, sizeof o);
#define BOTH(name, per)                                                  \
    o.c.name = floats(count * (per), 0xAB);                              \
    o.c.name##_floats = count * (per);                                   \
    o.ref.name = floats(count * (per), 0xCD);
    BOTH(local_head, g_info.local_out)
    BOTH(global_head, g_info.global_out)
    BOTH(joint_rotations, J * 9)
    BOTH(local_rotations, J * 9)
    BOTH(local_quaternions, J * 4)
    BOTH(positions, J * 3)
    BOTH(root_orientation, 9)
#undef BOTH
    return o;
}
static int same_outputs(const outputs_pair* o, size_t count) {
    const size_t J = g_info.num_joints;
    int same = 1;
#define SAME(name, per)                                                                    \
    if (memcmp(o->c.name, o->ref.name, count * (per) * sizeof(float)) != 0) {              \
        fprintf(stderr, "  %s differs from the C++ API's\n", #name);                       \
        same = 0;                                                                          \
    }
    SAME(local_head, g_info.local_out)
    SAME(global_head, g_info.global_out)
    SAME(joint_rotations, J * 9)
    SAME(local_rotations, J * 9)
    SAME(local_quaternions, J * 4)
    SAME(positions, J * 3)
    SAME(root_orientation, 9)
#undef SAME
    return same;
}
static void free_outputs(outputs_pair* o) {
    free(o->c.local_head); free(o->ref.local_head);
    free(o->c.global_head); free(o->ref.global_head);
    free(o->c.joint_rotations); free(o->ref.joint_rotations);
    free(o->c.local_rotations); free(o->ref.local_rotations);
    free(o->c.local_quaternions); free(o->ref.local_quaternions);
    free(o->c.positions); free(o->ref.positions);
    free(o->c.root_orientation); free(o->ref.root_orientation);
}

/* count frames through nemf_decode (or nemf_decode_frame per frame) and the C++ API; 1 when identical. */
static int decode_matches(const float* z_l, const float* z_g, size_t characters, const float* t, size_t count,
                          size_t frames_per_pass, int activations, int one_frame) {
    nemf_error err;
    size_t bind_bytes = 0, ws_bytes = 0, c, f;
    void** bind_mem = (void**)malloc(characters * sizeof(void*));
    nemf_binding** b = (nemf_binding**)malloc(characters * sizeof(nemf_binding*));
    outputs_pair o = make_outputs(count);
    void* ws;
    int same;
    REQUIRE(bind_mem && b);
    REQUIRE(nemf_binding_memory_size(g_model, &bind_bytes, &err) == NEMF_OK);
    for (c = 0; c < characters; ++c) {
        bind_mem[c] = block(bind_bytes);
        REQUIRE(nemf_bind(g_model, z_l + c * g_info.z_l_size, g_info.z_l_size, z_g + c * g_info.z_g_size,
                          g_info.z_g_size, at_offset(bind_mem[c], 4 * (c % 3)), bind_bytes, &b[c], &err) == NEMF_OK);
    }
    REQUIRE(nemf_decode_workspace_size(g_model, one_frame ? 1 : frames_per_pass, characters, &ws_bytes, &err) == NEMF_OK);
    ws = block(ws_bytes);
    if (one_frame) {
        for (f = 0; f < count; ++f) {
            nemf_frame_outputs fo;
            const size_t J = g_info.num_joints;
            fo.local_head = o.c.local_head + f * g_info.local_out; fo.local_head_floats = g_info.local_out;
            fo.global_head = o.c.global_head + f * g_info.global_out; fo.global_head_floats = g_info.global_out;
            fo.joint_rotations = o.c.joint_rotations + f * J * 9; fo.joint_rotations_floats = J * 9;
            fo.local_rotations = o.c.local_rotations + f * J * 9; fo.local_rotations_floats = J * 9;
            fo.local_quaternions = o.c.local_quaternions + f * J * 4; fo.local_quaternions_floats = J * 4;
            fo.positions = o.c.positions + f * J * 3; fo.positions_floats = J * 3;
            fo.root_orientation = o.c.root_orientation + f * 9; fo.root_orientation_floats = 9;
            REQUIRE(nemf_decode_frame(b[characters == 1 ? 0 : f], t[f], at_offset(ws, 12), ws_bytes, &fo,
                                      &err) == NEMF_OK);
        }
    } else {
        const nemf_status s = nemf_decode((const nemf_binding* const*)b, characters, t, count, activations,
                                          at_offset(ws, 20), ws_bytes, &o.c, &err);
        if (s != NEMF_OK) fprintf(stderr, "nemf_decode: %s\n", err.message);
        REQUIRE(s == NEMF_OK);
    }
    REQUIRE(ref_decode(z_l, z_g, characters, t, count, frames_per_pass, activations == NEMF_ACTIVATIONS_DYNAMIC_INT8,
                       one_frame, &o.ref) == 0);
    same = same_outputs(&o, count);
    if (!same)
        fprintf(stderr, "  (characters %zu, frames %zu, per pass %zu, activations %d, one_frame %d)\n", characters,
                count, frames_per_pass, activations, one_frame);
    free_outputs(&o);
    for (c = 0; c < characters; ++c) free(bind_mem[c]);
    free(bind_mem);
    free(b);
    free(ws);
    return same;
}

int main(int argc, char** argv) {
    nemf_error err;
    FILE* file;
    long size;
    void* blob_mem;
    unsigned char* blob;
    size_t model_bytes = 0;
    void* model_mem;
    uint32_t seed = 12345u;
    size_t i;

    if (argc != 2) {
        fprintf(stderr, "usage: %s MODEL.nemf\n", argv[0]);
        return 2;
    }
    file = fopen(argv[1], "rb");
    REQUIRE(file != NULL);
    REQUIRE(fseek(file, 0, SEEK_END) == 0);
    size = ftell(file);
    REQUIRE(size > 0);
    rewind(file);
    blob_mem = block((size_t)size + 64);
    blob = at_offset(blob_mem, 0);
    REQUIRE(fread(blob, 1, (size_t)size, file) == (size_t)size);
    fclose(file);

    REQUIRE(nemf_model_memory_size(&model_bytes, &err) == NEMF_OK);
    model_mem = block(model_bytes);
    CHECK(nemf_model_create(at_offset(model_mem, 3), model_bytes, blob, (size_t)size, &g_model, &err) == NEMF_OK);
    CHECK(err.code == NEMF_OK && err.message[0] == '\0');
    REQUIRE(g_model != NULL);
    REQUIRE(nemf_model_get_info(g_model, &g_info, &err) == NEMF_OK);
    REQUIRE(ref_model_load(blob, (size_t)size) == 0);
    printf("model: %u joints, z_l %u, z_g %u, heads %u + %u, clip %u frames at %g fps\n", g_info.num_joints,
           g_info.z_l_size, g_info.z_g_size, g_info.local_out, g_info.global_out, g_info.clip_length, g_info.fps);
    REQUIRE(g_info.has_skeleton && g_info.has_global_head && g_info.has_root_orientation);
    if (!g_info.has_local_encoder || !g_info.has_global_encoder)
        printf("the model has no encoders: encode and in-betweening are not compared on it\n");

    {   /* Decoding: bit for bit the C++ API's. */
        enum { N = 40, CHARS = 20 };
        float t[N], zl_chars[CHARS * 256], zg_chars[CHARS * 256];
        float* z_l = floats(g_info.z_l_size, 0);
        float* z_g = floats(g_info.z_g_size, 0);
        REQUIRE(g_info.z_l_size <= 256 && g_info.z_g_size <= 256);
        for (i = 0; i < g_info.z_l_size; ++i) z_l[i] = 0.8f * lcg(&seed);
        for (i = 0; i < g_info.z_g_size; ++i) z_g[i] = 0.8f * lcg(&seed);
        for (i = 0; i < CHARS * g_info.z_l_size; ++i) zl_chars[i] = 0.8f * lcg(&seed);
        for (i = 0; i < CHARS * g_info.z_g_size; ++i) zg_chars[i] = 0.8f * lcg(&seed);
        for (i = 0; i < N; ++i) REQUIRE(nemf_frame_to_t(g_model, 1.7 * (double)i - 3.0, &t[i], &err) == NEMF_OK);
        t[N - 1] = 1.3f; /* outside the window: extrapolation */
        CHECK(decode_matches(z_l, z_g, 1, t, 7, 1, NEMF_ACTIVATIONS_FLOAT32, 1));        /* decode_frame */
        CHECK(decode_matches(z_l, z_g, 1, t, 1, 1, NEMF_ACTIVATIONS_FLOAT32, 0));        /* a one-frame job */
        CHECK(decode_matches(z_l, z_g, 1, t, N, 16, NEMF_ACTIVATIONS_FLOAT32, 0));       /* passes 16, 16, 8 */
        CHECK(decode_matches(z_l, z_g, 1, t, N, 128, NEMF_ACTIVATIONS_FLOAT32, 0));      /* one pass */
        CHECK(decode_matches(z_l, z_g, 1, t, N, 1, NEMF_ACTIVATIONS_FLOAT32, 0));        /* one-frame passes */
        CHECK(decode_matches(z_l, z_g, 1, t, N, 32, NEMF_ACTIVATIONS_DYNAMIC_INT8, 0));  /* 8-bit activations */
        CHECK(decode_matches(zl_chars, zg_chars, CHARS, t, CHARS, 16, NEMF_ACTIVATIONS_FLOAT32, 0)); /* characters */
        CHECK(decode_matches(zl_chars, zg_chars, CHARS, t, CHARS, 1, NEMF_ACTIVATIONS_FLOAT32, 1));
        free(z_l);
        free(z_g);
    }

    if (g_info.has_local_encoder && g_info.has_global_encoder) {
        /* Encoding, the SLERP in-between, latent optimisation and the window decode: bit for bit too. */
        const uint32_t F = 32, J = g_info.num_joints;
        const float anchor[3] = {0.25f, 0.0f, -0.5f};
        float *z_l = floats(g_info.z_l_size, 0), *z_g = floats(g_info.z_g_size, 0);
        float *ref_zl = floats(g_info.z_l_size, 0), *ref_zg = floats(g_info.z_g_size, 0);
        float* feat_l = floats(g_info.local_encoder_inputs, 0);
        float* feat_g = floats(g_info.global_encoder_inputs, 0);
        float *lr = floats((size_t)F * J * 9, 0xAB), *ro = floats(F * 9, 0xAB), *rt = floats(F * 3, 0xAB),
              *pos = floats((size_t)F * J * 3, 0xAB);
        float *rlr = floats((size_t)F * J * 9, 0xCD), *rro = floats(F * 9, 0xCD), *rrt = floats(F * 3, 0xCD),
              *rpos = floats((size_t)F * J * 3, 0xCD);
        float *slr = floats((size_t)F * J * 9, 0xAB), *sro = floats(F * 9, 0xAB), *srt = floats(F * 3, 0xAB),
              *spos = floats((size_t)F * J * 3, 0xAB);
        float energies[2];
        uint32_t iterations = 0;
        uint8_t observed[32];
        size_t enc_l_bytes = 0, enc_g_bytes = 0, solver_bytes = 0;
        void *ws_l, *ws_g, *ws_s;
        nemf_motion motion, target, slerp;
        nemf_solver_options opt;
        nemf_solver_report report;

        for (i = 0; i < g_info.local_encoder_inputs; ++i) feat_l[i] = 0.5f * lcg(&seed);
        for (i = 0; i < g_info.global_encoder_inputs; ++i) feat_g[i] = 0.5f * lcg(&seed);
        REQUIRE(nemf_encoder_workspace_size(g_model, NEMF_ENCODER_LOCAL, &enc_l_bytes, &err) == NEMF_OK);
        ws_l = block(enc_l_bytes);
        CHECK(nemf_encode(g_model, NEMF_ENCODER_LOCAL, feat_l, g_info.local_encoder_inputs, at_offset(ws_l, 4),
                          enc_l_bytes, z_l, g_info.z_l_size, &err) == NEMF_OK);
        REQUIRE(nemf_encoder_workspace_size(g_model, NEMF_ENCODER_GLOBAL, &enc_g_bytes, &err) == NEMF_OK);
        ws_g = block(enc_g_bytes);
        CHECK(nemf_encode(g_model, NEMF_ENCODER_GLOBAL, feat_g, g_info.global_encoder_inputs, at_offset(ws_g, 4),
                          enc_g_bytes, z_g, g_info.z_g_size, &err) == NEMF_OK);
        CHECK(ref_encode(0, feat_l, g_info.local_encoder_inputs, ref_zl) == 0);
        CHECK(ref_encode(1, feat_g, g_info.global_encoder_inputs, ref_zg) == 0);
        CHECK(memcmp(z_l, ref_zl, g_info.z_l_size * sizeof(float)) == 0);
        CHECK(memcmp(z_g, ref_zg, g_info.z_g_size * sizeof(float)) == 0);

        /* The window decode of the encoded latents: the in-betweening target. */
        REQUIRE(nemf_solver_workspace_size(g_model, F, &solver_bytes, &err) == NEMF_OK);
        ws_s = block(solver_bytes);
        motion.frames = F; motion.joints = J;
        motion.local_rotations = lr; motion.root_orientation = ro; motion.root_translation = rt; motion.positions = pos;
        CHECK(nemf_decode_window(g_model, z_l, g_info.z_l_size, z_g, g_info.z_g_size, 0, anchor, at_offset(ws_s, 8),
                                 solver_bytes, &motion, &err) == NEMF_OK);
        CHECK(ref_decode_window(ref_zl, ref_zg, F, 0, anchor, rlr, rro, rrt, rpos) == 0);
        CHECK(memcmp(lr, rlr, (size_t)F * J * 9 * sizeof(float)) == 0);
        CHECK(memcmp(ro, rro, F * 9 * sizeof(float)) == 0);
        CHECK(memcmp(rt, rrt, F * 3 * sizeof(float)) == 0);
        CHECK(memcmp(pos, rpos, (size_t)F * J * 3 * sizeof(float)) == 0);

        /* SLERP across a 12-frame gap. */
        CHECK(nemf_gap_mask(F, 12, observed, sizeof observed, &err) == NEMF_OK);
        CHECK(observed[0] == 1 && observed[9] == 1 && observed[10] == 0 && observed[21] == 0 && observed[22] == 1); /* 10..21 */
        target = motion;
        slerp.frames = F; slerp.joints = J;
        slerp.local_rotations = slr; slerp.root_orientation = sro; slerp.root_translation = srt; slerp.positions = spos;
        CHECK(nemf_slerp_inbetween(g_model, &target, observed, &slerp, &err) == NEMF_OK);
        CHECK(ref_slerp(F, observed, lr, ro, rt, pos, rlr, rro, rrt, rpos) == 0);
        CHECK(memcmp(slr, rlr, (size_t)F * J * 9 * sizeof(float)) == 0);
        CHECK(memcmp(sro, rro, F * 9 * sizeof(float)) == 0);
        CHECK(memcmp(srt, rrt, F * 3 * sizeof(float)) == 0);
        CHECK(memcmp(spos, rpos, (size_t)F * J * 3 * sizeof(float)) == 0);

        /* Latent optimisation from zero latents against the observed frames of the target. */
        memset(z_l, 0, g_info.z_l_size * sizeof(float));
        memset(z_g, 0, g_info.z_g_size * sizeof(float));
        memset(ref_zl, 0, g_info.z_l_size * sizeof(float));
        memset(ref_zg, 0, g_info.z_g_size * sizeof(float));
        REQUIRE(nemf_solver_defaults(&opt, &err) == NEMF_OK);
        opt.max_iterations = 4;
        CHECK(nemf_solve_latents(g_model, &target, observed, &opt, z_l, g_info.z_l_size, z_g, g_info.z_g_size,
                                 at_offset(ws_s, 8), solver_bytes, &report, &err) == NEMF_OK);
        CHECK(ref_solve(F, observed, lr, ro, rt, pos, 4, ref_zl, ref_zg, energies, &iterations) == 0);
        CHECK(report.iterations == 4 && iterations == 4);
        CHECK(report.best_energy < report.initial_energy); /* the solve moved the latents */
        CHECK(memcmp(&report.initial_energy, &energies[0], sizeof(float)) == 0);
        CHECK(memcmp(&report.best_energy, &energies[1], sizeof(float)) == 0);
        CHECK(memcmp(z_l, ref_zl, g_info.z_l_size * sizeof(float)) == 0);
        CHECK(memcmp(z_g, ref_zg, g_info.z_g_size * sizeof(float)) == 0);
        printf("solve: energy %g -> %g in %u iterations (C and C++ identical)\n", report.initial_energy,
               report.best_energy, report.iterations);

#ifdef NEMF_C_TEST_COUNT_ALLOCATIONS
        {   /* No heap allocation inside these C API calls either. */
            const long before = g_allocations;
            long during;
            int okays = 0;
            opt.max_iterations = 2;
            okays += nemf_encode(g_model, NEMF_ENCODER_LOCAL, feat_l, g_info.local_encoder_inputs, ws_l, enc_l_bytes,
                                 z_l, g_info.z_l_size, &err) == NEMF_OK;
            okays += nemf_encode(g_model, NEMF_ENCODER_GLOBAL, feat_g, g_info.global_encoder_inputs, ws_g, enc_g_bytes, z_g,
                                 g_info.z_g_size, &err) == NEMF_OK;
            okays += nemf_decode_window(g_model, z_l, g_info.z_l_size, z_g, g_info.z_g_size, 0, anchor, ws_s,
                                        solver_bytes, &motion, &err) == NEMF_OK;
            okays += nemf_slerp_inbetween(g_model, &target, observed, &slerp, &err) == NEMF_OK;
            okays += nemf_solve_latents(g_model, &target, observed, &opt, z_l, g_info.z_l_size, z_g, g_info.z_g_size,
                                        ws_s, solver_bytes, &report, &err) == NEMF_OK;
            during = g_allocations - before;
            CHECK(okays == 5);
            CHECK(during == 0);
            printf("heap allocations inside %d encode / window / slerp / solve calls: %ld\n", okays, during);
        }
#endif

        /* Misuse of these calls. */
        REFUSED(nemf_encode(g_model, 5, feat_l, g_info.local_encoder_inputs, ws_l, enc_l_bytes, z_l, g_info.z_l_size, &err),
                NEMF_BAD_ARGUMENT);
        REFUSED(nemf_encode(g_model, NEMF_ENCODER_LOCAL, feat_l, g_info.local_encoder_inputs - 1, ws_l, enc_l_bytes, z_l,
                            g_info.z_l_size, &err), NEMF_BAD_ARGUMENT);
        REFUSED(nemf_encode(g_model, NEMF_ENCODER_LOCAL, feat_l, g_info.local_encoder_inputs, ws_l, enc_l_bytes, z_l,
                            g_info.z_l_size + 1, &err), NEMF_BAD_ARGUMENT);
        REFUSED(nemf_encode(g_model, NEMF_ENCODER_LOCAL, NULL, g_info.local_encoder_inputs, ws_l, enc_l_bytes, z_l,
                            g_info.z_l_size, &err), NEMF_NULL_ARGUMENT);
        REFUSED(nemf_encode(g_model, NEMF_ENCODER_GLOBAL, feat_g, g_info.global_encoder_inputs, ws_g, enc_g_bytes / 2,
                            z_g, g_info.z_g_size, &err), NEMF_BUFFER_TOO_SMALL);
        feat_g[3] = NAN;
        REFUSED(nemf_encode(g_model, NEMF_ENCODER_GLOBAL, feat_g, g_info.global_encoder_inputs, ws_g, enc_g_bytes, z_g,
                            g_info.z_g_size, &err), NEMF_NON_FINITE_INPUT);
        REFUSED(nemf_encode(NULL, NEMF_ENCODER_GLOBAL, feat_g, g_info.global_encoder_inputs, ws_g, enc_g_bytes, z_g,
                            g_info.z_g_size, &err), NEMF_NULL_ARGUMENT);
        REFUSED(nemf_gap_mask(F, 12, observed, F - 1, &err), NEMF_BUFFER_TOO_SMALL);
        REFUSED(nemf_gap_mask(F, F, observed, F, &err), NEMF_BAD_ARGUMENT);
        slerp.frames = F - 1;
        REFUSED(nemf_slerp_inbetween(g_model, &target, observed, &slerp, &err), NEMF_BAD_ARGUMENT);
        slerp.frames = F;
        REFUSED(nemf_slerp_inbetween(g_model, &target, NULL, &slerp, &err), NEMF_NULL_ARGUMENT);
        REFUSED(nemf_solve_latents(g_model, &target, observed, &opt, z_l, g_info.z_l_size - 1, z_g, g_info.z_g_size,
                                   ws_s, solver_bytes, &report, &err), NEMF_BAD_LATENT_SIZE);
        REFUSED(nemf_solve_latents(g_model, &target, observed, &opt, z_l, g_info.z_l_size, z_g, g_info.z_g_size, ws_s,
                                   solver_bytes / 2, &report, &err), NEMF_BUFFER_TOO_SMALL);
        REFUSED(nemf_solve_latents(g_model, &target, observed, NULL, z_l, g_info.z_l_size, z_g, g_info.z_g_size, ws_s,
                                   solver_bytes, &report, &err), NEMF_NULL_ARGUMENT);
        target.joints = J + 1;
        REFUSED(nemf_solve_latents(g_model, &target, observed, &opt, z_l, g_info.z_l_size, z_g, g_info.z_g_size, ws_s,
                                   solver_bytes, &report, &err), NEMF_BAD_ARGUMENT);
        target.joints = J;
        REFUSED(nemf_solver_workspace_size(g_model, g_info.clip_length + 1, &solver_bytes, &err), NEMF_BAD_ARGUMENT);
        REFUSED(nemf_decode_window(g_model, z_l, g_info.z_l_size, z_g, g_info.z_g_size, 0, NULL, ws_s, solver_bytes,
                                   &motion, &err), NEMF_NULL_ARGUMENT);
        REFUSED(nemf_decode_window(g_model, z_l, g_info.z_l_size, z_g, 3, 0, anchor, ws_s, solver_bytes, &motion, &err),
                NEMF_BAD_LATENT_SIZE);

        free(z_l); free(z_g); free(ref_zl); free(ref_zg); free(feat_l); free(feat_g);
        free(lr); free(ro); free(rt); free(pos); free(rlr); free(rro); free(rrt); free(rpos);
        free(slr); free(sro); free(srt); free(spos); free(ws_l); free(ws_g); free(ws_s);
    }

    {   /* Misuse: model creation, binding, decoding. */
        size_t bind_bytes = 0, ws_bytes = 0, ws_many = 0;
        void *bad_model_mem = block(model_bytes), *bind_mem, *bind_mem2, *zero_bind, *ws;
        unsigned char* copy_mem = (unsigned char*)block((size_t)size + 64);
        unsigned char* copy = at_offset(copy_mem, 0);
        nemf_model* m2 = NULL;
        nemf_binding *b = NULL, *b2 = NULL;
        const nemf_binding* pair[2];
        float* z_l = floats(g_info.z_l_size, 0);
        float* z_g = floats(g_info.z_g_size, 0);
        float t3[3] = {0.0f, 0.1f, 0.2f};
        outputs_pair o = make_outputs(3);
        nemf_frame_outputs one = o.c, none;
        nemf_model_info info;
        float tt = 0.0f;
        memset(&none, 0, sizeof none);
        one.local_head_floats = g_info.local_out;
        one.global_head_floats = g_info.global_out;
        one.joint_rotations_floats = g_info.num_joints * 9;
        one.local_rotations_floats = g_info.num_joints * 9;
        one.local_quaternions_floats = g_info.num_joints * 4;
        one.positions_floats = g_info.num_joints * 3;
        one.root_orientation_floats = 9;

        REFUSED(nemf_model_create(model_mem, model_bytes, blob, (size_t)size, NULL, &err), NEMF_NULL_ARGUMENT);
        REFUSED(nemf_model_create(NULL, model_bytes, blob, (size_t)size, &m2, &err), NEMF_NULL_ARGUMENT);
        REFUSED(nemf_model_create(bad_model_mem, model_bytes - 1, blob, (size_t)size, &m2, &err), NEMF_BUFFER_TOO_SMALL);
        REFUSED(nemf_model_create(bad_model_mem, model_bytes, NULL, (size_t)size, &m2, &err), NEMF_NULL_ARGUMENT);
        REFUSED(nemf_model_create(bad_model_mem, model_bytes, blob, 100, &m2, &err), NEMF_TRUNCATED);
        memcpy(copy + 4, blob, (size_t)size);
        REFUSED(nemf_model_create(bad_model_mem, model_bytes, copy + 4, (size_t)size, &m2, &err), NEMF_MISALIGNED_BUFFER);
        memcpy(copy, blob, (size_t)size);
        copy[0] ^= 0xFF;
        REFUSED(nemf_model_create(bad_model_mem, model_bytes, copy, (size_t)size, &m2, &err), NEMF_BAD_MAGIC);
        copy[0] ^= 0xFF;
        copy[(size_t)size / 2] ^= 0x01;
        REFUSED(nemf_model_create(bad_model_mem, model_bytes, copy, (size_t)size, &m2, &err), NEMF_CHECKSUM_MISMATCH);
        CHECK(m2 == NULL);
        /* The memory of a failed creation, and memory that never was a model, are not models. */
        REFUSED(nemf_model_get_info(NULL, &info, &err), NEMF_NULL_ARGUMENT);
        REFUSED(nemf_model_get_info((const nemf_model*)at_offset(bad_model_mem, 0), &info, &err), NEMF_INVALID_MODEL);
        memset(bad_model_mem, 0, model_bytes + 64);
        REFUSED(nemf_model_get_info((const nemf_model*)at_offset(bad_model_mem, 0), &info, &err), NEMF_INVALID_MODEL);
        REFUSED(nemf_frame_to_t(g_model, NAN, &tt, &err), NEMF_NON_FINITE_INPUT);
        REFUSED(nemf_seconds_to_t(g_model, 1.0, NULL, &err), NEMF_NULL_ARGUMENT);
        REFUSED(nemf_model_memory_size(NULL, &err), NEMF_NULL_ARGUMENT);

        REQUIRE(nemf_binding_memory_size(g_model, &bind_bytes, &err) == NEMF_OK);
        bind_mem = block(bind_bytes);
        bind_mem2 = block(bind_bytes);
        zero_bind = block(bind_bytes);
        memset(zero_bind, 0, bind_bytes + 64);
        REFUSED(nemf_bind(NULL, z_l, g_info.z_l_size, z_g, g_info.z_g_size, bind_mem, bind_bytes, &b, &err),
                NEMF_NULL_ARGUMENT);
        REFUSED(nemf_bind((const nemf_model*)at_offset(bad_model_mem, 0), z_l, g_info.z_l_size, z_g, g_info.z_g_size,
                          bind_mem, bind_bytes, &b, &err), NEMF_INVALID_MODEL);
        REFUSED(nemf_bind(g_model, z_l, g_info.z_l_size - 1, z_g, g_info.z_g_size, bind_mem, bind_bytes, &b, &err),
                NEMF_BAD_LATENT_SIZE);
        REFUSED(nemf_bind(g_model, z_l, g_info.z_l_size, z_g, g_info.z_g_size, bind_mem, bind_bytes - 1, &b, &err),
                NEMF_BUFFER_TOO_SMALL);
        REFUSED(nemf_bind(g_model, z_l, g_info.z_l_size, z_g, g_info.z_g_size, NULL, bind_bytes, &b, &err),
                NEMF_NULL_ARGUMENT);
        z_g[1] = INFINITY;
        REFUSED(nemf_bind(g_model, z_l, g_info.z_l_size, z_g, g_info.z_g_size, bind_mem, bind_bytes, &b, &err),
                NEMF_NON_FINITE_INPUT);
        CHECK(b == NULL);
        z_g[1] = 0.0f;
        REQUIRE(nemf_bind(g_model, z_l, g_info.z_l_size, z_g, g_info.z_g_size, bind_mem, bind_bytes, &b, &err) == NEMF_OK);
        REQUIRE(nemf_bind(g_model, z_l, g_info.z_l_size, z_g, g_info.z_g_size, bind_mem2, bind_bytes, &b2, &err) == NEMF_OK);
        REQUIRE(nemf_decode_workspace_size(g_model, 1, 1, &ws_bytes, &err) == NEMF_OK);
        REQUIRE(nemf_decode_workspace_size(g_model, 16, 2, &ws_many, &err) == NEMF_OK);
        ws = block(ws_many > ws_bytes ? ws_many : ws_bytes);
        CHECK(nemf_decode_frame(b, 0.25f, ws, ws_bytes, &one, &err) == NEMF_OK);

        REFUSED(nemf_decode_workspace_size(g_model, 0, 1, &ws_bytes, &err), NEMF_BAD_ARGUMENT);
        REFUSED(nemf_decode_workspace_size(NULL, 1, 1, &ws_bytes, &err), NEMF_NULL_ARGUMENT);
        REFUSED(nemf_decode_frame(NULL, 0.25f, ws, ws_bytes, &one, &err), NEMF_NULL_ARGUMENT);
        REFUSED(nemf_decode_frame((const nemf_binding*)zero_bind, 0.25f, ws, ws_bytes, &one, &err), NEMF_BINDING_MISMATCH);
        REFUSED(nemf_decode_frame(b, NAN, ws, ws_bytes, &one, &err), NEMF_NON_FINITE_INPUT);
        REFUSED(nemf_decode_frame(b, -INFINITY, ws, ws_bytes, &one, &err), NEMF_NON_FINITE_INPUT);
        REFUSED(nemf_decode_frame(b, 0.25f, NULL, ws_bytes, &one, &err), NEMF_NULL_ARGUMENT);
        REFUSED(nemf_decode_frame(b, 0.25f, ws, ws_bytes / 2, &one, &err), NEMF_BUFFER_TOO_SMALL);
        REFUSED(nemf_decode_frame(b, 0.25f, ws, ws_bytes, NULL, &err), NEMF_NULL_ARGUMENT);
        one.positions_floats -= 1;
        REFUSED(nemf_decode_frame(b, 0.25f, ws, ws_bytes, &one, &err), NEMF_BUFFER_TOO_SMALL);
        one.positions_floats += 1;
        one.root_orientation_floats = 8;
        REFUSED(nemf_decode_frame(b, 0.25f, ws, ws_bytes, &one, &err), NEMF_BUFFER_TOO_SMALL);
        one.root_orientation_floats = 9;
        CHECK(nemf_decode_frame(b, 0.25f, ws, ws_bytes, &none, &err) == NEMF_OK); /* nothing asked: nothing done */
        /* A batch: outputs sized for 1 frame are short for 3. */
        REFUSED(nemf_decode((const nemf_binding* const*)&b, 1, t3, 3, NEMF_ACTIVATIONS_FLOAT32, ws, ws_many, &one, &err),
                NEMF_BUFFER_TOO_SMALL);
        REFUSED(nemf_decode((const nemf_binding* const*)&b, 1, NULL, 3, NEMF_ACTIVATIONS_FLOAT32, ws, ws_many, &o.c, &err),
                NEMF_NULL_ARGUMENT);
        REFUSED(nemf_decode(NULL, 1, t3, 3, NEMF_ACTIVATIONS_FLOAT32, ws, ws_many, &o.c, &err), NEMF_NULL_ARGUMENT);
        REFUSED(nemf_decode((const nemf_binding* const*)&b, 1, t3, 3, 7, ws, ws_many, &o.c, &err), NEMF_BAD_ARGUMENT);
        pair[0] = b;
        pair[1] = b2;
        REFUSED(nemf_decode(pair, 2, t3, 3, NEMF_ACTIVATIONS_FLOAT32, ws, ws_many, &o.c, &err), NEMF_BAD_ARGUMENT);
        CHECK(nemf_decode(pair, 2, t3, 2, NEMF_ACTIVATIONS_FLOAT32, ws, ws_many, &o.c, &err) == NEMF_OK);
        REFUSED(nemf_decode(pair, 2, t3, 2, NEMF_ACTIVATIONS_FLOAT32, ws, 8, &o.c, &err), NEMF_BUFFER_TOO_SMALL);
        pair[1] = NULL;
        REFUSED(nemf_decode(pair, 2, t3, 2, NEMF_ACTIVATIONS_FLOAT32, ws, ws_many, &o.c, &err), NEMF_NULL_ARGUMENT);
        pair[1] = (const nemf_binding*)zero_bind;
        REFUSED(nemf_decode(pair, 2, t3, 2, NEMF_ACTIVATIONS_FLOAT32, ws, ws_many, &o.c, &err), NEMF_BINDING_MISMATCH);
        {   /* Bindings of two model handles (even of the same bytes) in one decode. */
            void* other_mem = block(model_bytes);
            void* other_bind_mem = block(bind_bytes);
            nemf_model* other = NULL;
            nemf_binding* other_b = NULL;
            REQUIRE(nemf_model_create(other_mem, model_bytes, blob, (size_t)size, &other, &err) == NEMF_OK);
            REQUIRE(nemf_bind(other, z_l, g_info.z_l_size, z_g, g_info.z_g_size, other_bind_mem, bind_bytes, &other_b,
                              &err) == NEMF_OK);
            pair[0] = b;
            pair[1] = other_b;
            REFUSED(nemf_decode(pair, 2, t3, 2, NEMF_ACTIVATIONS_FLOAT32, ws, ws_many, &o.c, &err), NEMF_BINDING_MISMATCH);
            free(other_bind_mem);
            free(other_mem);
        }
        t3[2] = NAN;
        REFUSED(nemf_decode((const nemf_binding* const*)&b, 1, t3, 3, NEMF_ACTIVATIONS_FLOAT32, ws, ws_many, &o.c, &err),
                NEMF_NON_FINITE_INPUT);
        /* dynamic int8 needs a workspace of 16 frames per pass even for one frame. */
        REFUSED(nemf_decode((const nemf_binding* const*)&b, 1, t3, 1, NEMF_ACTIVATIONS_DYNAMIC_INT8, ws, ws_bytes, &o.c,
                            &err), NEMF_BUFFER_TOO_SMALL);

        /* err may be null: the code alone comes back. */
        CHECK(nemf_decode_frame(b, NAN, ws, ws_bytes, &one, NULL) == NEMF_NON_FINITE_INPUT);
        CHECK(nemf_model_create(NULL, 0, blob, (size_t)size, &m2, NULL) == NEMF_NULL_ARGUMENT);
        CHECK(strcmp(nemf_status_name(NEMF_BUFFER_TOO_SMALL), "buffer_too_small") == 0);
        CHECK(strcmp(nemf_status_name((nemf_status)999), "unknown_status") == 0);

#ifdef NEMF_C_TEST_COUNT_ALLOCATIONS
        {   /* No heap allocation inside the C API (all memory set up above). */
            const long before = g_allocations;
            int okays = 0;
            nemf_model* m3 = NULL;
            nemf_binding* b3 = NULL;
            long during;
            t3[2] = 0.2f;
            memset(bad_model_mem, 0, model_bytes + 64);
            okays += nemf_model_create(bad_model_mem, model_bytes, blob, (size_t)size, &m3, &err) == NEMF_OK;
            okays += nemf_bind(g_model, z_l, g_info.z_l_size, z_g, g_info.z_g_size, zero_bind, bind_bytes, &b3, &err) == NEMF_OK;
            for (i = 0; i < 50; ++i) okays += nemf_decode_frame(b3, 0.01f * (float)i, ws, ws_bytes, &one, &err) == NEMF_OK;
            okays += nemf_decode((const nemf_binding* const*)&b3, 1, t3, 3, NEMF_ACTIVATIONS_FLOAT32, ws, ws_many, &o.c,
                                 &err) == NEMF_OK;
            pair[0] = b;
            pair[1] = b3;
            okays += nemf_decode(pair, 2, t3, 2, NEMF_ACTIVATIONS_FLOAT32, ws, ws_many, &o.c, &err) == NEMF_OK;
            okays += nemf_decode_frame(b3, NAN, ws, ws_bytes, &one, &err) == NEMF_NON_FINITE_INPUT;
            during = g_allocations - before;
            CHECK(okays == 55);
            CHECK(during == 0);
            printf("heap allocations inside %d C API calls: %ld\n", okays, during);
            {   /* The counter sees allocations. */
                void* p = malloc(10);
                CHECK(g_allocations > before);
                free(p);
            }
        }
#endif
        free_outputs(&o);
        free(bad_model_mem); free(copy_mem); free(bind_mem); free(bind_mem2); free(zero_bind); free(ws);
        free(z_l); free(z_g);
    }

    free(model_mem);
    free(blob_mem);
    printf("%d checks, %d failed\n", g_checks, g_failures);
    return g_failures == 0 ? 0 : 1;
}
