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
//   3. decode_frames / decode_heads_batch evaluate many t of one clip in one call, and
//      decode_frames_characters / decode_heads_characters many characters (bindings) at once; each
//      weight row is then read once per pass of up to 128 frames instead of once per frame.
// A model is shared read-only by all threads; each thread owns its workspace. A binding is
// read-only during decode, so threads may share one binding too. The library starts no threads:
// split a batch into frame ranges and give each of your threads one range and one workspace.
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

// How the batched calls multiply activations by int8 weight matrices (decode_options).
enum class activation_arithmetic : std::uint8_t {
    // Float activations (int8 weights are converted to float in registers). The batched results are
    // bit-identical to the single-frame calls.
    float32 = 0,
    // Dynamic quantization, as "int8" means in ONNX Runtime's and TFLite's integer kernels: every
    // block's inputs are quantized per frame to 8 bits (kernels::quantize_u8_t: h after a ReLU as
    // [0, max] -> 0..255, PE and other signed inputs as [-max|x|, max|x|] -> 1..255 around 128) and
    // multiplied by the int8 rows exactly in int32 (AVX-512 VNNI vpdpbusd where available), then
    // scaled to float; bias, LayerNorm and ReLU stay float. About twice as fast batched as float32
    // on AVX-512 VNNI, with a larger error (README: precision); weights of other types are multiplied
    // in float as in float32. Frames stay independent (a frame's result does not depend on the other
    // frames of the batch), so splitting a batch over threads gives the same bits. Needs a workspace
    // of at least batch_workspace_size_bytes(m, 16) (passes of whole vector lanes), even for one frame.
    dynamic_int8 = 1,
};

// Options of the batched decode calls; the default is what the calls without options do.
struct decode_options {
    activation_arithmetic activations = activation_arithmetic::float32;
};

namespace detail {
constexpr std::size_t round_floats(std::size_t n) noexcept { return (n + 15) / 16 * 16; }  // 64-byte steps

// Frames one pass of the batched network evaluation handles at most: the activations of a pass
// (about 0.5 MB at hidden 1024) stay in L2 while each block of weight rows streams past them.
constexpr std::size_t batch_pass_frames = 128;

// Float offsets of the workspace parts (after aligning the base to 64 bytes). A workspace holds
// `capacity` frames per pass: 1, or a multiple of kernels::lane_multiple up to batch_pass_frames.
//   post:      single-frame scratch of the post-processing (joint matrices, FK);
//   act:       two activation buffers [h | PE(t)] — frame-major rows for a pass of one frame, else
//              feature-major (frames in the lanes, `lanes` = capacity floats per feature row);
//   heads_t:   feature-major local and global head rows (passes of more than one frame);
//   quant:     passes of more than one frame: the 8-bit quad rows of h and PE and their per-frame
//              scales (activation_arithmetic::dynamic_int8);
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
        return capacity == 1 ? 2 * act : 2 * in_rows * capacity;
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
    const auto addr = reinterpret_cast<std::uintptr_t>(workspace);
    const std::size_t pad = (64 - addr % 64) % 64;
    if (bytes < pad || (bytes - pad) / sizeof(float) < floats_needed) return nullptr;
    return reinterpret_cast<float*>(static_cast<unsigned char*>(workspace) + pad);
}

// Frames per pass of a request for `frames` (1, or a multiple of lane_multiple, at most 128).
constexpr std::size_t pass_capacity(std::size_t frames) noexcept {
    return frames <= 1 ? 1
                       : (frames >= batch_pass_frames
                              ? batch_pass_frames
                              : (frames + kernels::lane_multiple - 1) / kernels::lane_multiple * kernels::lane_multiple);
}

// Frames per pass a workspace of `bytes` holds (0 if not even one).
inline std::size_t workspace_capacity(const workspace_layout& lay, const void* workspace, std::size_t bytes) noexcept {
    if (workspace == nullptr) return 0;
    const auto addr = reinterpret_cast<std::uintptr_t>(workspace);
    const std::size_t pad = (64 - addr % 64) % 64;
    if (bytes < pad) return 0;
    const std::size_t floats = (bytes - pad) / sizeof(float);
    for (std::size_t c = batch_pass_frames; c >= kernels::lane_multiple; c -= kernels::lane_multiple)
        if (lay.total(c) <= floats) return c;
    return lay.total(1) <= floats ? 1 : 0;
}
}  // namespace detail

// Bytes of workspace one decode_frame / decode_heads call needs (any alignment; 64 bytes of slack
// included). The same as batch_workspace_size_bytes(m, 1).
inline std::size_t workspace_size_bytes(const model& m) noexcept {
    if (!m.valid()) return 0;
    return detail::workspace_layout(m.arch()).total(1) * sizeof(float) + 64;
}

// Bytes of workspace with which the batched calls evaluate `frames` frames per pass (rounded up to a
// multiple of 16, at most 128). Any workspace of at least workspace_size_bytes(m) works for any
// number of frames: the calls go through the frames in passes of as many as the workspace holds.
// Batching is what makes the batched calls fast: each weight row is read once per pass, not once
// per frame. 0 if the model is invalid.
inline std::size_t batch_workspace_size_bytes(const model& m, std::size_t frames) noexcept {
    if (!m.valid()) return 0;
    return detail::workspace_layout(m.arch()).total(detail::pass_capacity(frames)) * sizeof(float) + 64;
}

namespace detail {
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

// One pass of 2..capacity frames, feature-major: frames in the vector lanes (capacity lanes, the
// padding lanes evaluated at t = 0 with the first frame's binding and ignored). Frame f uses
// bindings[f * binding_step] and t[f]; heads go to local[f * local_ld] and global[f * global_ld]
// (either may be null; with global null the global blocks are skipped).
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
    const std::size_t lanes = (n + kernels::lane_multiple - 1) / kernels::lane_multiple * kernels::lane_multiple;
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

// One: the single-frame calls (count 1), which then never instantiate the batched pass (code size on
// microcontrollers).
template <bool Q8 = false, bool One = false>
inline status heads_many(const latent_binding* bindings, std::size_t binding_step, const float* t, std::size_t count,
                         void* workspace, std::size_t workspace_bytes, float* local, float* global) noexcept {
    status s;
    const model* m = check_bindings(bindings, binding_step, count, s);
    if (m == nullptr) return s;
    const architecture& a = m->arch();
    const workspace_layout lay(a);
    const std::size_t cap = usable_capacity<Q8>(lay, workspace, workspace_bytes);
    if (cap == 0) return workspace == nullptr ? status::null_argument : status::buffer_too_small;
    if (count == 0) return status::ok;
    if (t == nullptr) return status::null_argument;
    for (std::size_t f = 0; f < count; ++f)
        if (!std::isfinite(t[f])) return status::non_finite_input;
    if (global != nullptr && !a.has_global_head()) return status::bad_argument;
    float* ws = align_workspace(workspace, workspace_bytes, lay.total(cap));
    for (std::size_t first = 0; first < count; first += cap) {
        const std::size_t n = count - first < cap ? count - first : cap;
        if constexpr (One)
            s = heads_pass_one(*m, bindings[0], t[0], ws, local, global);
        else
            s = heads_pass<Q8>(*m, bindings + first * binding_step, binding_step, t + first, n, ws, cap,
                               local ? local + first * a.local_out : nullptr, a.local_out,
                               global ? global + first * a.global_out : nullptr, a.global_out);
        if (s != status::ok) return s;
    }
    return status::ok;
}
// The options overloads: checks, then the float or the 8-bit instantiation.
inline status heads_many_with(const latent_binding* bindings, std::size_t binding_step, const float* t, std::size_t count,
                              void* workspace, std::size_t workspace_bytes, float* local, float* global,
                              const decode_options& opt) noexcept {
    if (!valid_options(opt)) return status::bad_argument;
    if (opt.activations == activation_arithmetic::dynamic_int8)
        return heads_many<true>(bindings, binding_step, t, count, workspace, workspace_bytes, local, global);
    return heads_many<false>(bindings, binding_step, t, count, workspace, workspace_bytes, local, global);
}
}  // namespace detail

// Raw network evaluation at t: the local head (local_out floats) and the global head (global_out
// floats). Either output may be null; with `global` null the global blocks are skipped entirely.
inline status decode_heads(const latent_binding& b, float t, void* workspace, std::size_t workspace_bytes,
                           float* local, float* global) noexcept {
    return detail::heads_many<false, true>(&b, 0, &t, 1, workspace, workspace_bytes, local, global);
}

// Batched raw evaluation of `count` times t[0..count) of one clip: local is count x local_out floats
// (frame-major), global count x global_out (or null: global blocks skipped; local may be null too).
// Results are bit-identical to decode_heads frame by frame. To split work over your own threads,
// give each thread a frame range [first, last) and its own workspace: call with t + first,
// local + first * local_out and global + first * global_out (the binding may be shared). On an error
// status the outputs are unspecified.
inline status decode_heads_batch(const latent_binding& b, const float* t, std::size_t count, void* workspace,
                                 std::size_t workspace_bytes, float* local, float* global) noexcept {
    return detail::heads_many(&b, 0, t, count, workspace, workspace_bytes, local, global);
}
// The same with options (decode_options: the activations' arithmetic). Unknown option values give
// bad_argument; dynamic_int8 with a workspace of fewer than 16 frames per pass gives buffer_too_small.
inline status decode_heads_batch(const latent_binding& b, const float* t, std::size_t count, void* workspace,
                                 std::size_t workspace_bytes, float* local, float* global,
                                 const decode_options& options) noexcept {
    return detail::heads_many_with(&b, 0, t, count, workspace, workspace_bytes, local, global, options);
}

// Many characters at once: frame f is evaluated with bindings[f] at t[f]. Every binding must be
// bound to the same model (else binding_mismatch). Same outputs and splitting rule as
// decode_heads_batch (offset bindings by first too).
inline status decode_heads_characters(const latent_binding* bindings, const float* t, std::size_t count,
                                      void* workspace, std::size_t workspace_bytes, float* local,
                                      float* global) noexcept {
    return detail::heads_many(bindings, 1, t, count, workspace, workspace_bytes, local, global);
}
inline status decode_heads_characters(const latent_binding* bindings, const float* t, std::size_t count,
                                      void* workspace, std::size_t workspace_bytes, float* local, float* global,
                                      const decode_options& options) noexcept {
    return detail::heads_many_with(bindings, 1, t, count, workspace, workspace_bytes, local, global, options);
}

// What decode_frame writes. Every pointer is optional (null = not wanted); arrays hold one entry
// per joint (arch().num_joints). For the batched calls (decode_frames*), every array holds `count`
// frames one after the other (frame-major): num_joints entries per frame for the joint arrays,
// local_out / global_out floats per frame for the heads and one matrix per frame for the root.
struct frame_outputs {
    float* local_head = nullptr;              // local_out raw channels
    float* global_head = nullptr;             // global_out raw channels (needs a global head)
    glm::mat3* joint_rotations = nullptr;     // root-frame global rotations, after root := I and joint copies
    glm::mat3* local_rotations = nullptr;     // parent-relative rotations (needs a skeleton)
    glm::quat* local_quaternions = nullptr;   // the same as unit quaternions, w >= 0 (needs a skeleton)
    glm::vec3* positions = nullptr;           // metres, root at origin, body frame (needs a skeleton)
    glm::mat3* root_orientation = nullptr;    // world root rotation (needs a root_orientation_6d segment)
};

// The outputs of frame `first` onwards of a frame-major batch: for splitting decode_frames over
// threads (each thread decodes [first, last) with frame_outputs_at(out, arch, first)).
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

namespace detail {
// Post-processing of one frame (reference §1.5) from its head rows; writes entry `f` of the outputs.
inline status post_process(const model& m, const float* local, const float* global, const segment_info* root_seg,
                           float* ws, const workspace_layout& lay, const frame_outputs& out, std::size_t f) noexcept {
    const architecture& a = m.arch();
    const std::uint32_t joints = a.num_joints;
    const bool needs_skeleton = out.local_rotations || out.local_quaternions || out.positions;
    if (out.local_head)
        for (std::uint32_t i = 0; i < a.local_out; ++i) out.local_head[f * a.local_out + i] = local[i];
    if (out.global_head)
        for (std::uint32_t i = 0; i < a.global_out; ++i) out.global_head[f * a.global_out + i] = global[i];
    if (out.root_orientation) {
        const float* head = root_seg->head == head_id::global ? global : local;
        float r[9];
        rot::matrix_from_6d(head + root_seg->first, r);
        if (!layers::all_finite(r, 9)) return status::non_finite_output;
        out.root_orientation[f] = rot::to_glm(r);
    }
    const segment_info* rot_seg = a.find_segment(channel_meaning::joint_rotations_6d);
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
    if (!needs_skeleton) return status::ok;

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

template <bool Q8 = false, bool One = false>
inline status frames_many(const latent_binding* bindings, std::size_t binding_step, const float* t, std::size_t count,
                          void* workspace, std::size_t workspace_bytes, const frame_outputs& out) noexcept {
    status s;
    const model* m = check_bindings(bindings, binding_step, count, s);
    if (m == nullptr) return s;
    const architecture& a = m->arch();
    const workspace_layout lay(a);
    const std::size_t cap = usable_capacity<Q8>(lay, workspace, workspace_bytes);
    if (cap == 0) return workspace == nullptr ? status::null_argument : status::buffer_too_small;
    const bool needs_skeleton = out.local_rotations || out.local_quaternions || out.positions;
    if (needs_skeleton && !m->has_skeleton()) return status::bad_argument;
    const segment_info* root_seg = a.find_segment(channel_meaning::root_orientation_6d);
    if (out.root_orientation && root_seg == nullptr) return status::bad_argument;
    if (out.global_head && !a.has_global_head()) return status::bad_argument;
    if (count == 0) return status::ok;
    if (t == nullptr) return status::null_argument;
    for (std::size_t f = 0; f < count; ++f)
        if (!std::isfinite(t[f])) return status::non_finite_input;

    float* ws = align_workspace(workspace, workspace_bytes, lay.total(cap));
    float* local = ws + lay.local_rows(cap);
    const bool root_in_global = root_seg && out.root_orientation && root_seg->head == head_id::global;
    float* global = (out.global_head || root_in_global) ? ws + lay.global_rows(cap) : nullptr;
    for (std::size_t first = 0; first < count; first += cap) {
        const std::size_t n = count - first < cap ? count - first : cap;
        if constexpr (One)
            s = heads_pass_one(*m, bindings[0], t[0], ws, local, global);
        else
            s = heads_pass<Q8>(*m, bindings + first * binding_step, binding_step, t + first, n, ws, cap, local, lay.local,
                               global, lay.global);
        if (s != status::ok) return s;
        for (std::size_t f = 0; f < n; ++f) {
            s = post_process(*m, local + f * lay.local, global ? global + f * lay.global : nullptr, root_seg, ws, lay, out,
                             first + f);
            if (s != status::ok) return s;
        }
    }
    return status::ok;
}
inline status frames_many_with(const latent_binding* bindings, std::size_t binding_step, const float* t, std::size_t count,
                               void* workspace, std::size_t workspace_bytes, const frame_outputs& out,
                               const decode_options& opt) noexcept {
    if (!valid_options(opt)) return status::bad_argument;
    if (opt.activations == activation_arithmetic::dynamic_int8)
        return frames_many<true>(bindings, binding_step, t, count, workspace, workspace_bytes, out);
    return frames_many<false>(bindings, binding_step, t, count, workspace, workspace_bytes, out);
}
}  // namespace detail

// Decodes one frame at network input t (see frame_to_t / seconds_to_t) and post-processes it as the
// reference's Architecture.decode (§1.5): 6D -> matrix (rows), root := identity when the model has
// root_transform, joint copies (the SMPL hands), global -> local, forward kinematics.
inline status decode_frame(const latent_binding& b, float t, void* workspace, std::size_t workspace_bytes,
                           const frame_outputs& out) noexcept {
    return detail::frames_many<false, true>(&b, 0, &t, 1, workspace, workspace_bytes, out);
}

// Decodes `count` frames t[0..count) of one clip into frame-major outputs (see frame_outputs), in
// passes of as many frames as the workspace holds (batch_workspace_size_bytes). Bit-identical to
// decode_frame frame by frame. Threads: split into frame ranges, each with its own workspace, and
// pass t + first and frame_outputs_at(out, arch, first). On an error status outputs are unspecified.
inline status decode_frames(const latent_binding& b, const float* t, std::size_t count, void* workspace,
                            std::size_t workspace_bytes, const frame_outputs& out) noexcept {
    return detail::frames_many(&b, 0, t, count, workspace, workspace_bytes, out);
}
inline status decode_frames(const latent_binding& b, const float* t, std::size_t count, void* workspace,
                            std::size_t workspace_bytes, const frame_outputs& out, const decode_options& options) noexcept {
    return detail::frames_many_with(&b, 0, t, count, workspace, workspace_bytes, out, options);
}

// Many characters at once: frame f is decoded with bindings[f] at t[f] (all bound to one model).
inline status decode_frames_characters(const latent_binding* bindings, const float* t, std::size_t count,
                                       void* workspace, std::size_t workspace_bytes, const frame_outputs& out) noexcept {
    return detail::frames_many(bindings, 1, t, count, workspace, workspace_bytes, out);
}
inline status decode_frames_characters(const latent_binding* bindings, const float* t, std::size_t count,
                                       void* workspace, std::size_t workspace_bytes, const frame_outputs& out,
                                       const decode_options& options) noexcept {
    return detail::frames_many_with(bindings, 1, t, count, workspace, workspace_bytes, out, options);
}

}  // namespace nemf
