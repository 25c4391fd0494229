#!/usr/bin/env -S /usr/bin/python3
"""PyTorch peer of benchmarks/run: the reference decoder (nemf_tools.reference) on the same weights,
one thread, f32, no_grad; batch 1 (one forward per frame) and batch 128 (one forward over 128 t of one
clip). Prints one JSON record per measurement on stdout.

    PYTHONPATH=tools/python /usr/bin/python3 benchmarks/bench_torch.py --pth FILE --name NAME [--smoke] [--runs N] [--onnx OUT.onnx]

--onnx also exports the same graph for the ONNX Runtime peer (nemf_tools.export_onnx).
"""

import argparse
import json
import os
import statistics
import sys
import time

import torch

from nemf_tools import export_onnx as exp


def work(arch, sd_shapes):
    """Weights read and FLOPs of one frame of the naive network (what PyTorch runs)."""
    macs = sum(s[0] * s[1] for k, s in sd_shapes.items() if k.endswith(".weight") and len(s) == 2
               and (k.startswith("mlp.") and int(k.split(".")[1]) <= arch["last_layer"]
                    or k.startswith("local_linear") or (k.startswith("global_linear") and arch["z_g_size"] > 0)))
    return 4 * macs, 2 * macs


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--pth", required=True)
    p.add_argument("--name", required=True)
    p.add_argument("--smoke", action="store_true")
    p.add_argument("--runs", type=int, default=None)
    p.add_argument("--onnx", default=None)
    args = p.parse_args()
    torch.set_num_threads(1)
    model, arch = exp.load_reference(args.pth)
    if args.onnx:
        exp.export_onnx(model, arch, args.onnx)
    runs = args.runs or (3 if args.smoke else 15)
    frames1 = 4 if args.smoke else 32
    batch = 128
    g = torch.Generator().manual_seed(0)
    z_l = torch.randn(1, arch["z_l_size"], generator=g) if arch["z_l_size"] else None
    z_g = torch.randn(1, arch["z_g_size"], generator=g) if arch["z_g_size"] else None
    arch = dict(arch)
    arch["last_layer"] = len(model.mlp) - 1 if z_g is not None else arch["local_head_layer"]
    nbytes, flops = work(arch, {k: tuple(v.shape) for k, v in model.state_dict().items()})
    t_all = (torch.arange(batch, dtype=torch.float32) / 128.0 * 2.0 - 1.0).reshape(1, batch, 1)
    config = torch.__config__.show()
    blas = os.path.realpath("/usr/lib/x86_64-linux-gnu/libblas.so.3") if "BLAS_INFO=generic" in config else "builtin"
    with torch.no_grad():
        for bsz in (1, batch):
            frames = frames1 if bsz == 1 else batch
            ts = [t_all[:, i:i + 1, :] for i in range(frames)] if bsz == 1 else [t_all]

            def body():
                for t in ts:
                    model(t, z_l, z_g)
            body()
            per = []
            for _ in range(runs):
                t0 = time.perf_counter()
                body()
                per.append((time.perf_counter() - t0) * 1e3 / frames)
            rec = {"runtime": "pytorch", "model": args.name, "precision": "f32", "what": "heads", "batch": bsz,
                   "threads": 1, "ms_per_frame_median": statistics.median(per), "ms_per_frame_min": min(per),
                   "ms_per_frame_max": max(per), "runs": runs, "bytes_per_frame": nbytes / bsz,
                   "flops_per_frame": flops, "version": torch.__version__, "blas": blas,
                   "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE", "")}
            print(json.dumps(rec), flush=True)
            print("pytorch %s: batch %d %.4f ms/frame" % (args.name, bsz, rec["ms_per_frame_median"]), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
