"""PyTorch reference of soft-DTW (Cuturi & Blondel, ICML 2017) and its divergence, the yardstick of
include/nemf/soft_dtw.hpp.

The recursion is written the textbook way, independently of the C++ one: an (n + 1) x (m + 1) table with
R[0][0] = 0 and infinite borders, R[i][j] = |x_i - y_j|^2 + softmin_g(R[i-1][j-1], R[i-1][j], R[i][j-1]),
softmin_g(a) = -g logsumexp(-a / g); sdtw = R[n][m]. Gradients come from autograd, in float64.
D(x, y) = sdtw(x, y) - (sdtw(x, x) + sdtw(y, y)) / 2 (the authors' normalisation, reference §7.5).

    /usr/bin/python3 -m nemf_tools.soft_dtw -o tests/fixtures/soft_dtw.golden

writes the C++ tests' golden cases (text, below); tests/tools/python/test_soft_dtw.py checks that the
committed file is what this command writes.

Golden format (text, one record per line, numbers as %.17g): ``NSDG 1 CASES``, then per case a line
``n m dim gamma`` and the lines x (n*dim), y (m*dim), sdtw, d sdtw/dx, d sdtw/dy, D, dD/dx, dD/dy. The
inputs are float32 values (so a float32 build reads exactly the same sequences); the outputs are float64.
"""

import argparse
import sys

import torch

# (n, m, dim, gamma, scale): different lengths, one-frame sequences, the authors' gamma 0.1 and others.
CASES = [
    (5, 5, 3, 0.1, 1.0),
    (7, 4, 2, 0.1, 1.0),
    (3, 9, 6, 0.5, 1.0),
    (12, 10, 3, 0.1, 0.5),
    (1, 6, 2, 0.1, 1.0),
    (6, 1, 2, 1.0, 1.0),
    (16, 12, 8, 0.1, 0.3),
    (9, 11, 4, 0.01, 1.0),
]


def soft_dtw(x, y, gamma):
    """sdtw_gamma(x, y) of x (n, d) and y (m, d), differentiable."""
    n, m = x.shape[0], y.shape[0]
    D = ((x[:, None, :] - y[None, :, :]) ** 2).sum(-1)
    inf = torch.tensor(float("inf"), dtype=x.dtype)
    R = [[inf] * (m + 1) for _ in range(n + 1)]
    R[0][0] = torch.tensor(0.0, dtype=x.dtype)
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            prev = torch.stack([R[i - 1][j - 1], R[i - 1][j], R[i][j - 1]])
            R[i][j] = D[i - 1, j - 1] - gamma * torch.logsumexp(-prev / gamma, 0)
    return R[n][m]


def divergence(x, y, gamma):
    return soft_dtw(x, y, gamma) - 0.5 * (soft_dtw(x, x, gamma) + soft_dtw(y, y, gamma))


def case_records(n, m, dim, gamma, scale, generator):
    """The golden lines of one case."""
    x = (scale * torch.randn(n, dim, generator=generator, dtype=torch.float64)).float().double()
    y = (scale * torch.randn(m, dim, generator=generator, dtype=torch.float64)).float().double()
    out = []
    for fn in (soft_dtw, divergence):
        xs, ys = x.clone().requires_grad_(True), y.clone().requires_grad_(True)
        v = fn(xs, ys, gamma)
        gx, gy = torch.autograd.grad(v, (xs, ys))
        out += [[v.item()], gx.flatten().tolist(), gy.flatten().tolist()]
    fmt = lambda vals: " ".join("%.17g" % v for v in vals)
    return [f"{n} {m} {dim} {gamma!r}", fmt(x.flatten().tolist()), fmt(y.flatten().tolist())] + [fmt(r) for r in out]


def golden_text(seed=5):
    g = torch.Generator().manual_seed(seed)
    lines = [f"NSDG 1 {len(CASES)}"]
    for case in CASES:
        lines += case_records(*case, g)
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-o", "--output", required=True, help="golden file written")
    ap.add_argument("--seed", type=int, default=5, help="seed of the sequences (default 5)")
    args = ap.parse_args(argv)
    with open(args.output, "w") as f:
        f.write(golden_text(args.seed))
    return 0


if __name__ == "__main__":
    sys.exit(main())
