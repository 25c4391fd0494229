"""Fit a latent prior to a model's training windows and write a copy of the blob with it (the PRIO section,
weights_format.md §12), which `nemf sample` then draws from instead of N(0, I).

  /usr/bin/python3 -m nemf_tools.prior MODEL.nemf --data DIR -o OUT.nemf [--kind lowrank] [--rank 16]

Every 128-frame window of the training clips (every clip under --data that --validation does not name; the
same split as nemf_tools.train) at --stride frames is encoded with the blob's own encoders (z = [mu_l, mu_g],
the encoders' means, in PyTorch with nemf_tools.train's modules), and a Gaussian is fitted to those latents:

* diag:    mean and per-dimension standard deviation (rank 0).
* lowrank: the sample covariance C's top --rank eigenvectors v_i with eigenvalues l_i as factor rows
           sqrt(l_i) v_i, and per-dimension scales sqrt(max(C_ii - sum_i l_i v_i^2, 0)) for the rest, so the
           prior's variances equal the latents' (a probabilistic-PCA-like fit; 4 dim (2 + rank) + 32 bytes).
* full:    the Cholesky factor L of C + 1e-6 I as factor = L^T (rank = dim, scales 0): the full covariance.

The section holds mean, scale and factor in f32 (z = mean + scale * e + factor^T u, e ~ N(0, I_dim),
u ~ N(0, I_rank)). --max-bytes refuses a section larger than the given size (the blob's size budget).
"""
import argparse
import json
import os
import sys
import types

import numpy as np
import torch

from . import blob as nb
from . import motion as nm
from . import skeleton_map as nsm
from . import train as nt

KINDS = ("diag", "lowrank", "full")


def load_model(path):
    """(Trainer in eval mode with the blob's decoder and encoders, read_blob dict, skeleton dict) of a blob."""
    args = types.SimpleNamespace(init_blob=path, init_logvar=0.0, dropout=0.0, lr=1e-4, weight_decay=0.0,
                                 bf16=False)
    tensors, sk = nt.read_init_blob(args)
    skeleton = {"names": list(sk["names"]), "parents": list(sk["parents"]),
                "offsets": np.asarray(sk["offsets"], dtype=np.float64).tolist()}
    tr = nt.Trainer(args, skeleton, nt.blob_stats(tensors))
    nt.load_blob_weights(tr, tensors, 0.0)
    tr.train_mode(False)
    with open(path, "rb") as f:
        info = nb.read_blob(f.read())
    return tr, info, skeleton


def resolve_split(data, skeleton_map="", validation=""):
    """(smap, training clip names, validation clip names) under `data`, with nemf_tools.train's defaults: the
    map from the first clip (bandai when its root is joint_Root, else cmu) and VALIDATION_CLIPS (CMU) or
    BANDAI_VALIDATION as the validation patterns."""
    names = nt.list_clips(data)
    if not names:
        raise SystemExit("nemf_tools.prior: no .bvh files under %s" % data)
    if not skeleton_map:
        first = nm.read_bvh(os.path.join(data, names[0] + ".bvh"))
        skeleton_map = "bandai" if first.names[0] == "joint_Root" else "cmu"
    smap = nsm.load(skeleton_map)
    if not validation:
        validation = ",".join(nt.VALIDATION_CLIPS) if smap.name == "cmu-cgspeed" else nt.BANDAI_VALIDATION
    val = [n for n in names if nt.is_validation(n, validation)]
    train = [n for n in names if n not in val]
    return smap, train, val


def window_set(tr, clips, names, stride, skeleton):
    """nemf_tools.train.WindowSet of `names` at `stride` with pos_model (FK on the model's offsets)."""
    return nt.WindowSet(clips, names, stride, "orient" if tr.stats["global_mean"].numel() == 6 else "orient_vel",
                        model_offsets=np.asarray(skeleton["offsets"]), parents=skeleton["parents"])


@torch.no_grad()
def encode_all(tr, ws, batch=64):
    """(N, z_l + z_g) float64: the encoders' means of every window of the WindowSet."""
    out = []
    for i in range(0, len(ws), batch):
        b = ws.batch(torch.arange(i, min(i + batch, len(ws))))
        z_l, z_g, _ = tr.encode(b, sample=False)
        out.append(torch.cat([z_l, z_g], dim=1).double().numpy())
    return np.concatenate(out) if out else np.zeros((0, 0))


def fit(Z, kind="lowrank", rank=16):
    """The PRIO dict (mean, scale, factor) of a Gaussian fitted to latents Z (N, dim); see the module doc."""
    Z = np.asarray(Z, dtype=np.float64)
    if kind not in KINDS:
        raise ValueError("kind must be one of " + ", ".join(KINDS))
    if Z.ndim != 2 or Z.shape[0] < 2:
        raise ValueError("need at least two latents to fit a prior")
    dim = Z.shape[1]
    mean = Z.mean(axis=0)
    C = np.cov(Z, rowvar=False, bias=True).reshape(dim, dim)
    if kind == "diag":
        return {"mean": mean, "scale": np.sqrt(np.diag(C)), "factor": np.zeros((0, dim))}
    if kind == "full":
        L = np.linalg.cholesky(C + 1e-6 * np.eye(dim))
        return {"mean": mean, "scale": np.zeros(dim), "factor": L.T.copy()}
    if not 0 <= rank <= dim:
        raise ValueError("rank must be in 0..%d" % dim)
    lam, V = np.linalg.eigh(C)  # ascending
    lam, V = np.clip(lam[::-1][:rank], 0.0, None), V[:, ::-1][:, :rank]
    factor = (V * np.sqrt(lam)).T  # (rank, dim)
    rest = np.diag(C) - (factor ** 2).sum(axis=0)
    return {"mean": mean, "scale": np.sqrt(np.clip(rest, 0.0, None)), "factor": factor}


def draw(prior, n, rng):
    """n latents (n, dim) from a PRIO dict with numpy's Generator `rng`: mean + scale * e + factor^T u."""
    mean, scale, factor = (np.asarray(prior[k], dtype=np.float64) for k in ("mean", "scale", "factor"))
    e = rng.standard_normal((n, mean.size))
    u = rng.standard_normal((n, factor.shape[0]))
    return mean + scale * e + u @ factor


def section_size(prior):
    return nb.PRIO_HEADER_SIZE + 4 * len(prior["mean"]) * (2 + len(prior["factor"]))


def main(argv=None):
    p = argparse.ArgumentParser(prog="nemf_tools.prior", description=__doc__.splitlines()[0])
    p.add_argument("model", help="model blob (.nemf) with both encoders")
    p.add_argument("--data", required=True, help="folder of BVH clips (subfolders included): the training data")
    p.add_argument("--skeleton-map", default="", help="skeleton map (default: as nemf_tools.train picks it)")
    p.add_argument("--validation", default="", help="comma-separated file-name patterns of the clips left out "
                   "(default: nemf_tools.train's)")
    p.add_argument("--stride", type=int, default=16, help="frames between training windows (default 16)")
    p.add_argument("--kind", choices=KINDS, default="lowrank")
    p.add_argument("--rank", type=int, default=16, help="factor rows of --kind lowrank (default 16)")
    p.add_argument("--untwist", action="store_true", help="the training clean-up motion.untwist_half_turns on the "
                   "clips before encoding (as nemf_tools.train --untwist)")
    p.add_argument("--max-bytes", type=int, default=0, help="refuse a PRIO section larger than this (0: no limit)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("-o", "--output", required=True, help="the blob with the PRIO section")
    p.add_argument("--json", default="", help="also write the fitted prior's summary here")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    tr, info, skeleton = load_model(args.model)
    smap, train_names, _ = resolve_split(args.data, args.skeleton_map, args.validation)
    clips = nt.load_clips(args.data, train_names, untwist=args.untwist, smap=smap)
    ws = window_set(tr, clips, train_names, args.stride, skeleton)
    Z = encode_all(tr, ws)
    if Z.shape[0] < 2:
        sys.exit("nemf_tools.prior: fewer than two training windows")
    prior = fit(Z, args.kind, args.rank)
    size = section_size(prior)
    if args.max_bytes and size > args.max_bytes:
        sys.exit("nemf_tools.prior: the PRIO section would be %d bytes, over --max-bytes %d" % (size, args.max_bytes))
    with open(args.model, "rb") as f:
        raw = f.read()
    extra = []  # sections nb.read_blob does not parse (FXPT) are copied as they are
    for k, (o, s, sver) in info["unknown_sections"].items():
        if sver != 1:
            sys.exit("nemf_tools.prior: cannot copy section %s of layout version %d" % (k, sver))
        extra.append((k.encode("latin-1"), raw[o:o + s]))
    out = nb.rewrite_blob(info, [(e["name"], info["stored"][e["name"]]) for e in info["tensor_entries"]],
                          extra_sections=extra, prior=prior)
    nb.read_blob(out)
    with open(args.output, "wb") as f:
        f.write(out)
    summary = {"model": args.model, "kind": args.kind, "rank": int(len(prior["factor"])), "windows": int(Z.shape[0]),
               "clips": len(ws.names), "stride": args.stride, "section_bytes": size, "blob_bytes": len(out),
               "latent_std_mean": float(np.sqrt(np.diag(np.cov(Z, rowvar=False))).mean()),
               "latent_mean_norm": float(np.linalg.norm(Z.mean(axis=0)))}
    print("fitted a %s prior (rank %d) to %d windows of %d clips: PRIO %d bytes, %s %d bytes" % (
        args.kind, summary["rank"], Z.shape[0], len(ws.names), size, args.output, len(out)))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(summary, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
