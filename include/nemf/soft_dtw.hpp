// nemf: soft-DTW (Cuturi & Blondel, ICML 2017) between two sequences of vectors, its gradient with
// respect to both sequences, and the divergence the authors' re-navigating minimises (reference §7.5):
//   sdtw_g(x, y) = softmin_g over alignments of the summed squared-Euclidean frame costs, computed by
//                  R[i][j] = |x_i - y_j|^2 + softmin_g(R[i-1][j-1], R[i-1][j], R[i][j-1]),
//                  softmin_g(a) = -g log sum_k exp(-a_k / g), no band; sdtw = R[n-1][m-1];
//   D(x, y)      = sdtw(x, y) - (sdtw(x, x) + sdtw(y, y)) / 2   (0 when x == y).
// The authors use g = 0.1. As g -> 0, sdtw tends to DTW from below: DTW - (n + m - 1) g log 3 <= sdtw <= DTW.
//
// Contract:
// * x is n frames of `dim` values (row-major, n * dim), y is m frames; Real is float or double.
// * The caller's workspace holds soft_dtw_workspace_count(n, m) Reals (divergence:
//   soft_dtw_divergence_workspace_count); nothing is allocated, nothing throws.
// * value is written on success; grad_x (n * dim) and grad_y (m * dim) are written when not null.
//   On failure nothing is written and the result names the bad argument: null_argument,
//   bad_argument (n, m or dim zero, gamma not finite or <= 0, sizes that overflow), buffer_too_small,
//   non_finite_input (a NaN or infinity in x or y).
// * Cost: 4 n m Reals of workspace, O(n m dim) time (forward, backward and gradient passes); 2 exponentials
//   and a logarithm per cell of the forward pass, none in the backward pass.
#pragma once

#include <cstddef>
#include <cstdint>

#include "nemf/error.hpp"

namespace nemf {
namespace detail {
template <class T> struct nondeduced { using type = T; };  // gamma takes Real from the sequences
}  // namespace detail

// Reals of workspace soft_dtw needs for sequences of n and m frames (0 when n * m overflows).
inline std::size_t soft_dtw_workspace_count(std::uint32_t n, std::uint32_t m) noexcept;

// Reals of workspace soft_dtw_divergence needs: enough for each of its three soft-DTW terms.
inline std::size_t soft_dtw_divergence_workspace_count(std::uint32_t n, std::uint32_t m) noexcept;

// sdtw_gamma(x, y) and, when asked, its gradients with respect to x and y.
template <class Real>
result soft_dtw(const Real* x, std::uint32_t n, const Real* y, std::uint32_t m, std::uint32_t dim,
                typename detail::nondeduced<Real>::type gamma, Real* workspace, std::size_t workspace_count,
                Real* value, Real* grad_x = nullptr, Real* grad_y = nullptr) noexcept;

// D(x, y) = sdtw(x, y) - (sdtw(x, x) + sdtw(y, y)) / 2 and, when asked, its gradients.
template <class Real>
result soft_dtw_divergence(const Real* x, std::uint32_t n, const Real* y, std::uint32_t m, std::uint32_t dim,
                           typename detail::nondeduced<Real>::type gamma, Real* workspace,
                           std::size_t workspace_count, Real* value, Real* grad_x = nullptr,
                           Real* grad_y = nullptr) noexcept;

}  // namespace nemf

#include "nemf/detail/soft_dtw_impl.hpp"
