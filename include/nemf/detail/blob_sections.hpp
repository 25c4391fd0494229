// nemf::detail: one reader per part of a blob, in the order of weights_format.md §8, which model::create
// (detail/blob_create.hpp) calls in turn; the encoder programs' and FXPT's readers are in blob_encoder.hpp
// and blob_fixed_point.hpp. Included by nemf/blob.hpp after its declarations.
//
// Each reader returns false after filling `r` with the status and message of the first rule its part breaks
// (model::create then discards the model it was filling), and reads only bytes that it or the earlier steps
// proved to lie inside the blob.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>

namespace nemf {
namespace detail {

// The header fields the later steps use (weights_format.md §2).
struct blob_header {
    const unsigned char* bytes = nullptr;
    std::uint64_t total = 0;  // total_size: the blob is [bytes, bytes + total)
    std::uint32_t version = 0;
    std::uint32_t checksum = 0;
    std::uint32_t section_count = 0;
    std::uint64_t table_offset = 0;

    const unsigned char* table() const noexcept { return bytes + table_offset; }
    std::uint64_t table_size() const noexcept { return std::uint64_t{section_count} * blob_layout::section_entry_size; }
};

// A section's bytes; null when the blob has no section of that kind.
struct section_span {
    const unsigned char* data = nullptr;
    std::uint64_t size = 0;
};
struct blob_sections {
    section_span arch, tensors, skeleton, fixed, skeleton_map, prior;
    section_span encoders[4];  // LENC, GENC, LENM, GENM
};

// The tensor table once read_tensor_table accepted it (weights_format.md §5).
struct tensor_table {
    const unsigned char* bytes = nullptr;    // the blob
    const unsigned char* entries = nullptr;  // the TENS section
    std::uint32_t count = 0;

    const unsigned char* entry(std::uint32_t i) const noexcept {
        return entries + blob_layout::tensor_table_header_size +
               static_cast<std::size_t>(i) * blob_layout::tensor_entry_size;
    }
    tensor_info tensor(std::uint32_t i) const noexcept {
        const unsigned char* e = entry(i);
        tensor_info t;
        t.name = reinterpret_cast<const char*>(e);
        t.type = static_cast<nemf::dtype>(load_u32(e + 48));
        t.rank = load_u32(e + 52);
        for (int k = 0; k < 4; ++k) t.shape[k] = load_u32(e + 56 + 4 * k);
        t.data = bytes + load_u64(e + 72);
        t.data_size = load_u64(e + 80);
        const std::uint64_t scale_offset = load_u64(e + 88);
        t.scales = scale_offset != 0 ? reinterpret_cast<const float*>(bytes + scale_offset) : nullptr;
        return t;
    }
    bool find(const char* name, tensor_info& out) const noexcept {
        if (name == nullptr) return false;
        for (std::uint32_t i = 0; i < count; ++i)
            if (std::strncmp(reinterpret_cast<const char*>(entry(i)), name, blob_layout::tensor_name_size) == 0) {
                out = tensor(i);
                return true;
            }
        return false;
    }
};

// weights_format.md §8 steps 1 and 2: the buffer and the header.
inline bool read_header(const void* data, std::size_t size, blob_header& h, result& r) noexcept {
    using namespace blob_layout;
    if (data == nullptr) return fail(r, status::null_argument).text("blob pointer is null"), false;
    if (reinterpret_cast<std::uintptr_t>(data) % min_base_alignment != 0)
        return fail(r, status::misaligned_buffer).text("blob base address must be 16-byte aligned (64 recommended)"),
               false;
    if (size < header_size)
        return fail(r, status::truncated)
                   .text("buffer of ")
                   .num(size)
                   .text(" bytes is shorter than the 64-byte header"),
               false;
    const auto* p = static_cast<const unsigned char*>(data);
    if (load_u32(p) != magic) return fail(r, status::bad_magic).text("not a nemf blob (magic is not 'NEMF')"), false;
    const std::uint32_t tag = load_u32(p + 4);
    if (tag == endian_tag_swapped)
        return fail(r, status::unsupported_endianness)
                   .text("blob is little-endian and this host is big-endian; nemf supports little-endian hosts only"),
               false;
    if (tag != endian_tag)
        return fail(r, status::bad_header).text("endian tag ").hex(tag).text(" is not 0x01020304"), false;
    h.version = load_u32(p + 8);
    if (h.version < static_cast<std::uint32_t>(format_version::first) ||
        h.version > static_cast<std::uint32_t>(format_version::latest))
        return fail(r, status::unsupported_version)
                   .text("format_version ")
                   .num(h.version)
                   .text(" is not supported (this reader knows 1..3)"),
               false;
    if (load_u32(p + 12) != header_size) return fail(r, status::bad_header).text("header_size is not 64"), false;
    h.total = load_u64(p + 16);
    if (h.total < header_size || h.total % alignment != 0)
        return fail(r, status::bad_header).text("total_size ").num(h.total).text(" is not a multiple of 64 >= 64"),
               false;
    if (h.total > size)
        return fail(r, status::truncated)
                   .text("blob says ")
                   .num(h.total)
                   .text(" bytes but the buffer holds ")
                   .num(size),
               false;
    h.bytes = p;
    h.checksum = load_u32(p + 24);
    h.section_count = load_u32(p + 28);
    h.table_offset = load_u64(p + 32);
    if (load_u32(p + 40) != 0) return fail(r, status::bad_header).text("header flags are not zero"), false;
    if (!is_zero(p + 44, 20)) return fail(r, status::bad_header).text("reserved header bytes are not zero"), false;
    return true;
}

// weights_format.md §8 step 3: the checksum, unless the caller trusts its bytes.
inline bool verify_checksum(const blob_header& h, const validate_options& options, result& r) noexcept {
    if (!options.verify_checksum) return true;
    const std::uint32_t actual = blob_checksum(h.bytes, static_cast<std::size_t>(h.total));
    if (actual != h.checksum)
        return fail(r, status::checksum_mismatch)
                   .text("checksum mismatch: stored ")
                   .hex(h.checksum)
                   .text(", computed ")
                   .hex(actual),
               false;
    return true;
}

// weights_format.md §8 step 4 (weights_format.md §3): the section table; finds the sections this reader knows.
inline bool read_section_table(const blob_header& h, blob_sections& out, result& r) noexcept {
    using namespace blob_layout;
    if (h.section_count < 1 || h.section_count > max_sections)
        return fail(r, status::bad_section_table)
                   .text("section_count ")
                   .num(h.section_count)
                   .text(" out of range 1..64"),
               false;
    if (h.table_offset % alignment != 0 || h.table_offset < header_size ||
        !in_blob(h.table_offset, h.table_size(), h.total))
        return fail(r, status::bad_section_table).text("section table outside the blob or misaligned"), false;
    const unsigned char* table = h.table();
    for (std::uint32_t i = 0; i < h.section_count; ++i) {
        const unsigned char* e = table + i * section_entry_size;
        const std::uint32_t kind = load_u32(e);
        const std::uint32_t sversion = load_u32(e + 4);
        const std::uint64_t off = load_u64(e + 8);
        const std::uint64_t sz = load_u64(e + 16);
        char k4[5];
        fourcc_text(kind, k4);
        auto bad = [&]() -> message_writer { return fail(r, status::bad_section_table).text("section ").text(k4); };
        if (load_u64(e + 24) != 0) return bad().text(" reserved field not zero"), false;
        if (off % alignment != 0 || !in_blob(off, sz, h.total) || sz == 0)
            return bad().text(" is empty, misaligned or outside the blob"), false;
        if (overlaps(off, sz, 0, header_size) || overlaps(off, sz, h.table_offset, h.table_size()))
            return bad().text(" overlaps the header or the section table"), false;
        for (std::uint32_t j = 0; j < i; ++j) {
            const unsigned char* o = table + j * section_entry_size;
            if (load_u32(o) == kind) return bad().text(" appears twice"), false;
            if (overlaps(off, sz, load_u64(o + 8), load_u64(o + 16)))
                return bad().text(" overlaps another section"), false;
        }
        section_span* known = kind == kind_arch             ? &out.arch
                              : kind == kind_tensors        ? &out.tensors
                              : kind == kind_skeleton       ? &out.skeleton
                              : kind == kind_local_encoder  ? &out.encoders[0]
                              : kind == kind_global_encoder ? &out.encoders[1]
                              : kind == kind_inbetween_local_encoder  ? &out.encoders[2]
                              : kind == kind_inbetween_global_encoder ? &out.encoders[3]
                              : kind == kind_fixed_point    ? &out.fixed
                              : kind == kind_skeleton_map   ? &out.skeleton_map
                              : kind == kind_prior          ? &out.prior
                                                            : nullptr;  // unknown kinds are skipped
        if (known == nullptr) continue;
        if (sversion != 1) return bad().text(" has layout version ").num(sversion).text(", expected 1"), false;
        if (kind == kind_arch && sz != arch_size)
            return fail(r, status::bad_section_table).text("ARCH size ").num(sz).text(" is not 488"), false;
        *known = section_span{h.bytes + off, sz};
    }
    if (out.arch.data == nullptr) return fail(r, status::missing_section).text("no ARCH section"), false;
    if (out.tensors.data == nullptr) return fail(r, status::missing_section).text("no TENS section"), false;
    return true;
}

// weights_format.md §4.1: layer record i of the ARCH section at `a`, against the fields read before it.
inline bool read_layer_record(const unsigned char* a, std::uint32_t i, architecture& arch, result& r) noexcept {
    auto bad = [&]() -> message_writer { return fail(r, status::bad_architecture).text("ARCH.layer ").num(i); };
    const unsigned char* l = a + 72 + 8 * i;
    if (i >= arch.num_layers) {
        if (!is_zero(l, 8))
            return fail(r, status::bad_architecture).text("ARCH.unused layer record ").num(i).text(" is not zero"),
                   false;
        return true;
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
        if (ended) return bad().text(" input list has a gap"), false;
        if (code > 4 || seen[code]) return bad().text(" input code invalid or repeated"), false;
        seen[code] = true;
        std::uint32_t width = 0;
        switch (static_cast<layer_input>(code)) {
            case layer_input::h:
                if (i == 0) return fail(r, status::bad_architecture).text("ARCH.layer 0 cannot take h"), false;
                li.col_h = col;
                width = arch.hidden;
                break;
            case layer_input::pe:
                li.col_pe = col;
                width = arch.pe_width();
                break;
            case layer_input::z_l:
                if (arch.z_l_size == 0) return bad().text(" takes z_l but z_l_size is 0"), false;
                li.col_z_l = col;
                width = arch.z_l_size;
                break;
            case layer_input::z_g:
                if (arch.z_g_size == 0) return bad().text(" takes z_g but z_g_size is 0"), false;
                li.col_z_g = col;
                width = arch.z_g_size;
                break;
            default: break;
        }
        li.inputs[li.num_inputs++] = static_cast<layer_input>(code);
        const bool latent =
            code == static_cast<std::uint8_t>(layer_input::z_l) || code == static_cast<std::uint8_t>(layer_input::z_g);
        if (latent)
            latent_seen = true;
        else if (latent_seen)
            latent_first = false;
        else
            plain_width += width;
        col += width;
    }
    if (li.num_inputs == 0) return bad().text(" has no inputs"), false;
    li.in_features = col;
    const std::uint8_t lf = l[4];
    if ((lf & ~7u) != 0 || !is_zero(l + 5, 3)) return bad().text(" flags/reserved invalid"), false;
    li.layer_norm = (lf & 1u) != 0;
    li.relu = (lf & 2u) != 0;
    li.latent_apart = (lf & 4u) != 0;  // allowed from format v3 on: read_decoder_tensors checks the version
    li.latent_col = li.in_features;
    if (li.latent_apart) {
        if (!latent_seen) return bad().text(" has flag bit 2 (latent columns apart) but takes no latent"), false;
        if (!latent_first)
            return bad().text(" has flag bit 2 (latent columns apart) but takes h or PE after a latent"), false;
        li.latent_col = plain_width;
    }
    return true;
}

// weights_format.md §4.2: segment record i: inside its head, of the width its meaning needs, overlapping
// no earlier segment of its head, its meaning (unless unused) not repeated.
inline bool read_segment_record(const unsigned char* a, std::uint32_t i, architecture& arch, result& r) noexcept {
    auto bad = [&](const char* what) -> message_writer {
        return fail(r, status::bad_architecture).text("ARCH.").text(what);
    };
    const unsigned char* s = a + 328 + 8 * i;
    if (i >= arch.num_segments) {
        if (!is_zero(s, 8)) return bad("unused segment record ").num(i).text(" is not zero"), false;
        return true;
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
        return bad("segment ").num(i).text(" has ").num(count).text(" channels, meaning needs ").num(expected[s[1]]),
               false;
    for (std::uint32_t j = 0; j < i; ++j) {
        const segment_info& o = arch.segments[j];
        if (o.head == si.head && overlaps(o.first, o.count, si.first, si.count))
            return bad("segments ").num(j).text(" and ").num(i).text(" overlap"), false;
        if (si.meaning != channel_meaning::unused && o.meaning == si.meaning)
            return bad("segment meaning repeated at ").num(i), false;
    }
    return true;
}

// weights_format.md §8 step 5, first part (weights_format.md §4): the ARCH record, 488 bytes at `a`.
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
    if (arch.hidden < 1 || arch.hidden > max_hidden)
        return bad("hidden ").num(arch.hidden).text(" out of range"), false;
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
            return bad("global_head_layer ")
                       .num(arch.global_head_layer)
                       .text(" must be num_layers-1 and after the local head"),
                   false;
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

    for (std::uint32_t i = 0; i < max_layers; ++i)
        if (!read_layer_record(a, i, arch, r)) return false;
    std::uint32_t joint_segments = 0;  // exactly one segment of 6J joint-rotation channels
    for (std::uint32_t i = 0; i < max_segments; ++i) {
        if (!read_segment_record(a, i, arch, r)) return false;
        if (i < arch.num_segments && arch.segments[i].meaning == channel_meaning::joint_rotations_6d) ++joint_segments;
    }
    if (joint_segments != 1) return bad("needs exactly one joint_rotations_6d segment"), false;
    // Joint copies (weights_format.md §4.3).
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

// weights_format.md §5, §5.2: tensor entry i of a TENS section the caller sized; its name, dtype, shape,
// data and scales regions (inside the blob, aligned, overlapping nothing else), scales and, when asked,
// finiteness of its elements.
inline bool read_tensor_entry(const blob_header& h, const unsigned char* tens, std::uint32_t i,
                              const validate_options& options, result& r) noexcept {
    using namespace blob_layout;
    const unsigned char* p = h.bytes;
    const unsigned char* e = tens + tensor_table_header_size + std::size_t{i} * tensor_entry_size;
    if (!valid_name(e, tensor_name_size))
        return fail(r, status::bad_tensor_table).text("tensor ").num(i).text(" has an invalid name"), false;
    const std::uint32_t dt = load_u32(e + 48);
    const std::uint32_t rank = load_u32(e + 52);
    auto where = [&](status s) -> message_writer {
        return fail(r, s).text("tensor '").text_n(reinterpret_cast<const char*>(e), tensor_name_size).text("': ");
    };
    if (dt < 1 || dt > 5) return where(status::bad_tensor_table).text("dtype ").num(dt).text(" unknown"), false;
    const auto type = static_cast<nemf::dtype>(dt);
    if (h.version < 2 && type != dtype::f32)
        return where(status::unsupported_dtype)
                   .text("dtype ")
                   .num(dt)
                   .text(" (")
                   .text(dtype_name(type))
                   .text(") needs format version 2; a version-1 blob holds f32 only"),
               false;
    if (rank < 1 || rank > 4)
        return where(status::bad_tensor_table).text("rank ").num(rank).text(" out of range 1..4"), false;
    std::uint64_t elements = 1;
    for (std::uint32_t d = 0; d < 4; ++d) {
        const std::uint32_t s = load_u32(e + 56 + 4 * d);
        if (d < rank) {
            if (s == 0) return where(status::bad_tensor_table).text("zero-sized dimension"), false;
            elements *= s;  // <= (2^32)^4 would overflow, so bound as we go
            if (elements > h.total) return where(status::bad_tensor).text("larger than the blob"), false;
        } else if (s != 0) {
            return where(status::bad_tensor_table).text("shape entries beyond rank are not zero"), false;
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
        return where(status::bad_tensor_table).text("scale_offset must be 0 for ").text(dtype_name(type)), false;
    if (sz != elements * esize)
        return where(status::bad_tensor).text("data_size ").num(sz).text(" is not ").num(elements * esize), false;
    if (off % alignment != 0 || !in_blob(off, sz, h.total))
        return where(status::bad_tensor).text("data misaligned or outside the blob"), false;
    if (scaled && (scale_off == 0 || scale_off % alignment != 0 || !in_blob(scale_off, scale_sz, h.total)))
        return where(status::bad_tensor)
                   .text(dtype_name(type))
                   .text(" needs ")
                   .num(rows)
                   .text(" row scales at a 64-aligned scale_offset inside the blob"),
               false;
    // The tensor's regions (data and, for int8 / int16, its scales) against everything else.
    const std::uint64_t reg_off[2] = {off, scale_off}, reg_sz[2] = {sz, scale_sz};
    for (int g = 0; g < (scaled ? 2 : 1); ++g) {
        const char* what = g == 0 ? "data" : "scales";
        if (overlaps(reg_off[g], reg_sz[g], 0, header_size) ||
            overlaps(reg_off[g], reg_sz[g], h.table_offset, h.table_size()))
            return where(status::bad_tensor).text(what).text(" overlaps the header or the section table"), false;
        for (std::uint32_t s = 0; s < h.section_count; ++s) {
            const unsigned char* se = h.table() + s * section_entry_size;
            if (overlaps(reg_off[g], reg_sz[g], load_u64(se + 8), load_u64(se + 16)))
                return where(status::bad_tensor).text(what).text(" overlaps a section"), false;
        }
    }
    if (scaled && overlaps(off, sz, scale_off, scale_sz))
        return where(status::bad_tensor).text("scales overlap the tensor's data"), false;
    for (std::uint32_t j = 0; j < i; ++j) {
        const unsigned char* o = tens + tensor_table_header_size + std::size_t{j} * tensor_entry_size;
        if (std::memcmp(o, e, tensor_name_size) == 0)
            return where(status::bad_tensor_table).text("name appears twice"), false;
        const auto otype = static_cast<nemf::dtype>(load_u32(o + 48));  // validated already
        const std::uint64_t o_reg_off[2] = {load_u64(o + 72), load_u64(o + 88)};
        const std::uint64_t o_reg_sz[2] = {load_u64(o + 80),
                                           dtype_has_scales(otype) ? std::uint64_t{load_u32(o + 56)} * 4 : 0};
        for (int g = 0; g < 2; ++g)
            for (int k = 0; k < 2; ++k)
                if (overlaps(reg_off[g], reg_sz[g], o_reg_off[k], o_reg_sz[k]))
                    return where(status::bad_tensor).text(g == 0 ? "data" : "scales").text(" overlaps another tensor"),
                           false;
    }
    if (scaled) {  // scales are always checked: a zero, negative or NaN scale is never a valid model
        for (std::uint32_t k = 0; k < rows; ++k) {
            const float sc = load_f32(p + scale_off + 4 * k);
            if (!(std::isfinite(sc) && sc > 0.0f))
                return where(status::bad_tensor).text("row scale ").num(k).text(" is not finite and > 0"), false;
        }
    }
    if (options.verify_finite) {
        const unsigned char* d = p + off;
        if (type == dtype::f32) {
            for (std::uint64_t k = 0; k < elements; ++k)
                if (!std::isfinite(load_f32(d + 4 * k)))
                    return where(status::non_finite_weights).text("element ").num(k).text(" is not finite"), false;
        } else if (type == dtype::f16 || type == dtype::bf16) {
            for (std::uint64_t k = 0; k < elements; ++k) {
                std::uint16_t bits;
                std::memcpy(&bits, d + 2 * k, 2);
                if (type == dtype::f16 ? !is_finite_f16(bits) : !is_finite_bf16(bits))
                    return where(status::non_finite_weights).text("element ").num(k).text(" is not finite"), false;
            }
        }
    }
    return true;
}

// weights_format.md §8 step 5, second part (weights_format.md §5): the TENS section and every entry of it.
inline bool read_tensor_table(const blob_header& h, section_span tens, const validate_options& options,
                              tensor_table& out, result& r) noexcept {
    using namespace blob_layout;
    auto bad = [&]() -> message_writer { return fail(r, status::bad_tensor_table); };
    if (tens.size < tensor_table_header_size) return bad().text("TENS smaller than its header"), false;
    const std::uint32_t count = load_u32(tens.data);
    if (count < 1 || count > max_tensors)
        return bad().text("tensor count ").num(count).text(" out of range 1..4096"), false;
    if (load_u32(tens.data + 4) != tensor_entry_size || load_u64(tens.data + 8) != 0)
        return bad().text("TENS entry_size is not 96 or reserved is not zero"), false;
    if (tens.size != tensor_table_header_size + std::uint64_t{count} * tensor_entry_size)
        return bad().text("TENS size does not match ").num(count).text(" entries"), false;
    for (std::uint32_t i = 0; i < count; ++i)
        if (!read_tensor_entry(h, tens.data, i, options, r)) return false;
    out = tensor_table{h.bytes, tens.data, count};
    return true;
}

// The weights, biases and LayerNorm parameters of the decoder, resolved by read_decoder_tensors.
struct decoder_tensors {
    weight_view local_weights, global_weights;
    const float* local_bias = nullptr;
    const float* global_bias = nullptr;
    nemf::dtype weight_type = nemf::dtype::f32;  // of the first weight matrix
    bool mixed = false;                          // some weight matrix has another dtype
};

// A tensor named `name` of shape (rows) when cols = 0, else (rows, cols).
inline bool find_shaped(const tensor_table& tt, const char* name, std::uint32_t rows, std::uint32_t cols,
                        tensor_info& t, result& r) noexcept {
    if (!tt.find(name, t))
        return fail(r, status::missing_tensor).text("tensor '").text(name).text("' is missing"), false;
    const bool is_vector = cols == 0;
    const bool shape_ok =
        is_vector ? (t.rank == 1 && t.shape[0] == rows) : (t.rank == 2 && t.shape[0] == rows && t.shape[1] == cols);
    if (!shape_ok) {
        auto w = fail(r, status::shape_mismatch).text("tensor '").text(name).text("' has shape (");
        for (std::uint32_t d = 0; d < t.rank; ++d) w.text(d ? "," : "").num(t.shape[d]);
        w.text("), architecture needs (").num(rows);
        if (!is_vector) w.text(",").num(cols);
        w.text(")");
        return false;
    }
    return true;
}
// A vector (bias, LayerNorm): f32 in every format version.
inline bool find_vector(const tensor_table& tt, const char* name, std::uint32_t rows, const float*& ptr,
                        result& r) noexcept {
    tensor_info t;
    if (!find_shaped(tt, name, rows, 0, t, r)) return false;
    if (t.type != dtype::f32)
        return fail(r, status::unsupported_dtype)
                   .text("tensor '")
                   .text(name)
                   .text("' is ")
                   .text(dtype_name(t.type))
                   .text("; biases and LayerNorm parameters must be f32"),
               false;
    ptr = static_cast<const float*>(t.data);
    return true;
}
// A weight matrix in any precision; records its dtype in `d`.
inline bool find_weights(const tensor_table& tt, const char* name, std::uint32_t rows, std::uint32_t cols,
                         weight_view& view, bool& first, decoder_tensors& d, result& r) noexcept {
    tensor_info t;
    if (!find_shaped(tt, name, rows, cols, t, r)) return false;
    view.type = t.type;
    view.data = t.data;
    view.scales = t.scales;
    view.rows = rows;
    view.cols = cols;
    view.stride = cols;
    if (first)
        d.weight_type = t.type;
    else if (t.type != d.weight_type)
        d.mixed = true;
    first = false;
    return true;
}

// weights_format.md §8 step 5, last part (weights_format.md §5.1): every tensor the decoder needs, with the shape the
// architecture implies; fills the blocks' views in `a` (splitting them at latent_col for flag bit 2).
inline bool read_decoder_tensors(const tensor_table& tt, std::uint32_t version, architecture& a, decoder_tensors& d,
                                 result& r) noexcept {
    bool first = true;
    char name[blob_layout::tensor_name_size];
    for (std::uint32_t i = 0; i < a.num_layers; ++i) {
        layer_info& l = a.layers[i];
        if (!find_weights(tt, indexed_name(name, "mlp.", i, ".fc.weight"), a.hidden, l.in_features, l.weights, first, d,
                          r))
            return false;
        if (l.latent_apart) {  // [h, PE] columns (hidden, latent_col) first, then the latent ones
            if (version < static_cast<std::uint32_t>(format_version::v3))
                return fail(r, status::bad_architecture)
                           .text("ARCH: layer ")
                           .num(i)
                           .text(
                               " stores its latent columns apart (flag bit 2), which needs format version 3; this blob "
                               "is version ")
                           .num(version),
                       false;
            const std::uint32_t k = l.latent_col;
            l.latent_weights = l.weights;
            l.latent_weights.data = static_cast<const unsigned char*>(l.weights.data) +
                                    std::size_t{a.hidden} * k * dtype_size(l.weights.type);
            l.latent_weights.cols = l.in_features - k;
            l.latent_weights.stride = l.in_features - k;
            l.weights.cols = k;
            l.weights.stride = k;
        }
        l.weight = l.weights.f32();
        if (!find_vector(tt, indexed_name(name, "mlp.", i, ".fc.bias"), a.hidden, l.bias, r)) return false;
        if (l.layer_norm) {
            if (!find_vector(tt, indexed_name(name, "mlp.", i, ".norm_layer.weight"), a.hidden, l.ln_weight, r))
                return false;
            if (!find_vector(tt, indexed_name(name, "mlp.", i, ".norm_layer.bias"), a.hidden, l.ln_bias, r))
                return false;
        }
    }
    if (!find_weights(tt, "local_linear.0.weight", a.local_out, a.hidden, d.local_weights, first, d, r)) return false;
    if (!find_vector(tt, "local_linear.0.bias", a.local_out, d.local_bias, r)) return false;
    if (a.has_global_head()) {
        if (!find_weights(tt, "global_linear.0.weight", a.global_out, a.hidden, d.global_weights, first, d, r))
            return false;
        if (!find_vector(tt, "global_linear.0.bias", a.global_out, d.global_bias, r)) return false;
    }
    return true;
}

// weights_format.md §8 step 6 (weights_format.md §6): the SKEL section, whose joint count must be ARCH's.
inline bool read_skeleton(section_span skel, const architecture& a, skeleton_view& out, result& r) noexcept {
    using namespace blob_layout;
    auto bad = [&]() -> message_writer { return fail(r, status::bad_skeleton).text("SKEL: "); };
    if (skel.size < 16) return bad().text("smaller than its header"), false;
    const std::uint32_t j = load_u32(skel.data);
    if (j != a.num_joints)
        return bad().text("num_joints ").num(j).text(" differs from ARCH.num_joints ").num(a.num_joints), false;
    if (skel.size != 16 + 48ull * j) return bad().text("size ").num(skel.size).text(" is not 16+48*J"), false;
    const std::uint32_t up = load_u32(skel.data + 4);
    if (up > 2) return bad().text("up_axis ").num(up).text(" is not 0, 1 or 2"), false;
    if (load_u32(skel.data + 8) != joint_name_size || load_u32(skel.data + 12) != 0)
        return bad().text("name_size is not 32 or reserved is not zero"), false;
    const unsigned char* parents = skel.data + 16;
    for (std::uint32_t k = 0; k < j; ++k) {
        const auto parent = static_cast<std::int32_t>(load_u32(parents + 4 * k));
        if ((k == 0 && parent != -1) || (k > 0 && (parent < 0 || parent >= static_cast<std::int32_t>(k))))
            return bad()
                       .text("joint ")
                       .num(k)
                       .text(" has parent ")
                       .snum(parent)
                       .text(" (needs -1 for the root, else 0 <= parent < joint)"),
                   false;
    }
    const unsigned char* offsets = parents + 4ull * j;
    for (std::uint32_t k = 0; k < 3 * j; ++k)
        if (!std::isfinite(load_f32(offsets + 4ull * k))) return bad().text("offset is not finite"), false;
    const unsigned char* names = offsets + 12ull * j;
    for (std::uint32_t k = 0; k < j; ++k)
        if (!valid_name(names + 32ull * k, joint_name_size))
            return bad().text("joint ").num(k).text(" has an invalid name"), false;
    out.num_joints = j;
    out.up_axis = up;
    out.parents = reinterpret_cast<const std::int32_t*>(parents);
    out.offsets = reinterpret_cast<const float*>(offsets);
    out.names = reinterpret_cast<const char*>(names);
    return true;
}

// weights_format.md §11: the SMAP section is 2..65536 bytes of UTF-8 text (no NUL, no control character
// but tab, LF and CR, no DEL) whose first non-blank character is '{'. Its JSON is the tools' to read.
inline bool read_skeleton_map(section_span s, const char*& text, std::size_t& size, result& r) noexcept {
    auto bad = [&]() -> message_writer { return fail(r, status::bad_skeleton).text("SMAP: "); };
    if (s.size < 2 || s.size > 65536) return bad().text("size ").num(s.size).text(" is not in 2..65536"), false;
    const unsigned char* p = s.data;
    const std::size_t n = static_cast<std::size_t>(s.size);
    bool seen_brace = false;
    for (std::size_t i = 0; i < n;) {
        const unsigned char c = p[i];
        if (c < 0x80) {
            if ((c < 0x20 && c != '\t' && c != '\n' && c != '\r') || c == 0x7f)
                return bad().text("control character at byte ").num(i), false;
            if (!seen_brace && c != ' ' && c != '\t' && c != '\n' && c != '\r') {
                if (c != '{') return bad().text("does not start with '{'"), false;
                seen_brace = true;
            }
            ++i;
            continue;
        }
        // A UTF-8 sequence of 2..4 bytes, shortest form, no surrogates, at most U+10FFFF.
        const std::size_t len = (c & 0xe0) == 0xc0 ? 2 : (c & 0xf0) == 0xe0 ? 3 : (c & 0xf8) == 0xf0 ? 4 : 0;
        if (len == 0 || i + len > n) return bad().text("invalid UTF-8 at byte ").num(i), false;
        std::uint32_t cp = c & (len == 2 ? 0x1fu : len == 3 ? 0x0fu : 0x07u);
        for (std::size_t k = 1; k < len; ++k) {
            if ((p[i + k] & 0xc0) != 0x80) return bad().text("invalid UTF-8 at byte ").num(i), false;
            cp = (cp << 6) | (p[i + k] & 0x3fu);
        }
        const std::uint32_t least = len == 2 ? 0x80u : len == 3 ? 0x800u : 0x10000u;
        if (cp < least || cp > 0x10ffffu || (cp >= 0xd800u && cp <= 0xdfffu))
            return bad().text("invalid UTF-8 at byte ").num(i), false;
        if (!seen_brace) return bad().text("does not start with '{'"), false;
        i += len;
    }
    if (!seen_brace) return bad().text("does not start with '{'"), false;
    text = reinterpret_cast<const char*>(p);
    size = n;
    return true;
}

// weights_format.md §12: the PRIO section, a Gaussian prior over z = [z_l, z_g] (dim = z_l_size + z_g_size):
// a 32-byte header (u32 z_l_size, u32 z_g_size, both ARCH's; u32 rank k in 0..dim; u32 flags = 0; 16 zero
// bytes), then f32 mean[dim], f32 scale[dim] (each finite and >= 0) and f32 factor[k][dim] (finite); the
// size is exactly 32 + 4 dim (2 + k). The values are checked whatever verify_finite says: the prior is small.
inline bool read_prior(section_span s, const architecture& a, prior_view& out, result& r) noexcept {
    using namespace blob_layout;
    auto bad = [&]() -> message_writer { return fail(r, status::bad_prior).text("PRIO: "); };
    if (s.size < prior_header_size) return bad().text("size ").num(s.size).text(" is smaller than its 32-byte header"), false;
    const std::uint32_t zl = load_u32(s.data), zg = load_u32(s.data + 4), k = load_u32(s.data + 8);
    if (zl != a.z_l_size || zg != a.z_g_size)
        return bad().text("latent sizes ").num(zl).text(" + ").num(zg).text(" differ from ARCH's ").num(a.z_l_size)
                   .text(" + ").num(a.z_g_size),
               false;
    const std::uint32_t dim = zl + zg;
    if (dim == 0) return bad().text("the model has no latent"), false;
    if (k > dim) return bad().text("rank ").num(k).text(" exceeds the latent size ").num(dim), false;
    if (load_u32(s.data + 12) != 0 || !is_zero(s.data + 16, 16))
        return bad().text("flags or reserved bytes are not zero"), false;
    const std::uint64_t expected = prior_header_size + 4ull * dim * (2ull + k);
    if (s.size != expected) return bad().text("size ").num(s.size).text(" is not 32 + 4 dim (2 + rank) = ").num(expected), false;
    const unsigned char* v = s.data + prior_header_size;
    for (std::uint64_t i = 0; i < std::uint64_t{dim} * (2ull + k); ++i) {
        const float x = load_f32(v + 4 * i);
        if (!std::isfinite(x)) return bad().text("value ").num(i).text(" is not finite"), false;
        if (i >= dim && i < 2ull * dim && x < 0.0f) return bad().text("scale ").num(i - dim).text(" is negative"), false;
    }
    out.dim = dim;
    out.rank = k;
    out.mean = reinterpret_cast<const float*>(v);
    out.scale = out.mean + dim;
    out.factor = out.scale + dim;
    return true;
}

}  // namespace detail
}  // namespace nemf
