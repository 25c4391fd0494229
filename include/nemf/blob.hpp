// nemf: the weight blob (format in weights_format.md) and the immutable model view over it.
//
// Contract:
// - `model::create(data, size, out)` checks everything weights_format.md §8 lists, once: bounds, sizes,
//   alignment, checksum, version, the architecture's rules, tensor shapes against the architecture and
//   finiteness. On success `out` is a view whose tensors are pointers into those bytes; on failure `out` is
//   invalid and the result holds a status code and a message naming the first rule the blob breaks.
//   create never throws, allocates or prints.
// - Nothing is copied: the caller keeps the bytes alive and unchanged for as long as the model is used.
// - A model is immutable after creation and may be shared by any number of threads.
// - The blob is little-endian; a big-endian host is refused with status::unsupported_endianness.
//
// The section readers behind create are in nemf/detail/blob_*.hpp, and the raw layout (header and record
// sizes, section kinds) in nemf/detail/blob_format.hpp, in namespace blob_layout like the limits below.
#pragma once

#include <cstddef>
#include <cstdint>

#include "nemf/detail/blob_format.hpp"
#include "nemf/error.hpp"
#include "nemf/precision.hpp"

namespace nemf {

// Append-only format versions (never renumber; ACL's rule).
enum class format_version : std::uint32_t {
    v1 = 1,
    v2 = 2,  // v1 + weight tensors in f16, bf16, int8 and int16 (per-row scales), weights_format.md §5.2
    v3 = 3,  // v2 + blocks whose latent columns are stored apart (weights_format.md §4.1, layer flag bit 2)
    first = v1,
    latest = v3,
};
// nemf::dtype (the storage precision of a tensor) is in precision.hpp.

enum class model_kind : std::uint32_t {
    generative = 1,     // conditioned on z_l / z_g (the authors' code, src/nemf/generative.py)
    single_motion = 2,  // one motion, no latents (the authors' code, src/nemf/basic.py)
};

// Codes of a block's inputs, in the order they are concatenated.
enum class layer_input : std::uint8_t { none = 0, h = 1, pe = 2, z_l = 3, z_g = 4 };

// What a range of head output channels means (weights_format.md §4.2).
enum class channel_meaning : std::uint8_t {
    unused = 0,
    joint_rotations_6d = 1,   // root-frame global joint rotations, rows-6D
    root_orientation_6d = 2,  // world root rotation, rows-6D
    root_velocity = 3,        // world m/s
    root_height = 4,          // metres along the up axis
    contact_logits = 5,
};

enum class head_id : std::uint8_t { local = 0, global = 1 };

// The limits create enforces, and the markers of absent entries.
namespace blob_layout {
constexpr std::uint32_t magic = 0x464D454Eu;  // bytes 'N' 'E' 'M' 'F'
constexpr std::size_t alignment = 64;          // of total_size, sections and tensor data
constexpr std::size_t min_base_alignment = 16; // of the blob's address in memory
constexpr std::uint32_t max_sections = 64;
constexpr std::uint32_t max_tensors = 4096;
constexpr std::uint32_t max_layers = 32;
constexpr std::uint32_t max_segments = 16;
constexpr std::uint32_t max_joint_copies = 8;
constexpr std::uint32_t max_joints = 256;
constexpr std::uint32_t max_hidden = 8192;
constexpr std::uint32_t max_pe_bandwidth = 16;
constexpr std::uint32_t max_latent = 65536;
constexpr std::uint32_t max_head = 65535;
constexpr std::uint32_t max_encoder_ops = 64;
constexpr std::uint32_t max_encoder_buffers = 8;
constexpr std::uint64_t max_encoder_buffer_floats = std::uint64_t{1} << 26;
constexpr std::uint32_t no_layer = 0xFFFFFFFFu;   // ARCH.global_head_layer without a global head
constexpr std::uint32_t no_tensor = 0xFFFFFFFFu;  // an encoder op's unused tensor index
}  // namespace blob_layout

// CRC-32 (IEEE, reflected 0xEDB88320; zlib's crc32). `crc` is the running value: start at 0.
inline std::uint32_t crc32_update(std::uint32_t crc, const void* data, std::size_t size) noexcept {
    static constexpr detail::crc32_table table{};
    const auto* p = static_cast<const unsigned char*>(data);
    std::uint32_t c = crc ^ 0xFFFFFFFFu;
    for (std::size_t i = 0; i < size; ++i) c = table.entries[(c ^ p[i]) & 0xFFu] ^ (c >> 8);
    return c ^ 0xFFFFFFFFu;
}

// The checksum a blob must carry: CRC-32 of [0, size) with the checksum field read as zero.
inline std::uint32_t blob_checksum(const void* data, std::size_t size) noexcept {
    const auto* p = static_cast<const unsigned char*>(data);
    const unsigned char zeros[4] = {0, 0, 0, 0};
    std::uint32_t c = crc32_update(0, p, 24);
    c = crc32_update(c, zeros, 4);
    return crc32_update(c, p + 28, size - 28);
}

// One block of the field, resolved to pointers into the blob.
struct layer_info {
    std::uint8_t num_inputs = 0;
    layer_input inputs[4] = {};
    bool layer_norm = false;
    bool relu = false;
    std::uint32_t in_features = 0;
    // Column where each input starts in the weight rows, or no_column when the block lacks it.
    static constexpr std::uint32_t no_column = 0xFFFFFFFFu;
    std::uint32_t col_h = no_column, col_pe = no_column, col_z_l = no_column, col_z_g = no_column;
    // The weight matrix W (hidden, in_features) is held as two views of its columns, in any precision
    // (use them with the kernels of kernels.hpp, or kernels::dequantize to read rows as f32):
    // `weights` holds columns [0, latent_col) and `latent_weights` columns [latent_col, in_features).
    // Without `latent_apart` (format v1/v2, and v3 blocks without flag bit 2) `weights` is the whole
    // row-major matrix and latent_col = in_features. With it (format v3) the columns of the latents
    // (z_l, z_g, which come last) are a dense matrix of their own after the [h, PE] one, so that the
    // per-frame products, which skip the latent columns, read contiguous rows.
    bool latent_apart = false;
    std::uint32_t latent_col = 0;
    weight_view weights;
    weight_view latent_weights;  // invalid (no data) unless latent_apart
    // `weights` as f32 when the blob stores this block's weights as f32; null for other precisions.
    const float* weight = nullptr;
    // Columns [c0, c0 + n) of W; they must lie on one side of latent_col (each input does).
    weight_view columns(std::uint32_t c0, std::uint32_t n) const noexcept {
        return c0 < latent_col || !latent_apart ? weights.columns(c0, n) : latent_weights.columns(c0 - latent_col, n);
    }
    const float* bias = nullptr;  // (hidden)
    const float* ln_weight = nullptr;
    const float* ln_bias = nullptr;
};

struct segment_info {
    head_id head = head_id::local;
    channel_meaning meaning = channel_meaning::unused;
    std::uint16_t first = 0;
    std::uint16_t count = 0;
};

struct joint_copy {
    std::uint16_t dst = 0;
    std::uint16_t src = 0;
};

// The architecture record (weights_format.md §4), decoded once by model::create.
struct architecture {
    model_kind kind = model_kind::generative;
    std::uint32_t hidden = 0;
    std::uint32_t num_layers = 0;
    std::uint32_t pe_bandwidth = 0;
    std::uint32_t z_l_size = 0;
    std::uint32_t z_g_size = 0;
    std::uint32_t local_head_layer = 0;
    std::uint32_t global_head_layer = blob_layout::no_layer;
    std::uint32_t local_out = 0;
    std::uint32_t global_out = 0;
    std::uint32_t clip_length = 0;
    float fps = 0.0f;
    float layer_norm_eps = 0.0f;
    std::uint32_t num_joints = 0;
    bool root_transform = false;
    std::uint32_t num_segments = 0;
    std::uint32_t num_joint_copies = 0;
    layer_info layers[blob_layout::max_layers] = {};
    segment_info segments[blob_layout::max_segments] = {};
    joint_copy joint_copies[blob_layout::max_joint_copies] = {};

    bool has_global_head() const noexcept { return global_head_layer != blob_layout::no_layer; }
    // Width of PE(t): 2n, or 1 (raw t) when n = 0.
    std::uint32_t pe_width() const noexcept { return pe_bandwidth == 0 ? 1u : 2u * pe_bandwidth; }
    // The segment with a given meaning, or nullptr.
    const segment_info* find_segment(channel_meaning m) const noexcept {
        for (std::uint32_t i = 0; i < num_segments; ++i)
            if (segments[i].meaning == m) return &segments[i];
        return nullptr;
    }
};

// A tensor of the table (weights_format.md §5), pointing into the blob.
struct tensor_info {
    const char* name = nullptr;  // NUL-terminated inside the blob
    nemf::dtype type = nemf::dtype::f32;
    std::uint32_t rank = 0;
    std::uint32_t shape[4] = {0, 0, 0, 0};
    const void* data = nullptr;
    std::uint64_t data_size = 0;
    const float* scales = nullptr;  // int8 / int16: shape[0] per-row scales; null otherwise

    std::uint64_t element_count() const noexcept {
        std::uint64_t n = 1;
        for (std::uint32_t i = 0; i < rank; ++i) n *= shape[i];
        return n;
    }
};

// The skeleton used by forward kinematics (weights_format.md §6).
struct skeleton_view {
    std::uint32_t num_joints = 0;
    std::uint32_t up_axis = 2;              // 0 = x, 1 = y, 2 = z
    const std::int32_t* parents = nullptr;  // parents[0] = -1, parents[j] < j
    const float* offsets = nullptr;         // (J, 3) metres, body frame
    const char* names = nullptr;            // J × 32 bytes, NUL-terminated

    const char* joint_name(std::uint32_t j) const noexcept {
        return names + static_cast<std::size_t>(j) * blob_layout::joint_name_size;
    }
};

// The PRIO section's Gaussian prior over z = [z_l, z_g] (weights_format.md §12), pointing into the blob.
struct prior_view {
    std::uint32_t dim = 0;           // z_l_size + z_g_size
    std::uint32_t rank = 0;          // rows of `factor` (0: a diagonal Gaussian)
    const float* mean = nullptr;     // [dim]
    const float* scale = nullptr;    // [dim], >= 0
    const float* factor = nullptr;   // [rank][dim] row-major; covariance = diag(scale^2) + factor^T factor
};

// Encoder programs (weights_format.md §7): a straight-line program over channel-major buffers.
enum class encoder_op : std::uint32_t {
    conv1d = 1,
    group_norm = 2,
    tanh = 3,
    relu = 4,
    prelu = 5,
    channel_mix = 6,
    avg_pool = 7,
    axpby = 8,
    copy = 9,
    linear_out = 10,
};

// local / global: the LENC / GENC encoders (weights_format.md §7); inbetween_local / inbetween_global: the
// in-betweening encoders LENM / GENM (§13), whose input is their plain encoder's plus a last channel, the
// per-frame observed mask (1 observed, 0 hidden).
enum class encoder_id : std::uint32_t { local = 0, global = 1, inbetween_local = 2, inbetween_global = 3 };

// One op, resolved: pointers into the blob and the shapes validation derived.
struct encoder_op_info {
    encoder_op op = encoder_op::copy;
    std::uint32_t src = 0, dst = 0;
    const float* weight = nullptr;
    const float* bias = nullptr;
    std::uint32_t weight_count = 0;  // prelu: 1 or C
    std::uint32_t in_channels = 0, in_frames = 0, out_channels = 0, out_frames = 0;
    std::uint32_t kernel = 0, stride = 0, pad_left = 0, pad_right = 0;
    bool reflect = false;                  // conv1d padding mode
    std::uint32_t groups = 0, window = 0;  // group_norm, avg_pool
    float f0 = 0.0f, f1 = 0.0f;
};

struct encoder_program {
    bool present = false;
    std::uint32_t input_channels = 0, input_frames = 0, num_buffers = 0, num_ops = 0, output_size = 0;
    const float* input_mean = nullptr;  // (input_channels) or null
    const float* input_std = nullptr;
    std::uint64_t buffer_floats = 0;  // floats per buffer (the largest C*T any op writes)
    // The program's bytes in the blob (LENC / GENC), validated by create. The ops are not kept resolved
    // here (64 of them would add 4.9 KB per encoder to a model on 32-bit targets): encode() resolves
    // them from these bytes one by one, in order (detail::encoder_reader).
    const unsigned char* section = nullptr;
};

// The integer-only decoder's parameters (FXPT section, weights_format.md §10), used with the int8 /
// int16 weights of the tensor table. Exponents say where the binary point is: a value v of exponent s
// stands for v * 2^-s. fixed_point.hpp evaluates it.
struct fixed_layer {
    std::int32_t in_exponent = 0;        // of the block's h and PE columns' inputs (int16)
    std::int32_t pre_norm_exponent = 0;  // of the int32 pre-LayerNorm values (and the binding constants)
    std::int32_t out_exponent = 0;       // of the block's int16 outputs
    std::uint32_t x_pre_shift = 0;       // accumulator pre-shift of the [h, PE] columns
    std::uint32_t z_pre_shift = 0;       // accumulator pre-shift of the latent columns
    std::uint32_t eps = 0;               // LayerNorm eps at exponent 2 * pre_norm_exponent
    const std::int32_t* multiplier = nullptr;  // per row, Q31 (0 .. 2^31 - 1)
    const std::int32_t* shift = nullptr;       // per row, 1..62: row scale = multiplier * 2^-shift
    const std::int32_t* bias = nullptr;        // per row, at pre_norm_exponent
    const std::int32_t* gamma = nullptr;       // per row, Q16 (LayerNorm blocks)
    const std::int32_t* beta = nullptr;        // per row, at out_exponent (LayerNorm blocks)
};
struct fixed_head {
    std::int32_t in_exponent = 0, out_exponent = 0;
    std::uint32_t pre_shift = 0;
    const std::int32_t* multiplier = nullptr;
    const std::int32_t* shift = nullptr;
    const std::int32_t* bias = nullptr;  // at out_exponent
};
struct fixed_program {
    bool present = false;
    std::int32_t latent_exponent = 0;  // of the int16 latents fixed::bind takes
    fixed_layer layers[blob_layout::max_layers] = {};
    fixed_head local, global;
};

struct validate_options {
    bool verify_checksum = true;  // skip only for bytes you already trust (the CRC reads every byte)
    bool verify_finite = true;    // reject NaN/inf weights
};

namespace detail {
struct encoder_reader;
}

class model {
public:
    model() = default;

    // Validates `size` bytes at `data` and, on success, makes `out` a view over them.
    // On failure `out` is left invalid and the result says what is wrong.
    static result create(const void* data, std::size_t size, model& out,
                         const validate_options& options = {}) noexcept;

    bool valid() const noexcept { return bytes_ != nullptr; }
    const architecture& arch() const noexcept { return arch_; }
    const layer_info& layer(std::uint32_t i) const noexcept {
        NEMF_ASSERT(i < arch_.num_layers);
        return arch_.layers[i];
    }
    // Head weights (out, hidden) row-major as f32, or null when stored in another precision; the
    // *_weights() views hold them in any precision.
    const float* local_head_weight() const noexcept { return local_wv_.f32(); }
    const float* local_head_bias() const noexcept { return local_b_; }
    const float* global_head_weight() const noexcept { return global_wv_.f32(); }
    const float* global_head_bias() const noexcept { return global_b_; }
    const weight_view& local_head_weights() const noexcept { return local_wv_; }
    const weight_view& global_head_weights() const noexcept { return global_wv_; }
    // The storage precision of the decoder's weight matrices (blocks and heads), when they all share
    // one; dtype::f32 for a version-1 blob. `mixed_weight_precision()` says whether they differ.
    nemf::dtype weight_precision() const noexcept { return weight_dtype_; }
    bool mixed_weight_precision() const noexcept { return mixed_dtype_; }

    // The encoder program that maps a feature window to z_l (local, inbetween_local) or z_g (global,
    // inbetween_global); check .present (an out-of-range id gives a program that is not present).
    const encoder_program& encoder(encoder_id id) const noexcept {
        const auto i = static_cast<std::uint32_t>(id);
        return i < 4 ? encoders_[i] : encoders_[4];
    }
    // Whether the model has both in-betweening encoders (LENM and GENM, weights_format.md §13).
    bool has_inbetween_encoders() const noexcept {
        return encoders_[2].present && encoders_[3].present;
    }

    // The integer-only decoder's parameters (fixed_point.hpp); check has_fixed_point().
    bool has_fixed_point() const noexcept { return fixed_.present; }
    const fixed_program& fixed_point() const noexcept { return fixed_; }

    bool has_skeleton() const noexcept { return skeleton_.parents != nullptr; }
    const skeleton_view& skeleton() const noexcept { return skeleton_; }
    // The skeleton map (weights_format.md §11): JSON text (UTF-8, not NUL-terminated) naming the source
    // joints the model was trained on; the tools read it. Null / 0 when the blob has no SMAP section.
    bool has_skeleton_map() const noexcept { return skeleton_map_ != nullptr; }
    const char* skeleton_map() const noexcept { return skeleton_map_; }
    std::size_t skeleton_map_size() const noexcept { return skeleton_map_size_; }
    // The latent prior (weights_format.md §12): z = mean + scale * e + factor^T u with e ~ N(0, I_dim),
    // u ~ N(0, I_rank), z = [z_l, z_g]. dim 0 / null pointers when the blob has no PRIO section.
    bool has_prior() const noexcept { return prior_.mean != nullptr; }
    const prior_view& prior() const noexcept { return prior_; }

    std::uint32_t format() const noexcept { return version_; }
    std::size_t size_bytes() const noexcept { return static_cast<std::size_t>(total_size_); }
    std::uint32_t stored_checksum() const noexcept { return checksum_; }
    // True when create() verified the checksum (it may have been skipped by the caller).
    bool checksum_verified() const noexcept { return checksum_verified_; }
    const void* data() const noexcept { return bytes_; }

    std::uint32_t tensor_count() const noexcept { return tensor_count_; }
    tensor_info tensor(std::uint32_t i) const noexcept;
    // Looks a tensor up by name; returns false when absent.
    bool find_tensor(const char* name, tensor_info& out) const noexcept;
    // Sum of the element counts of all tensors in the table.
    std::uint64_t parameter_count() const noexcept;

private:
    const unsigned char* bytes_ = nullptr;
    std::uint64_t total_size_ = 0;
    std::uint32_t version_ = 0;
    std::uint32_t checksum_ = 0;
    bool checksum_verified_ = false;
    const unsigned char* tensor_table_ = nullptr;
    std::uint32_t tensor_count_ = 0;
    architecture arch_{};
    weight_view local_wv_{};
    const float* local_b_ = nullptr;
    weight_view global_wv_{};
    const float* global_b_ = nullptr;
    nemf::dtype weight_dtype_ = nemf::dtype::f32;
    bool mixed_dtype_ = false;
    skeleton_view skeleton_{};
    const char* skeleton_map_ = nullptr;
    std::size_t skeleton_map_size_ = 0;
    prior_view prior_{};
    encoder_program encoders_[5]{};  // by encoder_id; [4] stays absent (what an out-of-range id gets)
    fixed_program fixed_{};
    static void reset(model& m) noexcept;  // m = a default (invalid) model, built in place
    friend struct detail::encoder_reader;  // reads the tensor table to resolve encoder ops
};

}  // namespace nemf

#include "nemf/detail/blob_sections.hpp"
#include "nemf/detail/blob_encoder.hpp"
#include "nemf/detail/blob_fixed_point.hpp"
#include "nemf/detail/blob_create.hpp"
#include "nemf/detail/blob_arguments.hpp"
