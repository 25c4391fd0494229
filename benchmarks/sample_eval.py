#!/usr/bin/env python3
"""Do a model's samples look like motion? (a) nearness to the training data, (b) foot skating, (c) diversity, for N
sampled 128-frame windows against the validation windows (issue #19 item 6; docs/samples.md has the numbers).

  PYTHONPATH=tools/python /usr/bin/python3 benchmarks/sample_eval.py --model models/default.nemf --data ../shared/data/mocap/cmu_mb \\
      [--prior blob|standard|diag|lowrank|full] [--rank 16] [--samples 64] [--seed 0] [--json OUT.json]

What is computed (every distance in cm):

* Windows: the training windows are every 128-frame window at --train-stride (16) of the model's training clips
  (every clip under --data that --validation does not name, nemf_tools.train's split and defaults); the
  validation windows are those of the validation clips at --val-stride (32). Data windows use the clips' own
  root path (features trans), root orientation and the forward kinematics of the clips' local rotations on the
  model's skeleton (the MPE truth of nemf_tools.train).
* Samples: z drawn with numpy (default_rng(seed + i) for sample i) from the prior, decoded in PyTorch from the
  blob's weights (nemf_tools.train's modules in float32, the reference forward) at the model's 128 frames:
  local rotations -> joint positions on the model's skeleton, the global head's root orientation, root
  height, and the root path integrated from the decoded root velocity from (0, 0) as `nemf sample` does
  (nemf::integrate_root_trajectory: x_t = x_{t-1} + v_{t-1} dt). The z are not the numbers `nemf sample
  --seed` draws (mt19937_64 there); they come from the same distribution. --prior: blob (the blob's PRIO
  section, what `nemf sample` uses), standard (N(0, I)), or diag / lowrank / full: a prior fitted here to the
  training windows' latents (nemf_tools.prior.fit) without writing a blob.
* Canonical positions of a window: world joint positions (y up) minus the first frame's root position on the
  floor plane (x, z; height kept), turned about y by minus the first frame's heading (the yaw of the root's
  forward axis, body +z). The distance of two windows is the RMS over frames and joints of the Euclidean
  distance between their canonical positions.
* (a) nearest: each window's distance to its nearest training window; the median over the samples and over the
  validation windows, and their ratio (goal <= 1.5).
* (b) foot skating: reconstruct.hpp's foot_skating_cm (the authors' metric, reference 8.2, without the mask-order
  bug) per window: feet = the skeleton map's left / right ankle (contact height 8 cm) and toe (4 cm); per frame
  and foot the horizontal speed (central differences, one-sided at the ends) / fps times (2 - 2^clamp(h/thr,
  0, 1)) when h < thr, 100x (cm), averaged over frames and feet; h = the joint's height above the window's
  floor, the 5th percentile (lower nearest rank) of its toes' heights (per window for samples and data
  alike: a sample has no clip). Mean over windows; goal: samples <= 2x the validation windows'.
* (c) diversity: the mean distance over all pairs of sampled windows, and of validation windows (goal: samples
  >= 0.8x).
* Context (no goal): the pose-only nearest distance (as (a) on the root-frame positions: no root path, no root
  orientation), the median joint speed and the mean horizontal root speed (m/s) of the world positions.
"""
import argparse
import json
import os
import sys
import time

import numpy as np
import torch

from nemf_tools import prior as npr
from nemf_tools import train as nt

HERE = os.path.dirname(os.path.abspath(__file__))

FOOT_THRESHOLDS = (0.08, 0.08, 0.04, 0.04)  # left ankle, right ankle, left toe, right toe (metres)


def six_to_mat(x):
    return nt.six_to_mat(torch.as_tensor(x, dtype=torch.float32)).double().numpy()


def canonical(world, R0, p0):
    """(W, T, J, 3) canonical positions of world positions given each window's first root rotation (W, 3, 3)
    and position (W, 3)."""
    fx, fz = R0[:, 0, 2], R0[:, 2, 2]  # forward axis (column 2) on the floor plane
    yaw = np.arctan2(fx, fz)
    c, s = np.cos(-yaw), np.sin(-yaw)
    x = world[..., 0] - p0[:, None, None, 0]
    z = world[..., 2] - p0[:, None, None, 2]
    c, s = c[:, None, None], s[:, None, None]
    return np.stack([c * x + s * z, world[..., 1], -s * x + c * z], axis=-1)


def flat(canon):
    return canon.reshape(canon.shape[0], -1)


def nearest(a, b, chunk=64):
    """RMS distance (cm) of each row of a to its nearest row of b; rows are flattened (T·J·3) canonical positions."""
    n = a.shape[1] // 3
    bb = (b * b).sum(1)
    out = []
    for i in range(0, a.shape[0], chunk):
        x = a[i:i + chunk]
        d2 = (x * x).sum(1)[:, None] + bb[None, :] - 2.0 * x @ b.T
        out.append(np.sqrt(np.clip(d2.min(1), 0.0, None) / n) * 100.0)
    return np.concatenate(out)


def mean_pairwise(a):
    n = a.shape[1] // 3
    aa = (a * a).sum(1)
    d2 = np.clip(aa[:, None] + aa[None, :] - 2.0 * a @ a.T, 0.0, None)
    iu = np.triu_indices(a.shape[0], 1)
    return float((np.sqrt(d2[iu] / n) * 100.0).mean())


def linear_velocity(x, dt):
    v = np.zeros_like(x)
    v[:, 0] = (x[:, 1] - x[:, 0]) / dt
    v[:, -1] = (x[:, -1] - x[:, -2]) / dt
    v[:, 1:-1] = (x[:, 2:] - x[:, :-2]) / (2 * dt)
    return v


def foot_skating(world, feet, fps):
    """Per window (W,) foot skating in cm of world positions (W, T, J, 3); feet = [l ankle, r ankle, l toe, r toe]."""
    toes = world[:, :, feet[2:], 1].reshape(world.shape[0], -1)
    hs = np.sort(toes, axis=1)
    floor = hs[:, int(np.floor(0.05 * (hs.shape[1] - 1)))]
    v = linear_velocity(world[:, :, feet], 1.0 / fps)
    disp = np.sqrt(v[..., 0] ** 2 + v[..., 2] ** 2) / fps  # (W, T, 4)
    h = world[:, :, feet, 1] - floor[:, None, None]
    thr = np.asarray(FOOT_THRESHOLDS)
    r = np.clip(h / thr, 0.0, 1.0)
    s = np.where(h < thr, disp * (2.0 - 2.0 ** r) * 100.0, 0.0)
    return s.mean(axis=(1, 2))


def speeds(world, fps):
    """(median joint speed, mean root horizontal speed), m/s, of world positions (W, T, J, 3): context for (a)-(c)."""
    v = np.linalg.norm(np.diff(world, axis=1), axis=-1) * fps
    root = np.linalg.norm(np.diff(world[:, :, 0, [0, 2]], axis=1), axis=-1) * fps
    return float(np.median(v)), float(root.mean())


def data_windows(ws):
    """(world positions (W, T, J, 3), first root rotations, first root positions, root-frame positions) of a
    WindowSet's windows."""
    b = ws.batch(torch.arange(len(ws)))
    R = six_to_mat(b["root"].numpy())  # (W, T, 3, 3)
    pos = b["pos_model"].double().numpy()
    trans = b["trans"].double().numpy()
    world = np.einsum("wtij,wtkj->wtki", R, pos) + trans[:, :, None, :]
    return world, R[:, 0], trans[:, 0], pos


@torch.no_grad()
def decode_windows(tr, Z, nl, fps, batch=16):
    """(world positions, first root rotations, first root positions, root-frame positions) of latents Z (N, z_l + z_g), z_l the first
    nl, decoded at the model's frames (see the module docstring)."""
    worlds, R0s, p0s, poses = [], [], [], []
    for i in range(0, Z.shape[0], batch):
        z = torch.tensor(Z[i:i + batch], dtype=torch.float32)
        G, pos, glob = tr.decode(z[:, :nl], z[:, nl:])
        R = six_to_mat(glob[..., 0:6].numpy())
        vel = glob[..., 6:9].double().numpy()
        height = glob[..., 9].double().numpy()
        trans = np.zeros(vel.shape)
        trans[:, 1:, [0, 2]] = np.cumsum(vel[:, :-1, [0, 2]] / fps, axis=1)
        trans[:, :, 1] = height
        world = np.einsum("wtij,wtkj->wtki", R, pos.double().numpy()) + trans[:, :, None, :]
        poses.append(pos.double().numpy())
        worlds.append(world)
        R0s.append(R[:, 0])
        p0s.append(trans[:, 0])
    return np.concatenate(worlds), np.concatenate(R0s), np.concatenate(p0s), np.concatenate(poses)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", default=os.path.join(HERE, "..", "models", "default.nemf"))
    p.add_argument("--data", default=os.path.join(HERE, "..", "..", "shared", "data", "mocap", "cmu_mb"))
    p.add_argument("--skeleton-map", default="", help="default: as nemf_tools.train picks it")
    p.add_argument("--validation", default="", help="comma-separated file-name patterns (default: nemf_tools.train's)")
    p.add_argument("--prior", default="blob", choices=("blob", "standard") + npr.KINDS)
    p.add_argument("--rank", type=int, default=16, help="with --prior lowrank")
    p.add_argument("--samples", type=int, default=64)
    p.add_argument("--seed", type=int, default=0, help="sample i uses numpy default_rng(seed + i)")
    p.add_argument("--train-stride", type=int, default=16)
    p.add_argument("--val-stride", type=int, default=32)
    p.add_argument("--untwist", action="store_true", help="fitted priors: encode the clips untwisted (train --untwist)")
    p.add_argument("--json", default="", help="write the numbers here")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    t0 = time.time()
    tr, info, skeleton = npr.load_model(args.model)
    if tr.decoder.training:
        raise SystemExit("model not in eval mode")
    smap, train_names, val_names = npr.resolve_split(args.data, args.skeleton_map, args.validation)
    if smap.up_axis != 1:
        raise SystemExit("sample_eval: needs a y-up skeleton map")
    if not val_names:
        raise SystemExit("sample_eval: no validation clips under " + args.data)
    fps = float(info["arch"]["fps"])
    if int(info["arch"]["clip_length"]) != nt.WINDOW:
        raise SystemExit("sample_eval: the model's clip length is not %d frames" % nt.WINDOW)
    names = skeleton["names"]
    feet = [names.index(smap.feet[0][2]), names.index(smap.feet[1][2]),
            names.index(smap.feet[0][3]), names.index(smap.feet[1][3])]

    clips = nt.load_clips(args.data, train_names + val_names, smap=smap)
    train_ws = npr.window_set(tr, clips, train_names, args.train_stride, skeleton)
    val_ws = npr.window_set(tr, clips, val_names, args.val_stride, skeleton)
    tw, tR, tp, tpos = data_windows(train_ws)
    train_flat = flat(canonical(tw, tR, tp))
    vw, vR, vp, vpos = data_windows(val_ws)
    val_flat = flat(canonical(vw, vR, vp))

    dim = int(info["arch"]["z_l_size"]) + int(info["arch"]["z_g_size"])
    if args.prior == "standard":
        prior = {"mean": np.zeros(dim), "scale": np.ones(dim), "factor": np.zeros((0, dim))}
    elif args.prior == "blob":
        if info["prior"] is None:
            raise SystemExit("sample_eval: %s has no PRIO section (use --prior standard or a fitted kind)" % args.model)
        prior = info["prior"]
    else:
        fit_clips = clips if not args.untwist else nt.load_clips(args.data, train_names, untwist=True, smap=smap)
        Zt = npr.encode_all(tr, npr.window_set(tr, fit_clips, train_names, args.train_stride, skeleton))
        prior = npr.fit(Zt, args.prior, args.rank)
    Z = np.concatenate([npr.draw(prior, 1, np.random.default_rng(args.seed + i)) for i in range(args.samples)])
    sw, sR, sp, spos = decode_windows(tr, Z, int(info["arch"]["z_l_size"]), fps)
    sample_flat = flat(canonical(sw, sR, sp))

    near_s, near_v = nearest(sample_flat, train_flat), nearest(val_flat, train_flat)
    skate_s, skate_v = foot_skating(sw, feet, fps), foot_skating(vw, feet, fps)
    div_s, div_v = mean_pairwise(sample_flat), mean_pairwise(val_flat)
    res = {
        "model": args.model, "prior": args.prior, "rank": int(len(prior["factor"])), "samples": args.samples,
        "seed": args.seed, "training_windows": len(train_ws), "training_clips": len(train_ws.names),
        "validation_windows": len(val_ws), "validation_clips": val_ws.names,
        "nearest_median_cm": {"samples": float(np.median(near_s)), "validation": float(np.median(near_v))},
        "foot_skating_cm": {"samples": float(skate_s.mean()), "validation": float(skate_v.mean())},
        "diversity_cm": {"samples": div_s, "validation": div_v},
        "context": {"pose_nearest_median_cm": {"samples": float(np.median(nearest(flat(spos), flat(tpos)))),
                                               "validation": float(np.median(nearest(flat(vpos), flat(tpos))))},
                    "median_joint_speed_m_s": {"samples": speeds(sw, fps)[0], "validation": speeds(vw, fps)[0]},
                    "mean_root_speed_m_s": {"samples": speeds(sw, fps)[1], "validation": speeds(vw, fps)[1]}},
        "decoded_in": "PyTorch (nemf_tools.train modules, float32) from the blob's weights",
        "seconds": round(time.time() - t0, 1),
    }
    res["ratios"] = {"nearest": res["nearest_median_cm"]["samples"] / res["nearest_median_cm"]["validation"],
                     "foot_skating": res["foot_skating_cm"]["samples"] / max(res["foot_skating_cm"]["validation"], 1e-12),
                     "diversity": div_s / div_v}
    res["goals_met"] = {"nearest <= 1.5": res["ratios"]["nearest"] <= 1.5,
                        "foot_skating <= 2": res["ratios"]["foot_skating"] <= 2.0,
                        "diversity >= 0.8": res["ratios"]["diversity"] >= 0.8}
    print("%s, prior %s (rank %d): %d samples; %d validation windows of %d clips; %d training windows of %d clips"
          % (args.model, args.prior, res["rank"], args.samples, len(val_ws), len(val_ws.names), len(train_ws),
             len(train_ws.names)))
    for key, label in (("nearest_median_cm", "(a) nearest training window, median"),
                       ("foot_skating_cm", "(b) foot skating, mean"), ("diversity_cm", "(c) diversity, mean pairwise")):
        k = key.split("_")[0] if key != "foot_skating_cm" else "foot_skating"
        print("%-40s samples %8.3f cm  validation %8.3f cm  ratio %.3f" % (
            label, res[key]["samples"], res[key]["validation"], res["ratios"][k]))
    c = res["context"]
    print("%-40s samples %8.3f cm  validation %8.3f cm" % ("context: pose-only nearest, median", *c["pose_nearest_median_cm"].values()))
    print("%-40s samples %8.3f m/s validation %8.3f m/s" % ("context: median joint speed", *c["median_joint_speed_m_s"].values()))
    print("%-40s samples %8.3f m/s validation %8.3f m/s" % ("context: mean root speed", *c["mean_root_speed_m_s"].values()))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
