// nemf: storage precisions of weight tensors (weights_format.md §5.2) and the read-only view of a
// weight matrix in any of them.
//
// Weights may be stored as f32, f16 (IEEE binary16), bf16 (the top 16 bits of an f32), or as int8 /
// int16 with one f32 scale per row (per output channel): W[r, c] = q[r, c] * scale[r]. Activations,
// biases and LayerNorm parameters stay f32; the kernels convert weights to f32 in registers.
//
// A weight_view is what the kernels (kernels.hpp) and the decoder read: element (r, c) of a view is
// at index r * stride + c of `data`, in the view's dtype, and row r's scale (int8 / int16 only) is
// scales[r]. Views are cheap values; rows() and columns() make sub-views without copying.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>

namespace nemf {

enum class dtype : std::uint32_t {
    f32 = 1,
    f16 = 2,   // IEEE-754 binary16 (format version 2)
    bf16 = 3,  // bfloat16: the high half of an f32 (format version 2)
    i8 = 4,    // int8 with per-row f32 scales (format version 2)
    i16 = 5,   // int16 with per-row f32 scales (format version 2)
};

// Bytes of one element; 0 for an unknown code.
constexpr std::size_t dtype_size(dtype t) noexcept {
    return t == dtype::f32 ? 4 : (t == dtype::f16 || t == dtype::bf16 || t == dtype::i16) ? 2 : t == dtype::i8 ? 1 : 0;
}
constexpr bool dtype_has_scales(dtype t) noexcept { return t == dtype::i8 || t == dtype::i16; }
// The names the converter's --precision option uses.
constexpr const char* dtype_name(dtype t) noexcept {
    return t == dtype::f32    ? "f32"
           : t == dtype::f16  ? "f16"
           : t == dtype::bf16 ? "bf16"
           : t == dtype::i8   ? "int8"
           : t == dtype::i16  ? "int16"
                              : "unknown";
}

// Storage element types, distinct from std::uint16_t so that kernels can be selected by type.
struct f16_t {
    std::uint16_t bits;
};
struct bf16_t {
    std::uint16_t bits;
};

// Exact conversions to f32 (every f16 and bf16 value is an f32 value).
inline float to_float(float x) noexcept { return x; }
inline float to_float(std::int8_t x) noexcept { return static_cast<float>(x); }
inline float to_float(std::int16_t x) noexcept { return static_cast<float>(x); }
inline float to_float(bf16_t x) noexcept {
    const std::uint32_t bits = std::uint32_t{x.bits} << 16;
    float f;
    std::memcpy(&f, &bits, 4);
    return f;
}
inline float to_float(f16_t x) noexcept {
    const std::uint32_t sign = std::uint32_t{x.bits & 0x8000u} << 16;
    const std::uint32_t exponent = (x.bits >> 10) & 0x1Fu;
    const std::uint32_t mantissa = x.bits & 0x3FFu;
    std::uint32_t bits;
    if (exponent == 0) {
        // Zero or subnormal: mantissa * 2^-24, exact in f32.
        const float v = static_cast<float>(mantissa) * 5.9604644775390625e-8f;
        std::memcpy(&bits, &v, 4);
        bits |= sign;
    } else if (exponent == 31) {
        bits = sign | 0x7F800000u | (mantissa << 13);  // inf / NaN
    } else {
        bits = sign | ((exponent + 112u) << 23) | (mantissa << 13);
    }
    float f;
    std::memcpy(&f, &bits, 4);
    return f;
}
// Whether a stored element is finite (f16 / bf16 exponents all ones are inf or NaN).
inline bool is_finite_f16(std::uint16_t bits) noexcept { return ((bits >> 10) & 0x1Fu) != 0x1Fu; }
inline bool is_finite_bf16(std::uint16_t bits) noexcept { return ((bits >> 7) & 0xFFu) != 0xFFu; }

// A row-major weight matrix (or a block of one) in any storage precision.
struct weight_view {
    dtype type = dtype::f32;
    const void* data = nullptr;      // element (r, c) at index r * stride + c, of type `type`
    const float* scales = nullptr;   // i8 / i16: scale of row r is scales[r]; null for the float types
    std::uint32_t rows = 0;
    std::uint32_t cols = 0;
    std::size_t stride = 0;          // elements from one row to the next (>= cols)

    bool valid() const noexcept { return data != nullptr; }
    // The data as f32, or null when the view holds another precision.
    const float* f32() const noexcept { return type == dtype::f32 ? static_cast<const float*>(data) : nullptr; }
    // Rows [r0, r0 + n) of this view.
    weight_view row_block(std::uint32_t r0, std::uint32_t n) const noexcept {
        weight_view v = *this;
        v.data = static_cast<const unsigned char*>(data) + static_cast<std::size_t>(r0) * stride * dtype_size(type);
        v.scales = scales ? scales + r0 : nullptr;
        v.rows = n;
        return v;
    }
    // Columns [c0, c0 + n) of this view (same rows and scales).
    weight_view columns(std::uint32_t c0, std::uint32_t n) const noexcept {
        weight_view v = *this;
        v.data = static_cast<const unsigned char*>(data) + static_cast<std::size_t>(c0) * dtype_size(type);
        v.cols = n;
        return v;
    }
    // W[r, c] as f32 (one element; the kernels convert whole vectors).
    float at(std::uint32_t r, std::uint32_t c) const noexcept {
        const std::size_t i = static_cast<std::size_t>(r) * stride + c;
        switch (type) {
            case dtype::f32: return static_cast<const float*>(data)[i];
            case dtype::f16: return to_float(static_cast<const f16_t*>(data)[i]);
            case dtype::bf16: return to_float(static_cast<const bf16_t*>(data)[i]);
            case dtype::i8: return to_float(static_cast<const std::int8_t*>(data)[i]) * scales[r];
            case dtype::i16: return to_float(static_cast<const std::int16_t*>(data)[i]) * scales[r];
        }
        return 0.0f;
    }
};

}  // namespace nemf
