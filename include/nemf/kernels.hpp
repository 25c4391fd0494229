// nemf: the compute kernels of the field on raw arrays: dense products in f32 (weights of any storage
// type), fused bias + LayerNorm + ReLU, exact int8 x int16 products (fixed_point.hpp) and products with
// 8-bit dynamically quantized activations (decode_options' dynamic_int8).
//
// One backend is chosen at compile time from the compiler's target macros: avx512, avx2 (+ FMA), neon
// (aarch64) or scalar; NEMF_FORCE_SCALAR forces the scalar one. The library adds no compiler flags: a
// consumer who wants SIMD builds with e.g. -mavx2 -mfma, -mavx512f or -march=native. A baseline
// x86-64 build with GCC or Clang (no -mavx2 -mfma, no -mavx512f; unless NEMF_NO_DISPATCH) dispatches
// at run time instead: backend_name is "dispatch", and every call runs the avx512 (with VNNI where the CPU has
// it), avx2 or scalar kernels, the best the CPU has (chosen once per process; force_backend picks
// one), with the bits that backend's compile-time build gives. Every call lives in the inline
// namespace nemf::kernels::NEMF_KERNELS_BACKEND_NS, so translation units built with different flags
// do not mix kernel definitions. The implementations are in nemf/detail/kernels/, one
// file per arithmetic family (float, int_exact, int8_dynamic) with one file per backend beside it.
//
// Everything is noexcept, allocates nothing, keeps no state (but a dispatch build's one pointer to
// the chosen backend's calls) and never reads outside the arrays it is given (tails use masked loads
// or a zero-padded copy).
//
// Summation order of the f32 products. Row-major (gemv_accumulate, gemm_accumulate, dot): every dot
// product W[o,:] . x is accumulated in one vector register, lane by lane over the columns in steps of
// the vector width (the tail zero-padded), then reduced by a fixed tree (and, for int8 / int16 rows,
// multiplied by the row scale and added in one fused step where the target has FMA); the order
// depends only on n, so gemm_accumulate gives, frame by frame, the same bits as gemv_accumulate, for
// every storage type. Feature-major (gemm_t_accumulate): each output is one FMA chain over k in
// order, whatever the blocking. The two orders differ, so feature-major results differ from row-major
// ones in the last bits (as do layer_norm_relu_t and bias_layer_norm_relu, and, for int8 / int16
// weights, where the row scale is applied): decode passes of more than row_major_batch_frames frames
// (feature-major) are not bit-identical to single-frame decoding, smaller passes (gemm_accumulate) are.
// They agree to within f32 rounding of the sums; tests/lib/test_kernels.cpp bounds |batched - single| by 1e-5 on
// the heads and 1e-4 on every decoded output, for every model and storage type it has.
#pragma once

#include <cstddef>
#include <cstdint>

#include "nemf/detail/kernels/backend.hpp"
#include "nemf/error.hpp"
#include "nemf/precision.hpp"

namespace nemf {
namespace kernels {
// The backends force_backend can ask for.
// avx512_vnni: avx512 with the integer products through AVX-512 VNNI (the same sums).
enum class backend_choice : std::uint8_t { automatic, scalar, avx2, avx512, avx512_vnni };

inline namespace NEMF_KERNELS_BACKEND_NS {

// backend_name: "avx512", "avx2", "neon", "scalar" or "dispatch" (defined in detail/kernels/backend.hpp).

// The backend the calls run now: in a dispatch build the one chosen at run time, else backend_name
// ("avx512_vnni" for an avx512 build with VNNI: the integer products through vpdpwssd / vpdpbusd).
inline const char* active_backend() noexcept;

// Makes every later call run backend b (automatic: the CPU's best). status::bad_argument, changing
// nothing, where this build or this CPU cannot run b; a compile-time build accepts only automatic and
// its own backend. Meant for start-up (or tests): calls running meanwhile on other threads stay
// correct but may run some products on the old backend and some on the new.
inline status force_backend(backend_choice b) noexcept;

// ---- f32 arithmetic (detail/kernels/float.hpp) -----------------------------------------------------

// sum_k a[k] b[k] over n elements.
inline float dot(const float* a, const float* b, std::uint32_t n) noexcept;

// y[o] += W[o, 0:n] . x  for o in [0, rows); row o of W starts at w + o * w_stride.
inline void gemv_accumulate(const float* w, std::size_t w_stride, std::uint32_t rows, const float* x, std::uint32_t n,
                            float* y) noexcept;

// Batched: y[f * ldy + o] += W[o, 0:n] . x[f * ldx + 0:n]  for o < rows, f < batch. Each block of
// weight rows is read once per batch while the frames stream past it. Bit-identical to
// gemv_accumulate frame by frame.
inline void gemm_accumulate(const float* w, std::size_t w_stride, std::uint32_t rows, const float* x, std::size_t ldx,
                            std::uint32_t n, std::size_t batch, float* y, std::size_t ldy) noexcept;

// Over a weight_view (any storage type, precision.hpp): f32 views run exactly the f32 kernels; int8 /
// int16 views sum q[o, k] * x[k] in f32 and multiply the row's sum by its scale; f16 / bf16 convert
// in registers.  y[o] += sum_k W(o, k) x[k]  for o < w.rows, k < w.cols.
inline void gemv_accumulate(const weight_view& w, const float* x, float* y) noexcept;

// Batched over a weight_view: y[f * ldy + o] += sum_k W(o, k) x[f * ldx + k]  for o < w.rows, f < batch.
// Each block of weight rows is read (and converted) once for a block of frames; bit-identical to
// gemv_accumulate(w, x + f * ldx, y + f * ldy) frame by frame.
inline void gemm_accumulate(const weight_view& w, const float* x, std::size_t ldx, std::size_t batch, float* y,
                            std::size_t ldy) noexcept;

// The transposed product, for gradients: x[k] += sum_o W(o, k) y[o]  for k < w.cols, o < w.rows.
inline void gemv_t_accumulate(const weight_view& w, const float* y, float* x) noexcept;

// Lanes of the feature-major kernels are processed in whole vectors: rows of xt / yt must hold
// round_up(lanes, lane_multiple) readable and writable floats (the padding lanes compute garbage
// that the caller ignores; keep them finite).
constexpr std::size_t lane_multiple = 16;

// Batches of up to this many frames are cheaper through gemm_accumulate (row-major, each frame's sums
// in gemv_accumulate's order) than through one feature-major pass of lane_multiple lanes, as measured
// on x86-64 (docs/speed.md): 16 with SIMD kernels, 6 with the scalar ones (their gemm_accumulate costs
// what one-frame products cost). Decode passes of 2..row_major_batch_frames frames use gemm_accumulate.
#if defined(NEMF_KERNELS_HAVE_SIMD)
constexpr std::size_t row_major_batch_frames = 16;
#else
constexpr std::size_t row_major_batch_frames = 6;
#endif

// Feature-major ("transposed") batched dense, frames in the vector lanes:
// yt[o * ldy + f] += sum_k W[o, k] * xt[k * ldx + f]  for o < rows, f < lanes (padded as above). Every
// weight is read once per call and broadcast over the frames; no horizontal sums, which makes this the
// fast form from a few frames up. Each output is one FMA chain over k in order (see the top).
inline void gemm_t_accumulate(const float* w, std::size_t w_stride, std::uint32_t rows, const float* xt, std::size_t ldx,
                              std::uint32_t n, std::size_t lanes, float* yt, std::size_t ldy) noexcept;

// The same over a weight_view: yt[o * ldy + f] += sum_k W(o, k) xt[k * ldx + f]. Non-f32 weights are
// converted to f32 once per pass, to exactly the values dequantize() gives (q * scale rounded to f32).
inline void gemm_t_accumulate(const weight_view& w, const float* xt, std::size_t ldx, std::size_t lanes, float* yt,
                              std::size_t ldy) noexcept;

// out[r * ld + c] = W(r, c) as f32 for r < w.rows, c < w.cols: the values the feature-major kernels
// use (q * scale rounded to f32 for int8 / int16; exact for f16 / bf16 / f32). Rows [r0, r1) of a
// tensor: dequantize(w.row_block(r0, r1 - r0), out, ld).
inline void dequantize(const weight_view& w, float* out, std::size_t ld) noexcept;

// In place over n features, fused: x += bias (if bias is not null); then, if gamma is not null,
// LayerNorm x = (x - mean) / sqrt(var + eps) * gamma + beta with the biased variance (two passes:
// mean, then the squared deviations); then, if relu, max(0, x) with NaN passed through.
inline void bias_layer_norm_relu(float* x, std::uint32_t n, const float* bias, const float* gamma, const float* beta,
                                 float eps, bool relu) noexcept;

// Feature-major LayerNorm (+ ReLU) of `lanes` frames (padded as for gemm_t_accumulate): feature o of
// frame f is xt[o * ldx + f]. The maths of bias_layer_norm_relu without the bias (two passes).
inline void layer_norm_relu_t(float* xt, std::size_t ldx, std::uint32_t n, std::size_t lanes, const float* gamma,
                              const float* beta, float eps, bool relu) noexcept;

// ---- Exact integer arithmetic (detail/kernels/int_exact.hpp) ---------------------------------------

// out[f * ldo + r] (+)= sum_c w[r * w_stride + c] * x[f * ldx + c], exactly (int64), for r < rows,
// f < frames; with accumulate the sums are added to out, else they replace it. An integer sum has one
// value whatever the order: every backend (and the Python reference) gives the same result. On
// Cortex-M cores with the DSP extension (M4, M7) the scalar backend sums with smlad
// (detail/kernels/int_exact_arm_dsp.hpp).
inline void dot_i8_i16(const std::int8_t* w, std::size_t w_stride, std::uint32_t rows, const std::int16_t* x,
                       std::size_t ldx, std::uint32_t n, std::size_t frames, std::int64_t* out, std::size_t ldo,
                       bool accumulate = false) noexcept;

// Throughput probe of the multiply-accumulate instruction dot_i8_i16 uses (vpdpwssd with AVX-512 VNNI,
// else pmaddwd + add; NEON smlal; smlad on Cortex-M with the DSP extension): runs iters steps of
// int_mac_chains independent chains and returns a checksum of the sums (so the work cannot be dropped).
// One step of one chain is int_macs_per_step() int16 x int16 products; int_macs_per_step() is 0 (and
// nothing runs) where dot_i8_i16 is plain loops.
constexpr int int_mac_chains = 12;
#if defined(NEMF_KERNELS_DISPATCH)
inline std::uint32_t int_macs_per_step() noexcept;  // the active backend's
#else
constexpr std::uint32_t int_macs_per_step() noexcept;
#endif
inline std::int64_t int_mac_probe(long iters) noexcept;

// ---- Dynamic int8 arithmetic (detail/kernels/int8_dynamic.hpp) -------------------------------------

// Quad rows of `rows` feature-major inputs xt (feature c of lane f at xt[c * ldx + f]) quantized to
// 8 bits: xq[g * ldq + f] (g < (rows + 3) / 4), the per-lane scales scale[f]; `is_signed` and the
// format: see int8_dynamic.hpp. lanes: padded as for gemm_t_accumulate (a multiple of lane_multiple).
inline void quantize_u8_t(const float* xt, std::size_t ldx, std::uint32_t rows, std::size_t lanes, bool is_signed,
                          std::uint32_t* xq, std::size_t ldq, float* scale) noexcept;

// yt[o * ldy + f] += sum_c W(o, c) x[c][f] for the int8 view w (o < w.rows, f < lanes), the inputs x
// as quantize_u8_t left them in xq / scale (with the same is_signed): exact int32 sums of the 8-bit
// integers, then one float multiply by w.scales[o] * scale[f].
inline void gemm_t_accumulate_u8(const weight_view& w, const std::uint32_t* xq, std::size_t ldq, const float* scale,
                                 bool is_signed, std::size_t lanes, float* yt, std::size_t ldy) noexcept;

// Throughput probe of the u8 x int8 instruction gemm_t_accumulate_u8 uses (vpdpbusd with AVX-512
// VNNI, else pmaddwd pairs; NEON usdot with I8MM, else widening multiplies), as int_mac_probe:
// u8_mac_chains chains, u8_macs_per_step() products per step of a chain, 0 where the products are loops.
constexpr int u8_mac_chains = 12;
#if defined(NEMF_KERNELS_DISPATCH)
inline std::uint32_t u8_macs_per_step() noexcept;  // the active backend's
#else
constexpr std::uint32_t u8_macs_per_step() noexcept;
#endif
inline std::int64_t u8_mac_probe(long iters) noexcept;

}  // inline namespace NEMF_KERNELS_BACKEND_NS
}  // namespace kernels
}  // namespace nemf

#if !defined(NEMF_KERNELS_DISPATCH)
#include "nemf/detail/kernels/float.hpp"
#include "nemf/detail/kernels/int8_dynamic.hpp"
#include "nemf/detail/kernels/int_exact.hpp"
#endif
#include "nemf/detail/kernels/dispatch.hpp"
