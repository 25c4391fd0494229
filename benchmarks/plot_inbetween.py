#!/usr/bin/python3
"""Plot benchmarks/inbetween_eval's JSON: L2P, L2Q, NPSS and foot skating per setting and method.

    /usr/bin/python3 benchmarks/plot_inbetween.py RESULT.json -o inbetween.png [RESULT2.json ...]

Several JSON files are merged (e.g. a baseline run and a later NeMF run); a (setting, method) pair that
appears twice keeps the last file's numbers.
"""
import argparse
import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="+", help="inbetween_eval --json output(s)")
    ap.add_argument("-o", "--output", required=True, help="PNG to write")
    args = ap.parse_args()

    rows = {}
    for path in args.results:
        with open(path) as f:
            data = json.load(f)
        for r in data["results"]:
            name = r["method"] + (f" ({r['iterations']} it)" if r["method"].startswith("nemf") else "")
            rows[(r["mode"], r["value"], name)] = r
    methods = sorted({k[2] for k in rows})
    metrics = [("l2p", "L2P"), ("l2q", "L2Q"), ("npss", "NPSS"), ("foot_skating_cm", "foot skating (cm)")]
    fig, axes = plt.subplots(2, len(metrics), figsize=(4.2 * len(metrics), 7), squeeze=False)
    for row, (mode, xlabel) in enumerate((("gap", "gap length (frames)"), ("every", "keyframe interval (frames)"))):
        for col, (key, title) in enumerate(metrics):
            ax = axes[row][col]
            for m in methods:
                pts = sorted((k[1], r[key]) for k, r in rows.items() if k[0] == mode and k[2] == m)
                if pts:
                    ax.plot([p[0] for p in pts], [p[1] for p in pts], marker="o", label=m)
            if key == "foot_skating_cm":
                gt = sorted({(k[1], r["foot_skating_gt_cm"]) for k, r in rows.items() if k[0] == mode})
                if gt:
                    ax.plot([p[0] for p in gt], [p[1] for p in gt], "k--", label="ground truth")
            ax.set_title(f"{title}, {mode}")
            ax.set_xlabel(xlabel)
            ax.grid(alpha=0.3)
            if row == 0 and col == 0 or key == "foot_skating_cm":
                ax.legend(fontsize=8)
    fig.suptitle("In-betweening on the validation clips (lower is better)")
    fig.tight_layout()
    fig.savefig(args.output, dpi=110)
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
