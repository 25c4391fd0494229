"""Re-navigating on the shipped model's held-out walks: `nemf renavigate` along a 4 m line, a circle of
radius 1.5 m and sines of amplitude 0.5 m (periods 4 m and 2.5 m), 128 frames, with the nemf method (the tool's defaults) and the
reroot baseline, plain and with --lock-feet; prints a markdown table of trajectory error, style distance, foot skating and solve time per case.

    /usr/bin/python3 benchmarks/renavigate_eval.py --nemf build/release/tools/nemf [--iters N] [--json OUT.json]

The walks are, by default, the CMU validation walks of models/default.nemf (models/README.md: 05_01, 07_05), read from
../shared/data/mocap/cmu_mb; --model, --data and --clips name others (the Bandai Namco model's held-out walks:
--model models/bandai.nemf --data ../shared/data/mocap/bandai
--clips dataset-1/dataset-1_walk_proud_001,dataset-2/dataset-2_walk_normal_008).
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CLIPS = ["05_01", "07_05"]
PATHS = [("line 4 m", ["--line", "4"]), ("circle r 1.5 m", ["--circle", "1.5"]), ("sine a 0.5 m, period 4 m", ["--sine", "0.5,4"]),
         ("sine a 0.5 m, period 2.5 m", ["--sine", "0.5,2.5"])]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--nemf", required=True, help="the nemf command-line tool")
    ap.add_argument("--model", default=str(ROOT / "models" / "default.nemf"), help="model blob (default: the shipped one)")
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "mocap" / "cmu_mb"), help="folder of the walks")
    ap.add_argument("--clips", default=",".join(CLIPS), help="comma-separated clip names under --data (no .bvh)")
    ap.add_argument("--iters", type=int, default=None, help="Adam iterations (default: the tool's)")
    ap.add_argument("--extra", default="", help="more nemf renavigate flags for the nemf method, one string")
    ap.add_argument("--json", help="all reports as one JSON file")
    args = ap.parse_args(argv)
    rows, reports = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for clip in [c for c in args.clips.split(",") if c]:
            for name, flags in PATHS:
                case = {}
                for method, more in (("nemf", []), ("reroot", []), ("reroot+lock", ["--lock-feet"])):
                    rep = os.path.join(tmp, "r.json")
                    cmd = [args.nemf, "renavigate", args.model, os.path.join(args.data, clip + ".bvh"), "-o",
                           os.path.join(tmp, "o.bvh"), "--method", method.split("+")[0], "--report", rep] + flags + more
                    if args.iters is not None and method == "nemf":
                        cmd += ["--iters", str(args.iters)]
                    if method == "nemf":
                        cmd += args.extra.split()
                    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
                    with open(rep) as f:
                        case[method] = json.load(f)
                reports.append({"clip": clip, "path": name, **case})
                n, r, rl = (case[k]["measures"] for k in ("nemf", "reroot", "reroot+lock"))
                rows.append("| %s | %s | %.2f | %.2f | %.3f | %.3f | %.3f | %.3f | %.3f | %.3f | %.0f |" % (
                    clip, name, n["trajectory_error_cm"], r["trajectory_error_cm"], n["style_distance"], rl["style_distance"],
                    n["foot_skating_cm"], r["foot_skating_cm"], rl["foot_skating_cm"], n["foot_skating_reference_cm"],
                    case["nemf"]["solve"]["total_ms"]))
    print("| walk | path | trajectory error (cm): nemf | reroot | style distance: nemf | reroot+lock | foot skating (cm): "
          "nemf | reroot | reroot+lock | reference | nemf total ms |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(reports, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
