// nemf: error codes, readable error results and the debug assert policy.
//
// Nothing in nemf throws, aborts or prints on bad input. Functions that can see untrusted data
// (model::create, bind) return a `result`: a status code plus a message written into the result
// itself, so that no allocation is needed. Hot per-frame calls return a bare `status`.
#pragma once

#include <cstddef>
#include <cstdint>

// NEMF_ASSERT checks programming errors in hot paths (TFLM's rule: validate once, assert in the hot
// path). It is off unless NEMF_ENABLE_ASSERTS is defined; a host may also define NEMF_ASSERT itself
// (to its engine's assert, for example) before including nemf.
#ifndef NEMF_ASSERT
#if defined(NEMF_ENABLE_ASSERTS)
#include <cassert>
#define NEMF_ASSERT(cond) assert(cond)
#else
#define NEMF_ASSERT(cond) ((void)0)
#endif
#endif

namespace nemf {

enum class status : std::uint32_t {
    ok = 0,
    null_argument,           // a required pointer was null
    misaligned_buffer,       // blob base not 16-aligned
    truncated,               // buffer shorter than the header or than total_size
    bad_magic,               // not a .nemf blob
    unsupported_endianness,  // blob or host is not little-endian
    unsupported_version,     // format_version unknown to this reader
    bad_header,              // header fields inconsistent or reserved bytes set
    checksum_mismatch,       // CRC-32 differs: the bytes are corrupt
    bad_section_table,       // section table or a section out of bounds, misaligned, overlapping
    missing_section,         // ARCH or TENS absent
    bad_architecture,        // ARCH record violates the format's rules
    bad_tensor_table,        // TENS header or entry malformed
    missing_tensor,          // a tensor the decoder needs is absent
    bad_tensor,              // tensor data out of bounds, misaligned, wrong size or overlapping
    shape_mismatch,          // tensor shape differs from what the architecture implies
    unsupported_dtype,       // dtype reserved for a later version
    bad_skeleton,            // SKEL section malformed
    non_finite_weights,      // a weight the decoder reads is NaN or infinite
    invalid_model,           // the model object was never created successfully
    buffer_too_small,        // caller memory (binding, workspace, output) too small
    bad_latent_size,         // z_l / z_g length differs from the model's
    binding_mismatch,        // binding made for another model, or never made
    non_finite_input,        // t or z is NaN or infinite
    non_finite_output,       // the network produced NaN or infinity (weights out of range)
    bad_argument,            // another argument out of range
    bad_encoder,             // LENC / GENC / LENM / GENM encoder program malformed
    bad_fixed_point,         // FXPT (integer-only decoder) section malformed
    bad_prior,               // PRIO (latent prior) section malformed
};

// Stable, human-readable name of a status code.
constexpr const char* status_name(status s) noexcept {
    switch (s) {
        case status::ok: return "ok";
        case status::null_argument: return "null_argument";
        case status::misaligned_buffer: return "misaligned_buffer";
        case status::truncated: return "truncated";
        case status::bad_magic: return "bad_magic";
        case status::unsupported_endianness: return "unsupported_endianness";
        case status::unsupported_version: return "unsupported_version";
        case status::bad_header: return "bad_header";
        case status::checksum_mismatch: return "checksum_mismatch";
        case status::bad_section_table: return "bad_section_table";
        case status::missing_section: return "missing_section";
        case status::bad_architecture: return "bad_architecture";
        case status::bad_tensor_table: return "bad_tensor_table";
        case status::missing_tensor: return "missing_tensor";
        case status::bad_tensor: return "bad_tensor";
        case status::shape_mismatch: return "shape_mismatch";
        case status::unsupported_dtype: return "unsupported_dtype";
        case status::bad_skeleton: return "bad_skeleton";
        case status::bad_encoder: return "bad_encoder";
        case status::non_finite_weights: return "non_finite_weights";
        case status::invalid_model: return "invalid_model";
        case status::buffer_too_small: return "buffer_too_small";
        case status::bad_latent_size: return "bad_latent_size";
        case status::binding_mismatch: return "binding_mismatch";
        case status::non_finite_input: return "non_finite_input";
        case status::non_finite_output: return "non_finite_output";
        case status::bad_argument: return "bad_argument";
        case status::bad_fixed_point: return "bad_fixed_point";
        case status::bad_prior: return "bad_prior";
    }
    return "unknown_status";
}

// A status plus a message that names what was wrong ("tensor 'mlp.3.fc.weight' has shape ...").
// The message lives inside the object: no allocation, safe to copy, always NUL-terminated.
struct result {
    static constexpr std::size_t message_capacity = 200;

    status code = status::ok;
    char message[message_capacity] = {};

    bool ok() const noexcept { return code == status::ok; }
    explicit operator bool() const noexcept { return ok(); }
};

// A failed result with `code` and `message` (copied, cut to result::message_capacity - 1 characters;
// null gives an empty message), for callers that report their own errors in nemf's result type.
inline result make_error(status code, const char* message) noexcept;

}  // namespace nemf

#include "nemf/detail/message_writer.hpp"
