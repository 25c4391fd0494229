"""Train the in-betweening encoders of a converted model (issue #22): z = [z_l, z_g] in one pass from a window's
observed frames, the model's decoder and plain encoders frozen (by default distilled from the plain encoders' z of
the whole window, below); write a copy of the blob with them (LENM / GENM, weights_format.md §13).

    PYTHONPATH=tools/python /usr/bin/python3 -m nemf_tools.direct --blob models/default.nemf --out DIR
        [--data DIR] [--minutes M] [--iterations N] [--seed S] [--threads T] [--lambda-z W] [--lambda-decode W]
        [--mirror | --no-mirror] [--time-warp S1,S2] [--keep last|best] [--refine N] [--stride S] [--untwist] ...

What it does:
* model: the blob's decoder (frozen: its tensors are copied into the output unchanged), skeleton and encoder
  input statistics (read as train.py --init-blob reads them). The in-betweening encoders have the structure
  of the blob's local and global encoders (the GlobalEncoder residual blocks, train.py) with one more input
  channel each, the last: the per-frame observed mask (1 observed, 0 hidden). Their other input is what
  nemf inbetween gives the plain encoders, the features of the SLERP in-between of the observed frames
  (train.slerp_inputs), standardised with the blob's statistics; the mask channel is not standardised
  (its stored input_mean 0, input_std 1). They start as the blob's own encoders with zero weights on the
  mask channel, so iteration 0 gives exactly the plain encoders' z of the SLERP-filled window.
* masks (inbetween_masks): a third each of one gap of 5-45 hidden frames anywhere in the window, keyframes
  every 5-30 frames (from frame 0, and the last frame), and a mixture: the first 8-64 frames observed,
  then keyframes every 5-30 frames and the last frame.
* loss: --lambda-z (default 1) × distillation: the mean squared difference of z = [z_l, z_g] to the plain
  encoders' z of the WHOLE true window (what nemf reconstruct encodes: the "oracle"), each latent divided by
  its spread over 512 training windows; plus --lambda-decode (default 0) × train.py's reconstruction terms of
  decode(z) against the whole true window (1·geo(joint rotations) + λ_local·geo(parent-relative rotations) +
  1·geo(root orientation) + 10·L1(positions) + 1·L1(root velocity) + 1·L1(root height) + 0.5·BCE(contacts));
  no KL term (the encoders give z = mu). Distillation is the default because it is what was measured best
  (docs/inbetweening.md): after 8 minutes on CMU (mirrored clips, lr 1e-4), direct with the mirror average
  and feet locked gave L2P 1.287 / 0.818 at gap 30 / keyframes every 20, both terms 1.316 / 0.823, iteration
  0 1.358 / 0.835; the decode terms alone had not moved L2P in 6 minutes. --refine N (default 0) distils to
  the oracle's z after N Adam steps (lr --refine-lr) on the decode terms against the whole window instead, the
  latents the solver finds on the whole window (they decode closer to it); measured on CMU with N = 10 and
  --stride 16 in the same budget (50 minutes after 6.8 of refining), direct gave 1.257 / 0.815 against the
  shipped 1.254 / 0.796: the encoders do not learn the refined latents, so the default stays 0.
  Adam, learning rate cosine-decayed to --lr-final × lr over whichever of --iterations and --minutes ends
  first; --keep last (default) or best writes the last iterate or the one with the lowest validation
  hidden-frame error.
* data: train.py's (the clips under --data, the validation clips never trained on, 128-frame windows of
  stride 8, --untwist as there, --skeleton-map, --validation); the training clips also mirrored (--mirror,
  default on where the map has a mirror plane) and played 0.8 and 1.25 times as fast (--time-warp, as
  train.py's; default 0.8,1.25), the augmentation the plain encoders were trained with.
* validation (every --val-every iterations and at the end): on the validation clips'
  windows (stride 64) with the 30 middle frames hidden (frames 49..78) and with keyframes every 20 (and the
  last), the distance of z to the oracle's (as the loss) and the position error on the hidden frames (cm, mean over hidden frames x joints of |p - p_true|,
  root-relative and root-orientation-free, p_true = FK of the true rotations on the model's skeleton:
  train.py's MPE restricted to the hidden frames, an L2P-like number but in the root frame) of SLERP (FK of
  the SLERP in-between's rotations on the model's skeleton), of the plain encoders fed the SLERP
  in-between (iteration 0), of the in-betweening encoders and of the oracle. This raw-decode error is
  measured before honour_constraints; the in-betweening quality that counts (L2P after it) comes from
  benchmarks/inbetween_eval.
* outputs in --out: model.nemf (the input blob plus LENM / GENM and their tensors lenm.* / genm.*; an
  existing LENM / GENM is replaced), direct_report.json, loss_log.csv.
Deterministic under --seed with a fixed --threads and an --iterations cap that ends before --minutes.
"""
import argparse
import csv
import json
import math
import os
import sys
import time
import types

import numpy as np
import torch

from . import blob as nb
from . import encoders as ne
from . import motion as nm
from . import skeleton_map as nsm
from . import torch_rotations as tr_rot
from . import train as nt

COMMAND = "PYTHONPATH=tools/python /usr/bin/python3 -m nemf_tools.direct"
WINDOW = nt.WINDOW


def inbetween_masks(B, gen, frames=WINDOW):
    """(B, frames) bool, True = observed, each row at least two observed frames: a third each of one gap of
    5..45 hidden frames starting anywhere (0 .. frames - length), keyframes every 5..30 frames from frame 0
    and the last frame, and the first 8..64 frames observed followed by keyframes every 5..30 and the last."""
    obs = torch.ones(B, frames, dtype=torch.bool)
    kind = torch.randint(0, 3, (B,), generator=gen)
    for i in range(B):
        if kind[i] == 0:
            n = int(torch.randint(5, 46, (1,), generator=gen))
            s = int(torch.randint(0, frames - n + 1, (1,), generator=gen))
            obs[i, s:s + n] = False
        else:
            k = int(torch.randint(5, 31, (1,), generator=gen))
            first = 0 if kind[i] == 1 else int(torch.randint(8, 65, (1,), generator=gen))
            obs[i] = False
            obs[i, :first] = True
            obs[i, first::k] = True
            obs[i, 0] = True
            obs[i, -1] = True
    return obs


def masked_encoder(plain):
    """A GlobalEncoder of plain's structure with one more input channel (the last), initialised from plain's
    weights (mu; logvar too, unused) with zero weights on the new channel: its output equals plain's on the
    same features whatever the extra channel holds."""
    sd = plain.state_dict()
    blocks = len(plain.encoder)
    channels = [sd["encoder.0.residual.0.weight"].shape[1] + 1] + \
               [sd["encoder.%d.residual.0.weight" % k].shape[0] for k in range(blocks)]
    kernel = sd["encoder.0.residual.0.weight"].shape[2]
    frames = WINDOW
    enc = ne.GlobalEncoder(tuple(channels), z=sd["mu.weight"].shape[0], frames=frames, kernel=kernel)
    new = dict(sd)
    for key in ("encoder.0.residual.0.weight", "encoder.0.shortcut.1.weight"):
        w = sd[key]
        new[key] = torch.cat([w, torch.zeros(w.shape[0], 1, w.shape[2])], dim=1)
    enc.load_state_dict(new)
    return enc


def masked_input(x, mean, std, observed):
    """(B, C + 1, T): the standardised features x (B, T, C) and the observed mask (B, T) as the last channel."""
    return torch.cat([(x - mean) / std, observed.float().unsqueeze(-1)], dim=-1).transpose(1, 2)


class Direct:
    """The frozen decoder (a train.Trainer from the blob) and the in-betweening encoders."""

    def __init__(self, args, tensors, skeleton):
        targs = types.SimpleNamespace(hidden=args.hidden, z_local=args.z_local, z_global=args.z_global,
                                      encoder_channels=args.encoder_channels, global_input=args.global_input,
                                      dropout=0.0, lr=args.lr, weight_decay=args.weight_decay, bf16=False,
                                      lambda_local_rot=args.lambda_local_rot, lambda_kl=0.0)
        self.tr = nt.Trainer(targs, skeleton, nt.blob_stats(tensors))
        nt.load_blob_weights(self.tr, tensors, -6.0)
        for prm in self.tr.decoder.parameters():
            prm.requires_grad_(False)
        self.lenm = masked_encoder(self.tr.lenc)
        self.genm = masked_encoder(self.tr.genc)
        self.global_input = args.global_input
        self.z_scale = (torch.ones(()), torch.ones(()))
        self.hidden_input = getattr(args, "hidden_input", "slerp")
        self.refine_steps = getattr(args, "refine", 0)
        self.refine_lr = getattr(args, "refine_lr", 0.1)
        self.targets = {}  # id(WindowSet) -> (z_l, z_g) of every window: the distillation targets (set_targets)

    def refined(self, b):
        """The distillation target of batch b: the plain encoders' z of the whole true window (oracle), then
        refine_steps Adam steps (lr refine_lr, each window's z alone) on the decode terms of train.py (losses,
        lambda_decode 1) against that window: the latents the solver would find on the whole window (the
        authors' motion reconstruction), which decode closer to it than the encoders' z."""
        z_l, z_g = self.oracle(b)
        if self.refine_steps <= 0:
            return z_l, z_g
        z_l, z_g = z_l.clone().requires_grad_(True), z_g.clone().requires_grad_(True)
        opt = torch.optim.Adam([z_l, z_g], lr=self.refine_lr)
        self.tr.decoder.train(True)  # the folded products, in bfloat16 (train.py --bf16) for speed
        self.tr.args.bf16 = True
        B = z_l.shape[0]
        try:
            for _ in range(self.refine_steps):
                _, loss = self.losses(b, z_l, z_g, 0.0, 1.0)
                opt.zero_grad()
                (loss * B).backward()  # each window's gradient as if it were alone (the terms are batch means)
                opt.step()
        finally:
            self.tr.args.bf16 = False
        return z_l.detach(), z_g.detach()

    def set_targets(self, ws, batch=128):
        """Compute and keep the targets (refined) of every window of ws, in order."""
        zl, zg = [], []
        for s0 in range(0, len(ws), batch):
            a, g = self.refined(ws.batch(torch.arange(s0, min(len(ws), s0 + batch))))
            zl.append(a)
            zg.append(g)
        self.targets[id(ws)] = (torch.cat(zl), torch.cat(zg))

    def target(self, ws, idx, b, oracle=None):
        """The targets of windows idx of ws (batch b): the stored ones (set_targets), else the oracle's z
        (`oracle` when the caller has it already)."""
        t = self.targets.get(id(ws))
        if t is not None:
            return t[0][idx], t[1][idx]
        return oracle if oracle is not None else self.oracle(b)

    @torch.no_grad()
    def measure_z_scale(self, train, gen):
        """Per-latent standard deviation of the targets (target) over up to 512 training windows (floored at
        1e-3): the distillation term weighs every latent alike whatever its spread."""
        idx = torch.randperm(len(train), generator=gen)[:512]
        zl, zg = self.target(train, idx, train.batch(idx))
        self.z_scale = (zl.std(0).clamp(min=1e-3), zg.std(0).clamp(min=1e-3))

    def inputs(self, b, observed):
        """The SLERP-filled features of batch b's observed frames (train.slerp_inputs) with the mask channel; with
        hidden_input "zero" the hidden frames' standardised features are 0 instead (a measurement only: the
        runtime's direct_latents feeds the SLERP in-between)."""
        x_l, x_g = nt.slerp_inputs(b, observed, self.tr.parents, self.global_input)
        st = self.tr.stats
        il = masked_input(x_l, st["local_mean"], st["local_std"], observed)
        ig = masked_input(x_g, st["global_mean"], st["global_std"], observed)
        if self.hidden_input == "zero":
            keep = torch.cat([observed.float().unsqueeze(1).expand(-1, il.shape[1] - 1, -1),
                              torch.ones_like(il[:, :1])], dim=1)
            il = il * keep
            keep = torch.cat([observed.float().unsqueeze(1).expand(-1, ig.shape[1] - 1, -1),
                              torch.ones_like(ig[:, :1])], dim=1)
            ig = ig * keep
        return il, ig, x_l, x_g

    def encode(self, b, observed):
        il, ig, _, _ = self.inputs(b, observed)
        return self.lenm(il)[0], self.genm(ig)[0]

    @torch.no_grad()
    def oracle(self, b):
        """The plain encoders' z of the whole true window (what reconstruct encodes): the distillation target."""
        self.tr.lenc.eval()
        self.tr.genc.eval()
        z_l, z_g, _ = self.tr.encode(b, False)
        return z_l, z_g

    def z_distance(self, z_l, z_g, zt_l, zt_g):
        """(B,) mean squared distance of z to the target z, each latent divided by its spread (z_scale)."""
        dz = torch.cat([(z_l - zt_l) / self.z_scale[0], (z_g - zt_g) / self.z_scale[1]], dim=1)
        return (dz ** 2).mean(1)

    def z_term(self, b, z_l, z_g, target=None):
        return self.z_distance(z_l, z_g, *(target if target is not None else self.oracle(b))).mean()

    def losses(self, b, z_l, z_g, lambda_z=0.0, lambda_decode=1.0, target=None):
        """lambda_decode x train.Trainer.losses' reconstruction terms of decode(z) against the whole window (no
        KL) + lambda_z x the mean squared difference of z to the plain encoders' z of the whole true window
        (each latent divided by the plain z's spread over training windows; 1 before it is measured)."""
        tr = self.tr
        if lambda_decode == 0.0:
            zero = torch.zeros(())
            terms = {k: zero for k in ("rot", "local_rot", "root", "pos", "root_vel", "height", "contacts", "kl")}
            terms["z"] = self.z_term(b, z_l, z_g, target)
            return terms, lambda_z * terms["z"]
        G, pos, glob = tr.decode(z_l, z_g)
        rot_gt, root_gt, w = tr_rot.six_to_mat(b["rot"]), tr_rot.six_to_mat(b["root"]), b["mask"]
        F = torch.nn.functional
        terms = {
            "rot": nt.masked_mean(tr_rot.geodesic(G, rot_gt), w),
            "local_rot": nt.masked_mean(tr_rot.geodesic(tr.local_rotations(G), tr.local_rotations(rot_gt)), w),
            "root": nt.masked_mean(tr_rot.geodesic(tr_rot.six_to_mat(glob[..., 0:6]), root_gt), w),
            "pos": nt.masked_mean((pos - b["pos"]).abs(), w),
            "root_vel": nt.masked_mean((glob[..., 6:9] - b["root_vel"]).abs(), w),
            "height": nt.masked_mean((glob[..., 9] - b["height"]).abs(), w),
            "contacts": nt.masked_mean(F.binary_cross_entropy_with_logits(glob[..., 10:18], b["contacts"],
                                                                          reduction="none"), w),
            "kl": torch.zeros(()),
        }
        total = lambda_decode * tr.total(terms, 0.0)
        terms["z"] = self.z_term(b, z_l, z_g, target) if lambda_z > 0.0 else torch.zeros(())
        return terms, total + lambda_z * terms["z"]

    def modes(self, training):
        self.lenm.train(training)
        self.genm.train(training)
        # the decoder is frozen; in training mode Trainer.decode takes the folded products (float32, the
        # reference forward to rounding), as train.py's steps do
        self.tr.decoder.train(training)

    @torch.no_grad()
    def validate(self, val):
        """Hidden-frame position error (cm, see the top of the file) of SLERP, the plain encoders on the SLERP
        in-between (iteration 0), the in-betweening encoders and the plain encoders on the whole true window
        (oracle: what reconstruct decodes), with the 30 middle frames hidden and with keyframes every 20; and the
        mean squared distance of z to the oracle's, each latent divided by its spread (z_scale), of the plain
        encoders on the SLERP in-between and of the in-betweening encoders."""
        self.modes(False)
        tr = self.tr
        J = tr.J
        gap = torch.ones(WINDOW, dtype=torch.bool)
        gap[(WINDOW - 30) // 2:(WINDOW - 30) // 2 + 30] = False
        keys = torch.zeros(WINDOW, dtype=torch.bool)
        keys[0::20] = True
        keys[-1] = True
        out = {}
        for setting, obs1 in (("gap30", gap), ("every20", keys)):
            sums = {"slerp": 0.0, "plain_encoders": 0.0, "direct": 0.0, "oracle": 0.0, "target": 0.0}
            zsums = {"plain_encoders": 0.0, "direct": 0.0}
            count = 0
            for s0 in range(0, len(val), 16):
                b = val.batch(torch.arange(s0, min(len(val), s0 + 16)))
                B = b["pos"].shape[0]
                obs = obs1.expand(B, WINDOW)
                truth = b["pos_model"]
                hidden = ~obs
                # SLERP: its rotations' FK on the model's skeleton (the positions of slerp_inputs' features)
                bm = dict(b, offsets=tr.offsets.expand(B, J, 3))
                x_lm, _ = nt.slerp_inputs(bm, obs, tr.parents, self.global_input)
                p_slerp = x_lm.reshape(B, WINDOW, J, 15)[..., 0:3]
                il, ig, x_l, x_g = self.inputs(b, obs)
                z_l, z_g, _ = tr.encode(dict(b, x_l=x_l, x_g=x_g), False)
                _, p_plain, _ = tr.decode(z_l, z_g)
                zd_l, zd_g = self.lenm(il)[0], self.genm(ig)[0]
                _, p_direct, _ = tr.decode(zd_l, zd_g)
                zo = self.oracle(b)
                _, p_oracle, _ = tr.decode(*zo)
                zt = self.target(val, torch.arange(s0, s0 + B), b, zo)
                p_target = p_oracle if zt is zo else tr.decode(*zt)[1]
                zo_l, zo_g = zt
                for name, zl_, zg_ in (("plain_encoders", z_l, z_g), ("direct", zd_l, zd_g)):
                    zsums[name] += float(self.z_distance(zl_, zg_, zo_l, zo_g).sum())
                for name, p in (("slerp", p_slerp), ("plain_encoders", p_plain), ("direct", p_direct),
                                ("oracle", p_oracle), ("target", p_target)):
                    e = (p - truth).norm(dim=-1).mean(-1)  # (B, T)
                    sums[name] += float(e[hidden].sum())
                count += int(hidden.sum())
            for name, v in sums.items():
                out["%s_%s_cm" % (setting, name)] = 100 * v / max(count, 1)
            for name, v in zsums.items():
                out["%s_%s_z_error" % (setting, name)] = v / len(val)
            out["%s_direct_over_slerp" % setting] = out["%s_direct_cm" % setting] / max(out["%s_slerp_cm" % setting],
                                                                                         1e-12)
        self.modes(True)
        return out


def write_blob(blob_path, raw, direct, out_path):
    """The input blob with LENM / GENM (and their tensors lenm.* / genm.*) added; existing ones replaced."""
    info = nb.read_blob(raw)
    keep = [e["name"] for e in info["tensor_entries"] if not e["name"].startswith(("lenm.", "genm."))]
    if len(keep) != len(info["tensor_entries"]):  # re-training a blob that has them: drop the old programs
        info["encoders"] = {k: v for k, v in info["encoders"].items() if k not in ("LENM", "GENM")}
        index = {e["name"]: i for i, e in enumerate(info["tensor_entries"])}
        remap = {index[n]: i for i, n in enumerate(keep)}
        for prog in info["encoders"].values():  # the kept programs' tensor indices in the new order
            for k in ("input_mean", "input_std"):
                prog[k] = remap.get(prog[k], prog[k])
            for op in prog["ops"]:
                for k in ("weight", "bias"):
                    op[k] = remap.get(op[k], op[k])
        info["tensor_entries"] = [info["tensor_entries"][index[n]] for n in keep]
    tensors = [(n, info["stored"][n]) for n in keep]
    st = direct.tr.stats
    add = {}
    for kind, enc, z, mean, std, prefix in (
            (nb.KIND_LENM, direct.lenm, info["arch"]["z_l_size"], st["local_mean"], st["local_std"], "lenm."),
            (nb.KIND_GENM, direct.genm, info["arch"]["z_g_size"], st["global_mean"], st["global_std"], "genm.")):
        mean = torch.cat([mean.reshape(-1), torch.zeros(1)])
        std = torch.cat([std.reshape(-1), torch.ones(1)])
        program, ts = ne.global_encoder_program(enc.state_dict(), z, WINDOW, mean=mean, std=std, prefix=prefix)
        tensors += [(n, t.detach().cpu().numpy().astype(np.float32)) for n, t in ts]
        add[kind] = program
    extra = []
    for k, (o, s, sver) in info["unknown_sections"].items():
        if sver != 1:
            sys.exit("nemf_tools.direct: cannot copy section %s of layout version %d" % (k, sver))
        extra.append((k.encode("latin-1"), raw[o:o + s]))
    out = nb.rewrite_blob(info, tensors, extra_sections=extra, add_encoders=add)
    nb.read_blob(out)
    with open(out_path, "wb") as f:
        f.write(out)
    return len(out)


GOLDEN_MAGIC = b"NDGZ"


def write_golden(args):
    """--golden FILE: one window of a clip, a mask and the PyTorch z of the blob's in-betweening encoders, for
    tests/lib/test_inbetween.cpp (nemf::direct_latents against this module). Little-endian: magic NDGZ, u32
    frames F, joints J, z_l size, z_g size; then f32 arrays: mask (F, 1 observed / 0 hidden), the local
    rotations as w-first unit quaternions (F x J x 4; joint 0 = the root's world orientation, others
    parent-relative: motion.hpp's pose_view), root translations (F x 3, metres, y up), the clip's own
    skeleton offsets (J x 3, metres), z_l, z_g."""
    args.init_blob = args.blob
    tensors, sk = nt.read_init_blob(args)
    info = nb.read_blob(open(args.blob, "rb").read())
    if "LENM" not in info["encoders"] or "GENM" not in info["encoders"]:
        sys.exit("nemf_tools.direct: %s has no LENM / GENM" % args.blob)
    torch.set_num_threads(args.threads)
    smap = nsm.SkeletonMap(json.loads(info["skeleton_map"]), args.blob) if info["skeleton_map"] else nsm.load("cmu")
    clips = nt.load_clips(args.data, [args.clip], smap=smap)
    poses, f = clips[args.clip]
    skeleton = {"names": list(sk["names"]), "parents": list(sk["parents"]),
                "offsets": np.asarray(sk["offsets"], dtype=np.float64).tolist()}
    T = f["pos"].shape[0]
    cut = {k: v[args.first_frame:args.first_frame + WINDOW] for k, v in f.items()
           if isinstance(v, np.ndarray) and v.ndim >= 1 and v.shape[0] == T}
    win = nt.WindowSet({"w": (poses, cut)},
                       ["w"], WINDOW, args.global_input, parents=skeleton["parents"])
    if len(win) != 1:
        sys.exit("nemf_tools.direct: clip %s has no %d frames from frame %d" % (args.clip, WINDOW, args.first_frame))
    d = Direct(args, tensors, skeleton)
    sd = {k: torch.tensor(np.asarray(v, dtype=np.float32)) for k, v in info["tensors"].items()}
    for enc, prefix in ((d.lenm, "lenm."), (d.genm, "genm.")):  # the blob's LENM / GENM weights
        state = enc.state_dict()
        for k in state:
            if not k.startswith("logvar."):
                state[k] = sd[prefix + k].reshape(state[k].shape)
        enc.load_state_dict(state)
    d.modes(False)
    obs = torch.zeros(WINDOW, dtype=torch.bool)
    if args.every:
        obs[0::args.every] = True
        obs[-1] = True
    else:
        obs[:] = True
        e = (WINDOW - args.gap) // 2
        obs[e:e + args.gap] = False
    b = win.batch(torch.arange(1))
    with torch.no_grad():
        z_l, z_g = d.encode(b, obs.unsqueeze(0))
    rot = torch.tensor(f["rotmat"][args.first_frame:args.first_frame + WINDOW], dtype=torch.float64)
    rot[:, 0] = tr_rot.six_to_mat(torch.tensor(f["root_orient"][args.first_frame:args.first_frame + WINDOW]))
    q = tr_rot.mat_to_quat(rot)
    trans = f["trans"][args.first_frame:args.first_frame + WINDOW]
    J = rot.shape[1]
    with open(args.golden, "wb") as out:
        out.write(GOLDEN_MAGIC + np.array([WINDOW, J, z_l.shape[1], z_g.shape[1]], dtype="<u4").tobytes())
        for arr in (obs.double().numpy(), q.numpy(), trans, np.asarray(poses.offsets), z_l[0].numpy(), z_g[0].numpy()):
            out.write(np.ascontiguousarray(arr, dtype="<f4").tobytes())
    print("wrote %s: %s frames %d..%d, %d observed" % (args.golden, args.clip, args.first_frame,
                                                        args.first_frame + WINDOW - 1, int(obs.sum())))
    return 0


def main(argv=None):
    p = argparse.ArgumentParser(prog="nemf_tools.direct", description=__doc__.splitlines()[0])
    p.add_argument("--blob", default=os.path.join(nt.REPO, "models", "default.nemf"),
                   help="the converted model (f32 .nemf with both encoders, their statistics and a skeleton)")
    p.add_argument("--out", help="output folder (model.nemf, direct_report.json, loss_log.csv); required unless --golden")
    p.add_argument("--data", default=os.path.join(nt.REPO, "..", "shared", "data", "mocap", "cmu_mb"),
                   help="folder of BVH clips (subfolders included)")
    p.add_argument("--skeleton-map", default="", metavar="MAP",
                   help="skeleton map (models/maps/ or cmu / bandai); default: the blob's SMAP, else as train.py")
    p.add_argument("--validation", default="", metavar="PATTERNS",
                   help="comma-separated file-name patterns of the validation clips (default: as train.py)")
    p.add_argument("--minutes", type=float, default=55.0, help="wall-clock budget for the optimisation")
    p.add_argument("--iterations", type=int, default=1000000, help="iteration cap (whichever ends first)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--lr-final", type=float, default=0.1, help="cosine decay of the learning rate to lr × this")
    p.add_argument("--weight-decay", type=float, default=1e-5)
    p.add_argument("--lambda-local-rot", type=float, default=0.0, help="weight of the parent-relative rotation term")
    p.add_argument("--lambda-z", type=float, default=1.0,
                   help="weight of the distillation term: z against the plain encoders' z of the whole true window")
    p.add_argument("--lambda-decode", type=float, default=0.0, help="weight of the decode (reconstruction) terms")
    p.add_argument("--refine", type=int, default=0, metavar="N",
                   help="distillation target: the oracle's z after N Adam steps on the decode terms against the whole "
                        "window (0: the oracle's z)")
    p.add_argument("--stride", type=int, default=8, help="stride of the training windows in frames")
    p.add_argument("--refine-lr", type=float, default=0.1, help="learning rate of --refine's steps")
    p.add_argument("--mirror", action=argparse.BooleanOptionalAction, default=True,
                   help="training clips only: add their mirror images (as train.py --mirror; maps with a mirror "
                        "plane; default on)")
    p.add_argument("--time-warp", default="0.8,1.25", metavar="S1,S2",
                   help="training clips only: add copies played S times faster (as train.py --time-warp)")
    p.add_argument("--hidden-input", choices=("slerp", "zero"), default="slerp",
                   help="the hidden frames' features: the SLERP in-between's (what direct_latents feeds), or zero after "
                        "standardisation (a measurement: no model.nemf is written)")
    p.add_argument("--keep", choices=("last", "best"), default="last",
                   help="write the last iterate, or the one with the lowest validation hidden-frame error")
    p.add_argument("--untwist", action="store_true", help="training clips only: as train.py --untwist")
    p.add_argument("--val-every", type=int, default=250)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--smoke", action="store_true", help="three training clips, one validation clip (tests)")
    p.add_argument("--golden", default="", metavar="FILE",
                   help="no training: write one window of --clip, its mask (--gap or --every) and the PyTorch z of the "
                        "blob's LENM / GENM to FILE (the golden of tests/lib/test_inbetween.cpp)")
    p.add_argument("--clip", default="05_01", help="with --golden: the clip (under --data, without .bvh)")
    p.add_argument("--first-frame", type=int, default=0, help="with --golden: the window's first frame")
    p.add_argument("--gap", type=int, default=30, help="with --golden: hide the middle GAP frames")
    p.add_argument("--every", type=int, default=0, help="with --golden: keyframes every K frames instead of a gap")
    args = p.parse_args(argv)
    if args.golden:
        return write_golden(args)
    if not args.out:
        p.error("--out is required for training")

    args.init_blob = args.blob
    tensors, sk = nt.read_init_blob(args)  # sets hidden, z sizes, encoder_channels, global_input
    with open(args.blob, "rb") as f:
        raw = f.read()
    info = nb.read_blob(raw)
    smap_text = info["skeleton_map"]
    torch.manual_seed(args.seed)
    np.random.seed(args.seed)
    torch.set_num_threads(args.threads)
    torch.use_deterministic_algorithms(True)
    os.makedirs(args.out, exist_ok=True)
    if args.skeleton_map:
        smap = nsm.load(args.skeleton_map)
    elif smap_text:
        smap = nsm.SkeletonMap(json.loads(smap_text), args.blob)
    else:
        smap = nsm.load("cmu")
    names = nt.list_clips(args.data)
    if not names:
        sys.exit("nemf_tools.direct: no .bvh files under %s" % args.data)
    patterns = args.validation or (",".join(nt.VALIDATION_CLIPS) if smap.name == "cmu-cgspeed"
                                   else nt.BANDAI_VALIDATION)
    val_names = [n for n in names if nt.is_validation(n, patterns)]
    train_names = [n for n in names if n not in val_names]
    if args.smoke:
        val_names = val_names[:1]
        train_names = [n for n in train_names if n in ("02_05", "05_02", "06_13", "09_01")][:3] or train_names[:3]
    if not val_names or not train_names:
        sys.exit("nemf_tools.direct: need training and validation clips under %s" % args.data)
    t0 = time.time()
    try:
        variants = nt.training_variants(args.time_warp, args.mirror and smap.has_mirror)
    except ValueError as e:
        p.error(str(e))
    clips = nt.load_clips(args.data, train_names, variants=variants, untwist=args.untwist, smap=smap)
    train_variants = [nt.variant_name(n, sp, mi) for n in train_names for sp, mi in variants]
    clips.update(nt.load_clips(args.data, val_names, smap=smap))
    skeleton = {"names": list(sk["names"]), "parents": list(sk["parents"]),
                "offsets": np.asarray(sk["offsets"], dtype=np.float64).tolist()}
    for n in train_names[:1] + val_names[:1]:
        if list(clips[n][0].parents) != skeleton["parents"]:
            sys.exit("nemf_tools.direct: clip %s has another hierarchy than the blob" % n)
    train = nt.WindowSet(clips, train_variants, args.stride, args.global_input, pad=True, parents=skeleton["parents"])
    val = nt.WindowSet(clips, val_names, WINDOW // 2, args.global_input, model_offsets=np.asarray(skeleton["offsets"]),
                       parents=skeleton["parents"])
    if len(val) == 0:
        sys.exit("nemf_tools.direct: the validation clips are shorter than a window")
    print("data: %d training clips (%d windows), %d validation clips (%d windows); %.1f s" % (
        len(train_names), len(train), len(val.names), len(val), time.time() - t0))

    d = Direct(args, tensors, skeleton)
    if args.refine > 0 and args.lambda_z > 0.0:
        t1 = time.time()
        d.set_targets(val)
        d.set_targets(train)
        print("targets: the oracle's z refined by %d steps for %d + %d windows; %.1f s" % (
            args.refine, len(train), len(val), time.time() - t1))
    d.measure_z_scale(train, torch.Generator().manual_seed(args.seed + 1))
    params = list(d.lenm.parameters()) + list(d.genm.parameters())
    opt = torch.optim.Adam(params, lr=args.lr, weight_decay=args.weight_decay)
    initial = d.validate(val)
    best = dict(initial, iteration=0)
    best_state = (d.lenm.state_dict(), d.genm.state_dict())
    best_state = tuple({k: v.clone() for k, v in s.items()} for s in best_state)
    score = lambda v: v["gap30_direct_cm"] + v["every20_direct_cm"]  # noqa: E731
    gen = torch.Generator().manual_seed(args.seed)
    n = len(train)
    perm, cursor = torch.randperm(n, generator=gen), 0
    start, budget, it = time.time(), args.minutes * 60, 0
    d.modes(True)
    with open(os.path.join(args.out, "loss_log.csv"), "w", newline="") as logf:
        log = csv.writer(logf)
        log.writerow(["iteration", "seconds", "lr", "total", "rot", "root", "pos", "root_vel", "height", "contacts", "z",
                      "val_gap30_direct_cm", "val_every20_direct_cm"])
        while it < args.iterations and time.time() - start < budget:
            if cursor + args.batch > n:
                perm, cursor = torch.randperm(n, generator=gen), 0
            idx = perm[cursor:cursor + args.batch]
            cursor += args.batch
            b = train.batch(idx)
            obs = inbetween_masks(idx.shape[0], gen)
            progress = min(1.0, max(it / args.iterations, (time.time() - start) / budget))
            lr = args.lr * (args.lr_final + (1 - args.lr_final) * 0.5 * (1 + math.cos(math.pi * progress)))
            for g in opt.param_groups:
                g["lr"] = lr
            z_l, z_g = d.encode(b, obs)
            terms, loss = d.losses(b, z_l, z_g, args.lambda_z, args.lambda_decode,
                                   d.target(train, idx, b) if args.lambda_z > 0.0 else None)
            opt.zero_grad()
            loss.backward()
            opt.step()
            it += 1
            row = [it, round(time.time() - start, 2), "%.3g" % lr, float(loss)] + \
                  [float(terms[k]) for k in ("rot", "root", "pos", "root_vel", "height", "contacts", "z")]
            if it % args.val_every == 0 or it == args.iterations:
                v = d.validate(val)
                row += [v["gap30_direct_cm"], v["every20_direct_cm"]]
                if score(v) < score(best):
                    best = dict(v, iteration=it)
                    best_state = tuple({k: t.clone() for k, t in m.state_dict().items()} for m in (d.lenm, d.genm))
            log.writerow(row)
            sys.stderr.write("\rit %d  loss %.4f  pos %.2f cm  best gap30 %.2f / every20 %.2f cm  %.0f s" % (
                it, float(loss), 100 * float(terms["pos"]), best["gap30_direct_cm"], best["every20_direct_cm"],
                time.time() - start))
    sys.stderr.write("\n")
    minutes = (time.time() - start) / 60
    last = d.validate(val)
    if score(last) < score(best):
        best = dict(last, iteration=it)
        best_state = tuple({k: t.clone() for k, t in m.state_dict().items()} for m in (d.lenm, d.genm))
    kept = dict(last, iteration=it)
    if args.keep == "best":
        d.lenm.load_state_dict(best_state[0])
        d.genm.load_state_dict(best_state[1])
        kept = best
    blob_path = os.path.join(args.out, "model.nemf")
    size = write_blob(args.blob, raw, d, blob_path) if args.hidden_input == "slerp" else 0
    if not size:
        blob_path = None
    report = {"command": " ".join([COMMAND] + (argv if argv is not None else sys.argv[1:])),
              "blob": args.blob, "iterations": it, "training_minutes": round(minutes, 2),
              "initial": initial, "best": best, "last": dict(last, iteration=it), "kept": args.keep,
              "metric": "hidden-frame position error (cm): mean over hidden frames x joints of |p - p_true|, "
                        "root-relative and root-orientation-free, p_true = FK of the true rotations on the "
                        "model's skeleton; gap30 = frames 49..78 hidden, every20 = keyframes 0, 20, .., 120, 127",
              "train_clips": train_names, "validation_clips": val.names, "train_windows": len(train),
              "validation_windows": len(val), "seed": args.seed, "threads": args.threads,
              "config": {k: getattr(args, k) for k in ("batch", "lr", "lr_final", "weight_decay", "lambda_local_rot",
                                                       "lambda_z", "lambda_decode", "refine", "refine_lr", "stride", "mirror", "time_warp", "hidden_input", "keep", "untwist", "val_every",
                                                       "smoke", "data", "validation")},
              "out_blob": blob_path, "out_blob_bytes": size}
    with open(os.path.join(args.out, "direct_report.json"), "w") as f:
        json.dump(report, f, indent=2)
    print("%d iterations in %.1f min; kept %s (iteration %d): gap 30 %.3f cm (SLERP %.3f, plain encoders %.3f, "
          "oracle %.3f; z error %.3f, plain %.3f), keyframes every 20 %.3f cm (SLERP %.3f, plain encoders %.3f, "
          "oracle %.3f; z error %.3f, plain %.3f); wrote %s (%d bytes)" % (
              it, minutes, args.keep, kept["iteration"], kept["gap30_direct_cm"], kept["gap30_slerp_cm"],
              kept["gap30_plain_encoders_cm"], kept["gap30_oracle_cm"], kept["gap30_direct_z_error"],
              kept["gap30_plain_encoders_z_error"], kept["every20_direct_cm"], kept["every20_slerp_cm"],
              kept["every20_plain_encoders_cm"], kept["every20_oracle_cm"], kept["every20_direct_z_error"],
              kept["every20_plain_encoders_z_error"], blob_path, size))
    return 0


if __name__ == "__main__":
    sys.exit(main())
