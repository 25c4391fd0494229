"""Single-motion fitting (nemf_tools.fit, defaults) at 128, 256 and 512 frames of CMU clips, each fit decoded by
`nemf decode MODEL --fps F -o OUT.bvh` at 30, 60 and 120 fps: the fit's errors, CPU time, blob and BVH sizes,
the decode cost per frame and the mean joint speed (world positions) at each rate. Prints a markdown table.

    PYTHONPATH=tools/python /usr/bin/python3 benchmarks/fit_eval.py --nemf build/release/tools/nemf [--json OUT.json]
        [--data DIR --cases CLIP:FRAMES,...]

Clips (default, ../shared/data/mocap/cmu_mb): 05_01 (walk, 128 frames), 01_01 (jumps, 256), 01_08 (climb, 512).
`--bandai` is --data ../shared/data/mocap/bandai with BANDAI_CASES: two validation walks (128 and 256 frames) and
the dance, the only Bandai clip of 512 frames or more (a training clip; single-motion fitting has no held-out data). Joint speeds are in m/s whatever the BVH's unit (the blob's skeleton map gives it).
"""
import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CASES = [("05_01", 128), ("01_01", 256), ("01_08", 512)]
BANDAI_CASES = [("dataset-1/dataset-1_walk_proud_001", 128), ("dataset-2/dataset-2_walk_elderly_008", 256),
                ("dataset-1/dataset-1_dance-short_normal_001", 512)]  # the only clip of 512 frames or more


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--nemf", required=True, help="the nemf command-line tool")
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "mocap" / "cmu_mb"), help="folder of the clips")
    ap.add_argument("--json", help="all reports as one JSON file")
    ap.add_argument("--cases", default="", help="CLIP:FRAMES,... under --data (default: the CMU cases)")
    ap.add_argument("--bandai", action="store_true", help="the Bandai Namco cases (see the top of the file)")
    ap.add_argument("--fit-args", default="", help="extra arguments for nemf_tools.fit, space-separated (default: none)")
    args = ap.parse_args(argv)
    from nemf_tools import blob as nb
    from nemf_tools import motion as nm
    cases = CASES
    if args.bandai:
        cases = BANDAI_CASES
        if "--data" not in (argv if argv is not None else sys.argv[1:]):
            args.data = str(ROOT.parent / "shared" / "data" / "mocap" / "bandai")
    if args.cases:
        cases = [(c.rsplit(":", 1)[0], int(c.rsplit(":", 1)[1])) for c in args.cases.split(",")]
    env = dict(os.environ, PYTHONPATH=str(ROOT / "tools" / "python"))
    rows, out = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for clip, frames in cases:
            blob, rep = os.path.join(tmp, "f.nemf"), os.path.join(tmp, "f.json")
            subprocess.run(["/usr/bin/python3", "-m", "nemf_tools.fit", os.path.join(args.data, clip + ".bvh"), "-o", blob,
                            "--frames", str(frames), "--report", rep] + args.fit_args.split(), check=True, env=env, stdout=subprocess.DEVNULL)
            r = json.load(open(rep))
            smap = nb.read_blob(open(blob, "rb").read()).get("skeleton_map")
            unit = float(json.loads(smap).get("unit_to_metres", 1.0)) if smap else 1.0  # BVH units -> metres
            speeds, cost = {}, {}
            for fps in (30, 60, 120):
                bvh = os.path.join(tmp, "d.bvh")
                res = subprocess.run([args.nemf, "decode", blob, "--fps", str(fps), "--seconds", str(frames / 30.0), "-o", bvh],
                                     check=True, capture_output=True, text=True)
                cost[fps] = float(re.search(r"decode ([0-9.]+) ms per frame", res.stdout).group(1))
                p = nm.to_poses(nm.read_bvh(bvh))
                w = nm.world_positions(p)
                speeds[fps] = float(np.linalg.norm(np.diff(w, axis=0), axis=-1).mean() * fps * unit)
            spread = max(speeds.values()) / min(speeds.values()) - 1.0
            r.update(speeds_m_s=speeds, decode_ms_per_frame=cost, speed_spread=spread)
            out.append(r)
            rows.append("| %s | %d | %.3f | %.3f | %.3f | %.2f | %.0f | %d | %d | %s | %.1f %% | %.4f |" % (
                clip, frames, r["mpe_cm"], r["mre_deg"], r["moe_deg"], r["mte_cm"], r["cpu_seconds"], r["blob_bytes"],
                r["bvh_bytes"], " / ".join("%.3f" % speeds[f] for f in (30, 60, 120)), 100 * spread, cost[30]))
    print("| clip | frames | MPE cm | MRE deg | MOE deg | MTE cm | CPU s | blob bytes | BVH bytes (whole clip) | "
          "joint speed m/s at 30 / 60 / 120 fps | spread | decode ms/frame |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
