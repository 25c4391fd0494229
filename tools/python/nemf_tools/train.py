"""Train a generative NeMF (decoder + local and global encoders) on CMU BVH clips and convert it into a blob.

    /usr/bin/python3 -m nemf_tools.train --out DIR [--data DIR] [--minutes M] [--iterations N] [--seed S]
                                         [--hidden 256] [--z-local 128] [--z-global 32] [--smoke] ...

What it does (the authors' encoders, data pipeline and training recipe, scaled down to 2 CPU cores):
* data: every BVH under --data (default ../shared/data/mocap/cmu_mb) through nemf_tools.motion
  (drop the T-pose frame, resample to 30 fps, the documented 21-joint subset, metres, root factored out,
  the authors' encoder features); 128-frame windows (stride 8 for training). Validation = whole clips, never trained
  on (VALIDATION_CLIPS: 8 clips, 7 kinds), windows of stride 64 on the clips as they are.
  Training clips shorter than one window are padded by repeating their last frame (what the C++
  reconstruction does) and the padded frames are masked out of the loss (--no-pad-short skips them).
  Augmentation of the training clips only: --mirror adds the left-right mirror image of every clip
  (motion.mirror_poses), --time-warp S1,S2 adds copies played S times faster (motion.prepare_cmu).
  --untwist removes the half turns of feet and hands about their own bone that some training captures carry
  (motion.untwist_half_turns; validation clips stay as captured); --clip-balance A draws windows with
  probability ~ (windows of their clip)^-A instead of shuffling all windows alike.
  --target-skeleton model computes the position targets by forward kinematics of the true rotations on the
  model's skeleton (the blob has one skeleton; CMU subjects differ by up to 6 cm in offsets), so that the
  rotation and position terms agree (the default, clip, is what models/default.nemf was trained with).
* model: NeuralMotionField(hidden, z_l, z_g, bandwidth 7, 11 blocks, local head on block 7 -> 6J channels,
  global head -> 18 channels = root orientation 6D, root velocity 3, root height 1, 8 contact logits: the
  authors' output_trans variant). Encoders: the residual-block structure of the authors' GlobalEncoder
  (§3.5) for both, local input [pos, velocity, global_xform, angular] per joint (15·J channels, §3.1),
  global input root_orient (6) and, with --global-input orient_vel (default), the root velocity in the
  heading frame (3: world velocity rotated by minus the yaw of the root's forward axis, so the channels do
  not depend on which way the clip faces), each standardised with the training-set statistics (§5.4).
  Optional dropout (--dropout) on the encoders' flattened features before mu/logvar, training only.
* loss: 1·geo(root orientation) + 1·geo(joint rotations, root frame) + λ_local·geo(parent-relative
  rotations, the MRE quantity) + 10·L1(positions) + 1·L1(root velocity) + 1·L1(root height)
  + 0.5·BCE(contacts) + lambda_kl·β·KL, β warmed up linearly over the first --kl-warmup fraction of the
  iterations (§6.3's one-off warm-up). Adam with weight decay, learning rate cosine-decayed to
  --lr-final × lr (1 = constant) over whichever of --iterations and --minutes ends first.
* second stage (how models/default.nemf was made): --init DIR starts from DIR's checkpoint; --global-only
  trains only the global encoder, the decoder blocks after the local head and the global head (positions
  and joint rotations come from the local head, so they cannot change); --lambda-seam adds the agreement
  (L1 root velocity + geodesic root orientation) of each window with another window of the same clip up
  to 64 frames away, on the capture frames both cover: what the windowed reconstruction blends.
* encoder stage (an experiment on a converted model; models/default.nemf was not made with it): --init-blob
  BLOB starts from a converted model (decoder, encoders' mu layers, input statistics, skeleton; the logvar
  layers, which blobs do not keep, start at weight 0, bias --init-logvar), --encoders-only freezes the
  decoder (the blob's decoder tensors come out unchanged), and --inbetween-fraction F gives F of every batch
  the encoder input that nemf inbetween builds, the SLERP in-between of randomly hidden frames (gaps of 5-45
  frames, or keyframes every 5-25; slerp_inputs, tested against nemf_motion), with the whole true window
  as the target: the encoders learn to fill gaps, and reconstruction keeps the other 1 - F.
* speed: training steps decode with decoder_forward_folded (each block's product split by input columns:
  the PE columns once per time grid, the latent columns once per window; the same function as the
  reference forward, to float rounding), and with --bf16 its products in bfloat16 (float32 accumulation,
  float32 master weights, LayerNorm and losses; validation, conversion and the runtime stay float32):
  2.3x the iterations per second of the reference forward on this machine's AVX512-BF16 core.
* every --val-every iterations: validation MPE (cm) and MRE (degrees) of encode-then-decode on the
  validation windows (z = mu), and the root travel ratio; the best validation loss is kept (the validation
  loss uses the same position targets as training). MPE is the paper's (the authors' src/evaluation.py), with prediction and truth on
  ONE skeleton: the truth is the forward kinematics of the clip's true local rotations on the model's
  skeleton, root-relative and root-orientation-free, like the prediction; mpe_own_skeleton_cm is the
  older number against the clip's captured skeleton (features `pos`), which adds the offset differences
  between CMU subjects (a floor of 1.8-3.1 cm on the validation clips of subjects other than the model's).
  MRE: geodesic of the local rotations of joints 1..J-1 (§8.1). Also the in-betweening MPE of the encoders
  alone on the hidden frames (validate_inbetween: gap 30, keyframes every 20; no solve).
* evaluation only: --evaluate DIR scores DIR's checkpoint (nemf.pth, *_encoder.pth, stats.npz, skeleton.json,
  the architecture from DIR/train_report.json) on its validation clips, no training; it prints and writes
  (--out DIR2: DIR2/evaluation.json) the overall, per-clip and per-joint MPE / MRE. With --blob FILE it also
  converts the checkpoint and says whether the result is byte-identical to FILE (that FILE is this model).
* evaluation of a converted model: --evaluate-blob BLOB (an f32 .nemf with encoders, e.g. models/default.nemf)
  scores it on VALIDATION_CLIPS, encode then decode, plain and with the mirror image averaged in (each
  window also encoded mirrored, its decode mirrored back and averaged: nemf reconstruct --mirror-average);
  --out DIR2 writes DIR2/evaluation.json.
* outputs in --out: nemf.pth, local_encoder.pth, global_encoder.pth, stats.npz, skeleton.json, loss_log.csv,
  train_report.json, and model.nemf (through nemf_tools.convert, encoders and statistics included).
Deterministic under --seed on one machine (fixed thread count, seeded shuffling and sampling; the
schedules are iteration-based when --iterations is given and ends before --minutes, or with --lr-final 1).
"""
import argparse
import csv
import fnmatch
import json
import math
import os
import sys
import time

import numpy as np
import torch
import torch.nn.functional as F

from . import convert as nemf_convert
from . import encoders as ne
from . import motion as nm
from . import reference as ref
from . import skeleton_map as nsm
from .torch_rotations import geodesic, mat_to_quat, quat_slerp, quat_to_mat, six_to_mat

# How the reports record the command line that made them (run from the repository root).
COMMAND = "PYTHONPATH=tools/python /usr/bin/python3 -m nemf_tools.train"
# The repository root (this file is tools/python/nemf_tools/train.py); --data defaults to the CMU clips
# beside it, ../shared/data/mocap/cmu_mb.
REPO = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", ".."))

WINDOW = 128
FPS = 30.0
# Held out, whole clips: climb, jump, walk (x2), dance, basketball, upper-body, turn/navigate.
VALIDATION_CLIPS = ["01_08", "01_01", "05_01", "07_05", "05_02", "06_02", "02_09", "06_11"]
GLOBAL_OUT = 18  # root orientation 6, root velocity 3, root height 1, contacts 8


def variant_name(name, speed, mirror):
    return name + ("" if speed == 1.0 else "@%gx" % speed) + ("~mirror" if mirror else "")


BANDAI_VALIDATION = "dataset-1_*_proud_*,dataset-2_*_008"  # the Bandai Namco default: one style, one take


def list_clips(data_dir):
    """Clip names: the paths of every .bvh under data_dir (subfolders included), relative, without .bvh."""
    out = []
    for root, _, files in os.walk(data_dir):
        for f in files:
            if f.endswith(".bvh"):
                out.append(os.path.relpath(os.path.join(root, f), data_dir)[:-4])
    return sorted(out)


def is_validation(name, patterns):
    """name (a clip path under --data) matches one of the comma-separated fnmatch patterns (on its file name)."""
    base = os.path.basename(name)
    return any(fnmatch.fnmatchcase(base, p.strip()) for p in patterns.split(",") if p.strip())


def load_clips(data_dir, names, variants=((1.0, False),), untwist=False, smap=None):
    """variant name -> (poses, features) for the given clips under data_dir, each in every
    (speed, mirror) variant; variants[0] should be (1.0, False), the clip as it is. untwist: the
    training-data clean-up motion.untwist_half_turns (the map's untwist joints). smap: the skeleton map
    (default CMU cgspeed)."""
    clips = {}
    names = sorted(names)
    smap = smap or nsm.load("cmu")
    for i, name in enumerate(names):
        bvh = nm.read_bvh(os.path.join(data_dir, name + ".bvh"))
        for speed, mirror in variants:
            clips[variant_name(name, speed, mirror)] = nm.prepare(bvh, smap, fps=FPS, speed=speed, mirror=mirror,
                                                                  untwist=untwist)
        sys.stderr.write("\rpreparing clips %d/%d" % (i + 1, len(names)))
    sys.stderr.write("\n")
    return clips


def training_variants(time_warp, mirror):
    """The (speed, mirror) variants of each training clip for --time-warp S1,S2 (extra copies played S times
    faster) and --mirror (the mirror image of every copy); the clip as it is first. ValueError on a speed that is
    not > 0 or is 1."""
    speeds = [float(x) for x in time_warp.split(",") if x.strip()]
    if any(not sp > 0 or sp == 1.0 for sp in speeds):
        raise ValueError("--time-warp speeds must be > 0 and not 1")
    variants = [(1.0, False)] + [(sp, False) for sp in speeds]
    if mirror:
        variants += [(sp, True) for sp, _ in list(variants)]
    return variants


def local_input(f):
    """(T, 15·J) frame-major: per joint [pos 3, velocity 3, global_xform 6, angular 3] (the authors' encode_local)."""
    T, J = f["pos"].shape[:2]
    return np.concatenate([f["pos"], f["velocity"], f["global_xform"], f["angular"]], axis=-1).reshape(T, J * 15)


def heading_velocity(root_orient, root_vel):
    """Root velocity (T, 3) in the heading frame: rotated about y by minus the yaw of the root's forward
    axis (body +z, world column 2 of R = rows-6D rows 0, 1 and their cross product). A forward axis
    within 1e-6 of vertical counts as yaw 0. tools/motion/reconstruct.hpp builds the same channels."""
    r0, r1 = root_orient[:, 0:3], root_orient[:, 3:6]
    fx = r0[:, 2]
    fz = r0[:, 0] * r1[:, 1] - r0[:, 1] * r1[:, 0]
    n = np.sqrt(fx * fx + fz * fz)
    ok = n > 1e-6
    c = np.where(ok, fz / np.where(ok, n, 1.0), 1.0)
    s = np.where(ok, fx / np.where(ok, n, 1.0), 0.0)
    vx, vy, vz = root_vel[:, 0], root_vel[:, 1], root_vel[:, 2]
    return np.stack([c * vx - s * vz, vy, s * vx + c * vz], axis=-1)


def global_input(f, kind):
    """(T, 6) root_orient, or (T, 9) root_orient + heading-frame root velocity (kind 'orient_vel')."""
    if kind == "orient":
        return f["root_orient"]
    return np.concatenate([f["root_orient"], heading_velocity(f["root_orient"], f["root_vel"])], axis=-1)


def fk_positions(rotmat, parents, offsets):
    """Root-frame joint positions (T, J, 3) of local rotations `rotmat` (root = identity) on `offsets`."""
    T, J = rotmat.shape[:2]
    G = np.zeros((T, J, 3, 3))
    pos = np.zeros((T, J, 3))
    for j, a in enumerate(parents):
        if a < 0:
            G[:, j] = rotmat[:, j]
        else:
            G[:, j] = G[:, a] @ rotmat[:, j]
            pos[:, j] = pos[:, a] + G[:, a] @ offsets[j]
    return pos


def decoder_forward_folded(dec, t, z_l, z_g, dtype=torch.float32):
    """The field's forward (ref.NeuralMotionField.forward, same parameters and outputs) for a batch that
    shares one time grid, computed faster for training. Each block's product is split by input columns:
    the PE columns once for the T frames, the latent columns once per window, and only the h columns per
    frame, which halves the arithmetic and skips the concatenations. dtype bfloat16 runs the products in
    bfloat16 (float32 accumulation; weights kept in float32, LayerNorm, ReLU and everything after the heads
    in float32), about 1.5x faster again on CPUs with AVX512-BF16. t: (B, T, 1) with the same times in
    every row (only row 0 is read)."""
    pe = dec.positional_encoding(t[:1])  # (1, T, P)
    P, H = pe.shape[-1], dec.hidden

    def product(x, w, b=None):
        return F.linear(x.to(dtype), w.to(dtype), None if b is None else b.to(dtype)).float()

    def block(i, h, z):
        m = dec.mlp[i]
        w = m.fc.weight
        off = 0 if i == 0 else H
        x = product(pe, w[:, off:off + P]) + product(z, w[:, off + P:], m.fc.bias).unsqueeze(1)
        if h is not None:
            x = product(h, w[:, :H]) + x
        if m.norm_layer is not None:
            x = m.norm_layer(x)
        return m.activation(x)

    h = block(0, None, z_l)
    for i in range(1, dec.local_layer + 1):
        h = block(i, h, z_l)
    head = dec.local_linear[0]
    local = product(h, head.weight, head.bias)
    zz = torch.cat([z_l, z_g], dim=-1)
    g = h
    for i in range(dec.local_layer + 1, dec.num_layers):
        g = block(i, g, zz)
    head = dec.global_linear[0]
    return local, product(g, head.weight, head.bias)


class WindowSet:
    """The frames of several clips stored once (concatenated) and WINDOW-frame windows as start
    indices into them; batch(idx) gathers the windows. Clips shorter than a window are padded by
    repeating their last frame (pad=True) with mask 0 on the padded frames, else skipped."""

    KEYS = ("x_l", "x_g", "rot", "pos", "root", "root_vel", "height", "contacts", "mask", "trans")

    def __init__(self, clips, names, stride, global_kind, pad=False, target_offsets=None, parents=None,
                 model_offsets=None):
        # model_offsets: also store "pos_model", FK of the true rotations on these offsets (the metric's truth).
        keys = self.KEYS + (("pos_model",) if model_offsets is not None else ())
        parts = {k: [] for k in keys}
        starts, clip_of, offset = [], [], 0
        self.skipped = []
        self.names = []  # the clips kept, in order: window w belongs to names[clip_of[w] - 1]
        clip_offsets = []  # each kept clip's own skeleton offsets (what its `pos` comes from)
        for name in names:
            poses, f = clips[name]
            T = f["pos"].shape[0]
            pos = f["pos"] if target_offsets is None else fk_positions(f["rotmat"], parents, target_offsets)
            arrs = {"x_l": local_input(f), "x_g": global_input(f, global_kind), "rot": f["global_xform"],
                    "pos": pos, "root": f["root_orient"], "root_vel": f["root_vel"], "height": f["height"][:, 0],
                    "contacts": f["contacts"], "mask": np.ones(T), "trans": f.get("trans", np.zeros((T, 3)))}
            if model_offsets is not None:
                arrs["pos_model"] = fk_positions(f["rotmat"], parents, np.asarray(model_offsets, dtype=np.float64))
            if T < WINDOW:
                if not pad:
                    self.skipped.append(name)
                    continue
                rep = np.minimum(np.arange(WINDOW), T - 1)
                arrs = {k: v[rep] for k, v in arrs.items()}
                arrs["mask"] = (np.arange(WINDOW) < T).astype(np.float64)
                T = WINDOW
            for k in keys:
                parts[k].append(arrs[k])
            self.names.append(name)
            clip_offsets.append(np.asarray(poses.offsets, dtype=np.float64) if poses is not None
                                else np.zeros((f["pos"].shape[1], 3)))
            new = [offset + s for s in range(0, T - WINDOW + 1, stride)]
            starts += new
            clip_of += [len(parts["x_l"])] * len(new)
            offset += T
        self.data = {k: torch.tensor(np.concatenate(v), dtype=torch.float32) for k, v in parts.items() if v}
        self.starts = torch.tensor(starts, dtype=torch.long)
        self.clip_of = torch.tensor(clip_of, dtype=torch.long)
        self.frames = offset
        # (clips + 1, J, 3), row c = the offsets of clip c (clip_of counts from 1; row 0 unused)
        self.offsets = torch.tensor(np.stack([clip_offsets[0]] + clip_offsets), dtype=torch.float32) \
            if clip_offsets else torch.zeros(1, 0, 3)

    def partners(self, idx, gen, reach=8):
        """For each window index, another window of the same clip up to `reach` windows away (itself if the
        clip has one window) and the frame offset of the partner's start."""
        n = len(self)
        k = torch.randint(1, reach + 1, (idx.shape[0],), generator=gen)
        fwd, back = (idx + k).clamp(max=n - 1), (idx - k).clamp(min=0)
        j = torch.where(self.clip_of[fwd] == self.clip_of[idx], fwd,
                        torch.where(self.clip_of[back] == self.clip_of[idx], back, idx))
        return j, self.starts[j] - self.starts[idx]

    def __len__(self):
        return self.starts.shape[0]

    def batch(self, idx):
        rows = self.starts[idx].unsqueeze(1) + torch.arange(WINDOW).unsqueeze(0)
        out = {k: v[rows] for k, v in self.data.items()}
        out["offsets"] = self.offsets[self.clip_of[idx]]
        return out


def window_draw_weights(clip_of, alpha):
    """Unnormalised draw probability of each window: (number of windows of its clip)^-alpha. alpha 1 gives
    every clip the same share of the draws, 0 every window the same."""
    per_clip = torch.bincount(clip_of)
    return per_clip[clip_of].double() ** (-float(alpha))


def masked_mean(x, w):
    """Mean of x (B, T, ...) over its trailing axes, then the w-weighted (B, T) mean."""
    x = x.reshape(w.shape[0], w.shape[1], -1).mean(-1)
    return (x * w).sum() / w.sum()


# ----------------------------------------------------------------------------------------------------------
# In-betweening inputs (--inbetween-fraction): the encoder is also trained on what nemf inbetween feeds it, the
# SLERP in-between of a window's observed frames (tools/motion/inbetween_tool.hpp: slerp_inbetween, then the
# features of that motion), with the whole true window as the target: the encoders learn to fill gaps, so the
# solver starts nearer the answer. The arithmetic follows nemf::slerp_inbetween and motion.compute_features.

def linear_velocity_t(x, dt=1.0 / FPS):
    """motion.linear_velocity over axis 1 (frames) of a batch."""
    v = torch.zeros_like(x)
    v[:, 0] = (x[:, 1] - x[:, 0]) / dt
    v[:, -1] = (x[:, -1] - x[:, -2]) / dt
    v[:, 1:-1] = (x[:, 2:] - x[:, :-2]) / (2 * dt)
    return v


def random_masks(B, gen, frames=WINDOW):
    """(B, frames) bool, True = observed: half gaps (length 5..45 frames, starting 8..frames-length-8 frames
    in), half keyframes (every 5..25 frames from frame 0, and the last frame), the settings of the authors' src/application.py
    and a little beyond."""
    obs = torch.ones(B, frames, dtype=torch.bool)
    kind = torch.rand(B, generator=gen) < 0.5
    for i in range(B):
        if kind[i]:
            n = int(torch.randint(5, 46, (1,), generator=gen))
            e = int(torch.randint(8, frames - n - 8 + 1, (1,), generator=gen))
            obs[i, e:e + n] = False
        else:
            k = int(torch.randint(5, 26, (1,), generator=gen))
            obs[i] = False
            obs[i, 0::k] = True
            obs[i, -1] = True
    return obs


def slerp_inputs(b, observed, parents, global_kind):
    """Encoder inputs (x_l (B, T, 15J), x_g (B, T, 6 or 9)) of the SLERP in-between of batch b's observed frames
    (`observed` (B, T) bool): local rotations and the root orientation slerped, the root translation linear,
    positions by FK on each window's own skeleton (b["offsets"]), then the features of nemf_motion."""
    B, T = observed.shape
    J = len(parents)
    G = six_to_mat(b["rot"])
    par = torch.tensor(parents[1:], dtype=torch.long)
    local = torch.cat([torch.eye(3).expand(B, T, 1, 3, 3), G[:, :, par].transpose(-1, -2) @ G[:, :, 1:]], dim=2)
    f = torch.arange(T).expand(B, T)
    prev = torch.where(observed, f, torch.full_like(f, -1)).cummax(dim=1).values
    nxt = torch.where(observed, f, torch.full_like(f, T)).flip(1).cummin(dim=1).values.flip(1)
    prev = torch.where(prev < 0, nxt, prev)  # before the first observed frame: hold it
    nxt = torch.where(nxt >= T, prev, nxt)   # after the last: hold it
    span = (nxt - prev).clamp(min=1)
    u = ((f - prev).float() / span.float()) * (nxt > prev).float()

    def gather(x, idx):  # x (B, T, ...), idx (B, T)
        return x.gather(1, idx.reshape((B, T) + (1,) * (x.dim() - 2)).expand(x.shape))
    ql = mat_to_quat(local)
    rot = quat_to_mat(quat_slerp(gather(ql, prev), gather(ql, nxt), u.unsqueeze(-1).expand(B, T, J)))
    rot[:, :, 0] = torch.eye(3)
    qr = mat_to_quat(six_to_mat(b["root"]))
    root = quat_to_mat(quat_slerp(gather(qr, prev), gather(qr, nxt), u))
    trans = gather(b["trans"], prev) * (1 - u).unsqueeze(-1) + gather(b["trans"], nxt) * u.unsqueeze(-1)
    Gs, pos = [rot[:, :, 0]], [torch.zeros(B, T, 3)]
    for j in range(1, J):
        a = parents[j]
        Gs.append(Gs[a] @ rot[:, :, j])
        pos.append(pos[a] + (Gs[a] @ b["offsets"][:, j].reshape(B, 1, 3, 1)).squeeze(-1))
    Gs, pos = torch.stack(Gs, dim=2), torch.stack(pos, dim=2)
    dR = linear_velocity_t(rot)
    W = dR @ rot.transpose(-1, -2)
    ang = torch.stack([(W[..., 2, 1] - W[..., 1, 2]) / 2, (W[..., 0, 2] - W[..., 2, 0]) / 2,
                       (W[..., 1, 0] - W[..., 0, 1]) / 2], dim=-1)
    six = lambda m: m[..., :2, :].reshape(m.shape[:-2] + (6,))  # noqa: E731  rows-6D
    x_l = torch.cat([pos, linear_velocity_t(pos), six(Gs), ang], dim=-1).reshape(B, T, J * 15)
    r6 = six(root)
    if global_kind == "orient":
        return x_l, r6
    rv = linear_velocity_t(trans)
    r0, r1 = r6[..., 0:3], r6[..., 3:6]
    fx = r0[..., 2]
    fz = r0[..., 0] * r1[..., 1] - r0[..., 1] * r1[..., 0]
    n = torch.sqrt(fx * fx + fz * fz)
    ok = n > 1e-6
    c = torch.where(ok, fz / torch.where(ok, n, torch.ones_like(n)), torch.ones_like(n))
    sn = torch.where(ok, fx / torch.where(ok, n, torch.ones_like(n)), torch.zeros_like(n))
    hv = torch.stack([c * rv[..., 0] - sn * rv[..., 2], rv[..., 1], sn * rv[..., 0] + c * rv[..., 2]], dim=-1)
    return x_l, torch.cat([r6, hv], dim=-1)


class Trainer:
    def __init__(self, args, skeleton, stats):
        self.args = args
        self.parents = skeleton["parents"]
        self.names = skeleton.get("names", [])
        self.offsets = torch.tensor(skeleton["offsets"], dtype=torch.float32)
        J = len(self.parents)
        self.J = J
        self.decoder = ref.NeuralMotionField(args.hidden, args.z_local, args.z_global, 7, 6 * J, GLOBAL_OUT)
        c = args.encoder_channels
        gin = 6 if args.global_input == "orient" else 9
        self.lenc = ne.GlobalEncoder((15 * J, c, c, c, c), z=args.z_local, frames=WINDOW, dropout=args.dropout)
        self.genc = ne.GlobalEncoder((gin, c // 4, c // 4, c // 4, c // 4), z=args.z_global, frames=WINDOW,
                                     dropout=args.dropout)
        self.stats = {k: torch.tensor(v, dtype=torch.float32) for k, v in stats.items()}
        params = list(self.decoder.parameters()) + list(self.lenc.parameters()) + list(self.genc.parameters())
        self.opt = torch.optim.Adam(params, lr=args.lr, weight_decay=args.weight_decay)
        t = torch.arange(WINDOW, dtype=torch.float32) / WINDOW * 2 - 1
        self.t = t.reshape(1, WINDOW, 1)
        self.child = torch.arange(1, J)
        self.parent = torch.tensor(self.parents[1:], dtype=torch.long)

    CHECKPOINT = (("decoder", "nemf.pth"), ("lenc", "local_encoder.pth"), ("genc", "global_encoder.pth"))

    def save_checkpoint(self, folder):
        os.makedirs(folder, exist_ok=True)
        for attr, name in self.CHECKPOINT:
            torch.save(getattr(self, attr).state_dict(), os.path.join(folder, name))

    def load_checkpoint(self, folder):
        for attr, name in self.CHECKPOINT:
            getattr(self, attr).load_state_dict(torch.load(os.path.join(folder, name), map_location="cpu"))

    def train_mode(self, on):
        for m in (self.decoder, self.lenc, self.genc):
            m.train(on)

    def encode(self, b, sample):
        xl = ((b["x_l"] - self.stats["local_mean"]) / self.stats["local_std"]).transpose(1, 2)
        xg = ((b["x_g"] - self.stats["global_mean"]) / self.stats["global_std"]).transpose(1, 2)
        mu_l, lv_l = self.lenc(xl)
        mu_g, lv_g = self.genc(xg)
        if sample:
            z_l = mu_l + torch.randn_like(mu_l) * torch.exp(0.5 * lv_l)
            z_g = mu_g + torch.randn_like(mu_g) * torch.exp(0.5 * lv_g)
        else:
            z_l, z_g = mu_l, mu_g
        kl = (-0.5 * (1 + lv_l - mu_l ** 2 - lv_l.exp()).sum(1)).mean() + \
             (-0.5 * (1 + lv_g - mu_g ** 2 - lv_g.exp()).sum(1)).mean()
        return z_l, z_g, kl

    def decode(self, z_l, z_g):
        B = z_l.shape[0]
        t = self.t.expand(B, -1, -1)
        if self.decoder.training:
            # training steps: the folded products (--bf16: in bfloat16); validation and conversion use the
            # reference forward in float32, as the blob's decoders do
            dtype = torch.bfloat16 if self.args.bf16 else torch.float32
            local, glob = decoder_forward_folded(self.decoder, t, z_l, z_g, dtype)
        else:
            local, glob = self.decoder(t, z_l, z_g)
        G = six_to_mat(local.reshape(B, WINDOW, self.J, 6))
        eye = torch.eye(3).expand(B, WINDOW, 1, 3, 3)
        G = torch.cat([eye, G[:, :, 1:]], dim=2)  # root := identity (root_transform)
        return G, self.positions(G), glob

    def positions(self, G):
        """Root-frame joint positions (B, T, J, 3) of root-frame rotations G on the model's skeleton."""
        pos = [torch.zeros(G.shape[0], G.shape[1], 3)]
        for j in range(1, self.J):
            p = self.parents[j]
            pos.append(pos[p] + G[:, :, p] @ self.offsets[j])
        return torch.stack(pos, dim=2)

    def local_rotations(self, G):
        """Parent-relative rotations of joints 1.. (B, T, J-1, 3, 3): inv(G_parent) G."""
        return G[:, :, self.parent].transpose(-1, -2) @ G[:, :, self.child]

    def losses(self, b, sample=True):
        z_l, z_g, kl = self.encode(b, sample)
        G, pos, glob = self.decode(z_l, z_g)
        rot_gt = six_to_mat(b["rot"])
        root_gt = six_to_mat(b["root"])
        w = b["mask"]
        terms = {
            "rot": masked_mean(geodesic(G, rot_gt), w),
            "local_rot": masked_mean(geodesic(self.local_rotations(G), self.local_rotations(rot_gt)), w),
            "root": masked_mean(geodesic(six_to_mat(glob[..., 0:6]), root_gt), w),
            "pos": masked_mean((pos - b["pos"]).abs(), w),
            "root_vel": masked_mean((glob[..., 6:9] - b["root_vel"]).abs(), w),
            "height": masked_mean((glob[..., 9] - b["height"]).abs(), w),
            "contacts": masked_mean(F.binary_cross_entropy_with_logits(glob[..., 10:18], b["contacts"],
                                                                       reduction="none"), w),
            "kl": kl,
        }
        return terms, G, pos, glob

    def total(self, terms, beta):
        return (terms["rot"] + self.args.lambda_local_rot * terms["local_rot"] + terms["root"] + 10 * terms["pos"]
                + terms["root_vel"] + terms["height"] + 0.5 * terms["contacts"]
                + self.args.lambda_kl * beta * terms["kl"])

    @torch.no_grad()
    def validate(self, val, detail=False):
        """Validation numbers over the windows of `val` (whole windows, no padding). MPE (the authors' src/evaluation.py): the
        truth is "pos_model" (FK of the true rotations on the model's skeleton) when `val` has it; the
        own-skeleton MPE is against the clip's features `pos`. detail: also per clip and per joint."""
        self.train_mode(False)
        n = len(val)
        mpe = mpe_own = mre = loss = 0.0
        travel = travel_gt = travel_err = 0.0
        win_mpe, win_own, win_mre, joint_mpe, joint_own, joint_mre = [], [], [], [], [], []
        for s in range(0, n, 16):
            b = val.batch(torch.arange(s, min(n, s + 16)))
            m = b["pos"].shape[0]
            terms, G, pos, glob = self.losses(b, sample=False)
            loss += float(self.total(terms, 0.0)) * m
            e = (pos - b.get("pos_model", b["pos"])).norm(dim=-1)  # (B, T, J)
            e_own = (pos - b["pos"]).norm(dim=-1)
            mpe += float(e.mean()) * m
            mpe_own += float(e_own.mean()) * m
            # MRE on local rotations of joints 1.. (the authors' src/evaluation.py): L = inv(G_parent) G.
            r = geodesic(self.local_rotations(G), self.local_rotations(six_to_mat(b["rot"])))  # (B, T, J-1)
            mre += float(r.mean()) * m
            if detail:
                win_mpe.append(e.mean((1, 2)).double())
                win_own.append(e_own.mean((1, 2)).double())
                win_mre.append(r.mean((1, 2)).double())
                joint_mpe.append(e.mean(1).double())
                joint_own.append(e_own.mean(1).double())
                joint_mre.append(r.mean(1).double())
            # Horizontal root travel over each window (the integral of the velocity, dt = 1/FPS).
            d = glob[..., [6, 8]].sum(1) / FPS
            d_gt = b["root_vel"][..., [0, 2]].sum(1) / FPS
            travel += float(d.norm(dim=-1).sum())
            travel_gt += float(d_gt.norm(dim=-1).sum())
            travel_err += float((d - d_gt).norm(dim=-1).sum())
        self.train_mode(True)
        out = {"loss": loss / n, "mpe_cm": 100 * mpe / n, "mpe_own_skeleton_cm": 100 * mpe_own / n,
               "mre_deg": math.degrees(mre / n),
               "root_travel_ratio": travel / max(travel_gt, 1e-12), "root_travel_error_m": travel_err / n}
        if detail:
            wm, wo, wr = torch.cat(win_mpe), torch.cat(win_own), torch.cat(win_mre)
            jm, jo, jr = torch.cat(joint_mpe), torch.cat(joint_own), torch.cat(joint_mre)
            out["per_clip"] = {}
            for c, name in enumerate(val.names):
                sel = val.clip_of == c + 1
                out["per_clip"][name] = {"windows": int(sel.sum()), "mpe_cm": 100 * float(wm[sel].mean()),
                                         "mpe_own_skeleton_cm": 100 * float(wo[sel].mean()),
                                         "mre_deg": math.degrees(float(wr[sel].mean()))}
            out["per_joint"] = {}
            for j in range(self.J):
                row = {"mpe_cm": 100 * float(jm[:, j].mean()), "mpe_own_skeleton_cm": 100 * float(jo[:, j].mean())}
                if j > 0:
                    row["mre_deg"] = math.degrees(float(jr[:, j - 1].mean()))
                out["per_joint"][self.names[j] if self.names else str(j)] = row
        return out

    @torch.no_grad()
    def validate_inbetween(self, val):
        """MPE (the authors' src/evaluation.py, cm) on the hidden frames of the validation windows when the encoders see the SLERP
        in-between (no solve): the 30 middle frames hidden ((128 - 30) // 2 on), and keyframes every 20."""
        self.train_mode(False)
        out = {}
        gap = torch.ones(WINDOW, dtype=torch.bool)
        gap[(WINDOW - 30) // 2:(WINDOW - 30) // 2 + 30] = False
        keys = torch.zeros(WINDOW, dtype=torch.bool)
        keys[0::20] = True
        keys[-1] = True
        for name, obs1 in (("inbetween_gap30_mpe_cm", gap), ("inbetween_every20_mpe_cm", keys)):
            tot, cnt = 0.0, 0
            for s0 in range(0, len(val), 16):
                b = val.batch(torch.arange(s0, min(len(val), s0 + 16)))
                obs = obs1.expand(b["pos"].shape[0], WINDOW)
                b["x_l"], b["x_g"] = slerp_inputs(b, obs, self.parents, self.args.global_input)
                z_l, z_g, _ = self.encode(b, False)
                _, pos, _ = self.decode(z_l, z_g)
                e = (pos - b.get("pos_model", b["pos"])).norm(dim=-1).mean(-1)  # (B, T)
                tot += float(e[~obs].sum())
                cnt += int((~obs).sum())
            out[name] = 100 * tot / max(cnt, 1)
        self.train_mode(True)
        return out


METRIC_DEFINITIONS = {
    "mpe_cm": "the authors' src/evaluation.py: mean over windows x frames x joints of |pos - pos_gt| (cm), both root-relative and "
              "root-orientation-free; pos_gt = forward kinematics of the clip's true local rotations on the model's "
              "skeleton (the one the prediction uses, the authors' single skeleton)",
    "mpe_own_skeleton_cm": "as mpe_cm but pos_gt = the clip's positions on its own captured skeleton (features pos); "
                           "includes the skeleton difference between CMU subjects",
    "mre_deg": "the authors' src/evaluation.py: mean geodesic (degrees) between decoded and true local rotations of joints 1..J-1",
    "inbetween_gap30_mpe_cm": "MPE as mpe_cm on the hidden frames only, the encoders given the SLERP in-between of the "
                              "window with its 30 middle frames hidden (frames 49..78), decoded without a solve",
    "inbetween_every20_mpe_cm": "the same with keyframes every 20 frames and the last one observed",
}


def mirror_partners(names, pairs=None):
    """partner[j]: the joint j mirrors onto (default: the CMU map's pairs), itself when unpaired."""
    partner = list(range(len(names)))
    for a, b in (pairs or nsm.load("cmu").mirror_pairs):
        i, j = names.index(a), names.index(b)
        partner[i], partner[j] = j, i
    return partner


@torch.no_grad()
def validate_mirror_average(tr, val, val_mirror, names):
    """MPE (cm) / MRE (deg), the authors' src/evaluation.py, of the average of each window's decode and the decode of its mirror
    image mirrored back (what nemf reconstruct --mirror-average does within a window): root-frame rotations
    averaged as quaternions (slerp 1/2), positions by FK of the average on the model's skeleton."""
    tr.train_mode(False)
    partner = mirror_partners(names)
    M = torch.diag(torch.tensor([-1.0, 1.0, 1.0]))
    mpe = mre = 0.0
    n = len(val)
    for s0 in range(0, n, 16):
        idx = torch.arange(s0, min(n, s0 + 16))
        b, bm = val.batch(idx), val_mirror.batch(idx)
        G, _, _ = tr.decode(*tr.encode(b, False)[:2])
        Gm, _, _ = tr.decode(*tr.encode(bm, False)[:2])
        Gm = M @ Gm[:, :, partner] @ M
        Ga = quat_to_mat(quat_slerp(mat_to_quat(G), mat_to_quat(Gm), torch.full(G.shape[:3], 0.5)))
        pos = tr.positions(Ga)
        m = idx.shape[0]
        mpe += float((pos - b["pos_model"]).norm(dim=-1).mean()) * m
        mre += float(geodesic(tr.local_rotations(Ga), tr.local_rotations(six_to_mat(b["rot"]))).mean()) * m
    tr.train_mode(True)
    return {"mpe_cm": 100 * mpe / n, "mre_deg": math.degrees(mre / n)}


def evaluate_blob(args):
    """--evaluate-blob BLOB: the validation numbers (the authors' src/evaluation.py) of a converted model on its validation
    clips (--validation; default as for training, by the blob's skeleton map: SMAP, else CMU), encode then decode
    (z = mu), plain and, when the map has a mirror, with the mirror image averaged in; no training."""
    tensors, sk = read_init_blob(args)
    with open(args.init_blob, "rb") as f:
        smap_text = nemf_convert.nb.read_blob(f.read())["skeleton_map"]
    smap = nsm.SkeletonMap(json.loads(smap_text), args.init_blob) if smap_text else nsm.load(args.skeleton_map or "cmu")
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    torch.use_deterministic_algorithms(True)
    skeleton = {"names": list(sk["names"]), "parents": list(sk["parents"]),
                "offsets": np.asarray(sk["offsets"], dtype=np.float64).tolist()}
    args.dropout = 0.0
    tr = Trainer(args, skeleton, blob_stats(tensors))
    load_blob_weights(tr, tensors, args.init_logvar)
    patterns = args.validation or (",".join(VALIDATION_CLIPS) if smap.name == "cmu-cgspeed" else BANDAI_VALIDATION)
    names = [n for n in list_clips(args.data) if is_validation(n, patterns)]
    if not names:
        sys.exit("nemf_train: none of the validation clips is under " + args.data)
    variants = ((1.0, False), (1.0, True)) if smap.has_mirror else ((1.0, False),)
    clips = load_clips(args.data, names, variants, smap=smap)
    off = np.asarray(skeleton["offsets"])
    val = WindowSet(clips, names, WINDOW // 2, args.global_input, model_offsets=off, parents=skeleton["parents"])
    v = tr.validate(val)
    mv = None
    if smap.has_mirror:
        val_m = WindowSet(clips, [variant_name(n, 1.0, True) for n in names], WINDOW // 2, args.global_input,
                          model_offsets=off, parents=skeleton["parents"])
        mv = validate_mirror_average(tr, val, val_m, skeleton["names"])
    print("%s: %d validation windows of %d clips (%d shorter than a window: not scored)" % (
        args.init_blob, len(val), len(val.names), len(val.skipped)))
    print("encode then decode: MPE %.4f cm, MRE %.4f deg" % (v["mpe_cm"], v["mre_deg"]) +
          ("; with the mirror image averaged in: MPE %.4f cm, MRE %.4f deg" % (mv["mpe_cm"], mv["mre_deg"]) if mv else ""))
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        with open(os.path.join(args.out, "evaluation.json"), "w") as f:
            json.dump({"blob": args.init_blob, "validation_clips": val.names, "validation_windows": len(val),
                       "validation": v, "mirror_average": mv, "metric_definitions": METRIC_DEFINITIONS}, f, indent=2)
    return 0


def evaluate(args, argv):
    """--evaluate DIR: the validation numbers of DIR's checkpoint, overall, per clip and per joint; no training."""
    d = args.evaluate
    with open(os.path.join(d, "train_report.json")) as f:
        trained = json.load(f)
    cfg = trained["config"]
    for k in ("hidden", "z_local", "z_global", "encoder_channels", "global_input", "dropout", "lambda_kl",
              "lambda_local_rot"):
        setattr(args, k, cfg[k])
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    torch.use_deterministic_algorithms(True)
    with open(os.path.join(d, "skeleton.json")) as f:
        skeleton = json.load(f)
    stats = dict(np.load(os.path.join(d, "stats.npz")))
    names = list_clips(args.data)
    val_names = [n for n in trained.get("validation_clips", VALIDATION_CLIPS) if n in names]
    if not val_names:
        sys.exit("nemf_train: none of the validation clips is under " + args.data)
    smap = nsm.load(args.skeleton_map or trained.get("skeleton_map_file", "cmu"))
    clips = load_clips(args.data, val_names, smap=smap)
    for n in val_names:
        if list(clips[n][0].parents) != list(skeleton["parents"]):
            sys.exit("nemf_train: clip %s has another hierarchy than the model" % n)
    val = WindowSet(clips, val_names, WINDOW // 2, args.global_input, model_offsets=np.asarray(skeleton["offsets"]),
                    parents=skeleton["parents"])
    tr = Trainer(args, skeleton, stats)
    tr.load_checkpoint(d)
    load = lambda name: torch.load(os.path.join(d, name), map_location="cpu")  # noqa: E731
    blob_identical = None
    if args.blob:
        conv = nemf_convert.build(load("nemf.pth"), WINDOW, FPS, skeleton, load("local_encoder.pth"),
                                  load("global_encoder.pth"), WINDOW, joint_copies=[],
                                  local_stats=(stats["local_mean"], stats["local_std"]),
                                  global_stats=(stats["global_mean"], stats["global_std"]))
        with open(args.blob, "rb") as f:
            blob_identical = conv.blob == f.read()
    v = tr.validate(val, detail=True)
    v.update(tr.validate_inbetween(val))
    per_clip, per_joint = v.pop("per_clip"), v.pop("per_joint")
    result = {"command": " ".join([COMMAND] + list(argv if argv is not None else sys.argv[1:])),
              "checkpoint": d, "blob": args.blob or None, "blob_identical": blob_identical,
              "validation_clips": val.names, "validation_windows": len(val), "validation": v,
              "per_clip": per_clip, "per_joint": per_joint, "metric_definitions": METRIC_DEFINITIONS}
    print("checkpoint %s%s: %d validation windows of %d clips" % (
        d, "" if blob_identical is None else " (converts to %s: %s)" % (
            args.blob, "byte-identical" if blob_identical else "DIFFERENT"), len(val), len(val.names)))
    print("MPE %.4f cm (own skeleton %.4f cm), MRE %.4f deg, root travel %.0f %% of the truth, loss %.4f" % (
        v["mpe_cm"], v["mpe_own_skeleton_cm"], v["mre_deg"], 100 * v["root_travel_ratio"], v["loss"]))
    print("in-betweening by the encoders alone (SLERP input, no solve), MPE on the hidden frames: gap 30 %.3f cm, "
          "keyframes every 20 %.3f cm" % (v["inbetween_gap30_mpe_cm"], v["inbetween_every20_mpe_cm"]))
    print("%-14s %7s %12s %9s %8s" % ("clip", "windows", "MPE cm", "own cm", "MRE deg"))
    for n, c in per_clip.items():
        print("%-14s %7d %12.3f %9.3f %8.2f" % (n, c["windows"], c["mpe_cm"], c["mpe_own_skeleton_cm"], c["mre_deg"]))
    print("%-14s %12s %9s %8s" % ("joint", "MPE cm", "own cm", "MRE deg"))
    for n, c in per_joint.items():
        print("%-14s %12.3f %9.3f %8s" % (n, c["mpe_cm"], c["mpe_own_skeleton_cm"],
                                          "%.2f" % c["mre_deg"] if "mre_deg" in c else "-"))
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        with open(os.path.join(args.out, "evaluation.json"), "w") as f:
            json.dump(result, f, indent=2)
        print("wrote " + os.path.join(args.out, "evaluation.json"))
    return 0 if blob_identical is not False else 1


def read_init_blob(args):
    """--init-blob: the blob's tensors (float32 torch) and skeleton; sets args' architecture from it."""
    with open(args.init_blob, "rb") as f:
        info = nemf_convert.nb.read_blob(f.read())
    a, t = info["arch"], info["tensors"]
    need = ("lenc.encoder.0.residual.0.weight", "genc.encoder.0.residual.0.weight", "lenc.input_mean", "genc.input_mean")
    if a["model_kind"] != 1 or any(k not in t for k in need) or info["skeleton"] is None:
        sys.exit("nemf_train: --init-blob %s is not a generative model with both encoders, their input statistics "
                 "and a skeleton" % args.init_blob)
    tensors = {k: torch.tensor(np.array(v, dtype=np.float32)) for k, v in t.items()}
    args.hidden, args.z_local, args.z_global = a["hidden"], a["z_l_size"], a["z_g_size"]
    args.encoder_channels = int(tensors["lenc.encoder.0.residual.0.weight"].shape[0])
    args.global_input = "orient" if tensors["genc.input_mean"].numel() == 6 else "orient_vel"
    return tensors, info["skeleton"]


def blob_stats(tensors):
    """The encoders' input statistics stored in a blob, as the Trainer takes them (float64 numpy)."""
    return {key: tensors[name].numpy().astype(np.float64).ravel() for key, name in (
        ("local_mean", "lenc.input_mean"), ("local_std", "lenc.input_std"),
        ("global_mean", "genc.input_mean"), ("global_std", "genc.input_std"))}


def load_blob_weights(tr, tensors, logvar_bias):
    """The decoder and the encoders' weights of a blob into the Trainer's modules (logvar: 0 and logvar_bias)."""
    for mod, prefix in ((tr.decoder, ""), (tr.lenc, "lenc."), (tr.genc, "genc.")):
        sd = mod.state_dict()
        for k in sd:
            if prefix + k in tensors:
                sd[k] = tensors[prefix + k].reshape(sd[k].shape)
            elif k.startswith("logvar."):
                sd[k] = torch.full_like(sd[k], logvar_bias if k.endswith("bias") else 0.0)
            elif k != "positional_encoding.frequencies":
                sys.exit("nemf_train: the blob lacks the tensor " + prefix + k)
        mod.load_state_dict(sd)


def main(argv=None):
    p = argparse.ArgumentParser(prog="nemf_tools.train", description=__doc__.splitlines()[0])
    p.add_argument("--out", help="output folder (required for training; with --evaluate: where evaluation.json goes)")
    p.add_argument("--data", default=os.path.join(REPO, "..", "shared", "data", "mocap", "cmu_mb"),
                   help="folder of BVH clips (subfolders included)")
    p.add_argument("--skeleton-map", default="", metavar="MAP",
                   help="skeleton map JSON (models/maps/; the short names cmu and bandai work too); default: "
                        "cmu, or bandai when --data holds Bandai Namco clips (joint_Root at the top)")
    p.add_argument("--validation", default="", metavar="PATTERNS",
                   help="comma-separated file-name patterns of the validation clips (never trained on); default: "
                        "the 8 CMU clips of VALIDATION_CLIPS with the CMU map, %s with the Bandai map" % BANDAI_VALIDATION)
    p.add_argument("--minutes", type=float, default=55.0, help="wall-clock budget for the optimisation")
    p.add_argument("--iterations", type=int, default=1000000, help="iteration cap (whichever ends first)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--hidden", type=int, default=256)
    p.add_argument("--z-local", type=int, default=128)
    p.add_argument("--z-global", type=int, default=32)
    p.add_argument("--encoder-channels", type=int, default=128)
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--lr-final", type=float, default=1.0, help="cosine decay of the learning rate to lr × this")
    p.add_argument("--weight-decay", type=float, default=1e-5)
    p.add_argument("--dropout", type=float, default=0.0, help="encoder dropout before mu/logvar (training only)")
    p.add_argument("--lambda-kl", type=float, default=1e-4)
    p.add_argument("--lambda-local-rot", type=float, default=0.0, help="weight of the parent-relative rotation term")
    p.add_argument("--kl-warmup", type=float, default=0.25, help="fraction of the iterations for the β warm-up")
    p.add_argument("--global-input", choices=("orient", "orient_vel"), default="orient_vel")
    p.add_argument("--mirror", action="store_true", help="add the left-right mirror image of every training clip")
    p.add_argument("--time-warp", default="", help="comma-separated speeds of extra training copies, e.g. 0.8,1.25")
    p.add_argument("--no-pad-short", dest="pad_short", action="store_false",
                   help="skip training clips shorter than one window instead of padding them")
    p.add_argument("--target-skeleton", choices=("clip", "model"), default="clip",
                   help="position targets from each clip's own skeleton or FK on the model's skeleton")
    p.add_argument("--init", default="", help="start from the nemf.pth / *_encoder.pth of this training folder")
    p.add_argument("--global-only", action="store_true",
                   help="train only the global path (global encoder, decoder blocks after the local head, global "
                        "head): positions and joint rotations, which the local head gives, cannot change")
    p.add_argument("--lambda-seam", type=float, default=0.0,
                   help="weight of the agreement of root velocity and orientation between overlapping windows "
                        "of one clip (what the windowed reconstruction blends)")
    p.add_argument("--init-blob", default="", metavar="BLOB",
                   help="start from a converted model (decoder, encoders' mu, input statistics and skeleton of an f32 "
                        ".nemf with encoders, e.g. models/default.nemf); the encoders' logvar layers, which blobs do "
                        "not store, start at weight 0 and bias --init-logvar")
    p.add_argument("--init-logvar", type=float, default=-6.0, help="with --init-blob: the logvar layers' bias")
    p.add_argument("--encoders-only", action="store_true",
                   help="train only the encoders (the decoder stays as it is: its blob section does not change)")
    p.add_argument("--inbetween-fraction", type=float, default=0.0,
                   help="fraction of each batch whose encoder input is the SLERP in-between of randomly hidden "
                        "frames (gaps of 5-45 frames or keyframes every 5-25), the target the whole window")
    p.add_argument("--untwist", action="store_true",
                   help="training clips only: remove half turns of feet and hands about their own bone "
                        "(nemf_motion.untwist_half_turns; positions unchanged); validation clips stay as captured")
    p.add_argument("--clip-balance", type=float, default=0.0,
                   help="draw training windows with probability ~ (windows of their clip)^-A (0: every window alike)")
    p.add_argument("--bf16", action="store_true",
                   help="training steps run the decoder's products in bfloat16 (validation stays float32)")
    p.add_argument("--val-every", type=int, default=250)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--smoke", action="store_true", help="a few clips, a tiny model, a few iterations (CI)")
    p.add_argument("--evaluate", default="", metavar="DIR",
                   help="evaluation only: score the checkpoint of training folder DIR on its validation clips")
    p.add_argument("--blob", default="", help="with --evaluate: check that DIR's checkpoint converts to this blob")
    p.add_argument("--evaluate-blob", default="", metavar="BLOB",
                   help="evaluation only: score a converted model (f32 .nemf with encoders) on the validation clips, "
                        "plain and with its mirror image averaged in (nemf reconstruct --mirror-average)")
    args = p.parse_args(argv)
    if args.evaluate:
        return evaluate(args, argv)
    if args.evaluate_blob:
        args.init_blob = args.evaluate_blob
        return evaluate_blob(args)
    if not args.out:
        p.error("--out is required for training")
    if args.smoke:
        args.hidden, args.z_local, args.z_global, args.encoder_channels = 16, 8, 4, 16
        args.iterations, args.val_every, args.batch = 4, 2, 4
    try:
        variants = training_variants(args.time_warp, args.mirror)
    except ValueError as e:
        p.error(str(e))

    init_tensors, init_skeleton = None, None
    if args.init_blob:
        init_tensors, init_skeleton = read_init_blob(args)
    if not 0.0 <= args.inbetween_fraction <= 1.0:
        p.error("--inbetween-fraction must be in [0, 1]")
    torch.manual_seed(args.seed)
    np.random.seed(args.seed)
    torch.set_num_threads(args.threads)
    torch.use_deterministic_algorithms(True)
    os.makedirs(args.out, exist_ok=True)
    t0 = time.time()

    names = list_clips(args.data)
    if not names:
        sys.exit("nemf_train: no .bvh files under %s" % args.data)
    if not args.skeleton_map:
        first = nm.read_bvh(os.path.join(args.data, names[0] + ".bvh"))
        args.skeleton_map = "bandai" if first.names[0] == "joint_Root" else "cmu"
    try:
        smap = nsm.load(args.skeleton_map)
    except nsm.MapError as e:
        sys.exit("nemf_train: %s" % e)
    if args.mirror and not smap.has_mirror:
        sys.exit("nemf_train: --mirror: the skeleton map %s has no mirror plane" % (smap.name or args.skeleton_map))
    if not args.validation:
        args.validation = ",".join(VALIDATION_CLIPS) if smap.name == "cmu-cgspeed" else BANDAI_VALIDATION
    val_names = [n for n in names if is_validation(n, args.validation)]
    train_names = [n for n in names if n not in val_names]
    if args.smoke:
        val_names = val_names[:1]
        train_names = [n for n in train_names if n in ("02_05", "05_02", "06_13", "09_01")][:3] or train_names[:3]
    clips = load_clips(args.data, train_names, variants, untwist=args.untwist, smap=smap)
    clips.update(load_clips(args.data, val_names, smap=smap))  # validation clips as captured, never cleaned
    poses = clips[train_names[0]][0]
    skeleton = {"names": poses.names, "parents": poses.parents, "offsets": np.asarray(poses.offsets).tolist(),
                "up": "xyz"[smap.up_axis]}
    if init_skeleton is not None:  # the model's skeleton (FK offsets) is the blob's
        if list(init_skeleton["names"]) != list(poses.names) or list(init_skeleton["parents"]) != list(poses.parents):
            sys.exit("nemf_train: --init-blob %s has another hierarchy than the training clips" % args.init_blob)
        skeleton["offsets"] = np.asarray(init_skeleton["offsets"], dtype=np.float64).tolist()
    train_variants = [variant_name(n, sp, mi) for n in train_names for sp, mi in variants]
    train = WindowSet(clips, train_variants, 8, args.global_input, pad=args.pad_short,
                      target_offsets=np.asarray(skeleton["offsets"]) if args.target_skeleton == "model" else None,
                      parents=poses.parents)
    val = WindowSet(clips, val_names, WINDOW // 2, args.global_input, model_offsets=np.asarray(skeleton["offsets"]),
                    parents=poses.parents)
    skipped = sorted(set(n.split("@")[0].split("~")[0] for n in train.skipped)) + val.skipped
    padded = [n for n in train_names if clips[n][1]["pos"].shape[0] < WINDOW] if args.pad_short else []
    train_names = [n for n in train_names if n not in skipped]
    val_names = [n for n in val_names if n not in val.skipped]
    # Statistics over the training frames only, augmented copies included, padding excluded
    # (§5.4: population std, exact zeros -> 1).
    used = [v for v in train_variants if v not in train.skipped]
    all_l = np.concatenate([local_input(clips[n][1]) for n in used])
    all_g = np.concatenate([global_input(clips[n][1], args.global_input) for n in used])

    def mean_std(x):
        m, s = x.mean(0), x.std(0)
        s[s == 0] = 1.0
        return m, s
    lm, ls = mean_std(all_l)
    gm, gs = mean_std(all_g)
    stats = {"local_mean": lm, "local_std": ls, "global_mean": gm, "global_std": gs}
    if args.init_blob:  # the encoders were trained on the blob's statistics: keep them
        stats = blob_stats(init_tensors)
        lm, ls, gm, gs = (stats[k] for k in ("local_mean", "local_std", "global_mean", "global_std"))
    np.savez(os.path.join(args.out, "stats.npz"), **stats)
    with open(os.path.join(args.out, "skeleton.json"), "w") as f:
        json.dump(skeleton, f)
    print("data: %d training clips x %d variants (%d windows, %d frames; padded to %d frames: %s), %d validation "
          "clips (%d windows), skipped: %s; %.1f s" % (
              len(train_names), len(variants), len(train), train.frames, WINDOW, ", ".join(padded) or "none",
              len(val_names), len(val), ", ".join(skipped) or "none", time.time() - t0))

    tr = Trainer(args, skeleton, stats)
    if args.init_blob:
        load_blob_weights(tr, init_tensors, args.init_logvar)
    if args.encoders_only:
        for prm in tr.decoder.parameters():
            prm.requires_grad_(False)
        tr.opt = torch.optim.Adam(list(tr.lenc.parameters()) + list(tr.genc.parameters()), lr=args.lr,
                                  weight_decay=args.weight_decay)
    if args.init:
        tr.load_checkpoint(args.init)
    if args.global_only:
        for prm in list(tr.lenc.parameters()) + list(tr.decoder.parameters()):
            prm.requires_grad_(False)
        for prm in list(tr.decoder.mlp[tr.decoder.local_layer + 1:].parameters()) + \
                list(tr.decoder.global_linear.parameters()):
            prm.requires_grad_(True)
        trainable = [q for q in list(tr.decoder.parameters()) + list(tr.genc.parameters()) if q.requires_grad]
        tr.opt = torch.optim.Adam(trainable, lr=args.lr, weight_decay=args.weight_decay)
    tr.train_mode(True)
    n = len(train)
    gen = torch.Generator().manual_seed(args.seed)
    perm, cursor = torch.randperm(n, generator=gen), 0
    log_path = os.path.join(args.out, "loss_log.csv")
    best = None
    start = time.time()
    budget = args.minutes * 60
    capped = args.iterations < 10 ** 6
    warm = max(1, int(args.kl_warmup * min(args.iterations, 10 ** 9)))
    with open(log_path, "w", newline="") as logf:
        log = csv.writer(logf)
        log.writerow(["iteration", "seconds", "beta", "lr", "total", "rot", "local_rot", "root", "pos", "root_vel",
                      "height", "contacts", "kl", "val_loss", "val_mpe_cm", "val_mre_deg", "val_root_travel_ratio",
                      "val_mpe_own_skeleton_cm", "val_inbetween_gap30_mpe_cm",
                      "val_inbetween_every20_mpe_cm"])
        it = 0
        last = None  # the validation of the newest iterate, when it was validated
        # --clip-balance a: window w drawn with probability proportional to (windows of its clip)^-a, so the
        # short clips (one window each: most runs and dances) are not outweighed by the long ones; 0 is the
        # plain shuffle of the windows (what models/default.nemf was trained with).
        draw_weights = window_draw_weights(train.clip_of, args.clip_balance) if args.clip_balance > 0 else None
        while it < args.iterations and time.time() - start < budget:
            if draw_weights is not None:
                idx = torch.multinomial(draw_weights, args.batch, replacement=True, generator=gen)
            else:
                if cursor + args.batch > n:
                    perm, cursor = torch.randperm(n, generator=gen), 0
                idx = perm[cursor:cursor + args.batch]
                cursor += args.batch
            if args.lambda_seam > 0:
                pidx, shift = train.partners(idx, gen)
                b = train.batch(torch.cat([idx, pidx]))
            else:
                b = train.batch(idx)
            k_ib = int(round(args.inbetween_fraction * idx.shape[0]))
            if k_ib > 0:  # the first k_ib windows see the SLERP in-between of random observed frames
                obs = random_masks(k_ib, gen)
                sub = {key: v[:k_ib] for key, v in b.items()}
                x_l, x_g = slerp_inputs(sub, obs, tr.parents, args.global_input)
                b["x_l"] = torch.cat([x_l, b["x_l"][k_ib:]])
                b["x_g"] = torch.cat([x_g, b["x_g"][k_ib:]])
            # Iteration-based schedules when a cap is given, else time-based.
            # The learning-rate decay follows whichever budget ends first (deterministic when the cap does).
            progress = max(it / args.iterations, (time.time() - start) / budget)
            frac = it / warm if capped else (time.time() - start) / (args.kl_warmup * budget)
            beta = min(1.0, 0.01 + frac)
            lr = args.lr * (args.lr_final + (1 - args.lr_final) * 0.5 * (1 + math.cos(math.pi * min(1.0, progress))))
            for g in tr.opt.param_groups:
                g["lr"] = lr
            terms, _, _, glob = tr.losses(b)
            loss = tr.total(terms, beta)
            if args.lambda_seam > 0:
                m = idx.shape[0]
                t = torch.arange(WINDOW).unsqueeze(0)
                tb = t - shift.unsqueeze(1)  # the partner's frame showing the same capture frame
                ok = ((tb >= 0) & (tb < WINDOW)).float() * b["mask"][:m]
                tbc = tb.clamp(0, WINDOW - 1)
                gb = glob[m:].gather(1, tbc.unsqueeze(-1).expand(-1, -1, glob.shape[-1]))
                ok = ok * b["mask"][m:].gather(1, tbc)
                va, vb = glob[:m, :, 6:9], gb[..., 6:9]
                ra, rb = six_to_mat(glob[:m, :, 0:6]), six_to_mat(gb[..., 0:6])
                seam = ((va - vb).abs().mean(-1) * ok).sum() / ok.sum().clamp(min=1) + \
                       (geodesic(ra, rb) * ok).sum() / ok.sum().clamp(min=1)
                terms["seam"] = seam
                loss = loss + args.lambda_seam * seam
            tr.opt.zero_grad()
            loss.backward()
            tr.opt.step()
            it += 1
            row = [it, round(time.time() - start, 2), round(beta, 4), "%.3g" % lr, float(loss)] + \
                  [float(terms[k]) for k in ("rot", "local_rot", "root", "pos", "root_vel", "height", "contacts", "kl")]
            if it % args.val_every == 0 or it == args.iterations:
                v = tr.validate(val)
                last = dict(v, iteration=it)
                row += [v["loss"], v["mpe_cm"], v["mre_deg"], v["root_travel_ratio"], v["mpe_own_skeleton_cm"]]
                ib = tr.validate_inbetween(val)
                v.update(ib)
                row += [ib["inbetween_gap30_mpe_cm"], ib["inbetween_every20_mpe_cm"]]
                if best is None or v["loss"] < best["loss"]:
                    best = dict(v, iteration=it)
                    tr.save_checkpoint(args.out)
            log.writerow(row)
            elapsed = time.time() - start
            done = max(it / args.iterations, elapsed / budget)
            bar = "#" * int(30 * done) + "." * (30 - int(30 * done))
            sys.stderr.write("\r[%s] it %d  loss %.4f  pos %.2f cm  best val MPE %s  %.0f s" % (
                bar, it, float(loss), 100 * float(terms["pos"]),
                "%.2f cm" % best["mpe_cm"] if best else "-", elapsed))
    sys.stderr.write("\n")
    minutes = (time.time() - start) / 60
    # The last iterate too (DIR/last/*.pth, usable with --init DIR/last), with its validation in the report:
    # the best validation loss includes the global terms, which stage 2 retrains, so a later iterate with
    # lower MPE / MRE can lose to an earlier one (build/train_s11: best loss at 11,250 of 21,903 iterations).
    if last is None or last["iteration"] != it:  # the time budget ended between validations
        last = dict(tr.validate(val), iteration=it)
    tr.save_checkpoint(os.path.join(args.out, "last"))
    if best is None:  # the budget ended before the first validation
        best = dict(last)
        tr.save_checkpoint(args.out)

    load = lambda name: torch.load(os.path.join(args.out, name), map_location="cpu")  # noqa: E731
    conv = nemf_convert.build(load("nemf.pth"), WINDOW, FPS, skeleton, load("local_encoder.pth"),
                              load("global_encoder.pth"), WINDOW, joint_copies=[],
                              local_stats=(lm, ls), global_stats=(gm, gs), skeleton_map=smap.text())
    blob_path = os.path.join(args.out, "model.nemf")
    with open(blob_path, "wb") as f:
        f.write(conv.blob)
    report = {"command": " ".join([COMMAND] + (argv or sys.argv[1:])),
              "iterations": it, "training_minutes": round(minutes, 2), "best": best, "last": last,
              "metric_definitions": METRIC_DEFINITIONS,
              "train_clips": train_names, "validation_clips": val_names, "skipped_clips": skipped,
              "padded_clips": padded, "variants": [variant_name("", sp, mi) or "as captured" for sp, mi in variants],
              "train_windows": len(train), "validation_windows": len(val),
              "skeleton_map": smap.name, "skeleton_map_file": args.skeleton_map, "data": args.data,
              "validation_patterns": args.validation,
              "blob_bytes": len(conv.blob), "parameters": conv.parameter_count, "seed": args.seed,
              "config": {k: getattr(args, k) for k in ("hidden", "z_local", "z_global", "encoder_channels", "batch",
                                                         "lr", "lr_final", "weight_decay", "dropout", "lambda_kl",
                                                         "clip_balance", "untwist", "lambda_local_rot", "kl_warmup", "global_input", "mirror",
                                                         "time_warp", "pad_short", "target_skeleton", "init",
                                                         "global_only", "lambda_seam", "init_blob", "init_logvar",
                                                         "encoders_only", "inbetween_fraction", "bf16")}}
    with open(os.path.join(args.out, "train_report.json"), "w") as f:
        json.dump(report, f, indent=2)
    print("trained %d iterations in %.1f min; best validation (iteration %d): MPE %.2f cm (own skeleton %.2f cm), "
          "MRE %.2f deg, root travel %.0f %% of the truth; wrote %s (%d bytes, %d parameters)" % (
              it, minutes, best["iteration"], best["mpe_cm"], best["mpe_own_skeleton_cm"], best["mre_deg"],
              100 * best["root_travel_ratio"], blob_path, len(conv.blob), conv.parameter_count))
    return 0


if __name__ == "__main__":
    sys.exit(main())
