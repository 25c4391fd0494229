"""Single-motion NeMF fitting (the paper's §3.2; reference §11): one clip as a continuous function of time,
f(t) with no latents, an MLP of the positional encoding of t, written as a single-motion .nemf blob that
`nemf decode MODEL --fps F --seconds S -o OUT.bvh` decodes at any frame rate.

    /usr/bin/python3 -m nemf_tools.fit CLIP.bvh -o CLIP.nemf [--frames N] [--start S] [--hidden H] [--bandwidth B]
                                       [--minutes M] [--iters N] [--lr LR] [--seed S] [--report R.json]
                                       [--skeleton-map MAP] [--first-frame auto|motion|rest]

The clip is prepared as the other tools prepare clips (nemf_tools.motion.prepare with the skeleton map: CMU
cgspeed, or Bandai Namco when the clip's root joint is joint_Root, or --skeleton-map; frame 0 dropped per
--first-frame, by default only when it is a hand-set rest pose such as CMU's T-pose; 30 fps, the map's joints,
metres; the map must be y up); frames [start, start + frames) are fitted. The blob carries the map (SMAP), so
`nemf decode` writes the clip's source joint names, offsets and unit. The network is
the authors' single-motion model (reference §11.1): 8 blocks with LayerNorm and ReLU, the local head on the last,
6J + 10 outputs (root-frame global joint rotations in rows-6D, root orientation rows-6D, root velocity in m/s,
root height), t = 2k / frames - 1. Loss (§11.2): geodesic(root orientation) + geodesic(joint rotations) +
10 L1(positions) + L1(root velocity) + L1(height) + L1(integrated root path). Adam, the whole window as one
batch; the step with the lowest loss is kept. Our deviations, measured (docs/real_motion.md): hidden 256 (the
authors' 1024 costs far more per step on a CPU), learning rate 1e-3 cosine-decayed to 1e-5 (the authors: 1e-4
constant), a CPU-time budget (--minutes) instead of 500 steps per 32 frames, and a positional-encoding bandwidth
that grows with the window (round(log2(frames)) - 1, 4..8; the authors' 7 for every length): t spans [-1, 1)
whatever the length, and where the highest frequency turns 1 radian or more per frame the field wiggles between the
frames it was fitted on. Measured, mean joint speeds of the decode at 30 and 120 fps: a 64-frame fit (hidden 64,
1,500 steps) 14 % apart with 7 frequencies (2 radians per frame), 5 % with 6; 256 frames with 8 (1 radian) 2.2 %,
512 frames with 9 (1 radian) 17.6 %; 128 frames with 7 (1 radian) 0.8 %. At half a radian per frame (the default)
see docs/real_motion.md. Between the frames (--between, default 1): each step also takes the loss, with that
weight, at one random offset u ~ U(0, 1) between every two fitted frames against their slerp (linear for
positions, velocity and path), which keeps the field from wiggling there (512 frames of 01_08: 1.5 % instead of
10.2 % between the 30- and 120-fps decodes); it doubles the cost of a step, hence the budget of 2.5 CPU minutes
per 128 frames (at most 10).

Report (--report, and printed): MPE (cm, root-relative positions on the clip's skeleton), MRE (degrees, local
rotations of joints 1..J-1), MOE (degrees, root orientation), MTE (cm, root path), as the authors' src/evaluation.py,
at the fitted frames; the blob and the clip's BVH sizes; the steps and CPU seconds spent.
A clip shorter than start + frames, or one whose joints the map does not find, is an error message and exit
code 2; nothing is written.
"""
import argparse
import json
import math
import os
import sys
import time

import numpy as np
import torch

from . import convert as nemf_convert
from . import motion as nm
from . import reference as ref
from . import skeleton_map as nsm
from .torch_rotations import geodesic, mat_to_quat, quat_slerp, quat_to_mat, six_to_mat

FPS = 30.0


def fk(G, parents, offsets):
    """Root-relative positions (T, J, 3) of root-frame global rotations G (T, J, 3, 3)."""
    P = [torch.zeros(G.shape[0], 3, dtype=G.dtype)]
    for j in range(1, len(parents)):
        P.append(P[parents[j]] + (G[:, parents[j]] @ offsets[j][:, None])[..., 0])
    return torch.stack(P, 1)


def local_from_global(G, parents):
    return torch.stack([G[:, 0]] + [G[:, parents[j]].transpose(-1, -2) @ G[:, j] for j in range(1, len(parents))], 1)


class Targets:
    """The fitted frames start .. start + frames - 1 of features `feats`: rotations, positions, root orientation,
    velocity and path, and their network inputs t = 2 k / frames - 1 (path step dt = 1 / 30 s)."""

    def __init__(self, feats, start, frames, J):
        sl = slice(start, start + frames)
        self.G = six_to_mat(torch.tensor(feats["global_xform"][sl], dtype=torch.float32).reshape(frames, J, 6))
        self.pos = torch.tensor(feats["pos"][sl], dtype=torch.float32)
        self.R = six_to_mat(torch.tensor(feats["root_orient"][sl], dtype=torch.float32))
        self.vel = torch.tensor(feats["root_vel"][sl], dtype=torch.float32)
        self.trans = torch.tensor(feats["trans"][sl], dtype=torch.float32)
        self.t = (torch.arange(frames, dtype=torch.float32) / frames * 2.0 - 1.0).reshape(1, frames, 1)
        self.dt = 1.0 / FPS
        self.frames = frames

    def between(self, u):
        """Targets at u (0..1) of the way from each fitted frame to the next (frames - 1 of them): rotations
        slerped (shortest arc), positions, velocity and path linear; t moved by 2 u / frames."""
        if not hasattr(self, "_q"):
            self._q = mat_to_quat(self.G), mat_to_quat(self.R)
        qG, qR = self._q
        o = Targets.__new__(Targets)
        uu = torch.full(qG.shape[:-1], float(u))[:-1]
        o.G = quat_to_mat(quat_slerp(qG[:-1], qG[1:], uu))
        o.R = quat_to_mat(quat_slerp(qR[:-1], qR[1:], uu[:, 0]))
        o.pos = (1.0 - u) * self.pos[:-1] + u * self.pos[1:]
        o.vel = (1.0 - u) * self.vel[:-1] + u * self.vel[1:]
        o.trans = (1.0 - u) * self.trans[:-1] + u * self.trans[1:]
        o.t = self.t[:, :-1] + 2.0 * u / self.frames
        o.dt, o.frames = self.dt, self.frames - 1
        return o


class Fit:
    """The single-motion field of the fitted frames (`feats` at 30 fps). between > 0: each step also takes the
    loss, weighted by `between`, at one random offset u ~ U(0, 1) between every two fitted frames against
    their slerp (Targets.between), so that the field does not wiggle between the frames it is fitted on.
    The metrics are always those of the fitted frames."""

    def __init__(self, poses, feats, start, frames, hidden, seed, bandwidth=7, between=0.0):
        torch.manual_seed(seed)
        self.gen = torch.Generator().manual_seed(seed + 1)
        self.parents = list(poses.parents)
        self.J = J = len(self.parents)
        self.offsets = torch.tensor(np.asarray(poses.offsets), dtype=torch.float32)
        self.frames = frames
        self.eval = Targets(feats, start, frames, J)
        self.between = between
        self.net = ref.NeuralMotionField(hidden, 0, 0, bandwidth=bandwidth, local_output=6 * J + 10, global_output=1,
                                         num_layers=8, local_layer=7)

    def outputs(self, on):
        """Rotations, root orientation, velocity, height and the integrated root path at the network inputs of
        Targets `on`, the path integrated with its step from its first root position."""
        t, dt = on.t, on.dt
        frames = t.shape[1]
        out, _ = self.net(t)
        out = out[0]
        J = self.J
        G = six_to_mat(out[:, :6 * J].reshape(frames, J, 6))
        G = torch.cat([torch.eye(3).expand(frames, 1, 3, 3), G[:, 1:]], 1)  # root := I (root_transform)
        R = six_to_mat(out[:, 6 * J:6 * J + 6])
        vel = out[:, 6 * J + 6:6 * J + 9]
        height = out[:, 6 * J + 9]
        S = torch.cat([torch.zeros(1, 3), torch.cumsum(vel, 0)[:-1]], 0)  # forward Euler (reference §4.3)
        tr0 = on.trans
        trans = torch.cat([tr0[0:1, 0:1] + dt * S[:, 0:1], height[:, None], tr0[0:1, 2:3] + dt * S[:, 2:3]], 1)
        return G, R, vel, height, trans

    def loss_on(self, on):
        G, R, vel, height, trans = self.outputs(on)
        P = fk(G, self.parents, self.offsets)
        return (geodesic(R, on.R).mean() + geodesic(G[:, 1:], on.G[:, 1:]).mean() + 10.0 * (P - on.pos).abs().mean()
                + (vel - on.vel).abs().mean() + (height - on.trans[:, 1]).abs().mean()
                + (trans - on.trans).abs().mean())

    def loss(self):
        loss = self.loss_on(self.eval)
        if self.between > 0 and self.frames > 1:
            u = float(torch.rand(1, generator=self.gen))
            loss = loss + self.between * self.loss_on(self.eval.between(u))
        return loss

    @torch.no_grad()
    def metrics(self):
        on = self.eval
        G, R, vel, height, trans = self.outputs(on)
        P = fk(G, self.parents, self.offsets)
        L, Lt = local_from_global(G, self.parents), local_from_global(on.G, self.parents)
        return {"mpe_cm": float((P - on.pos).norm(dim=-1).mean()) * 100.0,
                "mre_deg": float(torch.rad2deg(geodesic(L[:, 1:], Lt[:, 1:])).mean()),
                "moe_deg": float(torch.rad2deg(geodesic(R, on.R)).mean()),
                "mte_cm": float((trans - on.trans).norm(dim=-1).mean()) * 100.0}


def state_dict_for_blob(net):
    """The authors' checkpoint layout: blocks 0..7 and the local head; global_linear (unused by a single-motion
    model, reference §11.1) is kept so that the converter sees the authors' keys."""
    sd = {k: v.detach().clone() for k, v in net.state_dict().items()}
    return sd


def main(argv=None):
    ap = argparse.ArgumentParser(prog="nemf_tools.fit", description=__doc__.split("\n\n")[0])
    ap.add_argument("clip", help="a BVH clip whose joints the skeleton map finds (CMU cgspeed, Bandai Namco, or --skeleton-map)")
    ap.add_argument("-o", "--output", required=True, help="single-motion .nemf blob written")
    ap.add_argument("--frames", type=int, default=128, help="frames fitted at 30 fps (default 128)")
    ap.add_argument("--start", type=float, default=0.0, help="first frame's time in seconds after the T-pose frame (default 0)")
    ap.add_argument("--hidden", type=int, default=256, help="hidden width (default 256; the authors' 1024)")
    ap.add_argument("--bandwidth", type=int, default=None,
                    help="positional-encoding frequencies 2^0 .. 2^(n-1) (default: round(log2(frames)) - 1, 4..8, so the "
                         "highest turns about half a radian per frame; the authors' 7 whatever the length)")
    ap.add_argument("--minutes", type=float, default=None,
                    help="CPU-time budget in minutes (default: 2.5 per 128 frames, at most 10)")
    ap.add_argument("--iters", type=int, default=None, help="stop after this many Adam steps (default: the budget)")
    ap.add_argument("--lr", type=float, default=1e-3, help="Adam learning rate, cosine-decayed to 1/100 (default 1e-3)")
    ap.add_argument("--seed", type=int, default=0, help="initialisation seed (default 0)")
    ap.add_argument("--report", help="JSON report written")
    ap.add_argument("--skeleton-map", default="", metavar="MAP",
                    help="skeleton map JSON (models/maps/; the short names cmu and bandai work too); default: bandai when "
                         "the clip's root joint is joint_Root, else cmu")
    ap.add_argument("--between", type=float, default=1.0,
                    help="weight of the loss at a random offset between the fitted frames against their slerp "
                         "(default 1; 0: the fitted frames only)")
    ap.add_argument("--first-frame", default="auto", choices=nm.FIRST_FRAME_CHOICES,
                    help="drop frame 0: auto (default: only when it is a hand-set rest pose), motion (never), rest (always)")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    if a.frames < 2 or a.hidden < 8 or not (a.start >= 0.0) or not math.isfinite(a.start) or not a.lr > 0:
        print("nemf_tools.fit: --frames >= 2, --hidden >= 8, --start >= 0 and --lr > 0 are required", file=sys.stderr)
        return 2
    budget_min = a.minutes if a.minutes is not None else min(10.0, 2.5 * a.frames / 128.0)
    if not budget_min > 0:
        print("nemf_tools.fit: --minutes must be > 0", file=sys.stderr)
        return 2
    try:
        clip = nm.read_bvh(a.clip)
        smap = nsm.load(a.skeleton_map or ("bandai" if clip.names and clip.names[0] == "joint_Root" else "cmu"))
        if smap.up_axis != 1:
            raise ValueError("the skeleton map %s is not y up (the single-motion fit needs y up)" % (smap.name or "?"))
        if not (a.between >= 0.0 and math.isfinite(a.between)):
            raise ValueError("--between must be >= 0")
        poses, feats = nm.prepare(clip, smap, fps=FPS, first_frame=a.first_frame)
    except (OSError, ValueError, KeyError, nsm.MapError) as e:
        print("nemf_tools.fit: %s: %s" % (a.clip, e), file=sys.stderr)
        return 2
    start = int(round(a.start * FPS))
    T = feats["pos"].shape[0]
    if start + a.frames > T:
        print("nemf_tools.fit: %s has %d frames at 30 fps; frames %d..%d do not fit" % (a.clip, T, start, start + a.frames - 1),
              file=sys.stderr)
        return 2
    bandwidth = a.bandwidth if a.bandwidth is not None else min(8, max(4, int(round(math.log2(a.frames))) - 1))
    if not 1 <= bandwidth <= 16:
        print("nemf_tools.fit: --bandwidth must be 1..16", file=sys.stderr)
        return 2
    fit = Fit(poses, feats, start, a.frames, a.hidden, a.seed, bandwidth, a.between)
    opt = torch.optim.Adam(fit.net.parameters(), lr=a.lr)
    budget = budget_min * 60.0
    t0 = time.process_time()
    best, best_state, step = math.inf, None, 0
    while True:
        elapsed = time.process_time() - t0
        if (a.iters is not None and step >= a.iters) or (a.iters is None and elapsed >= budget):
            break
        frac = step / a.iters if a.iters else elapsed / budget
        for g in opt.param_groups:
            g["lr"] = a.lr * (0.01 + 0.99 * 0.5 * (1.0 + math.cos(math.pi * min(frac, 1.0))))
        loss = fit.loss()
        opt.zero_grad()
        loss.backward()
        opt.step()
        step += 1
        if float(loss) < best:
            best = float(loss)
            best_state = {k: v.detach().clone() for k, v in fit.net.state_dict().items()}
    cpu_s = time.process_time() - t0
    fit.net.load_state_dict(best_state)
    met = fit.metrics()
    skeleton = {"names": list(poses.names), "parents": list(poses.parents),
                "offsets": np.asarray(poses.offsets).tolist(), "up": "y"}
    try:
        conv = nemf_convert.build(state_dict_for_blob(fit.net), a.frames, FPS, skeleton, joint_copies=[],
                                  skeleton_map=smap.text())
    except nemf_convert.ConversionError as e:
        print("nemf_tools.fit: %s" % e, file=sys.stderr)
        return 1
    with open(a.output, "wb") as f:
        f.write(conv.blob)
    # bvh_bytes: the whole clip file, for scale (the fitted window is part of it).
    rep = {"clip": a.clip, "skeleton_map": smap.name, "first_frame": a.first_frame, "between": a.between,
           "frames": a.frames, "start_frame": start, "fps": FPS, "hidden": a.hidden, "bandwidth": bandwidth,
           "steps": step,
           "cpu_seconds": round(cpu_s, 1), "best_loss": best, "blob_bytes": len(conv.blob),
           "bvh_bytes": os.path.getsize(a.clip), "parameters": conv.parameter_count, **met,
           "metric_definitions": "at the fitted frames, against the clip prepared by nemf_tools.motion.prepare: MPE mean "
                                 "|root-relative position error| over all joints (cm); MRE mean geodesic of local rotations of "
                                 "joints 1..J-1 (deg); MOE mean geodesic of the root orientation (deg); MTE mean |root path "
                                 "error| (cm), the path integrated from the clip's first root position"}
    print("fitted %s frames %d..%d (%d frames at 30 fps) in %d steps, %.0f s CPU: MPE %.3f cm, MRE %.3f deg, MOE %.3f deg, "
          "MTE %.2f cm; %s: %d bytes (the BVH: %d bytes)" % (a.clip, start, start + a.frames - 1, a.frames, step, cpu_s,
                                                             met["mpe_cm"], met["mre_deg"], met["moe_deg"], met["mte_cm"],
                                                             a.output, len(conv.blob), rep["bvh_bytes"]))
    if a.report:
        with open(a.report, "w") as f:
            json.dump(rep, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
