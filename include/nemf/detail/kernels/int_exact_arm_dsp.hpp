// nemf kernels, exact integer arithmetic, Cortex-M cores with the DSP extension (M4, M7; selected by
// int_exact.hpp on M-profile Thumb-2 targets where the compiler defines __ARM_FEATURE_DSP, unless
// NEMF_FORCE_SCALAR is defined). Part of int_exact.hpp (include nemf/kernels.hpp).
//
// dot_i8_i16 with dual 16-bit multiply-accumulates (smlad: two int16 x int16 products added to an int32
// in one instruction). Four int8 weights are one 32-bit load, split by sxtb16 into the signed pairs
// [w0, w2] and [w1, w3]; the int16 activations of each chunk are first copied, per frame, into the
// same pairing ([x0, x2], [x1, x3]; 1 KB of stack), so a weight word costs one load, two sxtb16 and two
// smlad, and two rows share each load of the paired activations (single-row calls pair in registers).
// The sums are the generic path's: the same chunks of at most 511 columns (int_chunk_end) summed in
// int32, where no partial sum can overflow (|w x| <= 2^22, 511 * 2^22 < 2^31: smlad's wrap-around and
// Q flag never come into play), then added in int64. An integer sum has one value whatever the order,
// so the results are the generic path's bits (the test firmware_dsp, tests/lib/dsp_check.cpp, checks it
// on emulated Cortex-M4 and M7 cores).
// The backend namespace stays `scalar` (backend.hpp): a link that mixed translation units built with
// and without the DSP extension would keep one of two definitions that give the same results.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>

#if defined(NEMF_KERNELS_ARM_DSP)
#include <arm_acle.h>

namespace nemf {
namespace kernels {
inline namespace NEMF_KERNELS_BACKEND_NS {
namespace detail {
namespace arm_dsp {
inline std::uint32_t load_u32(const void* p) noexcept {  // unaligned word loads are fine on M4 / M7
    std::uint32_t v;
    std::memcpy(&v, p, 4);
    return v;
}
// The 0 < m < 4 bytes at p, zero-padded (reads nothing past p + m).
inline std::uint32_t load_u32_partial(const std::int8_t* p, std::uint32_t m) noexcept {
    const auto* b = reinterpret_cast<const unsigned char*>(p);
    std::uint32_t v = b[0];
    if (m > 1) v |= std::uint32_t{b[1]} << 8;
    if (m > 2) v |= std::uint32_t{b[2]} << 16;
    return v;
}
inline std::int32_t as_i32(std::uint32_t v) noexcept { return static_cast<std::int32_t>(v); }
// GCC 12's <arm_acle.h> has __sxtb16 but neither its rotated form nor pkhbt / pkhtb (and GCC does not
// fold a rotate or the equivalent masks into them): one instruction each through inline assembly.
// Activation pairs of 4 columns [a = x0 | x1 << 16, b = x2 | x3 << 16] -> [x0, x2] and [x1, x3].
inline std::uint32_t pair_even(std::uint32_t a, std::uint32_t b) noexcept {
    std::uint32_t r;
    __asm__("pkhbt %0, %1, %2, lsl #16" : "=r"(r) : "r"(a), "r"(b));
    return r;
}
inline std::uint32_t pair_odd(std::uint32_t a, std::uint32_t b) noexcept {
    std::uint32_t r;
    __asm__("pkhtb %0, %2, %1, asr #16" : "=r"(r) : "r"(a), "r"(b));
    return r;
}
// Bytes 1 and 3 of w sign-extended to the int16 pair [w1, w3] (sxtb16 with ror #8).
inline std::int32_t sxtb16_ror8(std::uint32_t w) noexcept {
    std::int32_t r;
    __asm__("sxtb16 %0, %1, ror #8" : "=r"(r) : "r"(w));
    return r;
}
// acc + w0 x0 + w1 x1 + w2 x2 + w3 x3 for the 4 weights in word w and the pairs xe = [x0, x2], xo = [x1, x3].
inline std::int32_t mac4(std::int32_t acc, std::uint32_t w, std::uint32_t xe, std::uint32_t xo) noexcept {
    const std::int32_t we = __sxtb16(as_i32(w));  // [w0, w2]
    const std::int32_t wo = sxtb16_ror8(w);       // [w1, w3]
    return __smlad(wo, as_i32(xo), __smlad(we, as_i32(xe), acc));
}

// The columns of one chunk (at most 511) of one frame, paired for mac4: xr[2 g] = [x4g, x4g+2],
// xr[2 g + 1] = [x4g+1, x4g+3]; the last group is zero-padded past m.
constexpr std::uint32_t max_groups = 128;  // ceil(511 / 4)
inline void pair_chunk(const std::int16_t* x, std::uint32_t m, std::uint32_t* xr) noexcept {
    std::uint32_t g = 0;
    for (; 4 * g + 4 <= m; ++g) {
        const std::uint32_t a = load_u32(x + 4 * g), b = load_u32(x + 4 * g + 2);
        xr[2 * g] = pair_even(a, b);
        xr[2 * g + 1] = pair_odd(a, b);
    }
    if (4 * g < m) {
        std::int16_t t[4] = {};
        std::memcpy(t, x + 4 * g, (m - 4 * g) * sizeof(std::int16_t));
        const std::uint32_t a = load_u32(t), b = load_u32(t + 2);
        xr[2 * g] = pair_even(a, b);
        xr[2 * g + 1] = pair_odd(a, b);
    }
}
// The chunk sums of two rows (w0, w1: their first column of the chunk) over m columns, x paired in xr.
inline void chunk2(const std::int8_t* w0, const std::int8_t* w1, const std::uint32_t* xr, std::uint32_t m,
                   std::int32_t& s0, std::int32_t& s1) noexcept {
    std::int32_t a0 = 0, a1 = 0;
    const std::uint32_t* xp = xr;
    // Two groups a step in assembly: 24 instructions for 16 products (GCC 12 made 28 of the same loop in C).
    if (m >= 8) {
        const std::uint32_t* const xend = xr + 4 * (m / 8);
        std::uint32_t xe, xo, wa, wb, t;
#define NEMF_DSP_GROUP2                                \
    "ldrd   %[xe], %[xo], [%[xp]], #8\n\t"             \
    "ldr    %[wa], [%[w0]], #4\n\t"                    \
    "ldr    %[wb], [%[w1]], #4\n\t"                    \
    "sxtb16 %[t], %[wa]\n\t"                           \
    "smlad  %[a0], %[t], %[xe], %[a0]\n\t"             \
    "sxtb16 %[wa], %[wa], ror #8\n\t"                  \
    "smlad  %[a0], %[wa], %[xo], %[a0]\n\t"            \
    "sxtb16 %[t], %[wb]\n\t"                           \
    "smlad  %[a1], %[t], %[xe], %[a1]\n\t"             \
    "sxtb16 %[wb], %[wb], ror #8\n\t"                  \
    "smlad  %[a1], %[wb], %[xo], %[a1]\n\t"
        __asm__("1:\n\t" NEMF_DSP_GROUP2 NEMF_DSP_GROUP2
                "cmp    %[xp], %[xend]\n\t"
                "bne    1b\n\t"
                : [a0] "+r"(a0), [a1] "+r"(a1), [xp] "+r"(xp), [w0] "+r"(w0), [w1] "+r"(w1), [xe] "=&r"(xe),
                  [xo] "=&r"(xo), [wa] "=&r"(wa), [wb] "=&r"(wb), [t] "=&r"(t)
                : [xend] "r"(xend)
                : "cc", "memory");
#undef NEMF_DSP_GROUP2
    }
    if (m % 8 >= 4) {
        const std::uint32_t xe = xp[0], xo = xp[1];
        xp += 2;
        a0 = mac4(a0, load_u32(w0), xe, xo);
        a1 = mac4(a1, load_u32(w1), xe, xo);
        w0 += 4;
        w1 += 4;
    }
    if (m % 4 != 0) {  // the tail: x is zero-padded, the weights are read only up to m
        const std::uint32_t xe = xp[0], xo = xp[1];
        a0 = mac4(a0, load_u32_partial(w0, m % 4), xe, xo);
        a1 = mac4(a1, load_u32_partial(w1, m % 4), xe, xo);
    }
    s0 = a0;
    s1 = a1;
}
// The chunk sum of one row with the activations paired in registers (no copy: for single-row calls).
inline std::int32_t chunk1(const std::int8_t* w, const std::int16_t* x, std::uint32_t m) noexcept {
    std::int32_t a = 0;
    std::uint32_t c = 0;
    for (; c + 4 <= m; c += 4) {
        const std::uint32_t p = load_u32(x + c), q = load_u32(x + c + 2);
        a = mac4(a, load_u32(w + c), pair_even(p, q), pair_odd(p, q));
    }
    for (; c < m; ++c) a += std::int32_t{w[c]} * std::int32_t{x[c]};
    return a;
}

// The contract of kernels::dot_i8_i16 (nemf/kernels.hpp).
inline void dot_i8_i16(const std::int8_t* w, std::size_t w_stride, std::uint32_t rows, const std::int16_t* x,
                       std::size_t ldx, std::uint32_t n, std::size_t frames, std::int64_t* out, std::size_t ldo,
                       bool accumulate) noexcept {
    for (std::size_t f = 0; f < frames; ++f) {
        const std::int16_t* xf = x + f * ldx;
        std::int64_t* of = out + f * ldo;
        if (rows == 1) {
            std::int64_t total = 0;
            for (std::uint32_t c0 = 0, c1 = 0; c0 < n; c0 = c1) {
                c1 = int_chunk_end(c0, n);
                total += chunk1(w + c0, xf + c0, c1 - c0);
            }
            of[0] = (accumulate ? of[0] : 0) + total;
            continue;
        }
        for (std::uint32_t r = 0; r < rows; ++r) of[r] = accumulate ? of[r] : 0;
        if (n == 0) continue;
        std::uint32_t xr[2 * max_groups];
        for (std::uint32_t c0 = 0, c1 = 0; c0 < n; c0 = c1) {
            c1 = int_chunk_end(c0, n);
            const std::uint32_t m = c1 - c0;
            pair_chunk(xf + c0, m, xr);
            std::uint32_t r = 0;
            for (; r + 2 <= rows; r += 2) {
                const std::int8_t* w0 = w + std::size_t{r} * w_stride + c0;
                std::int32_t s0, s1;
                chunk2(w0, w0 + w_stride, xr, m, s0, s1);
                of[r] += s0;
                of[r + 1] += s1;
            }
            if (r < rows) of[r] += chunk1(w + std::size_t{r} * w_stride + c0, xf + c0, m);
        }
    }
}
}  // namespace arm_dsp
}  // namespace detail
}  // inline namespace NEMF_KERNELS_BACKEND_NS
}  // namespace kernels
}  // namespace nemf

#endif  // defined(NEMF_KERNELS_ARM_DSP)
