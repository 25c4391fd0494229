// nemf::detail: the reader of the LENC / GENC encoder programs (weights_format.md §7): step 7 of §8.
// Included by nemf/blob.hpp after detail/blob_sections.hpp.
//
// The reader checks every index and shape against the tensor table and simulates the program's buffer
// shapes, so that encoder.hpp can run it without checks: every op reads only buffers already written,
// every tensor it names is f32 with the shape the op needs, and no buffer exceeds 2^26 floats.
#pragma once

#include <cmath>
#include <cstdint>

namespace nemf {
namespace detail {

// The buffers' shapes while the program is simulated.
struct encoder_shapes {
    bool written[blob_layout::max_encoder_buffers] = {};
    std::uint32_t channels[blob_layout::max_encoder_buffers] = {};
    std::uint32_t frames[blob_layout::max_encoder_buffers] = {};
};

inline message_writer encoder_error(result& r, const char* label) noexcept {
    return fail(r, status::bad_encoder).text(label).text(": ");
}

// Tensor `index` of the table, f32, of rank `rank` and shape `dims` (a 0 entry matches any size and
// receives it).
inline bool encoder_tensor(const tensor_table& tt, const char* label, std::uint32_t index, std::uint32_t rank,
                           std::uint32_t* dims, const float*& ptr, const char* what, std::uint32_t op,
                           result& r) noexcept {
    if (index >= tt.count)
        return encoder_error(r, label)
                   .text("op ")
                   .num(op)
                   .text(" ")
                   .text(what)
                   .text(" tensor index ")
                   .num(index)
                   .text(" out of range"),
               false;
    const tensor_info t = tt.tensor(index);
    if (t.type != dtype::f32)
        return fail(r, status::unsupported_dtype)
                   .text(label)
                   .text(" op ")
                   .num(op)
                   .text(": ")
                   .text(what)
                   .text(" tensor '")
                   .text(t.name)
                   .text("' is ")
                   .text(dtype_name(t.type))
                   .text("; encoder tensors must be f32"),
               false;
    bool ok = t.rank == rank;
    for (std::uint32_t d = 0; ok && d < rank; ++d) {
        if (dims[d] == 0) dims[d] = t.shape[d];
        ok = t.shape[d] == dims[d];
    }
    if (!ok)
        return fail(r, status::shape_mismatch)
                   .text(label)
                   .text(" op ")
                   .num(op)
                   .text(": ")
                   .text(what)
                   .text(" tensor '")
                   .text(t.name)
                   .text("' has the wrong shape"),
               false;
    ptr = static_cast<const float*>(t.data);
    return true;
}

// Op i of the program at `e`: its fields, its tensors and its output shape, against the shapes so far.
// `buffer_floats` is raised to the floats of the op's output when they are more.
inline bool read_encoder_op(const unsigned char* e, std::uint32_t i, const tensor_table& tt, const char* label,
                            const encoder_program& prog, encoder_shapes& sh, encoder_op_info& op,
                            std::uint64_t& buffer_floats, result& r) noexcept {
    using namespace blob_layout;
    auto bad = [&]() -> message_writer { return encoder_error(r, label).text("op ").num(i); };
    const unsigned char* o = e + encoder_header_size + std::size_t{i} * encoder_op_size;
    op = encoder_op_info{};
    const std::uint32_t code = load_u32(o);
    op.src = load_u32(o + 4);
    op.dst = load_u32(o + 8);
    const std::uint32_t wi = load_u32(o + 12), bi = load_u32(o + 16);
    const std::uint32_t p0 = load_u32(o + 20), p1 = load_u32(o + 24), p2 = load_u32(o + 28), p3 = load_u32(o + 32);
    op.f0 = load_f32(o + 36);
    op.f1 = load_f32(o + 40);
    if (code < 1 || code > 10) return bad().text(" has unknown opcode ").num(code), false;
    op.op = static_cast<encoder_op>(code);
    if (load_u32(o + 44) != 0) return bad().text(" reserved field is not zero"), false;
    if (op.src >= prog.num_buffers || op.dst >= prog.num_buffers || !sh.written[op.src])
        return bad().text(" reads an unwritten or missing buffer"), false;
    const bool in_place = code == 2 || code == 3 || code == 4 || code == 5 || code == 10;  // 10: writes z only
    if (in_place != (op.src == op.dst))
        return bad().text(in_place ? " must work in place" : " needs src != dst"), false;
    if (!std::isfinite(op.f0) || !std::isfinite(op.f1)) return bad().text(" float parameter not finite"), false;
    const bool last = i + 1 == prog.num_ops;
    if ((op.op == encoder_op::linear_out) != last)
        return encoder_error(r, label).text("linear_out must be the last op, exactly once"), false;
    op.in_channels = sh.channels[op.src];
    op.in_frames = sh.frames[op.src];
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
            if (!encoder_tensor(tt, label, wi, 3, dims, op.weight, "weight", i, r)) return false;
            op.out_channels = dims[0];
            op.kernel = dims[2];
            op.stride = p0;
            op.pad_left = p1;
            op.pad_right = p2;
            op.reflect = p3 == 1;
            if (p0 < 1 || p0 > 65536 || p1 > 65536 || p2 > 65536 || p3 > 1)
                return bad().text(" conv1d stride/padding out of range"), false;
            if (op.reflect && (p1 >= op.in_frames || p2 >= op.in_frames))
                return bad().text(" reflect padding needs pad < frames"), false;
            const std::uint64_t span = std::uint64_t{op.in_frames} + p1 + p2;
            if (span < op.kernel) return bad().text(" kernel longer than the padded input"), false;
            op.out_frames = static_cast<std::uint32_t>((span - op.kernel) / p0 + 1);
            break;
        }
        case encoder_op::group_norm: {
            takes_weight = takes_bias = bias_required = true;
            params_used = 1;
            floats_used[0] = true;
            op.groups = p0;
            if (p0 < 1 || op.in_channels % p0 != 0) return bad().text(" group count must divide the channels"), false;
            if (!(op.f0 > 0.0f)) return bad().text(" group_norm eps must be > 0"), false;
            std::uint32_t dims[1] = {op.in_channels};
            if (!encoder_tensor(tt, label, wi, 1, dims, op.weight, "weight", i, r)) return false;
            break;
        }
        case encoder_op::tanh:
        case encoder_op::relu: break;
        case encoder_op::prelu: {
            takes_weight = true;
            std::uint32_t dims[1] = {0};
            if (!encoder_tensor(tt, label, wi, 1, dims, op.weight, "weight", i, r)) return false;
            if (dims[0] != 1 && dims[0] != op.in_channels)
                return bad().text(" prelu slope must have 1 or C values"), false;
            op.weight_count = dims[0];
            break;
        }
        case encoder_op::channel_mix: {
            takes_weight = takes_bias = true;
            std::uint32_t dims[2] = {0, op.in_channels};
            if (!encoder_tensor(tt, label, wi, 2, dims, op.weight, "weight", i, r)) return false;
            op.out_channels = dims[0];
            break;
        }
        case encoder_op::avg_pool:
            params_used = 1;
            op.window = p0;
            if (p0 < 1 || p0 > op.in_frames) return bad().text(" avg_pool window out of range"), false;
            op.out_frames = op.in_frames / p0;
            break;
        case encoder_op::axpby:
            floats_used[0] = floats_used[1] = true;
            if (!sh.written[op.dst] || sh.channels[op.dst] != op.in_channels || sh.frames[op.dst] != op.in_frames)
                return bad().text(" axpby needs two buffers of one shape"), false;
            break;
        case encoder_op::copy: break;
        case encoder_op::linear_out: {
            takes_weight = takes_bias = bias_required = true;
            const std::uint64_t flat = std::uint64_t{op.in_channels} * op.in_frames;
            if (flat > 0xFFFFFFFFull) return encoder_error(r, label).text("linear_out input too large"), false;
            std::uint32_t dims[2] = {prog.output_size, static_cast<std::uint32_t>(flat)};
            if (!encoder_tensor(tt, label, wi, 2, dims, op.weight, "weight", i, r)) return false;
            op.out_channels = prog.output_size;
            op.out_frames = 1;
            break;
        }
    }
    if (takes_bias && (bi != no_tensor || bias_required)) {
        std::uint32_t dims[1] = {op.out_channels};
        if (!encoder_tensor(tt, label, bi, 1, dims, op.bias, "bias", i, r)) return false;
    }
    if ((!takes_weight && wi != no_tensor) || (!takes_bias && bi != no_tensor))
        return bad().text(" names a tensor it does not use"), false;
    const std::uint32_t params[4] = {p0, p1, p2, p3};
    for (std::uint32_t k = params_used; k < 4; ++k)
        if (params[k] != 0) return bad().text(" unused parameter is not zero"), false;
    if ((!floats_used[0] && op.f0 != 0.0f) || (!floats_used[1] && op.f1 != 0.0f))
        return bad().text(" unused float parameter is not zero"), false;
    const std::uint64_t floats = std::uint64_t{op.out_channels} * op.out_frames;
    if (floats > max_encoder_buffer_floats) return bad().text(" output larger than 2^26 floats"), false;
    if (op.op != encoder_op::linear_out) {
        sh.written[op.dst] = true;
        sh.channels[op.dst] = op.out_channels;
        sh.frames[op.dst] = op.out_frames;
        if (floats > buffer_floats) buffer_floats = floats;
    }
    return true;
}

// The encoder program section `sec` (labelled "LENC" or "GENC" in messages), whose output is a latent of
// `latent_size` values.
inline bool read_encoder(section_span sec, const tensor_table& tt, std::uint32_t latent_size, const char* label,
                         encoder_program& prog, result& r) noexcept {
    using namespace blob_layout;
    const unsigned char* e = sec.data;
    auto bad = [&]() -> message_writer { return encoder_error(r, label); };
    if (sec.size < encoder_header_size) return bad().text("smaller than its header"), false;
    prog.input_channels = load_u32(e);
    prog.input_frames = load_u32(e + 4);
    prog.num_buffers = load_u32(e + 8);
    prog.num_ops = load_u32(e + 12);
    prog.output_size = load_u32(e + 16);
    const std::uint32_t mean_index = load_u32(e + 20), std_index = load_u32(e + 24);
    if (prog.input_channels < 1 || prog.input_channels > 65536 || prog.input_frames < 1 || prog.input_frames > 65536)
        return bad().text("input channels/frames out of range 1..65536"), false;
    if (prog.num_buffers < 1 || prog.num_buffers > max_encoder_buffers)
        return bad().text("num_buffers out of range 1..8"), false;
    if (prog.num_ops < 1 || prog.num_ops > max_encoder_ops) return bad().text("num_ops out of range 1..64"), false;
    if (prog.output_size != latent_size || latent_size == 0)
        return bad().text("output_size ").num(prog.output_size).text(" differs from the latent size ").num(latent_size),
               false;
    if (load_u32(e + 28) != 0) return bad().text("reserved field is not zero"), false;
    if (sec.size != encoder_header_size + std::uint64_t{prog.num_ops} * encoder_op_size)
        return bad().text("section size does not match ").num(prog.num_ops).text(" ops"), false;

    // The input normalisation: both statistics or neither, (input_channels) each, std > 0.
    if ((mean_index == no_tensor) != (std_index == no_tensor))
        return bad().text("input_mean and input_std come together"), false;
    if (mean_index != no_tensor) {
        std::uint32_t d1[1] = {prog.input_channels}, d2[1] = {prog.input_channels};
        if (!encoder_tensor(tt, label, mean_index, 1, d1, prog.input_mean, "input_mean", 0, r) ||
            !encoder_tensor(tt, label, std_index, 1, d2, prog.input_std, "input_std", 0, r))
            return false;
        for (std::uint32_t c = 0; c < prog.input_channels; ++c)
            if (!(prog.input_std[c] > 0.0f)) return bad().text("input_std[").num(c).text("] is not > 0"), false;
    }

    encoder_shapes sh;  // buffer 0 holds the input window
    sh.written[0] = true;
    sh.channels[0] = prog.input_channels;
    sh.frames[0] = prog.input_frames;
    prog.buffer_floats = std::uint64_t{prog.input_channels} * prog.input_frames;
    if (prog.buffer_floats > max_encoder_buffer_floats)
        return bad().text("input window larger than 2^26 floats"), false;
    for (std::uint32_t i = 0; i < prog.num_ops; ++i) {
        encoder_op_info op;
        if (!read_encoder_op(e, i, tt, label, prog, sh, op, prog.buffer_floats, r)) return false;
    }
    prog.section = e;
    prog.present = true;
    return true;
}

// An in-betweening encoder section (LENM / GENM, weights_format.md §13): an encoder program as read_encoder
// reads it, whose input is its plain encoder's (`plain`, LENC / GENC, which must be present) plus one channel
// (the observed mask, last) over the same frames.
inline bool read_inbetween_encoder(section_span sec, const tensor_table& tt, std::uint32_t latent_size, const char* label,
                                   const encoder_program& plain, encoder_program& prog, result& r) noexcept {
    if (!plain.present)
        return encoder_error(r, label).text("needs its plain encoder (").text(label[0] == 'L' ? "LENC" : "GENC")
                   .text(")"),
               false;
    if (!read_encoder(sec, tt, latent_size, label, prog, r)) return false;
    if (prog.input_channels != plain.input_channels + 1 || prog.input_frames != plain.input_frames) {
        encoder_error(r, label).text("input ").num(prog.input_channels).text(" channels x ").num(prog.input_frames)
            .text(" frames is not its plain encoder's ").num(plain.input_channels).text(" + 1 x ").num(plain.input_frames);
        prog = encoder_program{};
        return false;
    }
    return true;
}

// Resolves the ops of one of a model's encoder programs, in order, from the blob bytes create validated
// (encode() uses it). next() repeats the op's validation, so bytes changed after create give false
// (encode: status::invalid_model), never an out-of-bounds read.
struct encoder_reader {
    tensor_table tt;
    const encoder_program& prog;
    const char* label;
    encoder_shapes sh;
    std::uint32_t next_op = 0;

    encoder_reader(const model& m, encoder_id id) noexcept
        : tt{m.bytes_, m.tensor_table_, m.tensor_count_}, prog(m.encoder(id)),
          label(id == encoder_id::local            ? "LENC"
                : id == encoder_id::global           ? "GENC"
                : id == encoder_id::inbetween_local  ? "LENM"
                                                     : "GENM") {
        sh.written[0] = true;  // buffer 0 holds the input window
        sh.channels[0] = prog.input_channels;
        sh.frames[0] = prog.input_frames;
    }
    bool next(encoder_op_info& op) noexcept {
        if (!prog.present || next_op >= prog.num_ops) return false;
        result r;
        std::uint64_t floats = 0;
        return read_encoder_op(prog.section, next_op++, tt, label, prog, sh, op, floats, r) &&
               floats <= prog.buffer_floats;
    }
};

}  // namespace detail
}  // namespace nemf
