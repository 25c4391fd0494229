#!/usr/bin/env python3
"""Collects the JSON lines of benchmarks/run's parts into one JSON file and prints the table.

    python3 benchmarks/report.py LINES_FILE [--json OUT]

Every measurement record gets the probed limits of the same run (read_gbps, fma_gflops) and what it
achieved: achieved_gbps (weight bytes per frame / time) and achieved_gflops, with the percentages.
Bytes and FLOPs are each runtime's own work per frame: nemf folds z into per-clip constants
and reads its weights in their storage precision, the peers run the naive f32 network.
Ratios compare the median times of one run: "nemf x" (a peer's time / nemf f32's) and "x ORT" (ONNX
Runtime's f32 time / this record's, same model and batch); each record gets ratio_to_onnxruntime.
Uses only the standard library (any python3).
"""
import json
import math
import sys


def main(argv):
    lines_file = argv[1]
    out = None
    if "--json" in argv:
        out = argv[argv.index("--json") + 1]
    limits = {}
    records = []
    with open(lines_file) as f:
        for line in f:
            line = line.strip()
            if not line.startswith("{"):
                continue
            try:
                r = json.loads(line)
            except ValueError:
                continue
            if r.get("probe") == "limits":
                limits = r
            else:
                records.append(r)
    bw, fma, imac = limits.get("read_gbps"), limits.get("fma_gflops"), limits.get("int16_gmacs")
    for r in records:
        r["read_gbps"] = bw
        r["read_gbps_44mb"] = limits.get("read_gbps_44mb")
        r["read_gbps_11mb"] = limits.get("read_gbps_11mb")
        r["read_gbps_3mb"] = limits.get("read_gbps_3mb")
        r["fma_gflops"] = fma
        if r.get("skipped"):
            continue
        ms = r["ms_per_frame_median"]
        if ms > 0:
            r["achieved_gbps"] = r["bytes_per_frame"] / (ms * 1e6)
            r["achieved_gflops"] = r["flops_per_frame"] / (ms * 1e6)
            if bw:
                r["percent_of_read_gbps"] = 100.0 * r["achieved_gbps"] / bw
            # Batch 1 re-reads the same weights every frame: against the read bandwidth probed at about
            # that working set (3, 11 or 44 MB, from the caches when they fit).
            ws = {3: limits.get("read_gbps_3mb"), 11: limits.get("read_gbps_11mb"), 44: limits.get("read_gbps_44mb")}
            if r["batch"] == 1 and all(ws.values()):
                mb = r["bytes_per_frame"] / 2 ** 20
                size = min(ws, key=lambda k: abs(math.log(max(mb, 1e-3) / k)))
                r["working_set_probe_mb"] = size
                r["percent_of_working_set_gbps"] = 100.0 * r["achieved_gbps"] / ws[size]
            if fma:
                r["percent_of_fma_gflops"] = 100.0 * r["achieved_gflops"] / fma
            # The integer-only decoder does its products as int16 multiply-accumulates (2 FLOPs each).
            if imac and "-integer" in r.get("precision", ""):
                r["int16_gmacs"] = imac
                r["percent_of_int16_macs"] = 100.0 * r["achieved_gflops"] / 2.0 / imac
            # The dynamic_int8 products: u8 x int8 multiply-accumulates (vpdpbusd).
            umac = limits.get("u8_gmacs")
            if umac and r.get("precision", "").endswith(("-dynamic", "-dynamic-inline")):
                r["u8_gmacs"] = umac
                r["percent_of_u8_macs"] = 100.0 * r["achieved_gflops"] / 2.0 / umac

    # The fastest record per (runtime, model, batch, what, precision): PyTorch may run under two
    # OpenBLAS settings.
    def key_of(r):
        return (r["runtime"], r["model"], r["batch"], r.get("what", "heads"), r.get("precision", "f32"))
    best = {}
    for r in records:
        if r.get("skipped") or "round" in r:
            continue
        key = key_of(r)
        if key not in best or r["ms_per_frame_median"] < best[key]["ms_per_frame_median"]:
            best[key] = r
    for r in records:
        if not r.get("skipped") and "round" not in r:
            r["best_of_runtime"] = best[key_of(r)] is r
            ort = best.get(("onnxruntime", r["model"], r["batch"], "heads", "f32"))
            if ort and r["ms_per_frame_median"] > 0:
                r["ratio_to_onnxruntime"] = ort["ms_per_frame_median"] / r["ms_per_frame_median"]

    print()
    print("limits probed in this run: read %.1f GB/s (512 MB buffer), %.1f GB/s (44 MB), %.1f GB/s (11 MB), %.1f GB/s (3 MB), "
          "FMA %.1f GFLOP/s (f32, one core), int16 MAC %.1f G/s, u8 x int8 MAC %.1f G/s, kernels %s"
          % (bw or 0, limits.get("read_gbps_44mb") or 0, limits.get("read_gbps_11mb") or 0, limits.get("read_gbps_3mb") or 0,
             fma or 0, imac or 0, limits.get("u8_gmacs") or 0, limits.get("kernels", "?")))
    hdr = "%-7s %5s %-12s %-13s %-17s %10s %10s %10s %11s %8s %6s %6s %8s %6s %8s %7s" % (
        "model", "batch", "runtime", "prec", "what", "median ms", "min ms", "max ms", "bytes/frame", "GB/s", "%BW", "%WS",
        "GFLOP/s", "%FMA", "nemf x", "x ORT")
    print(hdr)
    print("-" * len(hdr))
    order = {"nemf": 0, "nemf-portable": 0.5, "onnxruntime": 1, "pytorch": 2, "eigen": 3}
    porder = {"f32": 0, "f32-inline": 0.5, "f16": 1, "bf16": 2, "int16": 3, "int8": 4, "int8-inline": 4.5, "int8-dynamic": 5,
              "int8-dynamic-inline": 5.5, "int8-int16head": 5.7, "int8-int16head-dynamic": 5.8, "int16-integer": 6,
              "int8-integer": 7}
    keys = sorted(best, key=lambda k: (k[1], k[2], order.get(k[0], 9), k[3], porder.get(k[4], 9)))
    for k in keys:
        r = best[k]
        nemf = best.get(("nemf", k[1], k[2], "heads", "f32"))
        ratio = ""
        if nemf and r["runtime"] != "nemf" and nemf["ms_per_frame_median"] > 0:
            ratio = "%.2fx" % (r["ms_per_frame_median"] / nemf["ms_per_frame_median"])
        xort = "%.2fx" % r["ratio_to_onnxruntime"] if "ratio_to_onnxruntime" in r and r["runtime"] != "onnxruntime" else ""
        print("%-7s %5d %-12s %-13s %-17s %10.4f %10.4f %10.4f %11.0f %8.1f %6.1f %6s %8.1f %6.1f %8s %7s" % (
            k[1], k[2], k[0], k[4], r.get("what", "heads") + ("" if not r.get("openblas_coretype") else " (OB=%s)" % r["openblas_coretype"]),
            r["ms_per_frame_median"], r["ms_per_frame_min"], r["ms_per_frame_max"], r["bytes_per_frame"],
            r.get("achieved_gbps", 0), r.get("percent_of_read_gbps", 0),
            "%.1f" % r["percent_of_working_set_gbps"] if "percent_of_working_set_gbps" in r else "",
            r.get("achieved_gflops", 0), r.get("percent_of_int16_macs", r.get("percent_of_u8_macs", r.get("percent_of_fma_gflops", 0))), ratio, xort))
    for r in records:
        if r.get("skipped"):
            print("skipped: %s (%s): %s" % (r["runtime"], r.get("model", "-"), r.get("reason", "")))
    print("nemf x = the runtime's median time / nemf f32's (heads, same model and batch, same run); > 1 means nemf is faster.")
    print("x ORT = ONNX Runtime's f32 median time / this record's (same model and batch, same run); > 1 means faster than ORT.")
    print("bytes/frame = weight bytes read per frame (divided by the batch: one pass reads each weight once).")
    print("%FMA = achieved GFLOP/s against the f32 FMA probe; for the *-integer records, MACs against the int16 MAC probe; for")
    print("int8-dynamic (int8 weights x 8-bit activations quantized per frame), MACs against the u8 x int8 MAC probe.")
    print("%WS = batch 1: achieved GB/s against the read bandwidth probed at the nearest working set (3, 11 or 44 MB).")
    print("Bytes and FLOPs are each runtime's own per-frame work: nemf folds z into per-clip constants, the peers run the naive network.")
    paired_rounds(records)
    if out:
        with open(out, "w") as f:
            json.dump(records, f, indent=1)
        print("wrote %d records to %s" % (len(records), out))
    return 0


def paired_rounds(records):
    """Ratios to ONNX Runtime taken within each paired round (benchmarks/run --rounds): every nemf
    heads record of a round gets ratio_to_onnxruntime against that round's ORT record."""
    rounds = sorted({r["round"] for r in records if "round" in r and not r.get("skipped")})
    if not rounds:
        return
    ratios = {}
    for k in rounds:
        rs = [r for r in records if r.get("round") == k and not r.get("skipped")]
        for r in rs:
            if r["runtime"] != "nemf" or r.get("what", "heads") != "heads":
                continue
            ort = [o for o in rs if o["runtime"] == "onnxruntime" and o["model"] == r["model"] and o["batch"] == r["batch"]]
            if ort and r["ms_per_frame_median"] > 0:
                r["ratio_to_onnxruntime"] = ort[0]["ms_per_frame_median"] / r["ms_per_frame_median"]
                key = (r["model"], r["batch"], r.get("precision", "f32"))
                ratios.setdefault(key, []).append((k, r["ms_per_frame_median"], ort[0]["ms_per_frame_median"], r["ratio_to_onnxruntime"]))
    print()
    print("paired rounds (nemf, then ONNX Runtime seconds later; x ORT = ORT median / nemf median of the same round):")
    print("%-7s %5s %-13s  %s  %s" % ("model", "batch", "prec", "median x ORT", "rounds: nemf ms / ORT ms = x ORT"))
    porder = {"f32": 0, "f32-inline": 0.5, "int8": 1, "int8-inline": 1.5, "int8-int16head": 1.7, "int8-integer": 2}
    for key in sorted(ratios, key=lambda k: (k[0], k[1], porder.get(k[2], 9))):
        v = ratios[key]
        xs = sorted(x[3] for x in v)
        med = xs[len(xs) // 2] if len(xs) % 2 else 0.5 * (xs[len(xs) // 2 - 1] + xs[len(xs) // 2])
        print("%-7s %5d %-13s  %10.2fx   %s" % (key[0], key[1], key[2], med,
              "; ".join("%.3f / %.3f = %.2fx" % (x[1], x[2], x[3]) for x in v)))


if __name__ == "__main__":
    sys.exit(main(sys.argv))
