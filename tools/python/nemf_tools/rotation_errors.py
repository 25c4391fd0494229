"""Where a reconstruction's rotation error (the authors' src/evaluation.py MRE) lies: per joint of the model's CMU subset,
the error rotation E = R_true^T R_pred of the local (parent-relative) rotation split into twist about the
joint's bone and the swing that remains (E = swing · twist), with the mean signed twist (a constant bias,
as a calibration offset between capture subjects would give).

    /usr/bin/python3 -m nemf_tools.rotation_errors TRUTH.bvh RECON.bvh [--json OUT.json]

TRUTH is a raw CMU clip (T-pose frame 0), prepared as `nemf reconstruct` prepares it (frame 0 dropped,
resampled to RECON's frame rate, the 21-joint subset); RECON is `nemf reconstruct`'s output, whose frame i
is at i / fps from the truth's first frame after the T-pose. The bone axis of a joint is the offset of its
first descendant in the subset with a non-zero offset (breadth first), in the joint's own frame (BVH rest rotations are the identity); a leaf (Head,
hands, toes) uses its own offset, the direction of the bone that ends at it (for a hand: the forearm, so
its twist is pronation). Twist moves no joint of the subset (it spins the bone about itself), so positions
barely constrain it. A malformed file or a clip without the subset is an error message and exit code 2.
"""

import argparse
import json
import math
import sys

import numpy as np

from . import motion as nm


def swing_twist_deg(E, axis):
    """E (..., 3, 3) rotations, axis (3,): (total angle, signed twist about axis, swing angle) in degrees,
    with E = swing · twist (twist about `axis`, applied first). Quaternions are taken with w >= 0, so the
    twist lies in (-180, 180]."""
    a = np.asarray(axis, dtype=np.float64)
    n = np.linalg.norm(a)
    if not n > 0:
        raise ValueError("the twist axis has zero length")
    a = a / n
    q = nm.mat_to_quat(np.asarray(E, dtype=np.float64))
    w, v = q[..., 0], q[..., 1:]
    total = 2.0 * np.degrees(np.arctan2(np.linalg.norm(v, axis=-1), w))
    vt = v @ a
    twist = 2.0 * np.degrees(np.arctan2(vt, w))
    # swing = E · twist^-1; its quaternion is q · conj(q_twist), whose scalar part is (w² + vt²) / |q_twist|
    # and whose angle is 2 acos of that.
    swing = 2.0 * np.degrees(np.arccos(np.clip(np.sqrt(w * w + vt * vt), -1.0, 1.0)))
    return total, twist, swing


def bone_axes(p):
    """Per joint of Poses p: the axis its twist is measured about (see the module docstring)."""
    def children(j):
        return [k for k in range(len(p.names)) if p.parents[k] == j]
    axes = []
    for j in range(len(p.names)):
        axis, queue = None, children(j)
        while queue and axis is None:  # breadth first: zero-offset children (Neck under Spine1) are skipped
            k = queue.pop(0)
            if np.linalg.norm(p.offsets[k]) > 0:
                axis = p.offsets[k]
            queue += children(k)
        axes.append(axis if axis is not None else p.offsets[j])
    return axes


def rotation_errors(truth_clip, recon_clip):
    """{joint: {mre_deg, twist_deg, swing_deg, twist_bias_deg}} over the frames both have, and that count."""
    recon = nm.select_joints(nm.to_poses(recon_clip), nm.CMU_SUBSET)
    truth, _ = nm.prepare_cmu(truth_clip, fps=recon.fps)  # as reconstruct prepares it (metres: axes unchanged)
    T = min(truth.frames, recon.frames)
    if T < 1:
        raise ValueError("no frames to compare")
    if truth.names != recon.names:
        raise ValueError("the two files do not have the same joints")
    out = {}
    for j, axis in enumerate(bone_axes(truth)):
        if j == 0:
            continue  # the root's local rotation is factored out (MRE is over joints 1..J-1)
        if not np.linalg.norm(axis) > 0:
            raise ValueError(f"{truth.names[j]}: no bone to measure twist about")
        E = np.swapaxes(truth.rot[:T, j], -1, -2) @ recon.rot[:T, j]
        total, twist, swing = swing_twist_deg(E, axis)
        out[truth.names[j]] = {"mre_deg": float(total.mean()), "twist_deg": float(np.abs(twist).mean()),
                               "swing_deg": float(swing.mean()), "twist_bias_deg": float(twist.mean())}
    return out, T


def main(argv=None):
    ap = argparse.ArgumentParser(prog="nemf_tools.rotation_errors", description=__doc__.splitlines()[0])
    ap.add_argument("truth", help="raw CMU BVH (T-pose frame 0)")
    ap.add_argument("recon", help="nemf reconstruct output BVH")
    ap.add_argument("--json", help="write the numbers here too")
    args = ap.parse_args(argv)
    try:
        rows, frames = rotation_errors(nm.read_bvh(args.truth), nm.read_bvh(args.recon))
    except (OSError, ValueError) as e:  # nm.BVHError is a ValueError
        print(f"rotation_errors: {e}", file=sys.stderr)
        return 2
    print(f"{frames} frames; degrees, mean over frames (twist: |twist|; bias: signed mean twist)")
    print("%-14s %7s %7s %7s %7s" % ("joint", "MRE", "twist", "swing", "bias"))
    for name, r in rows.items():
        print("%-14s %7.2f %7.2f %7.2f %7.2f" % (name, r["mre_deg"], r["twist_deg"], r["swing_deg"], r["twist_bias_deg"]))
    mean = {k: sum(r[k] for r in rows.values()) / len(rows) for k in ("mre_deg", "twist_deg", "swing_deg")}
    print("%-14s %7.2f %7.2f %7.2f" % ("mean", mean["mre_deg"], mean["twist_deg"], mean["swing_deg"]))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump({"truth": args.truth, "recon": args.recon, "frames": frames, "per_joint": rows, "mean": mean}, f,
                      indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
