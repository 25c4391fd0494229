// nemf::detail: the reader of the FXPT section, the integer-only decoder's parameters (weights_format.md §10):
// step 7a of §8. Included by nemf/blob.hpp after detail/blob_sections.hpp.
//
// Every offset, exponent and shift is checked here so that the integer decoder can run without checks and
// without any overflow (fixed_point.hpp says why each bound holds).
#pragma once

#include <cstdint>

namespace nemf {
namespace detail {

// The FXPT section's bytes, and where its records end (its int32 arrays lie after them).
struct fixed_section {
    const unsigned char* data;
    std::uint64_t size;
    std::uint64_t records_end;

    // An int32 array of n entries at a 4-aligned offset past the records, inside the section.
    bool array_at(std::uint32_t offset, std::uint32_t n, const std::int32_t*& out) const noexcept {
        if (offset % 4 != 0 || offset < records_end || offset > size || (size - offset) / 4 < n) return false;
        out = reinterpret_cast<const std::int32_t*>(data + offset);
        return true;
    }
};

inline message_writer fixed_error(result& r) noexcept { return fail(r, status::bad_fixed_point).text("FXPT: "); }
inline bool integer_weights(const weight_view& w) noexcept { return w.type == dtype::i8 || w.type == dtype::i16; }
// Every row's multiplier is >= 0 and its shift, alone and moved by shift_delta, is in 1..62.
inline bool valid_row_scales(const std::int32_t* mult, const std::int32_t* shift, std::uint32_t n,
                             std::int32_t shift_delta) noexcept {
    for (std::uint32_t o = 0; o < n; ++o) {
        if (mult[o] < 0) return false;
        if (shift[o] < 1 || shift[o] > 62) return false;
        const std::int64_t zs = std::int64_t{shift[o]} + shift_delta;
        if (zs < 1 || zs > 62) return false;
    }
    return true;
}

// Block record i (weights_format.md §10.1), against the block's architecture and the previous block.
inline bool read_fixed_layer(const fixed_section& s, std::uint32_t i, const architecture& a, fixed_program& prog,
                             result& r) noexcept {
    using namespace blob_layout;
    auto bad = [&]() -> message_writer { return fixed_error(r).text("block ").num(i); };
    const std::uint32_t H = a.hidden;
    const std::int32_t s_z = prog.latent_exponent;
    const unsigned char* e = s.data + fixed_header_size + std::size_t{i} * fixed_layer_record_size;
    const layer_info& l = a.layers[i];
    fixed_layer& f = prog.layers[i];
    f.in_exponent = static_cast<std::int8_t>(e[0]);
    f.pre_norm_exponent = static_cast<std::int8_t>(e[1]);
    f.out_exponent = static_cast<std::int8_t>(e[2]);
    f.x_pre_shift = e[3];
    f.z_pre_shift = e[4];
    f.eps = load_u32(e + 8);
    if (e[5] != 0 || e[6] != 0 || e[7] != 0) return bad().text(" reserved bytes not zero"), false;
    if (!integer_weights(l.weights))
        return fail(r, status::unsupported_dtype)
                   .text("FXPT: block ")
                   .num(i)
                   .text(" weights are ")
                   .text(dtype_name(l.weights.type))
                   .text("; the integer-only decoder needs int8 or int16"),
               false;
    if (f.in_exponent < 0 || f.in_exponent > 14 || f.pre_norm_exponent < 0 || f.pre_norm_exponent > 30 ||
        f.out_exponent < 0 || f.out_exponent > 27)
        return bad().text(" exponents out of range (in 0..14, pre-norm 0..30, out 0..27)"), false;
    if (!l.layer_norm && f.pre_norm_exponent < f.out_exponent)
        return bad().text(" without LayerNorm has out_exponent above pre_norm_exponent"), false;
    if (i > 0 && l.col_h != layer_info::no_column && f.in_exponent != prog.layers[i - 1].out_exponent)
        return bad().text(" in_exponent differs from block ").num(i - 1).text("'s out_exponent"), false;
    if (f.x_pre_shift > 40 || f.z_pre_shift > 40) return bad().text(" pre-shift above 40"), false;
    if (f.eps < 1) return bad().text(" eps is 0"), false;
    const std::int32_t* arrays[5] = {};
    for (int k = 0; k < 5; ++k)
        if (!s.array_at(load_u32(e + 12 + 4 * k), H, arrays[k]))
            return bad().text(" array ").num(static_cast<std::uint32_t>(k)).text(" outside the section or misaligned"),
                   false;
    f.multiplier = arrays[0];
    f.shift = arrays[1];
    f.bias = arrays[2];
    f.gamma = arrays[3];
    f.beta = arrays[4];
    const bool has_z = l.col_z_l != layer_info::no_column || l.col_z_g != layer_info::no_column;
    const std::int32_t z_delta = has_z ? s_z - f.in_exponent - static_cast<std::int32_t>(f.z_pre_shift) +
                                             static_cast<std::int32_t>(f.x_pre_shift)
                                       : 0;
    if (!valid_row_scales(f.multiplier, f.shift, H, z_delta))
        return bad().text(" has a negative multiplier or a shift outside 1..62"), false;
    return true;
}

// Head record k (0 local, 1 global); skipped for a head the architecture lacks.
inline bool read_fixed_head(const fixed_section& s, int k, const architecture& a, const weight_view& w,
                            fixed_program& prog, result& r) noexcept {
    using namespace blob_layout;
    const unsigned char* e =
        s.data + fixed_header_size + std::size_t{a.num_layers} * fixed_layer_record_size + k * fixed_head_record_size;
    const std::uint32_t layer = k == 0 ? a.local_head_layer : a.global_head_layer;
    const std::uint32_t rows = k == 0 ? a.local_out : a.global_out;
    fixed_head& h = k == 0 ? prog.local : prog.global;
    const char* label = k == 0 ? "local head" : "global head";
    if (layer == no_layer) return true;
    auto bad = [&]() -> message_writer { return fixed_error(r).text(label); };
    h.in_exponent = static_cast<std::int8_t>(e[0]);
    h.out_exponent = static_cast<std::int8_t>(e[1]);
    h.pre_shift = e[2];
    if (e[3] != 0 || load_u32(e + 16) != 0) return bad().text(" reserved bytes not zero"), false;
    if (!integer_weights(w))
        return fail(r, status::unsupported_dtype)
                   .text("FXPT: ")
                   .text(label)
                   .text(" weights are ")
                   .text(dtype_name(w.type))
                   .text("; the integer-only decoder needs int8 or int16"),
               false;
    if (h.in_exponent != prog.layers[layer].out_exponent)
        return bad().text(" in_exponent differs from its block's out_exponent"), false;
    if (h.out_exponent < 0 || h.out_exponent > 30 || h.pre_shift > 40)
        return bad().text(" out_exponent outside 0..30 or pre-shift above 40"), false;
    if (!s.array_at(load_u32(e + 4), rows, h.multiplier) || !s.array_at(load_u32(e + 8), rows, h.shift) ||
        !s.array_at(load_u32(e + 12), rows, h.bias))
        return bad().text(" array outside the section or misaligned"), false;
    if (!valid_row_scales(h.multiplier, h.shift, rows, 0))
        return bad().text(" has a negative multiplier or a shift outside 1..62"), false;
    return true;
}

// The FXPT section `sec`, for the architecture and head weights create has already read.
inline bool read_fixed_point(section_span sec, const architecture& a, const weight_view& local_w,
                             const weight_view& global_w, fixed_program& prog, result& r) noexcept {
    using namespace blob_layout;
    const unsigned char* s = sec.data;
    const std::uint32_t L = a.num_layers, H = a.hidden;
    const fixed_section fs{s, sec.size,
                           fixed_header_size + std::uint64_t{L} * fixed_layer_record_size + 2 * fixed_head_record_size};
    if (sec.size < fs.records_end) return fixed_error(r).text("smaller than its header and records"), false;
    if (load_u32(s) != L || load_u32(s + 4) != H)
        return fixed_error(r).text("num_layers / hidden differ from ARCH"), false;
    const auto s_z = static_cast<std::int32_t>(load_u32(s + 8));
    if (s_z < 0 || s_z > 14)
        return fixed_error(r).text("latent_exponent ").snum(s_z).text(" out of range 0..14"), false;
    if (load_u32(s + 12) != fixed_layer_record_size || load_u32(s + 16) != fixed_head_record_size)
        return fixed_error(r).text("record sizes are not 32 and 20"), false;
    if (load_u32(s + 20) != 0 || load_u64(s + 24) != 0)
        return fixed_error(r).text("flags or reserved field not zero"), false;
    if (a.pe_bandwidth > 25) return fixed_error(r).text("pe_bandwidth above 25"), false;
    prog.latent_exponent = s_z;
    for (std::uint32_t i = 0; i < L; ++i)
        if (!read_fixed_layer(fs, i, a, prog, r)) return false;
    if (!read_fixed_head(fs, 0, a, local_w, prog, r) || !read_fixed_head(fs, 1, a, global_w, prog, r)) return false;
    prog.present = true;
    return true;
}

}  // namespace detail
}  // namespace nemf
