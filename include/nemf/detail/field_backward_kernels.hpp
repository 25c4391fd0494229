// nemf: the transposed register block of the decoder's gradients (field_backward.hpp). Not a public header.
#pragma once

#include <cstddef>
#include <cstdint>

#include "nemf/kernels.hpp"

namespace nemf {
namespace tape {

namespace detail {
// dx[c * ldx + f] (+)= sum_o W[o, c] * dy[o * ldy + f] for R columns c, all frame vectors: the
// transposed register block of kernels.hpp (dense_t_block with Transposed = true).
template <class S, int R, int FV>
inline void dense_transposed_cols(const float* w, std::size_t w_stride, std::uint32_t rows, const float* dy,
                                  std::size_t ldy, std::size_t vecs, float* dx, std::size_t ldx, bool accumulate) noexcept {
    constexpr std::uint32_t W = S::width;
    std::size_t v = 0;
    for (; v + FV <= vecs; v += FV)
        kernels::detail::dense_t_block<S, R, FV, true>(w, w_stride, dy + v * W, ldy, rows, dx + v * W, ldx, accumulate);
    for (; v < vecs; ++v) kernels::detail::dense_t_block<S, R, 1, true>(w, w_stride, dy + v * W, ldy, rows, dx + v * W, ldx, accumulate);
}
}  // namespace detail

}  // namespace tape
}  // namespace nemf
