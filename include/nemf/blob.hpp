// nemf: the weight blob (format in weights_format.md) and the immutable model view over it.
//
// A `model` is a view over caller-owned bytes. `model::create` validates everything once (bounds,
// sizes, alignment, checksum, version, shapes against the architecture, finiteness) and resolves
// the tensors the decoder needs into pointers into those bytes. Nothing is copied: the caller keeps
// the bytes alive and unchanged for as long as the model is used. A model is immutable after
// creation and may be shared by any number of threads.
//
// The blob is little-endian. A big-endian host is refused with status::unsupported_endianness.
#pragma once

#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>

#include "nemf/error.hpp"
#include "nemf/precision.hpp"

namespace nemf {

// Append-only format versions (never renumber; ACL's rule).
enum class format_version : std::uint32_t {
    v1 = 1,
    v2 = 2,  // v1 + weight tensors in f16, bf16, int8 and int16 (per-row scales), weights_format.md §5.2
    v3 = 3,  // v2 + blocks whose latent columns are stored apart from their [h, PE] rows (§4.1 flag bit 2)
    first = v1,
    latest = v3,
};
// nemf::dtype (the storage precision of a tensor) is in precision.hpp.

enum class model_kind : std::uint32_t {
    generative = 1,     // conditioned on z_l / z_g (reference §1.5)
    single_motion = 2,  // one motion, no latents (reference §11)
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

namespace blob_layout {
constexpr std::uint32_t magic = 0x464D454Eu;  // bytes 'N' 'E' 'M' 'F'
constexpr std::uint32_t endian_tag = 0x01020304u;
constexpr std::uint32_t endian_tag_swapped = 0x04030201u;
constexpr std::size_t header_size = 64;
constexpr std::size_t section_entry_size = 32;
constexpr std::size_t arch_size = 488;
constexpr std::size_t tensor_table_header_size = 16;
constexpr std::size_t tensor_entry_size = 96;
constexpr std::size_t tensor_name_size = 48;
constexpr std::size_t joint_name_size = 32;
constexpr std::size_t alignment = 64;
constexpr std::size_t min_base_alignment = 16;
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
constexpr std::uint32_t no_layer = 0xFFFFFFFFu;

constexpr std::uint32_t fourcc(char a, char b, char c, char d) {
    return static_cast<std::uint32_t>(static_cast<unsigned char>(a)) |
           (static_cast<std::uint32_t>(static_cast<unsigned char>(b)) << 8) |
           (static_cast<std::uint32_t>(static_cast<unsigned char>(c)) << 16) |
           (static_cast<std::uint32_t>(static_cast<unsigned char>(d)) << 24);
}
constexpr std::uint32_t kind_arch = fourcc('A', 'R', 'C', 'H');
constexpr std::uint32_t kind_tensors = fourcc('T', 'E', 'N', 'S');
constexpr std::uint32_t kind_skeleton = fourcc('S', 'K', 'E', 'L');
constexpr std::uint32_t kind_local_encoder = fourcc('L', 'E', 'N', 'C');
constexpr std::uint32_t kind_global_encoder = fourcc('G', 'E', 'N', 'C');
constexpr std::uint32_t kind_fixed_point = fourcc('F', 'X', 'P', 'T');
constexpr std::size_t fixed_header_size = 32;
constexpr std::size_t fixed_layer_record_size = 32;
constexpr std::size_t fixed_head_record_size = 20;
constexpr std::size_t encoder_header_size = 32;
constexpr std::size_t encoder_op_size = 48;
constexpr std::uint32_t max_encoder_ops = 64;
constexpr std::uint32_t max_encoder_buffers = 8;
constexpr std::uint64_t max_encoder_buffer_floats = std::uint64_t{1} << 26;
constexpr std::uint32_t no_tensor = 0xFFFFFFFFu;
}  // namespace blob_layout

// CRC-32 (IEEE, reflected 0xEDB88320; zlib's crc32). `crc` is the running value: start at 0.
namespace detail {
struct crc32_table {
    std::uint32_t entries[256];
    constexpr crc32_table() : entries{} {
        for (std::uint32_t i = 0; i < 256; ++i) {
            std::uint32_t c = i;
            for (int k = 0; k < 8; ++k) c = (c & 1u) ? (0xEDB88320u ^ (c >> 1)) : (c >> 1);
            entries[i] = c;
        }
    }
};
}  // namespace detail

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
    // (z_l, z_g, which come last) are a dense matrix of their own after the [h, PE] one, so a frame's
    // products read contiguous rows: `bind` is the only reader of the latent columns.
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
    const float* bias = nullptr;    // (hidden)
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

// The architecture record, decoded once by model::create.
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

// A tensor of the table, pointing into the blob.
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
    std::uint32_t up_axis = 2;         // 0 = x, 1 = y, 2 = z
    const std::int32_t* parents = nullptr;  // parents[0] = -1, parents[j] < j
    const float* offsets = nullptr;    // (J, 3) metres, body frame
    const char* names = nullptr;       // J × 32 bytes, NUL-terminated

    const char* joint_name(std::uint32_t j) const noexcept {
        return names + static_cast<std::size_t>(j) * blob_layout::joint_name_size;
    }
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

enum class encoder_id : std::uint32_t { local = 0, global = 1 };

// One op, resolved: pointers into the blob and the shapes validation derived.
struct encoder_op_info {
    encoder_op op = encoder_op::copy;
    std::uint32_t src = 0, dst = 0;
    const float* weight = nullptr;
    const float* bias = nullptr;
    std::uint32_t weight_count = 0;            // prelu: 1 or C
    std::uint32_t in_channels = 0, in_frames = 0, out_channels = 0, out_frames = 0;
    std::uint32_t kernel = 0, stride = 0, pad_left = 0, pad_right = 0;
    bool reflect = false;                      // conv1d padding mode
    std::uint32_t groups = 0, window = 0;      // group_norm, avg_pool
    float f0 = 0.0f, f1 = 0.0f;
};

struct encoder_program {
    bool present = false;
    std::uint32_t input_channels = 0, input_frames = 0, num_buffers = 0, num_ops = 0, output_size = 0;
    const float* input_mean = nullptr;  // (input_channels) or null
    const float* input_std = nullptr;
    std::uint64_t buffer_floats = 0;    // floats per buffer (the largest C*T any op writes)
    encoder_op_info ops[blob_layout::max_encoder_ops] = {};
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
    bool verify_checksum = true;  // skip only for bytes you already trust (CRC costs ~1 ms per MB)
    bool verify_finite = true;    // reject NaN/inf weights
};

namespace detail {
inline std::uint32_t load_u32(const unsigned char* p) noexcept {
    std::uint32_t v;
    std::memcpy(&v, p, 4);
    return v;
}
inline std::uint64_t load_u64(const unsigned char* p) noexcept {
    std::uint64_t v;
    std::memcpy(&v, p, 8);
    return v;
}
inline float load_f32(const unsigned char* p) noexcept {
    float v;
    std::memcpy(&v, p, 4);
    return v;
}
inline bool is_zero(const unsigned char* p, std::size_t n) noexcept {
    for (std::size_t i = 0; i < n; ++i)
        if (p[i] != 0) return false;
    return true;
}
// [a, a+n) and [b, b+m) intersect (both non-empty).
inline bool overlaps(std::uint64_t a, std::uint64_t n, std::uint64_t b, std::uint64_t m) noexcept {
    return n != 0 && m != 0 && a < b + m && b < a + n;
}
inline const char* fourcc_text(std::uint32_t kind, char (&out)[5]) noexcept {
    for (int i = 0; i < 4; ++i) {
        const char c = static_cast<char>((kind >> (8 * i)) & 0xFFu);
        out[i] = (c >= 32 && c < 127) ? c : '?';
    }
    out[4] = '\0';
    return out;
}
// Writes "prefix{i}suffix" into out (for tensor names such as "mlp.3.fc.weight").
inline const char* indexed_name(char (&out)[blob_layout::tensor_name_size], const char* prefix,
                                std::uint32_t i, const char* suffix) noexcept {
    std::size_t n = 0;
    auto put = [&](char c) {
        if (n + 1 < sizeof(out)) out[n++] = c;
    };
    for (const char* s = prefix; *s; ++s) put(*s);
    char digits[12];
    int d = 0;
    do {
        digits[d++] = static_cast<char>('0' + i % 10);
        i /= 10;
    } while (i != 0);
    while (d > 0) put(digits[--d]);
    for (const char* s = suffix; *s; ++s) put(*s);
    out[n] = '\0';
    return out;
}

// Argument checks shared by bind (field.hpp) and fixed::bind (fixed_point.hpp): latent counts and
// pointers against the architecture, then the caller's binding memory (non-null, 4-aligned, `needed`
// bytes). False with `r` filled on the first failure.
inline bool check_latent_arguments(const architecture& a, const void* z_l, std::size_t z_l_count, const void* z_g,
                                   std::size_t z_g_count, result& r) noexcept {
    if (z_l_count != a.z_l_size)
        return fail(r, status::bad_latent_size).text("z_l has ").num(z_l_count).text(" values, the model needs ").num(a.z_l_size), false;
    if (z_g_count != a.z_g_size)
        return fail(r, status::bad_latent_size).text("z_g has ").num(z_g_count).text(" values, the model needs ").num(a.z_g_size), false;
    if ((z_l_count && !z_l) || (z_g_count && !z_g)) return fail(r, status::null_argument).text("latent pointer is null"), false;
    return true;
}
inline bool check_binding_memory(const void* memory, std::size_t memory_bytes, std::size_t needed, result& r) noexcept {
    if (memory == nullptr) return fail(r, status::null_argument).text("binding memory is null"), false;
    if (reinterpret_cast<std::uintptr_t>(memory) % 4 != 0)
        return fail(r, status::misaligned_buffer).text("binding memory must be 4-byte aligned"), false;
    if (memory_bytes < needed)
        return fail(r, status::buffer_too_small).text("binding memory holds ").num(memory_bytes).text(" bytes, needs ").num(needed), false;
    return true;
}

// FXPT (weights_format.md §10): every offset, exponent and shift is checked here so that the integer
// decoder can run without checks and without any overflow (fixed_point.hpp says why each bound holds).
inline bool read_fixed_point(const unsigned char* s, std::uint64_t size, const architecture& a, const weight_view& local_w,
                             const weight_view& global_w, fixed_program& prog, result& r) noexcept {
    using namespace blob_layout;
    auto bad = [&]() -> message_writer { return fail(r, status::bad_fixed_point).text("FXPT: "); };
    const std::uint32_t L = a.num_layers, H = a.hidden;
    const std::uint64_t records_end = fixed_header_size + std::uint64_t{L} * fixed_layer_record_size + 2 * fixed_head_record_size;
    if (size < records_end) return bad().text("smaller than its header and records"), false;
    if (load_u32(s) != L || load_u32(s + 4) != H)
        return bad().text("num_layers / hidden differ from ARCH"), false;
    const auto s_z = static_cast<std::int32_t>(load_u32(s + 8));
    if (s_z < 0 || s_z > 14) return bad().text("latent_exponent ").snum(s_z).text(" out of range 0..14"), false;
    if (load_u32(s + 12) != fixed_layer_record_size || load_u32(s + 16) != fixed_head_record_size)
        return bad().text("record sizes are not 32 and 20"), false;
    if (load_u32(s + 20) != 0 || load_u64(s + 24) != 0) return bad().text("flags or reserved field not zero"), false;
    if (a.pe_bandwidth > 25) return bad().text("pe_bandwidth above 25"), false;
    // An int32 array of n entries at a 4-aligned offset past the records, inside the section.
    auto array_at = [&](std::uint32_t offset, std::uint32_t n, const std::int32_t*& out) -> bool {
        if (offset % 4 != 0 || offset < records_end || offset > size || (size - offset) / 4 < n) return false;
        out = reinterpret_cast<const std::int32_t*>(s + offset);
        return true;
    };
    auto integer_weights = [](const weight_view& w) { return w.type == dtype::i8 || w.type == dtype::i16; };
    auto check_rows = [&](const std::int32_t* mult, const std::int32_t* shift, std::uint32_t n, std::int32_t shift_delta) {
        for (std::uint32_t o = 0; o < n; ++o) {
            if (mult[o] < 0) return false;
            if (shift[o] < 1 || shift[o] > 62) return false;
            const std::int64_t zs = std::int64_t{shift[o]} + shift_delta;
            if (zs < 1 || zs > 62) return false;
        }
        return true;
    };
    prog.latent_exponent = s_z;
    for (std::uint32_t i = 0; i < L; ++i) {
        const unsigned char* e = s + fixed_header_size + std::size_t{i} * fixed_layer_record_size;
        const layer_info& l = a.layers[i];
        fixed_layer& f = prog.layers[i];
        f.in_exponent = static_cast<std::int8_t>(e[0]);
        f.pre_norm_exponent = static_cast<std::int8_t>(e[1]);
        f.out_exponent = static_cast<std::int8_t>(e[2]);
        f.x_pre_shift = e[3];
        f.z_pre_shift = e[4];
        f.eps = load_u32(e + 8);
        if (e[5] != 0 || e[6] != 0 || e[7] != 0) return bad().text("block ").num(i).text(" reserved bytes not zero"), false;
        if (!integer_weights(l.weights))
            return fail(r, status::unsupported_dtype).text("FXPT: block ").num(i).text(" weights are ").text(dtype_name(l.weights.type)).text("; the integer-only decoder needs int8 or int16"), false;
        if (f.in_exponent < 0 || f.in_exponent > 14 || f.pre_norm_exponent < 0 || f.pre_norm_exponent > 30 ||
            f.out_exponent < 0 || f.out_exponent > 27)
            return bad().text("block ").num(i).text(" exponents out of range (in 0..14, pre-norm 0..30, out 0..27)"), false;
        if (!l.layer_norm && f.pre_norm_exponent < f.out_exponent)
            return bad().text("block ").num(i).text(" without LayerNorm has out_exponent above pre_norm_exponent"), false;
        if (i > 0 && l.col_h != layer_info::no_column && f.in_exponent != prog.layers[i - 1].out_exponent)
            return bad().text("block ").num(i).text(" in_exponent differs from block ").num(i - 1).text("'s out_exponent"), false;
        if (f.x_pre_shift > 40 || f.z_pre_shift > 40) return bad().text("block ").num(i).text(" pre-shift above 40"), false;
        if (f.eps < 1) return bad().text("block ").num(i).text(" eps is 0"), false;
        const std::int32_t* arrays[5] = {};
        for (int k = 0; k < 5; ++k)
            if (!array_at(load_u32(e + 12 + 4 * k), H, arrays[k]))
                return bad().text("block ").num(i).text(" array ").num(static_cast<std::uint32_t>(k)).text(" outside the section or misaligned"), false;
        f.multiplier = arrays[0];
        f.shift = arrays[1];
        f.bias = arrays[2];
        f.gamma = arrays[3];
        f.beta = arrays[4];
        const bool has_z = l.col_z_l != layer_info::no_column || l.col_z_g != layer_info::no_column;
        const std::int32_t z_delta = has_z ? s_z - f.in_exponent - static_cast<std::int32_t>(f.z_pre_shift) +
                                                 static_cast<std::int32_t>(f.x_pre_shift)
                                           : 0;
        if (!check_rows(f.multiplier, f.shift, H, z_delta))
            return bad().text("block ").num(i).text(" has a negative multiplier or a shift outside 1..62"), false;
    }
    const unsigned char* heads = s + fixed_header_size + std::size_t{L} * fixed_layer_record_size;
    for (int k = 0; k < 2; ++k) {
        const unsigned char* e = heads + k * fixed_head_record_size;
        const std::uint32_t layer = k == 0 ? a.local_head_layer : a.global_head_layer;
        const std::uint32_t rows = k == 0 ? a.local_out : a.global_out;
        const weight_view& w = k == 0 ? local_w : global_w;
        fixed_head& h = k == 0 ? prog.local : prog.global;
        const char* label = k == 0 ? "local head" : "global head";
        if (layer == no_layer) continue;
        h.in_exponent = static_cast<std::int8_t>(e[0]);
        h.out_exponent = static_cast<std::int8_t>(e[1]);
        h.pre_shift = e[2];
        if (e[3] != 0 || load_u32(e + 16) != 0) return bad().text(label).text(" reserved bytes not zero"), false;
        if (!integer_weights(w))
            return fail(r, status::unsupported_dtype).text("FXPT: ").text(label).text(" weights are ").text(dtype_name(w.type)).text("; the integer-only decoder needs int8 or int16"), false;
        if (h.in_exponent != prog.layers[layer].out_exponent)
            return bad().text(label).text(" in_exponent differs from its block's out_exponent"), false;
        if (h.out_exponent < 0 || h.out_exponent > 30 || h.pre_shift > 40)
            return bad().text(label).text(" out_exponent outside 0..30 or pre-shift above 40"), false;
        if (!array_at(load_u32(e + 4), rows, h.multiplier) || !array_at(load_u32(e + 8), rows, h.shift) ||
            !array_at(load_u32(e + 12), rows, h.bias))
            return bad().text(label).text(" array outside the section or misaligned"), false;
        if (!check_rows(h.multiplier, h.shift, rows, 0))
            return bad().text(label).text(" has a negative multiplier or a shift outside 1..62"), false;
    }
    prog.present = true;
    return true;
}
}  // namespace detail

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

    // The encoder program that maps a feature window to z_l (local) or z_g (global); check .present.
    const encoder_program& encoder(encoder_id id) const noexcept {
        return id == encoder_id::local ? local_encoder_ : global_encoder_;
    }

    // The integer-only decoder's parameters (fixed_point.hpp); check has_fixed_point().
    bool has_fixed_point() const noexcept { return fixed_.present; }
    const fixed_program& fixed_point() const noexcept { return fixed_; }

    bool has_skeleton() const noexcept { return skeleton_.parents != nullptr; }
    const skeleton_view& skeleton() const noexcept { return skeleton_; }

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
    encoder_program local_encoder_{};
    encoder_program global_encoder_{};
    fixed_program fixed_{};

    static tensor_info read_entry(const unsigned char* base, const unsigned char* e) noexcept;
};

inline tensor_info model::read_entry(const unsigned char* base, const unsigned char* e) noexcept {
    tensor_info t;
    t.name = reinterpret_cast<const char*>(e);
    t.type = static_cast<nemf::dtype>(detail::load_u32(e + 48));
    t.rank = detail::load_u32(e + 52);
    for (int i = 0; i < 4; ++i) t.shape[i] = detail::load_u32(e + 56 + 4 * i);
    t.data = base + detail::load_u64(e + 72);
    t.data_size = detail::load_u64(e + 80);
    const std::uint64_t scale_offset = detail::load_u64(e + 88);
    t.scales = scale_offset != 0 ? reinterpret_cast<const float*>(base + scale_offset) : nullptr;
    return t;
}

inline tensor_info model::tensor(std::uint32_t i) const noexcept {
    NEMF_ASSERT(i < tensor_count_);
    return read_entry(bytes_, tensor_table_ + blob_layout::tensor_table_header_size +
                                  static_cast<std::size_t>(i) * blob_layout::tensor_entry_size);
}

inline bool model::find_tensor(const char* name, tensor_info& out) const noexcept {
    if (!valid() || name == nullptr) return false;
    for (std::uint32_t i = 0; i < tensor_count_; ++i) {
        const unsigned char* e = tensor_table_ + blob_layout::tensor_table_header_size +
                                 static_cast<std::size_t>(i) * blob_layout::tensor_entry_size;
        if (std::strncmp(reinterpret_cast<const char*>(e), name, blob_layout::tensor_name_size) == 0) {
            out = read_entry(bytes_, e);
            return true;
        }
    }
    return false;
}

inline std::uint64_t model::parameter_count() const noexcept {
    std::uint64_t n = 0;
    for (std::uint32_t i = 0; i < tensor_count_; ++i) n += tensor(i).element_count();
    return n;
}

namespace detail {

// The validation steps, in the order of weights_format.md §7. Each returns false after filling r.
struct blob_validator {
    const unsigned char* p;
    std::uint64_t total;
    result& r;

    struct region {
        std::uint64_t offset, size;
    };

    bool in_blob(std::uint64_t offset, std::uint64_t size) const noexcept {
        return offset <= total && size <= total - offset;
    }

    bool check_name(const unsigned char* name, std::size_t capacity) const noexcept {
        std::size_t n = 0;
        while (n < capacity && name[n] != 0) {
            if (name[n] < 32 || name[n] > 126) return false;
            ++n;
        }
        if (n == 0 || n == capacity) return false;
        return is_zero(name + n, capacity - n);  // NUL-padded
    }
};

inline bool read_architecture(const unsigned char* a, architecture& arch, result& r) noexcept {
    using namespace blob_layout;
    const std::uint32_t kind = load_u32(a + 0);
    if (kind != 1u && kind != 2u) {
        fail(r, status::bad_architecture).text("ARCH.model_kind ").num(kind).text(" is not 1 or 2");
        return false;
    }
    arch.kind = static_cast<model_kind>(kind);
    arch.hidden = load_u32(a + 4);
    arch.num_layers = load_u32(a + 8);
    arch.pe_bandwidth = load_u32(a + 12);
    arch.z_l_size = load_u32(a + 16);
    arch.z_g_size = load_u32(a + 20);
    arch.local_head_layer = load_u32(a + 24);
    arch.global_head_layer = load_u32(a + 28);
    arch.local_out = load_u32(a + 32);
    arch.global_out = load_u32(a + 36);
    arch.clip_length = load_u32(a + 40);
    arch.fps = load_f32(a + 44);
    arch.layer_norm_eps = load_f32(a + 48);
    arch.num_joints = load_u32(a + 52);
    const std::uint32_t flags = load_u32(a + 56);
    arch.num_segments = load_u32(a + 60);
    arch.num_joint_copies = load_u32(a + 64);

    auto bad = [&](const char* what) -> message_writer {
        return fail(r, status::bad_architecture).text("ARCH.").text(what);
    };
    if (arch.hidden < 1 || arch.hidden > max_hidden) return bad("hidden ").num(arch.hidden).text(" out of range"), false;
    if (arch.num_layers < 1 || arch.num_layers > max_layers)
        return bad("num_layers ").num(arch.num_layers).text(" out of range 1..32"), false;
    if (arch.pe_bandwidth > max_pe_bandwidth)
        return bad("pe_bandwidth ").num(arch.pe_bandwidth).text(" exceeds 16"), false;
    if (arch.z_l_size > max_latent || arch.z_g_size > max_latent) return bad("latent size out of range"), false;
    if ((arch.kind == model_kind::single_motion) && (arch.z_l_size != 0 || arch.z_g_size != 0))
        return bad("single-motion model with a latent"), false;
    if (arch.local_head_layer >= arch.num_layers)
        return bad("local_head_layer ").num(arch.local_head_layer).text(" >= num_layers"), false;
    if (arch.has_global_head()) {
        if (arch.global_head_layer != arch.num_layers - 1 || arch.global_head_layer <= arch.local_head_layer)
            return bad("global_head_layer ").num(arch.global_head_layer).text(" must be num_layers-1 and after the local head"), false;
        if (arch.global_out < 1 || arch.global_out > max_head) return bad("global_out out of range"), false;
    } else {
        if (arch.num_layers != arch.local_head_layer + 1)
            return bad("num_layers must be local_head_layer+1 without a global head"), false;
        if (arch.global_out != 0) return bad("global_out must be 0 without a global head"), false;
    }
    if (arch.local_out < 1 || arch.local_out > max_head) return bad("local_out out of range"), false;
    if (arch.clip_length < 1) return bad("clip_length is 0"), false;
    if (!(std::isfinite(arch.fps) && arch.fps > 0.0f)) return bad("fps must be finite and > 0"), false;
    if (!(std::isfinite(arch.layer_norm_eps) && arch.layer_norm_eps > 0.0f))
        return bad("layer_norm_eps must be finite and > 0"), false;
    if (arch.num_joints < 1 || arch.num_joints > max_joints)
        return bad("num_joints ").num(arch.num_joints).text(" out of range 1..256"), false;
    if ((flags & ~1u) != 0) return bad("flags has unknown bits ").hex(flags), false;
    arch.root_transform = (flags & 1u) != 0;
    if (arch.num_segments < 1 || arch.num_segments > max_segments) return bad("num_segments out of range 1..16"), false;
    if (arch.num_joint_copies > max_joint_copies) return bad("num_joint_copies exceeds 8"), false;
    if (load_u32(a + 68) != 0) return bad("reserved field at 68 is not zero"), false;

    // Layers.
    const std::uint32_t pe_w = arch.pe_width();
    for (std::uint32_t i = 0; i < max_layers; ++i) {
        const unsigned char* l = a + 72 + 8 * i;
        if (i >= arch.num_layers) {
            if (!is_zero(l, 8)) return bad("unused layer record ").num(i).text(" is not zero"), false;
            continue;
        }
        layer_info& li = arch.layers[i];
        bool seen[5] = {false, false, false, false, false};
        bool ended = false, latent_seen = false, latent_first = true;  // latent_first: no h / PE after a latent
        std::uint32_t col = 0, plain_width = 0;
        for (int k = 0; k < 4; ++k) {
            const std::uint8_t code = l[k];
            if (code == 0) {
                ended = true;
                continue;
            }
            if (ended) return bad("layer ").num(i).text(" input list has a gap"), false;
            if (code > 4 || seen[code]) return bad("layer ").num(i).text(" input code invalid or repeated"), false;
            seen[code] = true;
            std::uint32_t width = 0;
            switch (static_cast<layer_input>(code)) {
                case layer_input::h:
                    if (i == 0) return bad("layer 0 cannot take h"), false;
                    li.col_h = col;
                    width = arch.hidden;
                    break;
                case layer_input::pe:
                    li.col_pe = col;
                    width = pe_w;
                    break;
                case layer_input::z_l:
                    if (arch.z_l_size == 0) return bad("layer ").num(i).text(" takes z_l but z_l_size is 0"), false;
                    li.col_z_l = col;
                    width = arch.z_l_size;
                    break;
                case layer_input::z_g:
                    if (arch.z_g_size == 0) return bad("layer ").num(i).text(" takes z_g but z_g_size is 0"), false;
                    li.col_z_g = col;
                    width = arch.z_g_size;
                    break;
                default: break;
            }
            li.inputs[li.num_inputs++] = static_cast<layer_input>(code);
            const bool latent = code == static_cast<std::uint8_t>(layer_input::z_l) || code == static_cast<std::uint8_t>(layer_input::z_g);
            if (latent) latent_seen = true;
            else if (latent_seen) latent_first = false;
            else plain_width += width;
            col += width;
        }
        if (li.num_inputs == 0) return bad("layer ").num(i).text(" has no inputs"), false;
        li.in_features = col;
        const std::uint8_t lf = l[4];
        if ((lf & ~7u) != 0 || !is_zero(l + 5, 3)) return bad("layer ").num(i).text(" flags/reserved invalid"), false;
        li.layer_norm = (lf & 1u) != 0;
        li.relu = (lf & 2u) != 0;
        li.latent_apart = (lf & 4u) != 0;  // allowed from format v3 on: model::create checks the version
        li.latent_col = li.in_features;
        if (li.latent_apart) {
            if (!latent_seen) return bad("layer ").num(i).text(" has flag bit 2 (latent columns apart) but takes no latent"), false;
            if (!latent_first) return bad("layer ").num(i).text(" has flag bit 2 (latent columns apart) but takes h or PE after a latent"), false;
            li.latent_col = plain_width;
        }
    }

    // Segments: inside their head, no overlap, one joint-rotation segment of 6J channels.
    std::uint32_t joint_segments = 0;
    for (std::uint32_t i = 0; i < max_segments; ++i) {
        const unsigned char* s = a + 328 + 8 * i;
        if (i >= arch.num_segments) {
            if (!is_zero(s, 8)) return bad("unused segment record ").num(i).text(" is not zero"), false;
            continue;
        }
        segment_info& si = arch.segments[i];
        if (s[0] > 1 || s[1] > 5 || s[6] != 0 || s[7] != 0) return bad("segment ").num(i).text(" invalid"), false;
        si.head = static_cast<head_id>(s[0]);
        si.meaning = static_cast<channel_meaning>(s[1]);
        std::uint16_t first, count;
        std::memcpy(&first, s + 2, 2);
        std::memcpy(&count, s + 4, 2);
        si.first = first;
        si.count = count;
        const std::uint32_t width = si.head == head_id::local ? arch.local_out : arch.global_out;
        if (count == 0 || static_cast<std::uint32_t>(first) + count > width)
            return bad("segment ").num(i).text(" channels outside its head"), false;
        const std::uint32_t expected[6] = {0, 6 * arch.num_joints, 6, 3, 1, 0};
        if (expected[s[1]] != 0 && count != expected[s[1]])
            return bad("segment ").num(i).text(" has ").num(count).text(" channels, meaning needs ").num(expected[s[1]]), false;
        for (std::uint32_t j = 0; j < i; ++j) {
            const segment_info& o = arch.segments[j];
            if (o.head == si.head && overlaps(o.first, o.count, si.first, si.count))
                return bad("segments ").num(j).text(" and ").num(i).text(" overlap"), false;
            if (si.meaning != channel_meaning::unused && o.meaning == si.meaning)
                return bad("segment meaning repeated at ").num(i), false;
        }
        if (si.meaning == channel_meaning::joint_rotations_6d) ++joint_segments;
    }
    if (joint_segments != 1) return bad("needs exactly one joint_rotations_6d segment"), false;

    for (std::uint32_t i = 0; i < max_joint_copies; ++i) {
        const unsigned char* c = a + 456 + 4 * i;
        if (i >= arch.num_joint_copies) {
            if (!is_zero(c, 4)) return bad("unused joint copy ").num(i).text(" is not zero"), false;
            continue;
        }
        std::uint16_t dst, src;
        std::memcpy(&dst, c, 2);
        std::memcpy(&src, c + 2, 2);
        if (dst >= arch.num_joints || src >= arch.num_joints)
            return bad("joint copy ").num(i).text(" names a joint >= num_joints"), false;
        arch.joint_copies[i] = joint_copy{dst, src};
    }
    return true;
}

// Validates an encoder program section against the tensor table and simulates its buffer shapes.
inline bool read_encoder(const unsigned char* e, std::uint64_t size, const model& m, std::uint32_t latent_size,
                         const char* label, encoder_program& prog, result& r) noexcept {
    using namespace blob_layout;
    auto bad = [&]() -> message_writer { return fail(r, status::bad_encoder).text(label).text(": "); };
    if (size < encoder_header_size) return bad().text("smaller than its header"), false;
    prog.input_channels = load_u32(e);
    prog.input_frames = load_u32(e + 4);
    prog.num_buffers = load_u32(e + 8);
    prog.num_ops = load_u32(e + 12);
    prog.output_size = load_u32(e + 16);
    const std::uint32_t mean_index = load_u32(e + 20), std_index = load_u32(e + 24);
    if (prog.input_channels < 1 || prog.input_channels > 65536 || prog.input_frames < 1 || prog.input_frames > 65536)
        return bad().text("input channels/frames out of range 1..65536"), false;
    if (prog.num_buffers < 1 || prog.num_buffers > max_encoder_buffers) return bad().text("num_buffers out of range 1..8"), false;
    if (prog.num_ops < 1 || prog.num_ops > max_encoder_ops) return bad().text("num_ops out of range 1..64"), false;
    if (prog.output_size != latent_size || latent_size == 0)
        return bad().text("output_size ").num(prog.output_size).text(" differs from the latent size ").num(latent_size), false;
    if (load_u32(e + 28) != 0) return bad().text("reserved field is not zero"), false;
    if (size != encoder_header_size + std::uint64_t{prog.num_ops} * encoder_op_size)
        return bad().text("section size does not match ").num(prog.num_ops).text(" ops"), false;

    // A tensor by index with an exact shape (rank = number of given dims; 0 = any size, returned).
    auto tensor_of = [&](std::uint32_t index, std::uint32_t rank, std::uint32_t* dims, const float*& ptr,
                         const char* what, std::uint32_t op) -> bool {
        if (index >= m.tensor_count()) {
            bad().text("op ").num(op).text(" ").text(what).text(" tensor index ").num(index).text(" out of range");
            return false;
        }
        const tensor_info t = m.tensor(index);
        if (t.type != dtype::f32) {
            fail(r, status::unsupported_dtype).text(label).text(" op ").num(op).text(": ").text(what).text(" tensor '")
                .text(t.name).text("' is ").text(dtype_name(t.type)).text("; encoder tensors must be f32");
            return false;
        }
        bool ok = t.rank == rank;
        for (std::uint32_t d = 0; ok && d < rank; ++d) {
            if (dims[d] == 0) dims[d] = t.shape[d];
            ok = t.shape[d] == dims[d];
        }
        if (!ok) {
            fail(r, status::shape_mismatch).text(label).text(" op ").num(op).text(": ").text(what).text(" tensor '")
                .text(t.name).text("' has the wrong shape");
            return false;
        }
        ptr = static_cast<const float*>(t.data);
        return true;
    };
    if ((mean_index == no_tensor) != (std_index == no_tensor)) return bad().text("input_mean and input_std come together"), false;
    if (mean_index != no_tensor) {
        std::uint32_t d1[1] = {prog.input_channels}, d2[1] = {prog.input_channels};
        if (!tensor_of(mean_index, 1, d1, prog.input_mean, "input_mean", 0) ||
            !tensor_of(std_index, 1, d2, prog.input_std, "input_std", 0))
            return false;
        for (std::uint32_t c = 0; c < prog.input_channels; ++c)
            if (!(prog.input_std[c] > 0.0f)) return bad().text("input_std[").num(c).text("] is not > 0"), false;
    }

    bool written[max_encoder_buffers] = {true};
    std::uint32_t chans[max_encoder_buffers] = {prog.input_channels}, frames[max_encoder_buffers] = {prog.input_frames};
    prog.buffer_floats = std::uint64_t{prog.input_channels} * prog.input_frames;
    if (prog.buffer_floats > max_encoder_buffer_floats) return bad().text("input window larger than 2^26 floats"), false;
    for (std::uint32_t i = 0; i < prog.num_ops; ++i) {
        const unsigned char* o = e + encoder_header_size + std::size_t{i} * encoder_op_size;
        encoder_op_info& op = prog.ops[i];
        const std::uint32_t code = load_u32(o);
        op.src = load_u32(o + 4);
        op.dst = load_u32(o + 8);
        const std::uint32_t wi = load_u32(o + 12), bi = load_u32(o + 16);
        const std::uint32_t p0 = load_u32(o + 20), p1 = load_u32(o + 24), p2 = load_u32(o + 28), p3 = load_u32(o + 32);
        op.f0 = load_f32(o + 36);
        op.f1 = load_f32(o + 40);
        if (code < 1 || code > 10) return bad().text("op ").num(i).text(" has unknown opcode ").num(code), false;
        op.op = static_cast<encoder_op>(code);
        if (load_u32(o + 44) != 0) return bad().text("op ").num(i).text(" reserved field is not zero"), false;
        if (op.src >= prog.num_buffers || op.dst >= prog.num_buffers || !written[op.src])
            return bad().text("op ").num(i).text(" reads an unwritten or missing buffer"), false;
        const bool in_place = code == 2 || code == 3 || code == 4 || code == 5 || code == 10;  // 10: writes z only
        if (in_place != (op.src == op.dst)) return bad().text("op ").num(i).text(in_place ? " must work in place" : " needs src != dst"), false;
        if (!std::isfinite(op.f0) || !std::isfinite(op.f1)) return bad().text("op ").num(i).text(" float parameter not finite"), false;
        const bool last = i + 1 == prog.num_ops;
        if ((op.op == encoder_op::linear_out) != last) return bad().text("linear_out must be the last op, exactly once"), false;
        op.in_channels = chans[op.src];
        op.in_frames = frames[op.src];
        op.out_channels = op.in_channels;
        op.out_frames = op.in_frames;
        // Which inputs an op takes: unused weight/bias indices and parameters must be none/zero.
        bool takes_weight = false, takes_bias = false, bias_required = false;
        std::uint32_t params_used = 0;  // p0..p(n-1)
        bool floats_used[2] = {false, false};
        switch (op.op) {
            case encoder_op::conv1d: {
                takes_weight = takes_bias = true;
                params_used = 4;
                std::uint32_t dims[3] = {0, op.in_channels, 0};
                if (!tensor_of(wi, 3, dims, op.weight, "weight", i)) return false;
                op.out_channels = dims[0];
                op.kernel = dims[2];
                op.stride = p0;
                op.pad_left = p1;
                op.pad_right = p2;
                op.reflect = p3 == 1;
                if (p0 < 1 || p0 > 65536 || p1 > 65536 || p2 > 65536 || p3 > 1)
                    return bad().text("op ").num(i).text(" conv1d stride/padding out of range"), false;
                if (op.reflect && (p1 >= op.in_frames || p2 >= op.in_frames))
                    return bad().text("op ").num(i).text(" reflect padding needs pad < frames"), false;
                const std::uint64_t span = std::uint64_t{op.in_frames} + p1 + p2;
                if (span < op.kernel) return bad().text("op ").num(i).text(" kernel longer than the padded input"), false;
                op.out_frames = static_cast<std::uint32_t>((span - op.kernel) / p0 + 1);
                break;
            }
            case encoder_op::group_norm: {
                takes_weight = takes_bias = bias_required = true;
                params_used = 1;
                floats_used[0] = true;
                op.groups = p0;
                if (p0 < 1 || op.in_channels % p0 != 0) return bad().text("op ").num(i).text(" group count must divide the channels"), false;
                if (!(op.f0 > 0.0f)) return bad().text("op ").num(i).text(" group_norm eps must be > 0"), false;
                std::uint32_t dims[1] = {op.in_channels};
                if (!tensor_of(wi, 1, dims, op.weight, "weight", i)) return false;
                break;
            }
            case encoder_op::tanh:
            case encoder_op::relu:
                break;
            case encoder_op::prelu: {
                takes_weight = true;
                std::uint32_t dims[1] = {0};
                if (!tensor_of(wi, 1, dims, op.weight, "weight", i)) return false;
                if (dims[0] != 1 && dims[0] != op.in_channels) return bad().text("op ").num(i).text(" prelu slope must have 1 or C values"), false;
                op.weight_count = dims[0];
                break;
            }
            case encoder_op::channel_mix: {
                takes_weight = takes_bias = true;
                std::uint32_t dims[2] = {0, op.in_channels};
                if (!tensor_of(wi, 2, dims, op.weight, "weight", i)) return false;
                op.out_channels = dims[0];
                break;
            }
            case encoder_op::avg_pool:
                params_used = 1;
                op.window = p0;
                if (p0 < 1 || p0 > op.in_frames) return bad().text("op ").num(i).text(" avg_pool window out of range"), false;
                op.out_frames = op.in_frames / p0;
                break;
            case encoder_op::axpby:
                floats_used[0] = floats_used[1] = true;
                if (!written[op.dst] || chans[op.dst] != op.in_channels || frames[op.dst] != op.in_frames)
                    return bad().text("op ").num(i).text(" axpby needs two buffers of one shape"), false;
                break;
            case encoder_op::copy:
                break;
            case encoder_op::linear_out: {
                takes_weight = takes_bias = bias_required = true;
                const std::uint64_t flat = std::uint64_t{op.in_channels} * op.in_frames;
                if (flat > 0xFFFFFFFFull) return bad().text("linear_out input too large"), false;
                std::uint32_t dims[2] = {prog.output_size, static_cast<std::uint32_t>(flat)};
                if (!tensor_of(wi, 2, dims, op.weight, "weight", i)) return false;
                op.out_channels = prog.output_size;
                op.out_frames = 1;
                break;
            }
        }
        if (takes_bias && (bi != no_tensor || bias_required)) {
            std::uint32_t dims[1] = {op.out_channels};
            if (!tensor_of(bi, 1, dims, op.bias, "bias", i)) return false;
        }
        if ((!takes_weight && wi != no_tensor) || (!takes_bias && bi != no_tensor))
            return bad().text("op ").num(i).text(" names a tensor it does not use"), false;
        const std::uint32_t params[4] = {p0, p1, p2, p3};
        for (std::uint32_t k = params_used; k < 4; ++k)
            if (params[k] != 0) return bad().text("op ").num(i).text(" unused parameter is not zero"), false;
        if ((!floats_used[0] && op.f0 != 0.0f) || (!floats_used[1] && op.f1 != 0.0f))
            return bad().text("op ").num(i).text(" unused float parameter is not zero"), false;
        const std::uint64_t floats = std::uint64_t{op.out_channels} * op.out_frames;
        if (floats > max_encoder_buffer_floats) return bad().text("op ").num(i).text(" output larger than 2^26 floats"), false;
        if (op.op != encoder_op::linear_out) {
            written[op.dst] = true;
            chans[op.dst] = op.out_channels;
            frames[op.dst] = op.out_frames;
            if (floats > prog.buffer_floats) prog.buffer_floats = floats;
        }
    }
    prog.present = true;
    return true;
}

}  // namespace detail

inline result model::create(const void* data, std::size_t size, model& out,
                            const validate_options& options) noexcept {
    using namespace blob_layout;
    using detail::fail;
    using detail::load_u32;
    using detail::load_u64;
    result r;
    out = model{};

    // 1. The buffer.
    if (data == nullptr) return fail(r, status::null_argument).text("blob pointer is null"), r;
    if (reinterpret_cast<std::uintptr_t>(data) % min_base_alignment != 0)
        return fail(r, status::misaligned_buffer).text("blob base address must be 16-byte aligned (64 recommended)"), r;
    if (size < header_size) return fail(r, status::truncated).text("buffer of ").num(size).text(" bytes is shorter than the 64-byte header"), r;
    const auto* p = static_cast<const unsigned char*>(data);

    // 2. The header.
    if (load_u32(p) != magic) return fail(r, status::bad_magic).text("not a nemf blob (magic is not 'NEMF')"), r;
    const std::uint32_t tag = load_u32(p + 4);
    if (tag == endian_tag_swapped)
        return fail(r, status::unsupported_endianness).text("blob is little-endian and this host is big-endian; nemf supports little-endian hosts only"), r;
    if (tag != endian_tag) return fail(r, status::bad_header).text("endian tag ").hex(tag).text(" is not 0x01020304"), r;
    const std::uint32_t version = load_u32(p + 8);
    if (version < static_cast<std::uint32_t>(format_version::first) ||
        version > static_cast<std::uint32_t>(format_version::latest))
        return fail(r, status::unsupported_version).text("format_version ").num(version).text(" is not supported (this reader knows 1..3)"), r;
    if (load_u32(p + 12) != header_size) return fail(r, status::bad_header).text("header_size is not 64"), r;
    const std::uint64_t total = load_u64(p + 16);
    if (total < header_size || total % alignment != 0)
        return fail(r, status::bad_header).text("total_size ").num(total).text(" is not a multiple of 64 >= 64"), r;
    if (total > size)
        return fail(r, status::truncated).text("blob says ").num(total).text(" bytes but the buffer holds ").num(size), r;
    const std::uint32_t checksum = load_u32(p + 24);
    const std::uint32_t section_count = load_u32(p + 28);
    const std::uint64_t table_offset = load_u64(p + 32);
    if (load_u32(p + 40) != 0) return fail(r, status::bad_header).text("header flags are not zero"), r;
    if (!detail::is_zero(p + 44, 20)) return fail(r, status::bad_header).text("reserved header bytes are not zero"), r;

    // 3. The checksum.
    if (options.verify_checksum) {
        const std::uint32_t actual = blob_checksum(p, static_cast<std::size_t>(total));
        if (actual != checksum)
            return fail(r, status::checksum_mismatch).text("checksum mismatch: stored ").hex(checksum).text(", computed ").hex(actual), r;
    }

    detail::blob_validator v{p, total, r};

    // 4. Sections.
    if (section_count < 1 || section_count > max_sections)
        return fail(r, status::bad_section_table).text("section_count ").num(section_count).text(" out of range 1..64"), r;
    const std::uint64_t table_size = std::uint64_t{section_count} * section_entry_size;
    if (table_offset % alignment != 0 || table_offset < header_size || !v.in_blob(table_offset, table_size))
        return fail(r, status::bad_section_table).text("section table outside the blob or misaligned"), r;
    const unsigned char* table = p + table_offset;
    const unsigned char* arch_ptr = nullptr;
    const unsigned char* tens_ptr = nullptr;
    const unsigned char* skel_ptr = nullptr;
    const unsigned char* encoder_ptr[2] = {nullptr, nullptr};
    const unsigned char* fixed_ptr = nullptr;
    std::uint64_t fixed_size = 0;
    std::uint64_t encoder_size[2] = {0, 0};
    std::uint64_t tens_size = 0, skel_size = 0, tens_offset = 0;
    for (std::uint32_t i = 0; i < section_count; ++i) {
        const unsigned char* e = table + i * section_entry_size;
        const std::uint32_t kind = load_u32(e);
        const std::uint32_t sversion = load_u32(e + 4);
        const std::uint64_t off = load_u64(e + 8);
        const std::uint64_t sz = load_u64(e + 16);
        char k4[5];
        detail::fourcc_text(kind, k4);
        if (load_u64(e + 24) != 0) return fail(r, status::bad_section_table).text("section ").text(k4).text(" reserved field not zero"), r;
        if (off % alignment != 0 || !v.in_blob(off, sz) || sz == 0)
            return fail(r, status::bad_section_table).text("section ").text(k4).text(" is empty, misaligned or outside the blob"), r;
        if (detail::overlaps(off, sz, 0, header_size) || detail::overlaps(off, sz, table_offset, table_size))
            return fail(r, status::bad_section_table).text("section ").text(k4).text(" overlaps the header or the section table"), r;
        for (std::uint32_t j = 0; j < i; ++j) {
            const unsigned char* o = table + j * section_entry_size;
            if (load_u32(o) == kind) return fail(r, status::bad_section_table).text("section ").text(k4).text(" appears twice"), r;
            if (detail::overlaps(off, sz, load_u64(o + 8), load_u64(o + 16)))
                return fail(r, status::bad_section_table).text("section ").text(k4).text(" overlaps another section"), r;
        }
        const bool known = kind == kind_arch || kind == kind_tensors || kind == kind_skeleton ||
                           kind == kind_local_encoder || kind == kind_global_encoder || kind == kind_fixed_point;
        if (known && sversion != 1)
            return fail(r, status::bad_section_table).text("section ").text(k4).text(" has layout version ").num(sversion).text(", expected 1"), r;
        if (kind == kind_arch) {
            if (sz != arch_size) return fail(r, status::bad_section_table).text("ARCH size ").num(sz).text(" is not 488"), r;
            arch_ptr = p + off;
        } else if (kind == kind_tensors) {
            tens_ptr = p + off;
            tens_size = sz;
            tens_offset = off;
        } else if (kind == kind_skeleton) {
            skel_ptr = p + off;
            skel_size = sz;
        } else if (kind == kind_local_encoder || kind == kind_global_encoder) {
            const int k = kind == kind_local_encoder ? 0 : 1;
            encoder_ptr[k] = p + off;
            encoder_size[k] = sz;
        } else if (kind == kind_fixed_point) {
            fixed_ptr = p + off;
            fixed_size = sz;
        }
    }
    if (arch_ptr == nullptr) return fail(r, status::missing_section).text("no ARCH section"), r;
    if (tens_ptr == nullptr) return fail(r, status::missing_section).text("no TENS section"), r;

    // 5a. Architecture.
    model m;
    if (!detail::read_architecture(arch_ptr, m.arch_, r)) return r;

    // 5b. Tensor table: names, dtypes, shapes, data regions.
    if (tens_size < tensor_table_header_size) return fail(r, status::bad_tensor_table).text("TENS smaller than its header"), r;
    const std::uint32_t count = load_u32(tens_ptr);
    if (count < 1 || count > max_tensors) return fail(r, status::bad_tensor_table).text("tensor count ").num(count).text(" out of range 1..4096"), r;
    if (load_u32(tens_ptr + 4) != tensor_entry_size || load_u64(tens_ptr + 8) != 0)
        return fail(r, status::bad_tensor_table).text("TENS entry_size is not 96 or reserved is not zero"), r;
    if (tens_size != tensor_table_header_size + std::uint64_t{count} * tensor_entry_size)
        return fail(r, status::bad_tensor_table).text("TENS size does not match ").num(count).text(" entries"), r;
    for (std::uint32_t i = 0; i < count; ++i) {
        const unsigned char* e = tens_ptr + tensor_table_header_size + std::size_t{i} * tensor_entry_size;
        if (!v.check_name(e, tensor_name_size))
            return fail(r, status::bad_tensor_table).text("tensor ").num(i).text(" has an invalid name"), r;
        const std::uint32_t dt = load_u32(e + 48);
        const std::uint32_t rank = load_u32(e + 52);
        auto where = [&](status s) -> detail::message_writer {
            return fail(r, s).text("tensor '").text_n(reinterpret_cast<const char*>(e), tensor_name_size).text("': ");
        };
        if (dt < 1 || dt > 5) return where(status::bad_tensor_table).text("dtype ").num(dt).text(" unknown"), r;
        const auto type = static_cast<nemf::dtype>(dt);
        if (version < 2 && type != dtype::f32)
            return where(status::unsupported_dtype).text("dtype ").num(dt).text(" (").text(dtype_name(type)).text(") needs format version 2; a version-1 blob holds f32 only"), r;
        if (rank < 1 || rank > 4) return where(status::bad_tensor_table).text("rank ").num(rank).text(" out of range 1..4"), r;
        std::uint64_t elements = 1;
        for (std::uint32_t d = 0; d < 4; ++d) {
            const std::uint32_t s = load_u32(e + 56 + 4 * d);
            if (d < rank) {
                if (s == 0) return where(status::bad_tensor_table).text("zero-sized dimension"), r;
                elements *= s;  // <= (2^32)^4 would overflow, so bound as we go
                if (elements > total) return where(status::bad_tensor).text("larger than the blob"), r;
            } else if (s != 0) {
                return where(status::bad_tensor_table).text("shape entries beyond rank are not zero"), r;
            }
        }
        const std::uint64_t off = load_u64(e + 72);
        const std::uint64_t sz = load_u64(e + 80);
        const std::uint64_t scale_off = load_u64(e + 88);
        const std::uint64_t esize = dtype_size(type);
        const bool scaled = dtype_has_scales(type);
        const std::uint32_t rows = load_u32(e + 56);
        const std::uint64_t scale_sz = scaled ? std::uint64_t{rows} * 4 : 0;
        if (!scaled && scale_off != 0)
            return where(status::bad_tensor_table).text("scale_offset must be 0 for ").text(dtype_name(type)), r;
        if (sz != elements * esize) return where(status::bad_tensor).text("data_size ").num(sz).text(" is not ").num(elements * esize), r;
        if (off % alignment != 0 || !v.in_blob(off, sz)) return where(status::bad_tensor).text("data misaligned or outside the blob"), r;
        if (scaled && (scale_off == 0 || scale_off % alignment != 0 || !v.in_blob(scale_off, scale_sz)))
            return where(status::bad_tensor).text(dtype_name(type)).text(" needs ").num(rows).text(" row scales at a 64-aligned scale_offset inside the blob"), r;
        // The tensor's regions (data and, for int8 / int16, its scales) against everything else.
        const std::uint64_t reg_off[2] = {off, scale_off}, reg_sz[2] = {sz, scale_sz};
        for (int g = 0; g < (scaled ? 2 : 1); ++g) {
            const char* what = g == 0 ? "data" : "scales";
            if (detail::overlaps(reg_off[g], reg_sz[g], 0, header_size) || detail::overlaps(reg_off[g], reg_sz[g], table_offset, table_size))
                return where(status::bad_tensor).text(what).text(" overlaps the header or the section table"), r;
            for (std::uint32_t s = 0; s < section_count; ++s) {
                const unsigned char* se = table + s * section_entry_size;
                if (detail::overlaps(reg_off[g], reg_sz[g], load_u64(se + 8), load_u64(se + 16)))
                    return where(status::bad_tensor).text(what).text(" overlaps a section"), r;
            }
        }
        if (scaled && detail::overlaps(off, sz, scale_off, scale_sz))
            return where(status::bad_tensor).text("scales overlap the tensor's data"), r;
        for (std::uint32_t j = 0; j < i; ++j) {
            const unsigned char* o = tens_ptr + tensor_table_header_size + std::size_t{j} * tensor_entry_size;
            if (std::memcmp(o, e, tensor_name_size) == 0) return where(status::bad_tensor_table).text("name appears twice"), r;
            const auto otype = static_cast<nemf::dtype>(load_u32(o + 48));  // validated already
            const std::uint64_t o_reg_off[2] = {load_u64(o + 72), load_u64(o + 88)};
            const std::uint64_t o_reg_sz[2] = {load_u64(o + 80), dtype_has_scales(otype) ? std::uint64_t{load_u32(o + 56)} * 4 : 0};
            for (int g = 0; g < 2; ++g)
                for (int h = 0; h < 2; ++h)
                    if (detail::overlaps(reg_off[g], reg_sz[g], o_reg_off[h], o_reg_sz[h]))
                        return where(status::bad_tensor).text(g == 0 ? "data" : "scales").text(" overlaps another tensor"), r;
        }
        if (scaled) {  // scales are always checked: a zero, negative or NaN scale is never a valid model
            const unsigned char* d = p + scale_off;
            for (std::uint32_t k = 0; k < rows; ++k) {
                const float sc = detail::load_f32(d + 4 * k);
                if (!(std::isfinite(sc) && sc > 0.0f))
                    return where(status::bad_tensor).text("row scale ").num(k).text(" is not finite and > 0"), r;
            }
        }
        if (options.verify_finite) {
            const unsigned char* d = p + off;
            if (type == dtype::f32) {
                for (std::uint64_t k = 0; k < elements; ++k)
                    if (!std::isfinite(detail::load_f32(d + 4 * k)))
                        return where(status::non_finite_weights).text("element ").num(k).text(" is not finite"), r;
            } else if (type == dtype::f16 || type == dtype::bf16) {
                for (std::uint64_t k = 0; k < elements; ++k) {
                    std::uint16_t bits;
                    std::memcpy(&bits, d + 2 * k, 2);
                    if (type == dtype::f16 ? !is_finite_f16(bits) : !is_finite_bf16(bits))
                        return where(status::non_finite_weights).text("element ").num(k).text(" is not finite"), r;
                }
            }
        }
    }
    (void)tens_offset;
    m.bytes_ = p;  // find_tensor needs the view; reset below on failure
    m.total_size_ = total;
    m.tensor_table_ = tens_ptr;
    m.tensor_count_ = count;

    // 5c. The tensors the decoder needs, with the shapes the architecture implies.
    auto find_shaped = [&](const char* name, std::uint32_t rows, std::uint32_t cols, tensor_info& t) -> bool {
        if (!m.find_tensor(name, t)) {
            fail(r, status::missing_tensor).text("tensor '").text(name).text("' is missing");
            return false;
        }
        const bool is_vector = cols == 0;
        const bool shape_ok = is_vector ? (t.rank == 1 && t.shape[0] == rows)
                                        : (t.rank == 2 && t.shape[0] == rows && t.shape[1] == cols);
        if (!shape_ok) {
            auto w = fail(r, status::shape_mismatch).text("tensor '").text(name).text("' has shape (");
            for (std::uint32_t d = 0; d < t.rank; ++d) w.text(d ? "," : "").num(t.shape[d]);
            w.text("), architecture needs (").num(rows);
            if (!is_vector) w.text(",").num(cols);
            w.text(")");
            return false;
        }
        return true;
    };
    // Vectors (biases, LayerNorm) are f32 in every version.
    auto require = [&](const char* name, std::uint32_t rows, std::uint32_t cols, const float*& ptr) -> bool {
        tensor_info t;
        if (!find_shaped(name, rows, cols, t)) return false;
        if (t.type != dtype::f32) {
            fail(r, status::unsupported_dtype).text("tensor '").text(name).text("' is ").text(dtype_name(t.type)).text("; biases and LayerNorm parameters must be f32");
            return false;
        }
        ptr = static_cast<const float*>(t.data);
        return true;
    };
    // Weight matrices in any precision.
    bool first_weight = true;
    auto require_weights = [&](const char* name, std::uint32_t rows, std::uint32_t cols, weight_view& view) -> bool {
        tensor_info t;
        if (!find_shaped(name, rows, cols, t)) return false;
        view.type = t.type;
        view.data = t.data;
        view.scales = t.scales;
        view.rows = rows;
        view.cols = cols;
        view.stride = cols;
        if (first_weight) m.weight_dtype_ = t.type;
        else if (t.type != m.weight_dtype_) m.mixed_dtype_ = true;
        first_weight = false;
        return true;
    };
    architecture& a = m.arch_;
    char name[tensor_name_size];
    for (std::uint32_t i = 0; i < a.num_layers; ++i) {
        layer_info& l = a.layers[i];
        if (!require_weights(detail::indexed_name(name, "mlp.", i, ".fc.weight"), a.hidden, l.in_features, l.weights)) return r;
        if (l.latent_apart) {  // [h, PE] columns (hidden, latent_col) first, then the latent ones
            if (version < static_cast<std::uint32_t>(format_version::v3))
                return fail(r, status::bad_architecture).text("ARCH: layer ").num(i).text(" stores its latent columns apart (flag bit 2), which needs format version 3; this blob is version ").num(version), r;
            const std::uint32_t k = l.latent_col;
            l.latent_weights = l.weights;
            l.latent_weights.data = static_cast<const unsigned char*>(l.weights.data) + std::size_t{a.hidden} * k * dtype_size(l.weights.type);
            l.latent_weights.cols = l.in_features - k;
            l.latent_weights.stride = l.in_features - k;
            l.weights.cols = k;
            l.weights.stride = k;
        }
        l.weight = l.weights.f32();
        if (!require(detail::indexed_name(name, "mlp.", i, ".fc.bias"), a.hidden, 0, l.bias)) return r;
        if (l.layer_norm) {
            if (!require(detail::indexed_name(name, "mlp.", i, ".norm_layer.weight"), a.hidden, 0, l.ln_weight)) return r;
            if (!require(detail::indexed_name(name, "mlp.", i, ".norm_layer.bias"), a.hidden, 0, l.ln_bias)) return r;
        }
    }
    if (!require_weights("local_linear.0.weight", a.local_out, a.hidden, m.local_wv_)) return r;
    if (!require("local_linear.0.bias", a.local_out, 0, m.local_b_)) return r;
    if (a.has_global_head()) {
        if (!require_weights("global_linear.0.weight", a.global_out, a.hidden, m.global_wv_)) return r;
        if (!require("global_linear.0.bias", a.global_out, 0, m.global_b_)) return r;
    }

    // 6. Skeleton.
    if (skel_ptr != nullptr) {
        auto bad = [&]() { return fail(r, status::bad_skeleton).text("SKEL: "); };
        if (skel_size < 16) return bad().text("smaller than its header"), r;
        const std::uint32_t j = load_u32(skel_ptr);
        if (j != a.num_joints) return bad().text("num_joints ").num(j).text(" differs from ARCH.num_joints ").num(a.num_joints), r;
        if (skel_size != 16 + 48ull * j) return bad().text("size ").num(skel_size).text(" is not 16+48*J"), r;
        const std::uint32_t up = load_u32(skel_ptr + 4);
        if (up > 2) return bad().text("up_axis ").num(up).text(" is not 0, 1 or 2"), r;
        if (load_u32(skel_ptr + 8) != joint_name_size || load_u32(skel_ptr + 12) != 0)
            return bad().text("name_size is not 32 or reserved is not zero"), r;
        const unsigned char* parents = skel_ptr + 16;
        for (std::uint32_t k = 0; k < j; ++k) {
            const auto parent = static_cast<std::int32_t>(load_u32(parents + 4 * k));
            if ((k == 0 && parent != -1) || (k > 0 && (parent < 0 || parent >= static_cast<std::int32_t>(k))))
                return bad().text("joint ").num(k).text(" has parent ").snum(parent).text(" (needs -1 for the root, else 0 <= parent < joint)"), r;
        }
        const unsigned char* offsets = parents + 4ull * j;
        for (std::uint32_t k = 0; k < 3 * j; ++k)
            if (!std::isfinite(detail::load_f32(offsets + 4ull * k))) return bad().text("offset is not finite"), r;
        const unsigned char* names = offsets + 12ull * j;
        for (std::uint32_t k = 0; k < j; ++k)
            if (!v.check_name(names + 32ull * k, joint_name_size)) return bad().text("joint ").num(k).text(" has an invalid name"), r;
        m.skeleton_.num_joints = j;
        m.skeleton_.up_axis = up;
        m.skeleton_.parents = reinterpret_cast<const std::int32_t*>(parents);
        m.skeleton_.offsets = reinterpret_cast<const float*>(offsets);
        m.skeleton_.names = reinterpret_cast<const char*>(names);
    }

    // 7. Encoder programs.
    if (encoder_ptr[0] != nullptr &&
        !detail::read_encoder(encoder_ptr[0], encoder_size[0], m, a.z_l_size, "LENC", m.local_encoder_, r))
        return r;
    if (encoder_ptr[1] != nullptr &&
        !detail::read_encoder(encoder_ptr[1], encoder_size[1], m, a.z_g_size, "GENC", m.global_encoder_, r))
        return r;

    // 8. Integer-only decoder.
    if (fixed_ptr != nullptr && !detail::read_fixed_point(fixed_ptr, fixed_size, m.arch_, m.local_wv_, m.global_wv_, m.fixed_, r))
        return r;

    m.version_ = version;
    m.checksum_ = checksum;
    m.checksum_verified_ = options.verify_checksum;
    out = m;
    return r;
}

}  // namespace nemf
