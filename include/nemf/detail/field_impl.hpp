// nemf: implementation of field.hpp (the decoder). Not a public header: include "nemf/field.hpp".
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>

#include "nemf/blob.hpp"
#include "nemf/error.hpp"
#include "nemf/field.hpp"
#include "nemf/kernels.hpp"
#include "nemf/layers.hpp"
#include "nemf/memory.hpp"
#include "nemf/rotations.hpp"
#include "nemf/skeleton.hpp"

namespace nemf {
namespace detail {
// Frames one pass of the batched network evaluation handles at most: the activations of a pass
// (about 0.5 MB at hidden 1024) stay in L2 while each block of weight rows streams past them.
constexpr std::size_t batch_pass_frames = 128;
// Passes of 2 up to this many frames (float32 activations; 16 with SIMD kernels, 6 with the scalar
// ones) run frame-major through the row-major kernels (gemm_accumulate: each block of weight rows read
// once for a block of frames, each frame's sums in the order of a one-frame pass): they give
// decode_frame's bits and do not pay for the 16 lanes of a feature-major pass. Larger passes run
// feature-major. Chosen by measurement (kernels::row_major_batch_frames, docs/speed.md).
constexpr std::size_t small_pass_frames = kernels::row_major_batch_frames;

// Float offsets of the workspace parts (after aligning the base to 64 bytes). A workspace holds
// `capacity` frames per pass: 1, or a multiple of kernels::lane_multiple up to batch_pass_frames.
//   post:      single-frame scratch of the post-processing (joint matrices, FK);
//   act:       two activation buffers [h | PE(t)] — frame-major rows (`act` floats each) for a pass of
//              up to small_pass_frames frames, else feature-major (frames in the lanes, `lanes` =
//              capacity floats per feature row);
//   heads_t:   feature-major local and global head rows (feature-major passes);
//   quant:     feature-major passes: the 8-bit quad rows of h and PE and their per-frame scales
//              (activation_arithmetic::dynamic_int8);
//   heads:     frame-major local and global head rows of the pass (what post-processing reads).
struct workspace_layout {
    std::size_t joint_g, joint_l, fk_g, pos, post_total;
    std::size_t in_rows, act, local, global;
    const architecture* arch;
    explicit workspace_layout(const architecture& a) noexcept : arch(&a) {
        const std::size_t j9 = round_floats(9 * std::size_t{a.num_joints});
        joint_g = 0;
        joint_l = joint_g + j9;
        fk_g = joint_l + j9;
        pos = fk_g + j9;
        post_total = pos + round_floats(3 * std::size_t{a.num_joints});
        in_rows = std::size_t{a.hidden} + a.pe_width();
        act = round_floats(in_rows);
        local = round_floats(a.local_out);
        global = round_floats(a.global_out);
    }
    std::size_t act_floats(std::size_t capacity) const noexcept {
        const std::size_t rows = capacity < small_pass_frames ? capacity : small_pass_frames;
        const std::size_t frame_major = 2 * act * rows;
        if (capacity == 1) return frame_major;
        return 2 * in_rows * capacity > frame_major ? 2 * in_rows * capacity : frame_major;
    }
    std::size_t heads_t_floats(std::size_t capacity) const noexcept {
        return capacity == 1 ? 0 : (std::size_t{arch->local_out} + arch->global_out) * capacity;
    }
    std::size_t h_quads() const noexcept { return (std::size_t{arch->hidden} + 3) / 4; }
    std::size_t pe_quads() const noexcept { return (std::size_t{arch->pe_width()} + 3) / 4; }
    std::size_t quant_floats(std::size_t capacity) const noexcept {  // uint32 quads and float scales
        return capacity == 1 ? 0 : (h_quads() + pe_quads() + 2) * capacity;
    }
    std::size_t act_a() const noexcept { return post_total; }
    std::size_t heads_t(std::size_t capacity) const noexcept { return post_total + act_floats(capacity); }
    std::size_t quant(std::size_t capacity) const noexcept { return heads_t(capacity) + heads_t_floats(capacity); }
    std::size_t local_rows(std::size_t capacity) const noexcept { return quant(capacity) + quant_floats(capacity); }
    std::size_t global_rows(std::size_t capacity) const noexcept { return local_rows(capacity) + capacity * local; }
    std::size_t total(std::size_t capacity) const noexcept { return global_rows(capacity) + capacity * global; }
};

inline float* align_workspace(void* workspace, std::size_t bytes, std::size_t floats_needed) noexcept {
    if (workspace == nullptr) return nullptr;
    const std::size_t pad = align_padding(workspace);
    if (bytes < pad || (bytes - pad) / sizeof(float) < floats_needed) return nullptr;
    return static_cast<float*>(align_up(workspace));
}

// Frames per pass of a request for `frames` (1, or a multiple of lane_multiple, at most 128).
constexpr std::size_t pass_capacity(std::size_t frames) noexcept {
    return frames <= 1 ? 1
                       : (frames >= batch_pass_frames ? batch_pass_frames : round_up(frames, kernels::lane_multiple));
}

// Frames per pass a workspace of `bytes` holds (0 if not even one).
inline std::size_t workspace_capacity(const workspace_layout& lay, const void* workspace, std::size_t bytes) noexcept {
    if (workspace == nullptr) return 0;
    const std::size_t pad = align_padding(workspace);
    if (bytes < pad) return 0;
    const std::size_t floats = (bytes - pad) / sizeof(float);
    for (std::size_t c = batch_pass_frames; c >= kernels::lane_multiple; c -= kernels::lane_multiple)
        if (lay.total(c) <= floats) return c;
    return lay.total(1) <= floats ? 1 : 0;
}
// Checks shared by the batched head evaluations; returns the model (or null with the status set).
inline const model* check_bindings(const latent_binding* bindings, std::size_t binding_step, std::size_t count,
                                   status& s) noexcept {
    s = status::ok;
    if (bindings == nullptr) {
        s = status::null_argument;
        return nullptr;
    }
    if (binding_step != 0 && count == 0) return nullptr;  // nothing to decode, nothing to read (s = ok)
    const model* m = bindings[0].bound_model();
    if (m == nullptr || !m->valid()) {
        s = status::binding_mismatch;
        return nullptr;
    }
    for (std::size_t i = 1; binding_step != 0 && i < count; ++i)
        if (bindings[i * binding_step].bound_model() != m) {
            s = status::binding_mismatch;
            return nullptr;
        }
    return m;
}

// One pass of one frame, frame-major (dot-product kernels: the weight-streaming, memory-bound case).
inline status heads_pass_one(const model& m, const latent_binding& b, float t, float* ws, float* local, float* global) noexcept {
    const architecture& a = m.arch();
    const workspace_layout lay(a);
    const std::uint32_t H = a.hidden, pe_w = a.pe_width();
    float* cur = ws + lay.act_a();
    float* nxt = cur + lay.act;
    layers::positional_encoding(t, a.pe_bandwidth, cur + H);
    for (std::uint32_t k = 0; k < pe_w; ++k) nxt[H + k] = cur[H + k];
    const std::uint32_t last = (global != nullptr) ? a.num_layers - 1 : a.local_head_layer;
    for (std::uint32_t i = 0; i <= last; ++i) {
        const layer_info& l = a.layers[i];
        const float* c = b.layer_constants(i);
        for (std::uint32_t o = 0; o < H; ++o) nxt[o] = c[o];
        if (l.col_h != layer_info::no_column && l.col_pe != layer_info::no_column && l.col_pe == l.col_h + H) {
            // [h | PE] are adjacent columns, as they are adjacent in the activation row: one pass.
            kernels::gemv_accumulate(l.columns(l.col_h, H + pe_w), cur, nxt);
        } else {
            if (l.col_h != layer_info::no_column) kernels::gemv_accumulate(l.columns(l.col_h, H), cur, nxt);
            if (l.col_pe != layer_info::no_column) kernels::gemv_accumulate(l.columns(l.col_pe, pe_w), cur + H, nxt);
        }
        if (l.layer_norm || l.relu)
            kernels::bias_layer_norm_relu(nxt, H, nullptr, l.layer_norm ? l.ln_weight : nullptr, l.ln_bias,
                                          a.layer_norm_eps, l.relu);
        if (i == a.local_head_layer && local != nullptr) {
            for (std::uint32_t o = 0; o < a.local_out; ++o) local[o] = m.local_head_bias()[o];
            kernels::gemv_accumulate(m.local_head_weights(), nxt, local);
            if (!layers::all_finite(local, a.local_out)) return status::non_finite_output;
        }
        float* tmp = cur;
        cur = nxt;
        nxt = tmp;
    }
    if (global != nullptr) {
        for (std::uint32_t o = 0; o < a.global_out; ++o) global[o] = m.global_head_bias()[o];
        kernels::gemv_accumulate(m.global_head_weights(), cur, global);
        if (!layers::all_finite(global, a.global_out)) return status::non_finite_output;
    }
    return status::ok;
}

// One pass of 2..small_pass_frames frames, frame-major: the arithmetic of heads_pass_one for every
// frame (gemm_accumulate is gemv_accumulate frame by frame, bias_layer_norm_relu per frame), so each
// frame's heads have the bits of a one-frame pass, while each block of weight rows is read once for
// a block of frames. Frame f uses bindings[f * binding_step] and t[f]; heads as heads_pass_many.
inline status heads_pass_rows(const model& m, const latent_binding* bindings, std::size_t binding_step, const float* t,
                              std::size_t n, float* ws, float* local, std::size_t local_ld, float* global,
                              std::size_t global_ld) noexcept {
    NEMF_ASSERT(n <= small_pass_frames);
    const architecture& a = m.arch();
    const workspace_layout lay(a);
    const std::size_t ld = lay.act;  // floats per frame row
    const std::uint32_t H = a.hidden, pe_w = a.pe_width();
    float* cur = ws + lay.act_a();
    float* nxt = cur + n * ld;
    for (std::size_t f = 0; f < n; ++f) {
        layers::positional_encoding(t[f], a.pe_bandwidth, cur + f * ld + H);
        for (std::uint32_t k = 0; k < pe_w; ++k) nxt[f * ld + H + k] = cur[f * ld + H + k];
    }
    const std::uint32_t last = (global != nullptr) ? a.num_layers - 1 : a.local_head_layer;
    for (std::uint32_t i = 0; i <= last; ++i) {
        const layer_info& l = a.layers[i];
        for (std::size_t f = 0; f < n; ++f) {
            const float* c = bindings[f * binding_step].layer_constants(i);
            float* row = nxt + f * ld;
            for (std::uint32_t o = 0; o < H; ++o) row[o] = c[o];
        }
        if (l.col_h != layer_info::no_column && l.col_pe != layer_info::no_column && l.col_pe == l.col_h + H) {
            kernels::gemm_accumulate(l.columns(l.col_h, H + pe_w), cur, ld, n, nxt, ld);
        } else {
            if (l.col_h != layer_info::no_column) kernels::gemm_accumulate(l.columns(l.col_h, H), cur, ld, n, nxt, ld);
            if (l.col_pe != layer_info::no_column)
                kernels::gemm_accumulate(l.columns(l.col_pe, pe_w), cur + H, ld, n, nxt, ld);
        }
        if (l.layer_norm || l.relu)
            for (std::size_t f = 0; f < n; ++f)
                kernels::bias_layer_norm_relu(nxt + f * ld, H, nullptr, l.layer_norm ? l.ln_weight : nullptr, l.ln_bias,
                                              a.layer_norm_eps, l.relu);
        if (i == a.local_head_layer && local != nullptr) {
            for (std::size_t f = 0; f < n; ++f)
                for (std::uint32_t o = 0; o < a.local_out; ++o) local[f * local_ld + o] = m.local_head_bias()[o];
            kernels::gemm_accumulate(m.local_head_weights(), nxt, ld, n, local, local_ld);
            for (std::size_t f = 0; f < n; ++f)
                if (!layers::all_finite(local + f * local_ld, a.local_out)) return status::non_finite_output;
        }
        float* tmp = cur;
        cur = nxt;
        nxt = tmp;
    }
    if (global != nullptr) {
        for (std::size_t f = 0; f < n; ++f)
            for (std::uint32_t o = 0; o < a.global_out; ++o) global[f * global_ld + o] = m.global_head_bias()[o];
        kernels::gemm_accumulate(m.global_head_weights(), cur, ld, n, global, global_ld);
        for (std::size_t f = 0; f < n; ++f)
            if (!layers::all_finite(global + f * global_ld, a.global_out)) return status::non_finite_output;
    }
    return status::ok;
}

// Copies feature-major head rows (rows x lanes) out to frame-major rows of the first n frames.
inline bool heads_out(const float* ht, std::size_t lanes, std::uint32_t rows, std::size_t n, float* out,
                      std::size_t out_ld) noexcept {
    for (std::size_t f = 0; f < n; ++f) {
        float* o = out + f * out_ld;
        for (std::uint32_t r = 0; r < rows; ++r) o[r] = ht[r * lanes + f];
        if (!layers::all_finite(o, rows)) return false;
    }
    return true;
}

// One pass of small_pass_frames + 1..capacity frames (any count from 2 with Q8), feature-major: frames
// in the vector lanes (capacity lanes, the padding lanes evaluated at t = 0 with the first frame's
// binding and ignored). Frame f uses bindings[f * binding_step] and t[f]; heads go to
// local[f * local_ld] and global[f * global_ld] (either may be null; with global null the global
// blocks are skipped).
// With Q8 (activation_arithmetic::dynamic_int8) the int8 matrices multiply 8-bit quantized inputs; a
// template parameter, so that callers of the float calls only (firmware) carry no 8-bit code.
template <bool Q8>
inline status heads_pass_many(const model& m, const latent_binding* bindings, std::size_t binding_step, const float* t,
                              std::size_t n, float* ws, std::size_t capacity, float* local, std::size_t local_ld,
                              float* global, std::size_t global_ld) noexcept {
    constexpr bool q8 = Q8;
    const architecture& a = m.arch();
    const workspace_layout lay(a);
    const std::size_t L = capacity;                                        // floats per feature row
    const std::size_t lanes = round_up(n, kernels::lane_multiple);
    const std::uint32_t H = a.hidden, pe_w = a.pe_width();
    float* cur = ws + lay.act_a();
    float* nxt = cur + lay.in_rows * L;
    float* local_t = ws + lay.heads_t(capacity);
    float* global_t = local_t + std::size_t{a.local_out} * L;
    float pe[2 * blob_layout::max_pe_bandwidth + 1];  // model::create bounds pe_bandwidth
    for (std::size_t f = 0; f < lanes; ++f) {
        layers::positional_encoding(f < n ? t[f] : 0.0f, a.pe_bandwidth, pe);
        for (std::uint32_t k = 0; k < pe_w; ++k) cur[(H + k) * L + f] = nxt[(H + k) * L + f] = pe[k];
    }
    // dynamic_int8: h and PE as 8-bit quad rows with one scale per frame; PE is quantized once.
    auto* h_q = reinterpret_cast<std::uint32_t*>(ws + lay.quant(capacity));
    std::uint32_t* pe_q = h_q + lay.h_quads() * L;
    float* h_scale = reinterpret_cast<float*>(pe_q + lay.pe_quads() * L);
    float* pe_scale = h_scale + L;
    bool h_signed = false;
    if constexpr (q8) kernels::quantize_u8_t(cur + H * L, L, pe_w, lanes, true, pe_q, L, pe_scale);
    // y += W x for the h or PE part of a block's input (or a head's h).
    const auto product = [&](const weight_view& w, const float* x, const std::uint32_t* xq, const float* xs, bool is_signed,
                             float* y) {
        if constexpr (q8) {
            if (w.type == dtype::i8) {
                kernels::gemm_t_accumulate_u8(w, xq, L, xs, is_signed, lanes, y, L);
                return;
            }
        } else {
            (void)xq, (void)xs, (void)is_signed;
        }
        kernels::gemm_t_accumulate(w, x, L, lanes, y, L);
    };
    const std::uint32_t last = (global != nullptr) ? a.num_layers - 1 : a.local_head_layer;
    for (std::uint32_t i = 0; i <= last; ++i) {
        const layer_info& l = a.layers[i];
        if (binding_step == 0) {
            const float* c = bindings[0].layer_constants(i);
            for (std::uint32_t o = 0; o < H; ++o) {
                float* row = nxt + o * L;
                const float v = c[o];
                for (std::size_t f = 0; f < lanes; ++f) row[f] = v;
            }
        } else {
            // A transpose of the frames' constants, 16 features at a time (one cache line of each).
            for (std::uint32_t o0 = 0; o0 < H; o0 += 16) {
                const std::uint32_t o1 = H - o0 < 16 ? H : o0 + 16;
                for (std::size_t f = 0; f < lanes; ++f) {
                    const float* c = bindings[f < n ? f * binding_step : 0].layer_constants(i);
                    for (std::uint32_t o = o0; o < o1; ++o) nxt[o * L + f] = c[o];
                }
            }
        }
        if (!q8 && l.col_h != layer_info::no_column && l.col_pe != layer_info::no_column && l.col_pe == l.col_h + H) {
            kernels::gemm_t_accumulate(l.columns(l.col_h, H + pe_w), cur, L, lanes, nxt, L);
        } else {
            if (l.col_h != layer_info::no_column) product(l.columns(l.col_h, H), cur, h_q, h_scale, h_signed, nxt);
            if (l.col_pe != layer_info::no_column)
                product(l.columns(l.col_pe, pe_w), cur + H * L, pe_q, pe_scale, true, nxt);
        }
        if (l.layer_norm || l.relu)
            kernels::layer_norm_relu_t(nxt, L, H, lanes, l.layer_norm ? l.ln_weight : nullptr, l.ln_bias,
                                       a.layer_norm_eps, l.relu);
        if constexpr (q8) {  // the next block's (and the head's) h; inputs without a ReLU before them are signed
            h_signed = !l.relu;
            kernels::quantize_u8_t(nxt, L, H, lanes, h_signed, h_q, L, h_scale);
        }
        if (i == a.local_head_layer && local != nullptr) {
            for (std::uint32_t o = 0; o < a.local_out; ++o)
                for (std::size_t f = 0; f < lanes; ++f) local_t[o * L + f] = m.local_head_bias()[o];
            product(m.local_head_weights(), nxt, h_q, h_scale, h_signed, local_t);
            if (!heads_out(local_t, L, a.local_out, n, local, local_ld)) return status::non_finite_output;
        }
        float* tmp = cur;
        cur = nxt;
        nxt = tmp;
    }
    if (global != nullptr) {
        for (std::uint32_t o = 0; o < a.global_out; ++o)
            for (std::size_t f = 0; f < lanes; ++f) global_t[o * L + f] = m.global_head_bias()[o];
        product(m.global_head_weights(), cur, h_q, h_scale, h_signed, global_t);
        if (!heads_out(global_t, L, a.global_out, n, global, global_ld)) return status::non_finite_output;
    }
    return status::ok;
}

template <bool Q8>
inline status heads_pass(const model& m, const latent_binding* bindings, std::size_t binding_step, const float* t,
                         std::size_t n, float* ws, std::size_t capacity, float* local, std::size_t local_ld,
                         float* global, std::size_t global_ld) noexcept {
    if (n == 1 && !Q8) return heads_pass_one(m, bindings[0], t[0], ws, local, global);
    if (n <= small_pass_frames && !Q8)
        return heads_pass_rows(m, bindings, binding_step, t, n, ws, local, local_ld, global, global_ld);
    return heads_pass_many<Q8>(m, bindings, binding_step, t, n, ws, capacity, local, local_ld, global, global_ld);
}

// The pass capacity of a workspace (0: too small or null); dynamic_int8 passes are whole vector lanes.
template <bool Q8>
inline std::size_t usable_capacity(const workspace_layout& lay, const void* workspace, std::size_t bytes) noexcept {
    const std::size_t cap = workspace_capacity(lay, workspace, bytes);
    return Q8 && cap < kernels::lane_multiple ? 0 : cap;
}
inline bool valid_options(const decode_options& opt) noexcept {
    return opt.activations == activation_arithmetic::float32 || opt.activations == activation_arithmetic::dynamic_int8;
}

// Which head rows a job's outputs need.
struct needed_heads {
    bool local = false, global = false, joints = false, skeleton = false;
    const segment_info* root = nullptr;       // the root_orientation_6d segment when the root is asked for
    const segment_info* rotations = nullptr;  // the joint_rotations_6d segment when joints are asked for
};
inline needed_heads heads_for(const architecture& a, const frame_outputs& out) noexcept {
    needed_heads h;
    h.skeleton = out.local_rotations || out.local_quaternions || out.positions;
    h.joints = h.skeleton || out.joint_rotations;
    if (out.root_orientation) h.root = a.find_segment(channel_meaning::root_orientation_6d);
    if (h.joints) h.rotations = a.find_segment(channel_meaning::joint_rotations_6d);
    const bool root_global = h.root != nullptr && h.root->head == head_id::global;
    h.local = out.local_head || h.joints || (h.root != nullptr && !root_global);
    h.global = out.global_head || root_global;
    return h;
}

// Post-processing of one frame from its head rows (the authors' Architecture.decode): writes
// entry `f` of the outputs.
inline status post_process(const model& m, const float* local, const float* global, const needed_heads& h, float* ws,
                           const workspace_layout& lay, const frame_outputs& out, std::size_t f) noexcept {
    const architecture& a = m.arch();
    const std::uint32_t joints = a.num_joints;
    if (out.local_head)
        for (std::uint32_t i = 0; i < a.local_out; ++i) out.local_head[f * a.local_out + i] = local[i];
    if (out.global_head)
        for (std::uint32_t i = 0; i < a.global_out; ++i) out.global_head[f * a.global_out + i] = global[i];
    if (out.root_orientation) {
        const float* head = h.root->head == head_id::global ? global : local;
        float r[9];
        rot::matrix_from_6d(head + h.root->first, r);
        if (!layers::all_finite(r, 9)) return status::non_finite_output;
        out.root_orientation[f] = rot::to_glm(r);
    }
    if (!h.joints) return status::ok;
    const segment_info* rot_seg = h.rotations;
    NEMF_ASSERT(rot_seg != nullptr);  // model::create guarantees exactly one
    float* g = ws + lay.joint_g;
    for (std::uint32_t j = 0; j < joints; ++j) rot::matrix_from_6d(local + rot_seg->first + 6 * j, g + 9 * j);
    if (a.root_transform) rot::set_identity(g);
    for (std::uint32_t k = 0; k < a.num_joint_copies; ++k)
        rot::copy(g + 9 * a.joint_copies[k].src, g + 9 * a.joint_copies[k].dst);
    // Finite but overflowing head values (a corrupt or hostile model) would give NaN here.
    if (!layers::all_finite(g, 9 * joints)) return status::non_finite_output;
    const std::size_t fj = f * joints;
    if (out.joint_rotations)
        for (std::uint32_t j = 0; j < joints; ++j) out.joint_rotations[fj + j] = rot::to_glm(g + 9 * j);
    if (!h.skeleton) return status::ok;

    const skeleton_view& sk = m.skeleton();
    float* l = ws + lay.joint_l;
    fk::global_to_local(sk.parents, joints, g, l);
    for (std::uint32_t j = 0; j < joints; ++j) {
        if (out.local_rotations) out.local_rotations[fj + j] = rot::to_glm(l + 9 * j);
        if (out.local_quaternions) out.local_quaternions[fj + j] = matrix_to_quat(rot::to_glm(l + 9 * j));
    }
    if (out.positions) {
        float* p = ws + lay.pos;
        fk::forward_kinematics(sk.parents, sk.offsets, joints, l, ws + lay.fk_g, p);
        if (!layers::all_finite(p, 3 * joints)) return status::non_finite_output;
        for (std::uint32_t j = 0; j < joints; ++j) out.positions[fj + j] = glm::vec3(p[3 * j], p[3 * j + 1], p[3 * j + 2]);
    }
    return status::ok;
}

// What validation found out about a job, for the decode that follows: the bindings' model (null when
// there is nothing to decode), the frames per pass and the head rows the outputs need.
struct checked_job {
    const model* m = nullptr;
    std::size_t capacity = 0;
    needed_heads heads;
};

// decode_job::validate; on success `checked` describes the job (when not null).
inline status validate_job(const decode_job& job, checked_job* checked) noexcept {
    const bool characters = job.binding_count != 1;
    if (characters && job.binding_count != job.count) return status::bad_argument;
    status s;
    const model* m = check_bindings(job.bindings, characters ? 1 : 0, job.count, s);
    if (m == nullptr) return s;  // ok: no frames and nothing to read (checked->m stays null)
    if (!valid_options(job.options)) return status::bad_argument;
    const bool q8 = job.options.activations == activation_arithmetic::dynamic_int8;
    const architecture& a = m->arch();
    const workspace_layout lay(a);
    const std::size_t cap = q8 ? usable_capacity<true>(lay, job.workspace, job.workspace_bytes)
                               : usable_capacity<false>(lay, job.workspace, job.workspace_bytes);
    if (cap == 0) return job.workspace == nullptr ? status::null_argument : status::buffer_too_small;
    const frame_outputs& out = job.outputs;
    const needed_heads h = heads_for(a, out);
    if (h.skeleton && !m->has_skeleton()) return status::bad_argument;
    if (out.root_orientation && h.root == nullptr) return status::bad_argument;
    if (out.global_head && !a.has_global_head()) return status::bad_argument;
    if (job.count != 0 && job.t == nullptr) return status::null_argument;
    for (std::size_t f = 0; f < job.count; ++f)
        if (!std::isfinite(job.t[f])) return status::non_finite_input;
    if (checked) *checked = checked_job{m, cap, h};
    return status::ok;
}

// The decode after validation. One: a one-frame job, which then never instantiates the batched pass.
template <bool Q8, bool One>
inline status run_job(const decode_job& job, const checked_job& c) noexcept {
    const model& m = *c.m;
    const std::size_t cap = c.capacity;
    const needed_heads& h = c.heads;
    const workspace_layout lay(m.arch());
    const frame_outputs& out = job.outputs;
    if (job.count == 0 || (!h.local && !h.global)) return status::ok;
    const std::size_t step = job.binding_count != 1 ? 1 : 0;
    float* ws = align_workspace(job.workspace, job.workspace_bytes, lay.total(cap));
    float* local = h.local ? ws + lay.local_rows(cap) : nullptr;
    float* global = h.global ? ws + lay.global_rows(cap) : nullptr;
    for (std::size_t first = 0; first < job.count; first += cap) {
        const std::size_t n = job.count - first < cap ? job.count - first : cap;
        status s;
        if constexpr (One)
            s = heads_pass_one(m, job.bindings[0], job.t[0], ws, local, global);
        else
            s = heads_pass<Q8>(m, job.bindings + first * step, step, job.t + first, n, ws, cap, local, lay.local, global,
                               lay.global);
        if (s != status::ok) return s;
        for (std::size_t f = 0; f < n; ++f) {
            s = post_process(m, local ? local + f * lay.local : nullptr, global ? global + f * lay.global : nullptr, h, ws,
                             lay, out, first + f);
            if (s != status::ok) return s;
        }
    }
    return status::ok;
}
}  // namespace detail

inline float frame_to_t(const model& m, double frame) noexcept {
    return static_cast<float>(frame / static_cast<double>(m.arch().clip_length) * 2.0 - 1.0);
}
inline float seconds_to_t(const model& m, double seconds) noexcept {
    return frame_to_t(m, seconds * static_cast<double>(m.arch().fps));
}

inline std::size_t binding_size_bytes(const model& m) noexcept {
    if (!m.valid()) return 0;
    return std::size_t{m.arch().num_layers} * m.arch().hidden * sizeof(float);
}

inline result bind(const model& m, const float* z_l, std::size_t z_l_count, const float* z_g, std::size_t z_g_count,
                   void* memory, std::size_t memory_bytes, latent_binding& out) noexcept {
    using detail::fail;
    result r;
    out = latent_binding{};
    if (!m.valid()) return fail(r, status::invalid_model).text("model was not created successfully"), r;
    const architecture& a = m.arch();
    if (!detail::check_latent_arguments(a, z_l, z_l_count, z_g, z_g_count, r)) return r;
    if (!layers::all_finite(z_l, a.z_l_size) || !layers::all_finite(z_g, a.z_g_size))
        return fail(r, status::non_finite_input).text("latent contains NaN or infinity"), r;
    if (!detail::check_binding_memory(memory, memory_bytes, binding_size_bytes(m), r)) return r;
    float* c = static_cast<float*>(memory);
    for (std::uint32_t i = 0; i < a.num_layers; ++i) {
        const layer_info& l = a.layers[i];
        float* ci = c + std::size_t{i} * a.hidden;
        for (std::uint32_t o = 0; o < a.hidden; ++o) ci[o] = l.bias[o];
        if (l.col_z_l != layer_info::no_column)
            kernels::gemv_accumulate(l.columns(l.col_z_l, a.z_l_size), z_l, ci);
        if (l.col_z_g != layer_info::no_column)
            kernels::gemv_accumulate(l.columns(l.col_z_g, a.z_g_size), z_g, ci);
    }
    out.model_ = &m;
    out.constants_ = c;
    return r;
}

inline frame_outputs frame_outputs_at(const frame_outputs& out, const architecture& a, std::size_t first) noexcept {
    frame_outputs r;
    const std::size_t j = first * a.num_joints;
    r.local_head = out.local_head ? out.local_head + first * a.local_out : nullptr;
    r.global_head = out.global_head ? out.global_head + first * a.global_out : nullptr;
    r.joint_rotations = out.joint_rotations ? out.joint_rotations + j : nullptr;
    r.local_rotations = out.local_rotations ? out.local_rotations + j : nullptr;
    r.local_quaternions = out.local_quaternions ? out.local_quaternions + j : nullptr;
    r.positions = out.positions ? out.positions + j : nullptr;
    r.root_orientation = out.root_orientation ? out.root_orientation + first : nullptr;
    return r;
}

inline std::size_t workspace_size_bytes(const model& m) noexcept {
    if (!m.valid()) return 0;
    return detail::workspace_layout(m.arch()).total(1) * sizeof(float) + cache_line_bytes;
}
inline std::size_t batch_workspace_size_bytes(const model& m, std::size_t frames) noexcept {
    if (!m.valid()) return 0;
    return detail::workspace_layout(m.arch()).total(detail::pass_capacity(frames)) * sizeof(float) + cache_line_bytes;
}

inline status decode_job::validate() const noexcept { return detail::validate_job(*this, nullptr); }

inline status decode_job::run() const noexcept {
    detail::checked_job c;
    const status s = detail::validate_job(*this, &c);
    if (s != status::ok || c.m == nullptr) return s;
    if (options.activations == activation_arithmetic::dynamic_int8) return detail::run_job<true, false>(*this, c);
    return detail::run_job<false, false>(*this, c);
}

inline decode_job decode_job::frames(std::size_t first, std::size_t n) const noexcept {
    decode_job j = *this;
    const model* m = bindings != nullptr ? bindings[0].bound_model() : nullptr;
    if (m == nullptr || !m->valid() || first > count || n > count - first) {
        j.count = 0;  // nothing to decode (validate() still checks the rest)
        return j;
    }
    if (binding_count != 1) {
        j.bindings = bindings + first;
        j.binding_count = n;
    }
    j.t = t + first;
    j.count = n;
    j.outputs = frame_outputs_at(outputs, m->arch(), first);
    return j;
}

inline status decode_frame(const latent_binding& binding, float t, void* workspace, std::size_t workspace_bytes,
                           const frame_outputs& outputs) noexcept {
    decode_job job;
    job.bindings = &binding;
    job.t = &t;
    job.count = 1;
    job.workspace = workspace;
    job.workspace_bytes = workspace_bytes;
    job.outputs = outputs;
    detail::checked_job c;
    const status s = detail::validate_job(job, &c);
    if (s != status::ok || c.m == nullptr) return s;
    return detail::run_job<false, true>(job, c);
}

}  // namespace nemf
