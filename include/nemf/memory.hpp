// nemf: the memory layer — sizes and alignment of caller-provided workspaces.
//
// Contract:
// * Every part of a workspace nemf carves out starts on a cache line (`cache_line_bytes`), so the
//   SIMD kernels may use aligned loads and two parts never share a line.
// * Sizes in floats are rounded to whole cache lines with `round_floats`; the workspace size
//   functions add at most `cache_line_bytes` for the alignment of the caller's pointer, which
//   `align_up` then consumes.
// * Nothing here allocates, throws or reads memory; pointers are only compared and offset.
#pragma once

#include <cstddef>
#include <cstdint>

namespace nemf {

// Alignment, in bytes, of every workspace part (one cache line on the targets nemf supports).
constexpr std::size_t cache_line_bytes = 64;

// The smallest multiple of `multiple` that is >= n. Precondition: multiple > 0.
constexpr std::size_t round_up(std::size_t n, std::size_t multiple) noexcept {
    return (n + multiple - 1) / multiple * multiple;
}

// n floats rounded up to whole 64-byte cache lines (a multiple of 16 floats).
constexpr std::size_t round_floats(std::size_t n) noexcept { return round_up(n, 16); }

// Bytes from p to the next address that is a multiple of `alignment` (0 when p is aligned already).
// Precondition: alignment > 0.
inline std::size_t align_padding(const void* p, std::size_t alignment = cache_line_bytes) noexcept {
    const auto addr = reinterpret_cast<std::uintptr_t>(p);
    return static_cast<std::size_t>((alignment - addr % alignment) % alignment);
}

// p advanced by align_padding(p, alignment) bytes: the first aligned address at or after p.
inline void* align_up(void* p, std::size_t alignment = cache_line_bytes) noexcept {
    return static_cast<unsigned char*>(p) + align_padding(p, alignment);
}
inline const void* align_up(const void* p, std::size_t alignment = cache_line_bytes) noexcept {
    return static_cast<const unsigned char*>(p) + align_padding(p, alignment);
}

// Whether p is a multiple of `alignment`. Precondition: alignment > 0.
inline bool is_aligned(const void* p, std::size_t alignment) noexcept { return align_padding(p, alignment) == 0; }

}  // namespace nemf
