"""PyTorch reference of nemf's latent optimisation (include/nemf/solver.hpp; the authors' src/application.py).

The decoder is rebuilt from a .nemf blob (nemf_tools.blob reader) as plain torch operations in the
blob's own layer order ([h | PE | z_l | z_g] concatenations, LayerNorm, ReLU, both heads), and the energy is
written out exactly as solver.hpp documents it, so that torch autograd gives an independent gradient:

  E = w_rot * mean geodesic(root-frame global joint rotations)     over observed frames x joints
    + w_pos * mean |root-relative FK positions - target|            over observed frames x joints x 3
    + w_or  * mean geodesic(root orientation)                       over observed frames
    + w_tr  * mean |root translation - target|                      over observed frames x 3
    + w_pri * 0.5 * (|z_l|^2 + |z_g|^2) / (z_l_size + z_g_size)
  geodesic: acos(clamp((tr(A B^T) - 1) / 2, -1 + 1e-7, 1 - 1e-7)) (the authors' src/nemf/losses.py).
  translation: horizontal = target[f0] + dt * (S[f] - S[f0]), S[f] = sum_{k<f} root velocity[k], f0 the first
  observed frame; up axis = decoded height.

Commands:
  golden --blob M.nemf -o G.bin [--seed S]      energy + autograd gradients (float64) of a few cases, for
                                                 tests/lib/test_solver.cpp (format: see write_golden)
  time --blob M.nemf --iters N [--frames W]      one solve with torch.optim.Adam + StepLR, timed (JSON on stdout)
"""
import argparse
import json
import math
import struct
import sys
import time

import numpy as np
import torch
import torch.nn.functional as F

from . import blob as nemf_blob
from .torch_rotations import geodesic, six_to_mat as rot6d_to_matrix

UP = {"x": 0, "y": 1, "z": 2}


class BlobDecoder:
    """The decoder of a blob as torch tensors of `dtype`."""

    def __init__(self, path, dtype=torch.float64):
        with open(path, "rb") as f:
            blob = nemf_blob.read_blob(f.read())
        self.arch = a = blob["arch"]
        self.dtype = dtype
        self.t = {k: torch.tensor(np.array(v), dtype=dtype) for k, v in blob["tensors"].items()}
        sk = blob["skeleton"]
        if sk is None:
            raise ValueError("the blob has no skeleton")
        self.parents = list(sk["parents"])
        self.offsets = torch.tensor(np.array(sk["offsets"]), dtype=dtype).reshape(-1, 3)
        self.up = UP[sk["up"]]
        self.J = a["num_joints"]
        self.fps = a["fps"]
        self.clip_length = a["clip_length"]
        self.root_transform = bool(a["flags"] & nemf_blob.ARCH_FLAG_ROOT_TRANSFORM)
        self.copies = list(a["joint_copies"])
        self.seg = {s["meaning"]: s for s in a["segments"]}

    def frame_t(self, frames):
        k = torch.arange(frames, dtype=self.dtype)
        return (k / self.clip_length * 2.0 - 1.0).to(torch.float32).to(self.dtype)  # the C++ t is float32

    def pe(self, t):
        n = self.arch["pe_bandwidth"]
        if n == 0:
            return t[:, None]
        cols = []
        for i in range(n):
            f = t * (2.0 ** i)
            cols += [torch.sin(f), torch.cos(f)]
        return torch.stack(cols, dim=-1)

    def heads(self, t, z_l, z_g, relu_inputs=None):
        """Local and global head outputs; with a list `relu_inputs`, each ReLU's smallest |input| is
        appended to it (cmd_golden's differentiability margin; nothing is computed otherwise)."""
        a = self.arch
        T = t.shape[0]
        pe = self.pe(t)
        h = None
        local = None
        for i, layer in enumerate(a["layers"]):
            parts = []
            for code in layer["inputs"]:
                if code == nemf_blob.INPUT_H:
                    parts.append(h)
                elif code == nemf_blob.INPUT_PE:
                    parts.append(pe)
                elif code == nemf_blob.INPUT_ZL:
                    parts.append(z_l.expand(T, -1))
                elif code == nemf_blob.INPUT_ZG:
                    parts.append(z_g.expand(T, -1))
            x = torch.cat(parts, dim=-1)
            y = x @ self.t["mlp.%d.fc.weight" % i].T + self.t["mlp.%d.fc.bias" % i]
            if layer["flags"] & nemf_blob.LAYER_NORM:
                y = F.layer_norm(y, (a["hidden"],), self.t["mlp.%d.norm_layer.weight" % i],
                                 self.t["mlp.%d.norm_layer.bias" % i], eps=float(np.float32(a["layer_norm_eps"])))
            if layer["flags"] & nemf_blob.LAYER_RELU:
                if relu_inputs is not None:
                    relu_inputs.append(float(y.detach().abs().min()))
                y = torch.relu(y)
            h = y
            if i == a["local_head_layer"]:
                local = h @ self.t["local_linear.0.weight"].T + self.t["local_linear.0.bias"]
        glob = h @ self.t["global_linear.0.weight"].T + self.t["global_linear.0.bias"]
        return local, glob

    def channels(self, head_out, meaning):
        s = self.seg[meaning]
        src = head_out[s["head"]]
        return src[:, s["first"]:s["first"] + s["count"]]


def fk_positions(dec, L):
    """Local rotations (F, J, 3, 3) -> (global rotations, positions (F, J, 3)), root offset 0."""
    G = [L[:, 0]]
    P = [torch.zeros(L.shape[0], 3, dtype=L.dtype)]
    for j in range(1, dec.J):
        p = dec.parents[j]
        G.append(G[p] @ L[:, j])
        P.append(P[p] + G[p] @ dec.offsets[j])
    return torch.stack(G, 1), torch.stack(P, 1)


def decode_motion(dec, z_l, z_g, frames):
    """Decoded root-frame globals G (F,J,3,3), FK positions, root orientation, velocity, height."""
    t = dec.frame_t(frames)
    local, glob = dec.heads(t, z_l, z_g)
    out = {0: local, 1: glob}
    d6 = dec.channels(out, nemf_blob.MEANING_JOINT_ROTATIONS_6D).reshape(frames, dec.J, 6)
    G = rot6d_to_matrix(d6)
    if dec.root_transform:
        G = torch.cat([torch.eye(3, dtype=G.dtype).expand(frames, 1, 3, 3), G[:, 1:]], dim=1)
    for dst, src in dec.copies:
        G = G.clone()
        G[:, dst] = G[:, src]
    par = dec.parents[1:]
    Lr = torch.cat([G[:, :1], torch.linalg.inv(G[:, par]) @ G[:, 1:]], dim=1)
    _, P = fk_positions(dec, Lr)
    R = rot6d_to_matrix(dec.channels(out, nemf_blob.MEANING_ROOT_ORIENTATION_6D))
    v = dec.channels(out, nemf_blob.MEANING_ROOT_VELOCITY)
    h = dec.channels(out, nemf_blob.MEANING_ROOT_HEIGHT)[:, 0]
    return G, P, R, v, h, Lr


def target_globals(dec, local_rotations):
    """Target local rotations (F, J, 3, 3), joint 0 identity -> root-frame globals and FK positions."""
    L = local_rotations.clone()
    L[:, 0] = torch.eye(3, dtype=L.dtype)
    return fk_positions(dec, L)


def energy(dec, target, mask, z_l, z_g, weights):
    """target: dict of torch tensors local_rotations (F,J,3,3), root_orientation (F,3,3), root_translation
    (F,3), positions (F,J,3) or None. mask: bool (F,). weights: (rot, pos, orient, trans, prior)."""
    w_rot, w_pos, w_or, w_tr, w_pri = weights
    frames = target["root_translation"].shape[0]
    G, P, R, v, h, _ = decode_motion(dec, z_l, z_g, frames)
    TG, TP = target_globals(dec, target["local_rotations"])
    if target.get("positions") is not None:
        TP = target["positions"]
    obs = torch.nonzero(mask).flatten()
    f0 = int(obs[0])
    e = w_rot * geodesic(G[obs], TG[obs]).mean()
    e = e + w_pos * (P[obs] - TP[obs]).abs().mean()
    e = e + w_or * geodesic(R[obs], target["root_orientation"][obs]).mean()
    dt = 1.0 / float(np.float32(dec.fps))
    S = torch.cat([torch.zeros(1, 3, dtype=v.dtype), torch.cumsum(v, 0)[:-1]], 0)
    trans = target["root_translation"][f0] + dt * (S - S[f0])
    trans = torch.cat([trans[:, :dec.up], h[:, None], trans[:, dec.up + 1:]], dim=1)
    e = e + w_tr * (trans[obs] - target["root_translation"][obs]).abs().mean()
    n_z = z_l.numel() + z_g.numel()
    e = e + w_pri * 0.5 * ((z_l ** 2).sum() + (z_g ** 2).sum()) / n_z
    return e


def synthetic_target(dec, frames, rng, dtype):
    """A target the decoder can nearly reach: the decoded motion of a random z* with noise added."""
    a = dec.arch
    zs_l = torch.tensor(rng.normal(0, 1, a["z_l_size"]), dtype=dtype)
    zs_g = torch.tensor(rng.normal(0, 1, a["z_g_size"]), dtype=dtype)
    with torch.no_grad():
        G, P, R, v, h, Lr = decode_motion(dec, zs_l, zs_g, frames)
        dt = 1.0 / float(np.float32(dec.fps))
        S = torch.cat([torch.zeros(1, 3, dtype=dtype), torch.cumsum(v, 0)[:-1]], 0)
        trans = dt * S
        trans[:, dec.up] = h
        trans = trans + torch.tensor(rng.normal(0, 0.05, (frames, 3)), dtype=dtype)
        Lr = Lr.clone()
        Lr[:, 0] = torch.eye(3, dtype=dtype)
        P = P + torch.tensor(rng.normal(0, 0.01, P.shape), dtype=dtype)
    return {"local_rotations": Lr, "root_orientation": R, "root_translation": trans, "positions": P}, zs_l, zs_g


def write_golden(path, cases):
    """Binary, little-endian: b'NEMFSOLV', u32 case count, then per case: u32 frames, joints, z_l, z_g,
    has_positions; f64 weights[5], mask[F], local_rotations[F*J*9], root_orientation[F*9],
    root_translation[F*3], positions[F*J*3] (zeros when has_positions is 0), z_l, z_g, energy,
    grad_z_l, grad_z_g. Row-major matrices acting on column vectors."""
    with open(path, "wb") as f:
        f.write(b"NEMFSOLV" + struct.pack("<I", len(cases)))
        for c in cases:
            Fr, J = c["mask"].shape[0], c["local_rotations"].shape[1]
            f.write(struct.pack("<IIIII", Fr, J, c["z_l"].size, c["z_g"].size, 1 if c["positions"] is not None else 0))
            pos = c["positions"] if c["positions"] is not None else np.zeros((Fr, J, 3))
            for arr in (c["weights"], c["mask"].astype(np.float64), c["local_rotations"], c["root_orientation"],
                        c["root_translation"], pos, c["z_l"], c["z_g"], np.array([c["energy"]]), c["grad_z_l"],
                        c["grad_z_g"]):
                f.write(np.ascontiguousarray(arr, dtype="<f8").tobytes())


def cmd_golden(args):
    torch.set_num_threads(1)
    dtype = torch.float64
    dec = BlobDecoder(args.blob, dtype)
    rng = np.random.default_rng(args.seed)
    a = dec.arch
    W = a["clip_length"]
    settings = [
        # (frames, mask kind, weights, keep positions)
        (W, "gap30", (1.0, 10.0, 1.0, 1.0, 0.0), True),
        (W, "every20", (1.0, 10.0, 1.0, 1.0, 0.1), True),
        (W // 2 + 3, "all", (0.7, 5.0, 2.0, 3.0, 0.0), False),
    ]
    cases = []
    for frames, kind, weights, keep_pos in settings:
        # A point where the energy is differentiable to float32 precision: the C++ side decodes in float32,
        # so a ReLU input within float32 rounding of 0 (the energy's kink) can switch sides there and move the
        # gradient by far more than rounding. Such draws (1e-5 of margin on LayerNorm outputs of order 1) are
        # drawn again; the margin is printed.
        for attempt in range(50):
            target, zs_l, zs_g = synthetic_target(dec, frames, rng, dtype)
            z_l = (zs_l + torch.tensor(rng.normal(0, 0.5, zs_l.shape), dtype=dtype)).float().double()
            z_g = (zs_g + torch.tensor(rng.normal(0, 0.5, zs_g.shape), dtype=dtype)).float().double()
            relu_inputs = []
            with torch.no_grad():
                dec.heads(dec.frame_t(frames), z_l, z_g, relu_inputs)
            relu_margin = min(relu_inputs, default=float("inf"))
            if relu_margin >= 1e-5:
                break
        else:
            raise SystemExit("golden: no draw with every ReLU input at least 1e-5 from 0 in 50 tries")
        z_l.requires_grad_(True)
        z_g.requires_grad_(True)
        if not keep_pos:
            target["positions"] = None
        mask = np.zeros(frames, dtype=bool)
        if kind == "gap30":
            e0 = (frames - 30) // 2
            mask[:] = True
            mask[e0:e0 + 30] = False
        elif kind == "every20":
            mask[::20] = True
            mask[-1] = True
        else:
            mask[:] = True
        # The C++ side reads float32 inputs: round the target to float32 here too.
        tgt = {k: (None if v is None else v.float().double()) for k, v in target.items()}
        e = energy(dec, tgt, torch.tensor(mask), z_l, z_g, weights)
        e.backward()
        cases.append({
            "weights": np.array(weights, dtype=np.float64), "mask": mask,
            "local_rotations": tgt["local_rotations"].numpy(), "root_orientation": tgt["root_orientation"].numpy(),
            "root_translation": tgt["root_translation"].numpy(),
            "positions": None if tgt["positions"] is None else tgt["positions"].numpy(),
            "z_l": z_l.detach().numpy(), "z_g": z_g.detach().numpy(), "energy": float(e),
            "grad_z_l": z_l.grad.numpy(), "grad_z_g": z_g.grad.numpy(),
        })
        print("case %-8s frames %3d energy %.6f |grad| %.4g, smallest |ReLU input| %.3g (draw %d)" % (
            kind, frames, float(e), math.sqrt(float((z_l.grad ** 2).sum() + (z_g.grad ** 2).sum())), relu_margin,
            attempt + 1))
    write_golden(args.output, cases)
    print("wrote", args.output)


def cmd_time(args):
    """One solve on a synthetic target, float32, torch.optim.Adam + StepLR as the authors' src/application.py."""
    torch.set_num_threads(args.threads)
    dtype = torch.float32
    dec = BlobDecoder(args.blob, dtype)
    rng = np.random.default_rng(args.seed)
    frames = args.frames or dec.arch["clip_length"]
    target, zs_l, zs_g = synthetic_target(dec, frames, rng, dtype)
    mask = torch.ones(frames, dtype=torch.bool)
    e0 = (frames - args.gap) // 2
    mask[e0:e0 + args.gap] = False
    z_l = (zs_l + torch.tensor(rng.normal(0, 0.5, zs_l.shape), dtype=dtype)).requires_grad_(True)
    z_g = (zs_g + torch.tensor(rng.normal(0, 0.5, zs_g.shape), dtype=dtype)).requires_grad_(True)
    opt = torch.optim.Adam([z_l, z_g], lr=0.1)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=200, gamma=0.7)
    weights = (1.0, 10.0, 1.0, 1.0, 0.0)
    energies = []
    start = time.perf_counter()
    for _ in range(args.iters):
        opt.zero_grad()
        e = energy(dec, target, mask, z_l, z_g, weights)
        e.backward()
        opt.step()
        sched.step()
        energies.append(float(e))
    seconds = time.perf_counter() - start
    print(json.dumps({"runtime": "pytorch", "iterations": args.iters, "frames": frames, "threads": args.threads,
                      "solve_ms": seconds * 1e3, "ms_per_iteration": seconds * 1e3 / max(args.iters, 1),
                      "first_energy": energies[0] if energies else None,
                      "last_energy": energies[-1] if energies else None}))


def main(argv=None):
    ap = argparse.ArgumentParser(prog="nemf_tools.latent", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    g = sub.add_parser("golden")
    g.add_argument("--blob", required=True)
    g.add_argument("-o", "--output", required=True)
    g.add_argument("--seed", type=int, default=5)
    t = sub.add_parser("time")
    t.add_argument("--blob", required=True)
    t.add_argument("--iters", type=int, default=100)
    t.add_argument("--frames", type=int, default=0)
    t.add_argument("--gap", type=int, default=30)
    t.add_argument("--threads", type=int, default=1)
    t.add_argument("--seed", type=int, default=7)
    args = ap.parse_args(argv)
    return cmd_golden(args) if args.cmd == "golden" else cmd_time(args)


if __name__ == "__main__":
    sys.exit(main())
