// nemf::detail: the argument checks that bind (field.hpp) and fixed::bind (fixed_point.hpp) share.
// Included by nemf/blob.hpp after its declarations.
#pragma once

#include <cstddef>
#include <cstdint>

namespace nemf {
namespace detail {

// The latent counts against the architecture, then the pointers (null only for an empty latent).
// False with `r` filled on the first failure.
inline bool check_latent_arguments(const architecture& a, const void* z_l, std::size_t z_l_count, const void* z_g,
                                   std::size_t z_g_count, result& r) noexcept {
    if (z_l_count != a.z_l_size)
        return fail(r, status::bad_latent_size)
                   .text("z_l has ")
                   .num(z_l_count)
                   .text(" values, the model needs ")
                   .num(a.z_l_size),
               false;
    if (z_g_count != a.z_g_size)
        return fail(r, status::bad_latent_size)
                   .text("z_g has ")
                   .num(z_g_count)
                   .text(" values, the model needs ")
                   .num(a.z_g_size),
               false;
    if ((z_l_count && !z_l) || (z_g_count && !z_g))
        return fail(r, status::null_argument).text("latent pointer is null"), false;
    return true;
}

// The caller's binding memory: non-null, 4-aligned, at least `needed` bytes. False with `r` filled otherwise.
inline bool check_binding_memory(const void* memory, std::size_t memory_bytes, std::size_t needed, result& r) noexcept {
    if (memory == nullptr) return fail(r, status::null_argument).text("binding memory is null"), false;
    if (reinterpret_cast<std::uintptr_t>(memory) % 4 != 0)
        return fail(r, status::misaligned_buffer).text("binding memory must be 4-byte aligned"), false;
    if (memory_bytes < needed)
        return fail(r, status::buffer_too_small)
                   .text("binding memory holds ")
                   .num(memory_bytes)
                   .text(" bytes, needs ")
                   .num(needed),
               false;
    return true;
}

}  // namespace detail
}  // namespace nemf
