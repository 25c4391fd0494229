#!/usr/bin/env -S /usr/bin/python3
"""Draws the JSON records of benchmarks/run (--json FILE) as bar charts: per model and batch size, the
median ms per frame of nemf in every storage precision and of each peer (min-max as error bars), log scale.

    /usr/bin/python3 benchmarks/plot.py RESULTS.json -o PLOT.png

Needs python3-matplotlib (Debian's, importable by /usr/bin/python3).
"""
import argparse
import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

# "-inline": the same weights with the latent columns inside the rows (format v1 / v2 layout).
PRECISIONS = ("f32", "f32-inline", "f16", "bf16", "int16", "int8", "int8-inline", "int8-int16head", "int8-dynamic",
              "int8-int16head-dynamic", "int8-integer")
PEERS = ["onnxruntime", "pytorch", "eigen"]


def main():
    p = argparse.ArgumentParser()
    p.add_argument("json")
    p.add_argument("-o", "--output", required=True)
    args = p.parse_args()
    with open(args.json) as f:
        records = [r for r in json.load(f) if not r.get("skipped") and r.get("what", "heads") == "heads"
                   and r.get("best_of_runtime", True) and "round" not in r]
    models = [m for m in ("paper", "default", "small") if any(r["model"] == m for r in records)]
    batches = sorted({r["batch"] for r in records})
    if not models:
        raise SystemExit("plot.py: no measurement records in %s" % args.json)
    fig, axes = plt.subplots(len(models), len(batches), figsize=(5.5 * len(batches), 3.6 * len(models)), squeeze=False)
    for i, model in enumerate(models):
        for j, batch in enumerate(batches):
            ax = axes[i][j]
            labels, med, lo, hi, colors = [], [], [], [], []
            for prec in PRECISIONS:
                for r in records:
                    if r["runtime"] == "nemf" and r["model"] == model and r["batch"] == batch and r.get("precision") == prec:
                        labels.append("nemf\n" + prec.replace("-integer", "\nint-only").replace("-dynamic", "\n8-bit act")
                                      .replace("-inline", "\ninline").replace("-int16head", "\nhead i16"))
                        med.append(r["ms_per_frame_median"]), lo.append(r["ms_per_frame_min"]), hi.append(r["ms_per_frame_max"])
                        colors.append("tab:cyan" if prec.endswith("-inline") else "tab:blue")
            for peer in PEERS:
                for r in records:
                    if r["runtime"] == peer and r["model"] == model and r["batch"] == batch:
                        labels.append(peer.replace("onnxruntime", "ORT") + "\nf32")
                        med.append(r["ms_per_frame_median"]), lo.append(r["ms_per_frame_min"]), hi.append(r["ms_per_frame_max"])
                        colors.append("tab:gray")
            x = range(len(labels))
            ax.bar(x, med, color=colors, yerr=[[m - a for m, a in zip(med, lo)], [b - m for m, b in zip(med, hi)]],
                   capsize=2)
            ax.set_xticks(list(x))
            ax.set_xticklabels(labels, fontsize=7)
            ax.set_yscale("log")
            ax.set_ylabel("ms per frame")
            ax.set_title("%s model, batch %d" % (model, batch), fontsize=9)
            for k, v in enumerate(med):
                ax.text(k, v, ("%.3g" % v), ha="center", va="bottom", fontsize=6)
    fig.tight_layout()
    fig.savefig(args.output, dpi=120)
    print("wrote %s" % args.output)


if __name__ == "__main__":
    main()
