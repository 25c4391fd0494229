"""Draw BVH motions side by side: onion-skin skeleton frames and the root trajectory seen from above.

    /usr/bin/python3 -m nemf_tools.plot A.bvh [B.bvh ...] -o OUT.png [--labels "ground truth,reconstruction"]
                                          [--frames 8] [--up y|z] [--seconds S] [--paths ,R1.json,R2.json]

Each BVH gets one column: the top panel shows --frames poses spread evenly over the clip (older poses
fainter, drawn side-on: horizontal axis = the clip's main direction of travel, vertical = up); the bottom
panel shows the root path on the ground plane with the first frame marked, the onion-skin poses seen from above,
and with --paths the target path of a `nemf renavigate --report` (dashed; one report per file, empty for none;
its metres are converted with --metres-per-unit). Units are whatever the files use (CMU BVH: inches/0.45; nemf
output keeps the input's unit). Needs Debian's python3-matplotlib.
"""
import argparse
import json
import os
import sys

import numpy as np

from . import motion as nm


def load(path, seconds=None):
    clip = nm.read_bvh(path)
    p = nm.to_poses(clip)
    pos = nm.world_positions(p)
    if seconds is not None:
        pos = pos[: max(1, int(round(seconds * p.fps)))]
    return pos, p.parents, p.fps


def main(argv=None):
    ap = argparse.ArgumentParser(prog="nemf_tools.plot", description=__doc__.splitlines()[0])
    ap.add_argument("bvh", nargs="+")
    ap.add_argument("-o", "--output", required=True)
    ap.add_argument("--labels", default=None, help="comma-separated titles, one per file")
    ap.add_argument("--frames", type=int, default=8, help="poses per onion skin")
    ap.add_argument("--up", choices=("y", "z"), default="y", help="up axis of the files (CMU BVH: y)")
    ap.add_argument("--seconds", type=float, default=None, help="draw only the first S seconds")
    ap.add_argument("--paths", default=None, help="comma-separated nemf renavigate reports, one per file (empty: none)")
    ap.add_argument("--metres-per-unit", type=float, default=0.0254 / 0.45,
                    help="metres per unit of the files, for --paths (default: CMU BVH, 0.0254 / 0.45)")
    a = ap.parse_args(argv)
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("plot_motion: needs matplotlib (Debian: apt-get install python3-matplotlib)", file=sys.stderr)
        return 2
    labels = a.labels.split(",") if a.labels else [os.path.basename(b) for b in a.bvh]
    if len(labels) != len(a.bvh):
        print("plot_motion: %d labels for %d files" % (len(labels), len(a.bvh)), file=sys.stderr)
        return 2
    paths = a.paths.split(",") if a.paths else [""] * len(a.bvh)
    if len(paths) != len(a.bvh):
        print("plot_motion: %d --paths entries for %d files" % (len(paths), len(a.bvh)), file=sys.stderr)
        return 2
    try:
        motions = [load(b, a.seconds) for b in a.bvh]
        targets = []
        for r in paths:
            if not r:
                targets.append(None)
                continue
            with open(r) as f:
                report = json.load(f)
            try:
                pts = np.asarray(report["path"]["points"], dtype=np.float64)
            except (KeyError, TypeError, ValueError):
                pts = np.zeros((0,))
            if pts.ndim != 2 or pts.shape[1] != 2 or not np.all(np.isfinite(pts)):
                raise ValueError("%s: path.points is not a list of finite [x, z] pairs" % r)
            targets.append(pts / a.metres_per_unit)
    except (OSError, ValueError, KeyError) as e:
        print("plot_motion: %s" % e, file=sys.stderr)
        return 1
    up = 1 if a.up == "y" else 2
    ground = [i for i in range(3) if i != up]
    # One side-on axis for all columns: the first clip's main direction of travel on the ground plane.
    root = motions[0][0][:, 0][:, ground]
    d = root[-1] - root[0]
    if np.linalg.norm(d) < 1e-6:
        d = np.array([1.0, 0.0])
    d = d / np.linalg.norm(d)

    fig, axes = plt.subplots(2, len(motions), figsize=(4.5 * len(motions), 7.5), squeeze=False,
                             gridspec_kw={"height_ratios": [3, 2]})
    for col, ((pos, parents, fps), label) in enumerate(zip(motions, labels)):
        ax = axes[0][col]
        T = pos.shape[0]
        picks = np.linspace(0, T - 1, min(a.frames, T)).round().astype(int)
        side = pos[..., ground] @ d
        for k, f in enumerate(picks):
            alpha = 0.15 + 0.85 * (k + 1) / len(picks)
            for j, pj in enumerate(parents):
                if pj >= 0:
                    ax.plot([side[f, pj], side[f, j]], [pos[f, pj, up], pos[f, j, up]], color="C%d" % col, alpha=alpha,
                            lw=1.8)
        ax.set_title("%s\n%d frames at %g fps" % (label, T, fps))
        ax.set_aspect("equal")
        ax.set_xlabel("along the path")
        ax.set_ylabel("up")
        bx = axes[1][col]
        for k, f in enumerate(picks):
            alpha = 0.1 + 0.5 * (k + 1) / len(picks)
            for j, pj in enumerate(parents):
                if pj >= 0:
                    bx.plot([pos[f, pj, ground[0]], pos[f, j, ground[0]]], [pos[f, pj, ground[1]], pos[f, j, ground[1]]],
                            color="C%d" % col, alpha=alpha, lw=1.0)
        r = pos[:, 0][:, ground]
        bx.plot(r[:, 0], r[:, 1], color="C%d" % col)
        bx.plot(r[0, 0], r[0, 1], "o", color="k", ms=4)
        if targets[col] is not None:
            bx.plot(targets[col][:, 0], targets[col][:, 1], "--", color="k", lw=1.0, label="target path")
            bx.legend(loc="best", fontsize=8)
        bx.set_aspect("equal", adjustable="datalim")
        bx.set_title("root trajectory and poses (from above)")
    fig.tight_layout()
    fig.savefig(a.output, dpi=90)
    print("wrote %s" % a.output)
    return 0


if __name__ == "__main__":
    sys.exit(main())
