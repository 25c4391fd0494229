// nemf::detail: the raw byte layout of a blob (weights_format.md §2 to §7 and §10) and the byte readers the
// section readers use. Included by nemf/blob.hpp before its declarations; it needs nothing else of nemf.
//
// Every reader here takes a pointer the caller has already bounds-checked and reads through memcpy, so that
// no field needs to be aligned.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>

namespace nemf {
namespace blob_layout {
// File header (§2) and section table (§3).
constexpr std::uint32_t endian_tag = 0x01020304u;
constexpr std::uint32_t endian_tag_swapped = 0x04030201u;
constexpr std::size_t header_size = 64;
constexpr std::size_t section_entry_size = 32;
// Record sizes of ARCH (§4), TENS (§5), SKEL names (§6), LENC / GENC (§7) and FXPT (§10).
constexpr std::size_t arch_size = 488;
constexpr std::size_t tensor_table_header_size = 16;
constexpr std::size_t tensor_entry_size = 96;
constexpr std::size_t tensor_name_size = 48;
constexpr std::size_t joint_name_size = 32;
constexpr std::size_t encoder_header_size = 32;
constexpr std::size_t encoder_op_size = 48;
constexpr std::size_t fixed_header_size = 32;
constexpr std::size_t fixed_layer_record_size = 32;
constexpr std::size_t fixed_head_record_size = 20;

// Section kinds: four ASCII bytes read as a little-endian u32.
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
constexpr std::uint32_t kind_inbetween_local_encoder = fourcc('L', 'E', 'N', 'M');   // §13
constexpr std::uint32_t kind_inbetween_global_encoder = fourcc('G', 'E', 'N', 'M');  // §13
constexpr std::uint32_t kind_fixed_point = fourcc('F', 'X', 'P', 'T');
constexpr std::uint32_t kind_skeleton_map = fourcc('S', 'M', 'A', 'P');
constexpr std::uint32_t kind_prior = fourcc('P', 'R', 'I', 'O');
constexpr std::uint32_t prior_header_size = 32;  // weights_format.md §12
}  // namespace blob_layout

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
// [offset, offset + size) lies inside a blob of `total` bytes (without overflow).
inline bool in_blob(std::uint64_t offset, std::uint64_t size, std::uint64_t total) noexcept {
    return offset <= total && size <= total - offset;
}
// A name field of `capacity` bytes: 1 .. capacity-1 printable ASCII characters, then NUL padding.
inline bool valid_name(const unsigned char* name, std::size_t capacity) noexcept {
    std::size_t n = 0;
    while (n < capacity && name[n] != 0) {
        if (name[n] < 32 || name[n] > 126) return false;
        ++n;
    }
    if (n == 0 || n == capacity) return false;
    return is_zero(name + n, capacity - n);
}
// A section kind as four printable characters ('?' for the others), for messages.
inline const char* fourcc_text(std::uint32_t kind, char (&out)[5]) noexcept {
    for (int i = 0; i < 4; ++i) {
        const char c = static_cast<char>((kind >> (8 * i)) & 0xFFu);
        out[i] = (c >= 32 && c < 127) ? c : '?';
    }
    out[4] = '\0';
    return out;
}
// Writes "prefix{i}suffix" into out (for tensor names such as "mlp.3.fc.weight").
inline const char* indexed_name(char (&out)[blob_layout::tensor_name_size], const char* prefix, std::uint32_t i,
                                const char* suffix) noexcept {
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

// The table of CRC-32 (IEEE, reflected polynomial 0xEDB88320), built at compile time.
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
}  // namespace nemf
