"""Table of `nemf reconstruct --report` files: one row per clip (MPE, MRE, MOE of the authors' src/evaluation.py, foot
skating), then the mean of the clips, the way README.md and models/README.md quote validation errors.

    /usr/bin/python3 -m nemf_tools.summary demo_out/validation/plain/*.json [--label plain]
    /usr/bin/python3 -m nemf_tools.summary A/*.json --json summary.json

A report without errors (a clip with no ground truth) or one that is not a reconstruct report is an error
with the file named, exit code 2.
"""

import argparse
import json
import os
import sys

COLUMNS = (("mpe_cm", "MPE cm"), ("mre_deg", "MRE deg"), ("moe_deg", "MOE deg"))


def read_report(path):
    """(clip name, {column: value}) of one report; raises ValueError with the reason."""
    try:
        with open(path, encoding="utf-8") as f:
            report = json.load(f)
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"{path}: cannot read a JSON report ({e})") from None
    errors = report.get("errors") if isinstance(report, dict) else None
    if not isinstance(errors, dict):
        raise ValueError(f"{path}: no 'errors' block (not a nemf reconstruct report with a ground truth)")
    row = {}
    for key, _ in COLUMNS:
        value = errors.get(key)
        if not isinstance(value, (int, float)):
            raise ValueError(f"{path}: errors.{key} is missing or not a number")
        row[key] = float(value)
    skating = report.get("foot_skating", {})
    value = skating.get("reconstruction_cm") if isinstance(skating, dict) else None
    row["foot_skating_cm"] = float(value) if isinstance(value, (int, float)) else None
    clip = os.path.splitext(os.path.basename(str(report.get("input", path))))[0]
    return clip, row


def summarise(paths):
    """Rows (clip, values) in the order given and the mean of every column over the clips."""
    rows = [read_report(p) for p in paths]
    if not rows:
        raise ValueError("no reports given")
    mean = {}
    for key in [k for k, _ in COLUMNS] + ["foot_skating_cm"]:
        values = [r[key] for _, r in rows if r[key] is not None]
        mean[key] = sum(values) / len(values) if values else None
    return rows, mean


def format_table(rows, mean, label):
    def cell(v, digits):
        return "-" if v is None else f"{v:.{digits}f}"
    head = f"| clip ({label}) | " + " | ".join(name for _, name in COLUMNS) + " | foot skating cm |"
    lines = [head, "|" + "---|" * (len(COLUMNS) + 2)]
    for clip, r in rows:
        lines.append(f"| {clip} | " + " | ".join(cell(r[k], 2) for k, _ in COLUMNS) + f" | {cell(r['foot_skating_cm'], 3)} |")
    lines.append(f"| mean of {len(rows)} clips | " + " | ".join(cell(mean[k], 3) for k, _ in COLUMNS)
                 + f" | {cell(mean['foot_skating_cm'], 3)} |")
    return "\n".join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(prog="nemf_tools.summary", description=__doc__.split("\n\n")[0])
    p.add_argument("reports", nargs="+", help="nemf reconstruct --report files")
    p.add_argument("--label", default="reconstruction", help="what the table shows, printed in its header")
    p.add_argument("--json", help="also write the rows and the mean here")
    args = p.parse_args(argv)
    try:
        rows, mean = summarise(args.reports)
    except ValueError as e:
        print(f"reconstruct_summary: {e}", file=sys.stderr)
        return 2
    print(format_table(rows, mean, args.label))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump({"label": args.label, "clips": [dict(clip=c, **r) for c, r in rows], "mean_of_clips": mean},
                      f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
