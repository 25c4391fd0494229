// nemf: soft-DTW (soft_dtw.hpp). Not a public header.
//
// The recursion keeps only the n x m cells: a cell's soft-min runs over the predecessors that exist
// (the first cell has none and costs D[0][0]; a cell on the first row or column has one, whose
// soft-min is itself), which is the usual (n + 1) x (m + 1) table with infinite borders without
// the infinities. The backward pass (Cuturi & Blondel, Algorithm 2) walks the same cells in reverse:
//   E[i][j] = sum over successors s in {(i+1, j), (i, j+1), (i+1, j+1)} of E[s] exp((R[s] - D[s] - R[i][j]) / g),
// E[n-1][m-1] = 1; R[s] - D[s] is the soft-min that read R[i][j], so exp(...) is the weight that soft-min gave
// R[i][j], kept from the forward pass (no exponential in the backward pass, none above 1).
// E is d sdtw / d D; the chain rule through D[i][j] = |x_i - y_j|^2 gives the sequences' gradients.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <type_traits>

#include "nemf/detail/message_writer.hpp"

namespace nemf {

inline std::size_t soft_dtw_workspace_count(std::uint32_t n, std::uint32_t m) noexcept {
    const std::size_t cells = static_cast<std::size_t>(n) * m;  // fits: 32-bit n, m and a 64-bit size_t,
    if (n != 0 && cells / n != m) return 0;                      // checked for 32-bit size_t
    if (cells > std::numeric_limits<std::size_t>::max() / 4) return 0;
    return 4 * cells;
}

inline std::size_t soft_dtw_divergence_workspace_count(std::uint32_t n, std::uint32_t m) noexcept {
    const std::size_t a = soft_dtw_workspace_count(n, m), b = soft_dtw_workspace_count(n, n),
                      c = soft_dtw_workspace_count(m, m);
    if (a == 0 || b == 0 || c == 0) return 0;
    return a > b ? (a > c ? a : c) : (b > c ? b : c);
}

namespace detail {

template <class Real>
bool sdtw_all_finite(const Real* v, std::size_t count) noexcept {
    for (std::size_t i = 0; i < count; ++i)
        if (!std::isfinite(v[i])) return false;
    return true;
}

template <class Real>
result sdtw_check(const Real* x, std::uint32_t n, const Real* y, std::uint32_t m, std::uint32_t dim, Real gamma,
                  const Real* workspace, std::size_t workspace_count, const Real* value, std::size_t needed) noexcept {
    static_assert(std::is_same<Real, float>::value || std::is_same<Real, double>::value,
                  "soft_dtw: Real is float or double");
    result r;
    if (!x || !y || !workspace || !value) {
        fail(r, status::null_argument).text("soft_dtw: x, y, workspace and value must not be null");
        return r;
    }
    if (n == 0 || m == 0 || dim == 0) {
        fail(r, status::bad_argument).text("soft_dtw: empty sequence (n = ").num(n).text(", m = ").num(m)
            .text(", dim = ").num(dim).text(")");
        return r;
    }
    if (!(std::isfinite(gamma) && gamma > Real(0))) {
        fail(r, status::bad_argument).text("soft_dtw: gamma must be finite and > 0");
        return r;
    }
    if (needed == 0 || static_cast<std::size_t>(n) * dim / dim != n || static_cast<std::size_t>(m) * dim / dim != m) {
        fail(r, status::bad_argument).text("soft_dtw: sequence sizes overflow the address space");
        return r;
    }
    if (workspace_count < needed) {
        fail(r, status::buffer_too_small).text("soft_dtw: workspace holds ").num(workspace_count)
            .text(" values, needs ").num(needed);
        return r;
    }
    if (!sdtw_all_finite(x, static_cast<std::size_t>(n) * dim) || !sdtw_all_finite(y, static_cast<std::size_t>(m) * dim)) {
        fail(r, status::non_finite_input).text("soft_dtw: a sequence holds NaN or infinity");
        return r;
    }
    return r;
}

// -g log(exp(-a / g) + exp(-b / g) + exp(-c / g)) over the first `count` of a, b, c, shifted by their
// minimum so that no exponent is positive.
template <class Real>
Real sdtw_softmin(Real a, Real b, Real c, int count, Real gamma) noexcept {
    if (count == 1) return a;
    Real lo = a < b ? a : b;
    if (count == 3 && c < lo) lo = c;
    Real s = std::exp(-(a - lo) / gamma) + std::exp(-(b - lo) / gamma);
    if (count == 3) s += std::exp(-(c - lo) / gamma);
    return lo - gamma * std::log(s);
}

// sdtw(x, y); adds sx * d sdtw / dx into gx and sy * d sdtw / dy into gy (each when not null).
// gx and gy may be the same array (x and y the same sequence). Arguments are valid (sdtw_check).
// Workspace: R (n m), then the soft-min weights of every cell over its three predecessors (3 n m):
// W[c][k] = exp(-(R[pred_k] - min) / g) / sum, the derivative of the cell's soft-min by that predecessor;
// the backward pass then needs no exponential (E[c] = sum over successors s of E[s] W[s][k(s -> c)],
// Algorithm 2's exp((R[s] - D[s] - R[c]) / g) being W[s][k] exactly), and E overwrites R.
template <class Real>
Real sdtw_core(const Real* x, std::uint32_t n, const Real* y, std::uint32_t m, std::uint32_t dim, Real gamma,
               Real* ws, Real sx, Real* gx, Real sy, Real* gy) noexcept {
    const std::size_t cells = static_cast<std::size_t>(n) * m;
    Real* R = ws;
    Real* W = ws + cells;  // per cell: diagonal (i-1, j-1), up (i-1, j), left (i, j-1)
    const bool grad = gx || gy;
    for (std::uint32_t i = 0; i < n; ++i) {
        const Real* xi = x + static_cast<std::size_t>(i) * dim;
        for (std::uint32_t j = 0; j < m; ++j) {
            const Real* yj = y + static_cast<std::size_t>(j) * dim;
            // |x_i - y_j|^2 in four partial sums (a fixed order: independent of the build's vector width).
            Real d0 = 0, d1 = 0, d2 = 0, d3 = 0;
            std::uint32_t k = 0;
            for (; k + 4 <= dim; k += 4) {
                const Real e0 = xi[k] - yj[k], e1 = xi[k + 1] - yj[k + 1], e2 = xi[k + 2] - yj[k + 2], e3 = xi[k + 3] - yj[k + 3];
                d0 += e0 * e0, d1 += e1 * e1, d2 += e2 * e2, d3 += e3 * e3;
            }
            for (; k < dim; ++k) d0 += (xi[k] - yj[k]) * (xi[k] - yj[k]);
            const Real d = (d0 + d1) + (d2 + d3);
            const std::size_t c = static_cast<std::size_t>(i) * m + j;
            Real soft = 0, wd = 0, wu = 0, wl = 0;
            if (i > 0 && j > 0) {
                const Real a = R[c - m - 1], b = R[c - m], l = R[c - 1];
                Real lo = a < b ? a : b;
                lo = l < lo ? l : lo;
                // The minimum's term is exp(0) = 1: two exponentials per cell.
                const Real ea = a == lo ? Real(1) : std::exp(-(a - lo) / gamma);
                const Real eb = b == lo ? Real(1) : std::exp(-(b - lo) / gamma);
                const Real el = l == lo ? Real(1) : std::exp(-(l - lo) / gamma);
                const Real sum = ea + eb + el;  // >= 1: the minimum's term is exp(0)
                soft = lo - gamma * std::log(sum);
                wd = ea / sum, wu = eb / sum, wl = el / sum;
            } else if (i > 0) {
                soft = R[c - m], wu = 1;
            } else if (j > 0) {
                soft = R[c - 1], wl = 1;
            }
            R[c] = d + soft;
            if (grad) W[3 * c] = wd, W[3 * c + 1] = wu, W[3 * c + 2] = wl;
        }
    }
    const Real value = R[cells - 1];
    if (!grad) return value;

    Real* E = R;  // R is not read again
    for (std::uint32_t i = n; i-- > 0;)
        for (std::uint32_t j = m; j-- > 0;) {
            const std::size_t c = static_cast<std::size_t>(i) * m + j;
            if (c == cells - 1) {
                E[c] = 1;
                continue;
            }
            Real e = 0;
            if (i + 1 < n) e += E[c + m] * W[3 * (c + m) + 1];
            if (j + 1 < m) e += E[c + 1] * W[3 * (c + 1) + 2];
            if (i + 1 < n && j + 1 < m) e += E[c + m + 1] * W[3 * (c + m + 1)];
            E[c] = e;
        }
    for (std::uint32_t i = 0; i < n; ++i)
        for (std::uint32_t j = 0; j < m; ++j) {
            const Real w = 2 * E[static_cast<std::size_t>(i) * m + j];
            const Real* xi = x + static_cast<std::size_t>(i) * dim;
            const Real* yj = y + static_cast<std::size_t>(j) * dim;
            for (std::uint32_t k = 0; k < dim; ++k) {
                const Real g = w * (xi[k] - yj[k]);
                if (gx) gx[static_cast<std::size_t>(i) * dim + k] += sx * g;
                if (gy) gy[static_cast<std::size_t>(j) * dim + k] -= sy * g;
            }
        }
    return value;
}

template <class Real>
void sdtw_zero(Real* g, std::size_t count) noexcept {
    if (g)
        for (std::size_t i = 0; i < count; ++i) g[i] = 0;
}

}  // namespace detail

template <class Real>
result soft_dtw(const Real* x, std::uint32_t n, const Real* y, std::uint32_t m, std::uint32_t dim,
                typename detail::nondeduced<Real>::type gamma, Real* workspace, std::size_t workspace_count,
                Real* value, Real* grad_x, Real* grad_y) noexcept {
    result r = detail::sdtw_check<Real>(x, n, y, m, dim, gamma, workspace, workspace_count, value,
                                        soft_dtw_workspace_count(n, m));
    if (!r) return r;
    detail::sdtw_zero(grad_x, static_cast<std::size_t>(n) * dim);
    detail::sdtw_zero(grad_y, static_cast<std::size_t>(m) * dim);
    *value = detail::sdtw_core<Real>(x, n, y, m, dim, gamma, workspace, Real(1), grad_x, Real(1), grad_y);
    return r;
}

template <class Real>
result soft_dtw_divergence(const Real* x, std::uint32_t n, const Real* y, std::uint32_t m, std::uint32_t dim,
                           typename detail::nondeduced<Real>::type gamma, Real* workspace,
                           std::size_t workspace_count, Real* value, Real* grad_x, Real* grad_y) noexcept {
    result r = detail::sdtw_check<Real>(x, n, y, m, dim, gamma, workspace, workspace_count, value,
                                        soft_dtw_divergence_workspace_count(n, m));
    if (!r) return r;
    detail::sdtw_zero(grad_x, static_cast<std::size_t>(n) * dim);
    detail::sdtw_zero(grad_y, static_cast<std::size_t>(m) * dim);
    const Real half = Real(0.5);
    const Real xy = detail::sdtw_core<Real>(x, n, y, m, dim, gamma, workspace, Real(1), grad_x, Real(1), grad_y);
    const Real xx = detail::sdtw_core<Real>(x, n, x, n, dim, gamma, workspace, -half, grad_x, -half, grad_x);
    const Real yy = detail::sdtw_core<Real>(y, m, y, m, dim, gamma, workspace, -half, grad_y, -half, grad_y);
    *value = xy - half * (xx + yy);
    return r;
}

}  // namespace nemf
