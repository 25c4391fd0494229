#!/usr/bin/env -S /usr/bin/python3
"""Train a generative NeMF (decoder + local and global encoders) on CMU BVH clips and convert it into a blob.

    /usr/bin/python3 tools/nemf_train.py --out DIR [--data DIR] [--minutes M] [--iterations N] [--seed S]
                                         [--hidden 256] [--z-local 128] [--z-global 32] [--smoke]

What it does (reference §3, §5, §6.3, scaled down to 2 CPU cores):
* data: every BVH under --data (default ../shared/data/mocap/cmu_mb) through tools/nemf_motion.py
  (drop the T-pose frame, resample to 30 fps, the documented 21-joint subset, metres, root factored out,
  the features of §5.3); 128-frame windows (stride 8 for training). Validation = whole clips, never trained
  on (VALIDATION_CLIPS: 8 clips, 7 kinds; CMU's run clips are shorter than one window).
* model: NeuralMotionField(hidden, z_l, z_g, bandwidth 7, 11 blocks, local head on block 7 -> 6J channels,
  global head -> 18 channels = root orientation 6D, root velocity 3, root height 1, 8 contact logits: the
  authors' output_trans variant). Encoders: the residual-block structure of the authors' GlobalEncoder
  (§3.5) for both, local input [pos, velocity, global_xform, angular] per joint (15·J channels, §3.1),
  global input root_orient (6), each standardised with the training-set statistics (§5.4).
* loss: 1·geo(root orientation) + 1·geo(joint rotations) + 10·L1(positions) + 1·L1(root velocity)
  + 1·L1(root height) + 0.5·BCE(contacts) + lambda_kl·β·KL, β warmed up linearly over the first
  --kl-warmup fraction of the iterations (§6.3's one-off warm-up). Adam with weight decay.
* every --val-every iterations: validation MPE (cm) and MRE (degrees) of encode-then-decode on the
  validation windows (z = mu); the best is kept.
* outputs in --out: nemf.pth, local_encoder.pth, global_encoder.pth, stats.npz, skeleton.json, loss_log.csv,
  train_report.json, and model.nemf (through tools/nemf_convert.py, encoders and statistics included).
Deterministic under --seed on one machine (fixed thread count, seeded shuffling and sampling).
"""
import argparse
import csv
import json
import math
import os
import sys
import time

import numpy as np
import torch
import torch.nn.functional as F

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import nemf_convert  # noqa: E402
import nemf_encoders as ne  # noqa: E402
import nemf_motion as nm  # noqa: E402
import nemf_reference as ref  # noqa: E402

WINDOW = 128
FPS = 30.0
# Held out, whole clips: climb, jump, walk (x2), dance, basketball, upper-body, turn/navigate.
VALIDATION_CLIPS = ["01_08", "01_01", "05_01", "07_05", "05_02", "06_02", "02_09", "06_11"]
GLOBAL_OUT = 18  # root orientation 6, root velocity 3, root height 1, contacts 8


def load_clips(data_dir, names=None, cache_dir=None):
    """name -> (poses, features) for every BVH (or the given names) under data_dir."""
    files = sorted(f[:-4] for f in os.listdir(data_dir) if f.endswith(".bvh"))
    if names is not None:
        files = [f for f in files if f in names]
    clips = {}
    for i, name in enumerate(files):
        cache = os.path.join(cache_dir, name + ".npz") if cache_dir else None
        p, feats = nm.prepare_cmu(nm.read_bvh(os.path.join(data_dir, name + ".bvh")), fps=FPS)
        clips[name] = (p, feats)
        sys.stderr.write("\rpreparing clips %d/%d" % (i + 1, len(files)))
    sys.stderr.write("\n")
    return clips


def local_input(f):
    """(T, 15·J) frame-major: per joint [pos 3, velocity 3, global_xform 6, angular 3] (reference §3.1)."""
    T, J = f["pos"].shape[:2]
    return np.concatenate([f["pos"], f["velocity"], f["global_xform"], f["angular"]], axis=-1).reshape(T, J * 15)


def windows(clips, names, stride):
    """Stacked 128-frame windows of the arrays the model and the loss need."""
    out = {k: [] for k in ("x_l", "x_g", "rot", "pos", "root", "root_vel", "height", "contacts")}
    for name in names:
        _, f = clips[name]
        T = f["pos"].shape[0]
        xl, xg = local_input(f), f["root_orient"]
        rot = f["global_xform"]
        for s in range(0, T - WINDOW + 1, stride):
            e = s + WINDOW
            out["x_l"].append(xl[s:e])
            out["x_g"].append(xg[s:e])
            out["rot"].append(rot[s:e])
            out["pos"].append(f["pos"][s:e])
            out["root"].append(f["root_orient"][s:e])
            out["root_vel"].append(f["root_vel"][s:e])
            out["height"].append(f["height"][s:e, 0])
            out["contacts"].append(f["contacts"][s:e])
    return {k: torch.tensor(np.stack(v), dtype=torch.float32) for k, v in out.items() if v}


def six_to_mat(x):
    return ref.rotation_6d_to_matrix(x)


def geodesic(a, b):
    """Mean angle (radians) between rotation batches, acos clamped at ±(1 − 1e-7) as reference §6.2."""
    m = a @ b.transpose(-1, -2)
    c = (m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2] - 1) / 2
    return torch.acos(c.clamp(-1 + 1e-7, 1 - 1e-7))


class Trainer:
    def __init__(self, args, skeleton, stats):
        self.args = args
        self.parents = skeleton["parents"]
        self.offsets = torch.tensor(skeleton["offsets"], dtype=torch.float32)
        J = len(self.parents)
        self.J = J
        self.decoder = ref.NeuralMotionField(args.hidden, args.z_local, args.z_global, 7, 6 * J, GLOBAL_OUT)
        c = args.encoder_channels
        self.lenc = ne.GlobalEncoder((15 * J, c, c, c, c), z=args.z_local, frames=WINDOW)
        self.genc = ne.GlobalEncoder((6, c // 4, c // 4, c // 4, c // 4), z=args.z_global, frames=WINDOW)
        self.stats = {k: torch.tensor(v, dtype=torch.float32) for k, v in stats.items()}
        params = list(self.decoder.parameters()) + list(self.lenc.parameters()) + list(self.genc.parameters())
        self.opt = torch.optim.Adam(params, lr=args.lr, weight_decay=args.weight_decay)
        t = torch.arange(WINDOW, dtype=torch.float32) / WINDOW * 2 - 1
        self.t = t.reshape(1, WINDOW, 1)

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
        local, glob = self.decoder(self.t.expand(B, -1, -1), z_l, z_g)
        G = six_to_mat(local.reshape(B, WINDOW, self.J, 6))
        eye = torch.eye(3).expand(B, WINDOW, 1, 3, 3)
        G = torch.cat([eye, G[:, :, 1:]], dim=2)  # root := identity (root_transform)
        pos = [torch.zeros(B, WINDOW, 3)]
        for j in range(1, self.J):
            p = self.parents[j]
            pos.append(pos[p] + G[:, :, p] @ self.offsets[j])
        return G, torch.stack(pos, dim=2), glob

    def losses(self, b, sample=True):
        z_l, z_g, kl = self.encode(b, sample)
        G, pos, glob = self.decode(z_l, z_g)
        rot_gt = six_to_mat(b["rot"])
        root_gt = six_to_mat(b["root"])
        terms = {
            "rot": geodesic(G, rot_gt).mean(),
            "root": geodesic(six_to_mat(glob[..., 0:6]), root_gt).mean(),
            "pos": (pos - b["pos"]).abs().mean(),
            "root_vel": (glob[..., 6:9] - b["root_vel"]).abs().mean(),
            "height": (glob[..., 9] - b["height"]).abs().mean(),
            "contacts": F.binary_cross_entropy_with_logits(glob[..., 10:18], b["contacts"]),
            "kl": kl,
        }
        return terms, G, pos

    def total(self, terms, beta):
        return (terms["rot"] + terms["root"] + 10 * terms["pos"] + terms["root_vel"] + terms["height"]
                + 0.5 * terms["contacts"] + self.args.lambda_kl * beta * terms["kl"])

    @torch.no_grad()
    def validate(self, val):
        n = val["pos"].shape[0]
        mpe = mre = 0.0
        loss = 0.0
        for s in range(0, n, 16):
            b = {k: v[s:s + 16] for k, v in val.items()}
            terms, G, pos = self.losses(b, sample=False)
            loss += float(self.total(terms, 0.0)) * b["pos"].shape[0]
            mpe += float((pos - b["pos"]).norm(dim=-1).mean()) * b["pos"].shape[0]
            # MRE on local rotations of joints 1.. (reference §8.1): L = inv(G_parent) G.
            Ggt = six_to_mat(b["rot"])
            err = 0.0
            for j in range(1, self.J):
                p = self.parents[j]
                L = G[:, :, p].transpose(-1, -2) @ G[:, :, j]
                Lgt = Ggt[:, :, p].transpose(-1, -2) @ Ggt[:, :, j]
                err += float(geodesic(L, Lgt).mean())
            mre += err / (self.J - 1) * b["pos"].shape[0]
        return {"loss": loss / n, "mpe_cm": 100 * mpe / n, "mre_deg": math.degrees(mre / n)}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True)
    p.add_argument("--data", default=os.path.join(HERE, "..", "..", "shared", "data", "mocap", "cmu_mb"))
    p.add_argument("--minutes", type=float, default=55.0, help="wall-clock budget for the optimisation")
    p.add_argument("--iterations", type=int, default=1000000, help="iteration cap (whichever ends first)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--hidden", type=int, default=256)
    p.add_argument("--z-local", type=int, default=128)
    p.add_argument("--z-global", type=int, default=32)
    p.add_argument("--encoder-channels", type=int, default=128)
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--weight-decay", type=float, default=1e-5)
    p.add_argument("--lambda-kl", type=float, default=1e-4)
    p.add_argument("--kl-warmup", type=float, default=0.25, help="fraction of the iterations for the β warm-up")
    p.add_argument("--val-every", type=int, default=250)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--smoke", action="store_true", help="a few clips, a tiny model, a few iterations (CI)")
    args = p.parse_args(argv)
    if args.smoke:
        args.hidden, args.z_local, args.z_global, args.encoder_channels = 16, 8, 4, 16
        args.iterations, args.val_every, args.batch = 4, 2, 4

    torch.manual_seed(args.seed)
    np.random.seed(args.seed)
    torch.set_num_threads(args.threads)
    torch.use_deterministic_algorithms(True)
    os.makedirs(args.out, exist_ok=True)
    t0 = time.time()

    names = sorted(f[:-4] for f in os.listdir(args.data) if f.endswith(".bvh"))
    val_names = [n for n in VALIDATION_CLIPS if n in names]
    train_names = [n for n in names if n not in VALIDATION_CLIPS]
    if args.smoke:
        val_names, train_names = val_names[:1], [n for n in train_names if n in ("02_05", "05_02", "06_13")][:2]
    clips = load_clips(args.data, set(val_names + train_names))
    long_enough = lambda n: clips[n][1]["pos"].shape[0] >= WINDOW  # noqa: E731
    skipped = [n for n in train_names + val_names if not long_enough(n)]
    train_names = [n for n in train_names if long_enough(n)]
    val_names = [n for n in val_names if long_enough(n)]
    train = windows(clips, train_names, 8)
    val = windows(clips, val_names, WINDOW // 2)
    poses = clips[train_names[0]][0]
    skeleton = {"names": poses.names, "parents": poses.parents, "offsets": np.asarray(poses.offsets).tolist(),
                "up": "y"}
    # Statistics over the training frames only (§5.4: population std, exact zeros -> 1).
    all_l = np.concatenate([local_input(clips[n][1]) for n in train_names])
    all_g = np.concatenate([clips[n][1]["root_orient"] for n in train_names])

    def mean_std(x):
        m, s = x.mean(0), x.std(0)
        s[s == 0] = 1.0
        return m, s
    lm, ls = mean_std(all_l)
    gm, gs = mean_std(all_g)
    stats = {"local_mean": lm, "local_std": ls, "global_mean": gm, "global_std": gs}
    np.savez(os.path.join(args.out, "stats.npz"), **stats)
    with open(os.path.join(args.out, "skeleton.json"), "w") as f:
        json.dump(skeleton, f)
    print("data: %d training clips (%d windows), %d validation clips (%d windows), skipped (shorter than %d "
          "frames at 30 fps): %s; %.1f s" % (len(train_names), train["pos"].shape[0], len(val_names),
                                              val["pos"].shape[0], WINDOW, ", ".join(skipped) or "none",
                                              time.time() - t0))

    tr = Trainer(args, skeleton, stats)
    n = train["pos"].shape[0]
    gen = torch.Generator().manual_seed(args.seed)
    perm, cursor = torch.randperm(n, generator=gen), 0
    log_path = os.path.join(args.out, "loss_log.csv")
    best = None
    start = time.time()
    budget = args.minutes * 60
    warm = max(1, int(args.kl_warmup * min(args.iterations, 10 ** 9)))
    with open(log_path, "w", newline="") as logf:
        log = csv.writer(logf)
        log.writerow(["iteration", "seconds", "beta", "total", "rot", "root", "pos", "root_vel", "height",
                      "contacts", "kl", "val_loss", "val_mpe_cm", "val_mre_deg"])
        it = 0
        while it < args.iterations and time.time() - start < budget:
            if cursor + args.batch > n:
                perm, cursor = torch.randperm(n, generator=gen), 0
            idx = perm[cursor:cursor + args.batch]
            cursor += args.batch
            b = {k: v[idx] for k, v in train.items()}
            # Iteration-based warm-up when a cap is given, else time-based.
            frac = it / warm if args.iterations < 10 ** 6 else (time.time() - start) / (args.kl_warmup * budget)
            beta = min(1.0, 0.01 + frac)
            terms, _, _ = tr.losses(b)
            loss = tr.total(terms, beta)
            tr.opt.zero_grad()
            loss.backward()
            tr.opt.step()
            it += 1
            row = [it, round(time.time() - start, 2), round(beta, 4), float(loss)] + \
                  [float(terms[k]) for k in ("rot", "root", "pos", "root_vel", "height", "contacts", "kl")]
            if it % args.val_every == 0 or it == args.iterations:
                v = tr.validate(val)
                row += [v["loss"], v["mpe_cm"], v["mre_deg"]]
                if best is None or v["loss"] < best["loss"]:
                    best = dict(v, iteration=it)
                    torch.save(tr.decoder.state_dict(), os.path.join(args.out, "nemf.pth"))
                    torch.save(tr.lenc.state_dict(), os.path.join(args.out, "local_encoder.pth"))
                    torch.save(tr.genc.state_dict(), os.path.join(args.out, "global_encoder.pth"))
            log.writerow(row)
            elapsed = time.time() - start
            done = max(it / args.iterations, elapsed / budget)
            bar = "#" * int(30 * done) + "." * (30 - int(30 * done))
            sys.stderr.write("\r[%s] it %d  loss %.4f  pos %.2f cm  best val MPE %s  %.0f s" % (
                bar, it, float(loss), 100 * float(terms["pos"]),
                "%.2f cm" % best["mpe_cm"] if best else "-", elapsed))
    sys.stderr.write("\n")
    minutes = (time.time() - start) / 60
    if best is None:  # the budget ended before the first validation
        v = tr.validate(val)
        best = dict(v, iteration=it)
        torch.save(tr.decoder.state_dict(), os.path.join(args.out, "nemf.pth"))
        torch.save(tr.lenc.state_dict(), os.path.join(args.out, "local_encoder.pth"))
        torch.save(tr.genc.state_dict(), os.path.join(args.out, "global_encoder.pth"))

    load = lambda name: torch.load(os.path.join(args.out, name), map_location="cpu")  # noqa: E731
    conv = nemf_convert.build(load("nemf.pth"), WINDOW, FPS, skeleton, load("local_encoder.pth"),
                              load("global_encoder.pth"), WINDOW, joint_copies=[],
                              local_stats=(lm, ls), global_stats=(gm, gs))
    blob_path = os.path.join(args.out, "model.nemf")
    with open(blob_path, "wb") as f:
        f.write(conv.blob)
    report = {"command": " ".join(["/usr/bin/python3", "tools/nemf_train.py"] + (argv or sys.argv[1:])),
              "iterations": it, "training_minutes": round(minutes, 2), "best": best,
              "train_clips": train_names, "validation_clips": val_names, "skipped_clips": skipped,
              "blob_bytes": len(conv.blob), "parameters": conv.parameter_count, "seed": args.seed,
              "config": {k: getattr(args, k) for k in ("hidden", "z_local", "z_global", "encoder_channels", "batch",
                                                         "lr", "weight_decay", "lambda_kl", "kl_warmup")}}
    with open(os.path.join(args.out, "train_report.json"), "w") as f:
        json.dump(report, f, indent=2)
    print("trained %d iterations in %.1f min; best validation (iteration %d): MPE %.2f cm, MRE %.2f deg; "
          "wrote %s (%d bytes, %d parameters)" % (it, minutes, best["iteration"], best["mpe_cm"], best["mre_deg"],
                                                   blob_path, len(conv.blob), conv.parameter_count))
    return 0


if __name__ == "__main__":
    sys.exit(main())
