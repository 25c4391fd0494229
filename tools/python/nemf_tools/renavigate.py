"""PyTorch reference of nemf's re-navigating energy (include/nemf/renavigate.hpp; the authors'
motion_renavigating, reference §7.5), written from the header's definition with torch autograd, and the
PyTorch side of benchmarks/renavigate_speed.

  E = trajectory * mean over frames and the horizontal axes of |decoded root - path|
    + position   * D(canonical joint positions, the reference's)
    + angle      * D(cosine of heading to path tangent, the reference's)
  D(x, y) = sdtw(x, y) - (sdtw(x, x) + sdtw(y, y)) / 2, soft-DTW with smoothing gamma, squared-Euclidean cost.

soft-DTW here runs over anti-diagonals of the (n + 1) x (m + 1) table (each diagonal one vector operation,
so autograd sees n + m steps, not n m), with a large finite border instead of infinity so that autograd
never multiplies an infinity by zero; tests/tools/python/test_renavigate.py checks it against
nemf_tools.soft_dtw (the cell-by-cell textbook recursion).

Commands:
  time --blob M.nemf --setup S.bin --iters N     one solve with torch.optim.Adam + StepLR from the start that
                                                 benchmarks/renavigate_bench wrote (JSON on stdout)
"""
import argparse
import json
import struct
import sys
import time

import numpy as np
import torch

from . import latent

BORDER = 1e10  # the table's border: large enough that exp(-(BORDER - x) / gamma) is 0


def soft_dtw(x, y, gamma):
    """sdtw_gamma(x, y) of x (n, d) and y (m, d), differentiable, by anti-diagonals."""
    D = ((x[:, None, :] - y[None, :, :]) ** 2).sum(-1)
    n, m = D.shape
    big = torch.tensor(BORDER, dtype=D.dtype)
    i = torch.arange(n + 1)
    prev2 = torch.full((n + 1,), BORDER, dtype=D.dtype)
    prev2 = torch.where(i == 0, torch.zeros((), dtype=D.dtype), prev2)  # diagonal 0: R[0][0] = 0
    prev1 = torch.full((n + 1,), BORDER, dtype=D.dtype)                  # diagonal 1: borders
    for k in range(2, n + m + 1):
        j = k - i
        valid = (i >= 1) & (i <= n) & (j >= 1) & (j <= m)
        diag = torch.cat([big[None], prev2[:-1]])  # R[i-1][j-1]
        up = torch.cat([big[None], prev1[:-1]])    # R[i-1][j]
        left = prev1                                # R[i][j-1]
        soft = -gamma * torch.logsumexp(-torch.stack([diag, up, left]) / gamma, 0)
        d = D[(i - 1).clamp(0, n - 1), (j - 1).clamp(0, m - 1)]
        cur = torch.where(valid, d + soft, big)
        prev2, prev1 = prev1, cur
    return prev1[n]


def divergence(x, y, gamma, yy=None):
    """D(x, y); yy: sdtw(y, y) when already known."""
    if yy is None:
        yy = soft_dtw(y, y, gamma)
    return soft_dtw(x, y, gamma) - 0.5 * (soft_dtw(x, x, gamma) + yy)


def heading(R, up):
    """Unit horizontal forward (R's body +z, up removed) of rotations R (..., 3, 3)."""
    w = R[..., :, 2].clone()
    w[..., up] = 0.0
    return w / w.norm(dim=-1, keepdim=True)


def canonical(R, P, h, up):
    """Canonical positions (F, J, 3): (right . v, up . v + h, forward . v), v = R p."""
    fwd = heading(R, up)
    u = torch.zeros(3, dtype=R.dtype)
    u[up] = 1.0
    right = torch.cross(u.expand_as(fwd), fwd, dim=-1)
    v = torch.einsum("fab,fjb->fja", R, P)
    c0 = (v * right[:, None, :]).sum(-1)
    c1 = v[..., up] + h[:, None]
    c2 = (v * fwd[:, None, :]).sum(-1)
    return torch.stack([c0, c1, c2], -1)


def tangents(path, up):
    """Unit horizontal tangents of a path (F, 3): forward / central / backward differences."""
    Fr = path.shape[0]
    a = torch.clamp(torch.arange(Fr) - 1, min=0)
    b = torch.clamp(torch.arange(Fr) + 1, max=Fr - 1)
    d = path[b] - path[a]
    d[:, up] = 0.0
    n = d.norm(dim=-1, keepdim=True)
    return torch.where(n > 1e-9, d / n.clamp(min=1e-30), torch.zeros_like(d))


def energy(dec, path, ref_canon, ref_cos, z_l, z_g, weights, gamma, self_terms=None):
    """weights: (trajectory, position, angle). path (F, 3); ref_canon (R, J, 3); ref_cos (R,)."""
    w_tr, w_pos, w_ang = weights
    frames = path.shape[0]
    G, P, R, v, h, _ = latent.decode_motion(dec, z_l, z_g, frames)
    canon = canonical(R, P, h, dec.up)
    cos = (heading(R, dec.up) * tangents(path, dec.up)).sum(-1)
    dt = 1.0 / float(np.float32(dec.fps))
    S = torch.cat([torch.zeros(1, 3, dtype=v.dtype), torch.cumsum(v, 0)[:-1]], 0)
    trans = path[0] + dt * S
    horiz = [k for k in range(3) if k != dec.up]
    e = w_tr * (trans[:, horiz] - path[:, horiz]).abs().mean()
    yy_pos, yy_cos = self_terms if self_terms is not None else (None, None)
    e = e + w_pos * divergence(canon.reshape(frames, -1), ref_canon.reshape(ref_canon.shape[0], -1), gamma, yy_pos)
    e = e + w_ang * divergence(cos[:, None], ref_cos[:, None], gamma, yy_cos)
    return e


def read_setup(path, dtype):
    """benchmarks/renavigate_bench's --setup file (little-endian): b'NEMFRNAV', u32 frames, reference frames,
    joints, z_l, z_g; f32 path[F*3], canonical[R*J*3], cosines[R], z_l, z_g."""
    with open(path, "rb") as f:
        data = f.read()
    if data[:8] != b"NEMFRNAV":
        raise ValueError("%s: not a renavigate_bench setup file" % path)
    Fr, R, J, nl, ng = struct.unpack_from("<5I", data, 8)
    vals = np.frombuffer(data, dtype="<f4", offset=28)
    sizes = [Fr * 3, R * J * 3, R, nl, ng]
    if vals.size != sum(sizes):
        raise ValueError("%s: size does not match its header" % path)
    out, o = [], 0
    for s in sizes:
        out.append(torch.tensor(vals[o:o + s].astype(np.float64), dtype=dtype))
        o += s
    path_, canon, cos, z_l, z_g = out
    return path_.reshape(Fr, 3), canon.reshape(R, J, 3), cos, z_l, z_g


def cmd_time(args):
    """One solve, float32, torch.optim.Adam + StepLR(200, 0.7) as the authors' src/application.py."""
    torch.set_num_threads(args.threads)
    dtype = torch.float32
    dec = latent.BlobDecoder(args.blob, dtype)
    path, canon, cos, z_l, z_g = read_setup(args.setup, dtype)
    z_l.requires_grad_(True)
    z_g.requires_grad_(True)
    weights = (1.0, 0.5, 1.0)
    with torch.no_grad():
        self_terms = (soft_dtw(canon.reshape(canon.shape[0], -1), canon.reshape(canon.shape[0], -1), args.gamma),
                      soft_dtw(cos[:, None], cos[:, None], args.gamma))
    opt = torch.optim.Adam([z_l, z_g], lr=args.lr)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=200, gamma=0.7)
    energies = []
    start = time.perf_counter()
    for _ in range(args.iters):
        opt.zero_grad()
        e = energy(dec, path, canon, cos, z_l, z_g, weights, args.gamma, self_terms)
        e.backward()
        opt.step()
        sched.step()
        energies.append(float(e))
    seconds = time.perf_counter() - start
    print(json.dumps({"runtime": "pytorch", "iterations": args.iters, "frames": int(path.shape[0]),
                      "threads": args.threads, "solve_ms": seconds * 1e3,
                      "ms_per_iteration": seconds * 1e3 / max(args.iters, 1),
                      "first_energy": energies[0] if energies else None,
                      "last_energy": energies[-1] if energies else None}))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("time", help="one timed solve from a renavigate_bench setup")
    t.add_argument("--blob", required=True, help="model blob (.nemf)")
    t.add_argument("--setup", required=True, help="start written by benchmarks/renavigate_bench --setup")
    t.add_argument("--iters", type=int, default=100, help="Adam iterations (default 100)")
    t.add_argument("--lr", type=float, default=0.1, help="Adam learning rate (default 0.1)")
    t.add_argument("--gamma", type=float, default=0.1, help="soft-DTW smoothing (default 0.1)")
    t.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    args = ap.parse_args(argv)
    cmd_time(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
