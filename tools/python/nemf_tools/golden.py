"""Build a seeded reference NeMF decoder, convert it to a .nemf blob and write golden outputs.

    /usr/bin/python3 -m nemf_tools.golden --config {paper,basic,small} --seed S --out-dir DIR [--name NAME]
                                          [--no-checkpoint] [--norm-init {default,random}] [--arithmetic {f64,f32}]
                                          [--report-f64] [--precision P] [--dense-grid N] [--cases C]
                                          [--all-precisions] [--calibrate {none,bias,gptq}]
    /usr/bin/python3 -m nemf_tools.golden --from-blob MODEL.nemf --seed S --out-dir DIR --name NAME ...

Writes DIR/NAME.pth (torch.save of the state_dict; skipped with --no-checkpoint), DIR/NAME.nemf (through
convert.convert_state_dict, skeleton smpl-male, clip_length 128, fps 30) and DIR/NAME.golden.

Configurations (all bandwidth 7, LayerNorm, 11 blocks, local head on block 7):
    paper  hidden 1024, z_l 1024, z_g 256, local 144, global 6   3 cases x 200 t
    basic  hidden 1024, z_l 0,    z_g 0,   local 154, global 1   1 case  x 256 t (no z, no global head)
    small  hidden 32,   z_l 16,   z_g 8,   local 144, global 6   4 cases x 50 t (all 200 t distinct)

Weights: torch.manual_seed(S) then default PyTorch initialisation. --norm-init random (the default for
``small`` only) then replaces every LayerNorm weight by 1 + 0.25 N(0,1) and bias by 0.25 N(0,1), so that a
decoder that ignores the LayerNorm affine parameters cannot match the golden (default init has them at 1
and 0). z and t come from generators seeded from S.

Golden format (little-endian, no padding):
    u8[4] "NMFG"; u32 version = 1; u32 num_cases; u32 z_l_size; u32 z_g_size; u32 local_out;
    u32 global_out (0 without a global head); u32 J (joints of positions, 0 if none)
    per case: f32 z_l[z_l_size]; f32 z_g[z_g_size]; u32 num_t; f32 t[num_t]; f32 local[num_t][local_out];
              f32 global[num_t][global_out]; f32 positions[num_t][J][3]
local/global are the raw head outputs of the reference (eval, no_grad, one batched call per case), run by
default in float64 from the float32 weights, t and z (--arithmetic f64), i.e. the network's exact values;
positions come from decode_pose (rows-6D, root := I, hands := wrists, global_to_local, FK) on the SMPL male
skeleton, root at the origin, body frame.

Storage precisions (weights_format.md §5.2):
    --precision P      write NAME.nemf with the decoder weight matrices stored in P (f16, bf16, int16, int8;
                       nemf_convert --precision) and make the golden outputs from THOSE stored weights
                       (dequantized into the reference), i.e. the exact values of the quantized network.
    --all-precisions   also write NAME.f16.nemf, NAME.bf16.nemf, NAME.int16.nemf and NAME.int8.nemf
                       (quantize.requantize of NAME.nemf); the golden stays the f32 network's, so the
                       accuracy of each precision against f32 can be measured on it.
    --dense-grid N     every case is the dense grid t = k / N * 2 - 1, k = 0..N-1 (the training window at
                       N / 128 times the training frame rate) instead of the mixed t values; --cases C sets
                       the number of latents (z ~ N(0, I), seeded).
    --calibrate M      how int8 / int16 integers are chosen, for --precision and --all-precisions alike
                       (nemf_tools.calibrate, default gptq): gptq = error-compensating rounding on
                       calibration activations (t ~ U[-1, 1), z ~ N(0, I) from calibrate's fixed seed,
                       never the golden's latents) plus bias correction; bias = round to nearest plus bias
                       correction; none = plain round to nearest (blob.quantize; the quantizer of the
                       committed fixture tests/fixtures/small_v2_int8.*).
    --from-blob FILE   the reference is an f32 blob's own network (architecture, tensors, skeleton, joint
                       copies from the blob; e.g. the shipped models/default.nemf, whose checkpoint is not in
                       the repository) instead of a seeded configuration; NAME.nemf is a copy of FILE.
"""

import argparse
import copy
import os
import random
import struct
import sys
import time


import numpy as np  # noqa: E402
import torch  # noqa: E402

from . import blob as nb
from . import convert as nemf_convert
from . import quantize as nemf_quantize
from . import reference as ref

GOLDEN_MAGIC = b"NMFG"
GOLDEN_VERSION = 1
CLIP_LENGTH = 128
FPS = 30.0

CONFIGS = {
    "paper": dict(hidden=1024, local_z=1024, global_z=256, local_output=144, global_output=6,
                  cases=3, num_t=200, norm_init="default"),
    "basic": dict(hidden=1024, local_z=0, global_z=0, local_output=154, global_output=1,
                  cases=1, num_t=256, norm_init="default"),
    "small": dict(hidden=32, local_z=16, global_z=8, local_output=144, global_output=6,
                  cases=4, num_t=50, norm_init="random"),
}


def build_model(config, seed, norm_init=None):
    """The seeded reference field for a configuration name (eval mode)."""
    c = CONFIGS[config]
    torch.manual_seed(seed)
    model = ref.NeuralMotionField(hidden=c["hidden"], local_z=c["local_z"], global_z=c["global_z"], bandwidth=7,
                                  local_output=c["local_output"], global_output=c["global_output"],
                                  norm_layer=True, num_layers=11, local_layer=7)
    if (norm_init or c["norm_init"]) == "random":
        g = torch.Generator().manual_seed(seed * 2 + 1)
        with torch.no_grad():
            for block in model.mlp:
                ln = block.norm_layer
                ln.weight.copy_(1.0 + 0.25 * torch.randn(ln.weight.shape, generator=g))
                ln.bias.copy_(0.25 * torch.randn(ln.bias.shape, generator=g))
    return model.eval()


def frame_to_t(k, clip_length=CLIP_LENGTH):
    return k / clip_length * 2.0 - 1.0


def make_t_cases(num_cases, num_t, seed):
    """Per case a list of float32-representable t values, all distinct over all cases: a mix of training
    grid points k/128*2-1, fractional 30-fps frames, frames of 60/24/29.97/120/240-fps clips mapped by
    t = 2 (s 30) / 128 - 1, and out-of-window values in [-3, 3]. Order is shuffled."""
    rng = random.Random(seed * 7919 + 17)
    used = set()

    def add(case, v):
        f = float(np.float32(v))
        if f in used:
            return False
        used.add(f)
        case.append(f)
        return True

    ks = list(range(CLIP_LENGTH))
    rng.shuffle(ks)
    grid_per_case = max(1, min(int(round(0.4 * num_t)), CLIP_LENGTH // num_cases - 1))
    first_specials = [frame_to_t(0), 1.0, -1.7, 1.25, 2.9]
    last_specials = [frame_to_t(127), -3.0, 3.0, 0.0]
    cases = []
    for c in range(num_cases):
        case = []
        forced = (first_specials if c == 0 else []) + (last_specials if c == num_cases - 1 else [])
        for v in forced:
            add(case, v)
        target = min(num_t, len(case) + grid_per_case)
        while len(case) < target and ks:
            add(case, frame_to_t(ks.pop()))
        i = 0
        while len(case) < num_t:
            kind = i % 3
            i += 1
            if kind == 0:      # fractional frame of the 30-fps training grid
                k = rng.randrange(0, CLIP_LENGTH)
                frac = rng.choice([0.37, 0.5, 0.25, rng.random()])
                v = frame_to_t(k + frac)
            elif kind == 1:    # a frame of a clip at another rate, mapped to 30-fps frames
                rate = rng.choice([60.0, 24.0, 29.97, 120.0, 240.0])
                m = rng.randrange(0, int(CLIP_LENGTH / FPS * rate))
                v = frame_to_t(m / rate * FPS)
            else:              # outside the training window [-1, 1)
                v = rng.uniform(-3.0, -1.0) if rng.random() < 0.5 else rng.uniform(1.0, 3.0)
            add(case, v)
        rng.shuffle(case)
        cases.append(case)
    return cases


def model_from_blob(info):
    """The reference field holding an f32 blob's decoder (read_blob dict); also returns the config dict
    (as in CONFIGS) and the pose post-processing arguments of decode_pose."""
    a = info["arch"]
    if a["model_kind"] != nb.MODEL_GENERATIVE or a["global_head_layer"] == nb.NO_HEAD:
        raise ValueError("--from-blob takes a generative model with a global head")
    norm = bool(a["layers"][0]["flags"] & nb.LAYER_NORM)
    model = ref.NeuralMotionField(hidden=a["hidden"], local_z=a["z_l_size"], global_z=a["z_g_size"],
                                  bandwidth=a["pe_bandwidth"], local_output=a["local_out"],
                                  global_output=a["global_out"], norm_layer=norm, num_layers=a["num_layers"],
                                  local_layer=a["local_head_layer"])
    sd = model.state_dict()
    for k in sd:
        if k != "positional_encoding.frequencies":
            sd[k] = torch.from_numpy(np.array(info["tensors"][k], dtype=np.float32))
    model.load_state_dict(sd)
    c = dict(hidden=a["hidden"], local_z=a["z_l_size"], global_z=a["z_g_size"], local_output=a["local_out"],
             global_output=a["global_out"], cases=3, num_t=200)
    skel = info["skeleton"]
    if skel is None:
        raise ValueError("--from-blob needs a blob with a skeleton")
    pose = dict(num_joints=a["num_joints"], root_transform=bool(a["flags"] & nb.ARCH_FLAG_ROOT_TRANSFORM),
                copies=[tuple(cp) for cp in a["joint_copies"]], parents=list(skel["parents"]),
                offsets=np.asarray(skel["offsets"], dtype=np.float64).tolist())
    return model.eval(), c, pose


def load_stored_weights(model, blob):
    """Replace the reference's decoder tensors by the values a blob stores (dequantized: the exact
    weights the runtime computes with)."""
    info = nb.read_blob(blob)
    sd = model.state_dict()
    for k in sd:
        if k != "positional_encoding.frequencies":
            sd[k] = torch.from_numpy(np.array(info["tensors"][k], dtype=np.float32))
    model.load_state_dict(sd)
    return model


def compute_cases(model, config, seed, dtype=torch.float32, dense_grid=0, num_cases=None, pose=None):
    """Run the reference on every case. Returns a list of dicts z_l, z_g, t, local, global, positions
    (numpy float32 unless dtype is float64). config: a CONFIGS name or a config dict; dense_grid N > 0:
    every case is t = k / N * 2 - 1, k < N; pose: decode_pose keyword arguments (default SMPL, 24 joints)."""
    c = CONFIGS[config] if isinstance(config, str) else config
    g = torch.Generator().manual_seed(seed * 2 + 2)
    cases_n = num_cases or c["cases"]
    if dense_grid:
        t_cases = [[float(np.float32(k / dense_grid * 2.0 - 1.0)) for k in range(dense_grid)] for _ in range(cases_n)]
    else:
        t_cases = make_t_cases(cases_n, c["num_t"], seed)
    pose = dict(pose or {"num_joints": 24})
    J = pose.pop("num_joints")
    out = []
    with torch.no_grad():
        for ts in t_cases:
            z_l = torch.randn(c["local_z"], generator=g) if c["local_z"] else torch.zeros(0)
            z_g = torch.randn(c["global_z"], generator=g) if c["global_z"] else torch.zeros(0)
            t = torch.tensor(ts, dtype=torch.float32).reshape(1, -1, 1)
            local, glob = model(t.to(dtype), z_l[None].to(dtype) if c["local_z"] else None,
                                z_g[None].to(dtype) if c["global_z"] else None)
            pos = ref.decode_pose(local, J, **pose)
            out.append({
                "z_l": z_l.numpy().astype(np.float32), "z_g": z_g.numpy().astype(np.float32),
                "t": t.reshape(-1).numpy(), "local": local[0].numpy(),
                "global": glob[0].numpy() if glob is not None else np.zeros((len(ts), 0), np.float32),
                "positions": pos[0].numpy(),
            })
    return out


def write_golden(path, cases, z_l_size, z_g_size, local_out, global_out, J):
    parts = [struct.pack("<4s7I", GOLDEN_MAGIC, GOLDEN_VERSION, len(cases), z_l_size, z_g_size, local_out,
                         global_out, J)]
    for c in cases:
        n = len(c["t"])
        assert c["z_l"].shape == (z_l_size,) and c["z_g"].shape == (z_g_size,)
        assert c["local"].shape == (n, local_out) and c["global"].shape == (n, global_out)
        assert c["positions"].shape == (n, J, 3)
        parts.append(np.ascontiguousarray(c["z_l"], "<f4").tobytes())
        parts.append(np.ascontiguousarray(c["z_g"], "<f4").tobytes())
        parts.append(struct.pack("<I", n))
        for k in ("t", "local", "global", "positions"):
            parts.append(np.ascontiguousarray(c[k], "<f4").tobytes())
    data = b"".join(parts)
    with open(path, "wb") as f:
        f.write(data)
    return len(data)


def read_golden(path_or_bytes):
    """Parse a golden file; returns dict with the header fields and a list of cases (numpy arrays)."""
    if isinstance(path_or_bytes, (bytes, bytearray)):
        data = bytes(path_or_bytes)
    else:
        with open(path_or_bytes, "rb") as f:
            data = f.read()
    magic, version, num_cases, zl, zg, lo, go, J = struct.unpack_from("<4s7I", data, 0)
    if magic != GOLDEN_MAGIC or version != GOLDEN_VERSION:
        raise ValueError("not a version-1 NMFG golden file")
    pos = 32

    def take(count, shape):
        nonlocal pos
        a = np.frombuffer(data, "<f4", count, pos).reshape(shape)
        pos += 4 * count
        return a

    cases = []
    for _ in range(num_cases):
        c = {"z_l": take(zl, (zl,)), "z_g": take(zg, (zg,))}
        (n,) = struct.unpack_from("<I", data, pos)
        pos += 4
        c["t"] = take(n, (n,))
        c["local"] = take(n * lo, (n, lo))
        c["global"] = take(n * go, (n, go))
        c["positions"] = take(n * J * 3, (n, J, 3))
        cases.append(c)
    if pos != len(data):
        raise ValueError("golden file has %d trailing bytes" % (len(data) - pos))
    return {"version": version, "z_l_size": zl, "z_g_size": zg, "local_out": lo, "global_out": go, "J": J,
            "cases": cases}


def main(argv=None):
    p = argparse.ArgumentParser(prog="nemf_tools.golden", description=__doc__.split("\n")[1],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", choices=sorted(CONFIGS), help="a seeded configuration (or --from-blob)")
    p.add_argument("--from-blob", default=None, help="reference = this f32 blob's network (no checkpoint written)")
    p.add_argument("--precision", choices=sorted(nb.PRECISIONS), default="f32",
                   help="storage precision of NAME.nemf's weight matrices; the golden is that stored network's")
    p.add_argument("--all-precisions", action="store_true",
                   help="also write NAME.{f16,bf16,int16,int8}.nemf (the golden stays the f32 network's)")
    p.add_argument("--calibrate", choices=("none", "bias", "gptq"), default="gptq",
                   help="int8 / int16: how the integers are chosen (nemf_tools.calibrate; default gptq)")
    p.add_argument("--dense-grid", type=int, default=0, help="cases are the dense grid of N t values in [-1, 1)")
    p.add_argument("--cases", type=int, default=None, help="number of latents (default: the config's)")
    p.add_argument("--seed", type=int, required=True)
    p.add_argument("--int16-head", action="store_true",
                   help="with --precision int8: the local head and the block it reads in int16 (nemf_tools.convert --int16-head)")
    p.add_argument("--latent-columns", choices=("inline", "apart"), default="inline",
                   help="blob layout of the seeded model (nemf_tools.convert --latent-columns); default inline "
                        "(format v1 / v2, what the committed v1 / v2 fixtures are); apart: format v3")
    p.add_argument("--out-dir", required=True)
    p.add_argument("--name", default=None, help="file stem (default: the config name)")
    p.add_argument("--no-checkpoint", action="store_true", help="do not write NAME.pth")
    p.add_argument("--norm-init", choices=("default", "random"), default=None,
                   help="LayerNorm affine initialisation (default: random for small, default otherwise)")
    p.add_argument("--arithmetic", choices=("f64", "f32"), default="f64",
                   help="arithmetic of the reference run that makes the golden outputs (default f64)")
    p.add_argument("--report-f64", action="store_true",
                   help="also run the reference in float64 and print the largest float32 deviation")
    args = p.parse_args(argv)
    if (args.config is None) == (args.from_blob is None):
        p.error("give exactly one of --config and --from-blob")
    name = args.name or args.config or "model"
    os.makedirs(args.out_dir, exist_ok=True)
    t0 = time.time()
    pose = None

    def cal_log(line):
        print("make_golden: " + line.strip())
    calibration = dict(log=cal_log)
    blob_path = os.path.join(args.out_dir, name + ".nemf")

    if args.from_blob:
        with open(args.from_blob, "rb") as f:
            src = f.read()
        info = nb.read_blob(src)
        if any(e["dtype"] != nb.DTYPE_F32 for e in info["tensor_entries"]):
            print("make_golden: --from-blob needs an f32 blob", file=sys.stderr)
            return 2
        model, c, pose = model_from_blob(info)
        blob = src if args.precision == "f32" else nemf_quantize.requantize(src, args.precision, args.calibrate,
                                                                           int16_head=args.int16_head,
                                                                           **calibration)
        with open(blob_path, "wb") as f:
            f.write(blob)
        print("wrote %s (%d bytes, from %s)" % (blob_path, len(blob), args.from_blob))
    else:
        c = CONFIGS[args.config]
        model = build_model(args.config, args.seed, args.norm_init)
        sd = model.state_dict()
        if not args.no_checkpoint:
            pth = os.path.join(args.out_dir, name + ".pth")
            torch.save(sd, pth)
            print("wrote %s (%d bytes)" % (pth, os.path.getsize(pth)))

        try:
            conv = nemf_convert.build(sd, CLIP_LENGTH, FPS, "smpl-male", precision=args.precision,
                                      calibrate=args.calibrate, calibration=calibration,
                                      latent_columns=args.latent_columns, int16_head=args.int16_head)
        except nemf_convert.ConversionError as e:
            print("make_golden: conversion failed: %s" % e, file=sys.stderr)
            return 2
        blob = conv.blob
        with open(blob_path, "wb") as f:
            f.write(blob)
        print("wrote %s (%d bytes, %s parameters, weights %s)" % (blob_path, len(blob),
                                                                  format(conv.parameter_count, ","), args.precision))
    if args.precision != "f32":
        load_stored_weights(model, blob)  # the golden is the stored (quantized) network's exact output
    if args.all_precisions:
        if args.precision != "f32":
            p.error("--all-precisions needs --precision f32")
        # int8_int16head: int8 with the local head and the block it reads in int16 (nemf_tools.convert --int16-head)
        for stem, prec, head in (("f16", "f16", False), ("bf16", "bf16", False), ("int16", "int16", False),
                                 ("int8", "int8", False), ("int8_int16head", "int8", True)):
            qpath = os.path.join(args.out_dir, "%s.%s.nemf" % (name, stem))
            q = nemf_quantize.requantize(blob, prec, args.calibrate, int16_head=head, **calibration)
            with open(qpath, "wb") as f:
                f.write(q)
            print("wrote %s (%d bytes%s)" % (qpath, len(q), (", %s calibration" % args.calibrate)
                                              if prec in ("int8", "int16") else ""))
    grid = dict(dense_grid=args.dense_grid, num_cases=args.cases, pose=pose)

    # The golden outputs are the reference network's exact values: the same float32 weights, t and z
    # evaluated in float64 (then stored as float32). A float32 PyTorch run is itself off by up to
    # ~9e-6 m on positions of the paper model (--report-f64), so it is a poor yardstick for 1e-5.
    if args.arithmetic == "f64":
        cases = compute_cases(copy.deepcopy(model).double(), c, args.seed, dtype=torch.float64, **grid)
        for case in cases:
            for k in ("local", "global", "positions"):
                case[k] = case[k].astype(np.float32)
    else:
        cases = compute_cases(model, c, args.seed, **grid)
    global_out = c["global_output"] if c["global_z"] else 0
    J = pose["num_joints"] if pose else 24
    gpath = os.path.join(args.out_dir, name + ".golden")
    size = write_golden(gpath, cases, c["local_z"], c["global_z"], c["local_output"], global_out, J)
    print("wrote %s (%d bytes: %d cases x %d t, z_l %d, z_g %d, local %d, global %d, J %d)"
          % (gpath, size, len(cases), len(cases[0]["t"]), c["local_z"], c["global_z"], c["local_output"], global_out, J))

    if args.report_f64:
        c32 = compute_cases(model, c, args.seed, **grid)
        c64 = compute_cases(copy.deepcopy(model).double(), c, args.seed, dtype=torch.float64, **grid)
        for k in ("local", "global", "positions"):
            d = max((float(np.abs(a[k].astype(np.float64) - b[k]).max()) if a[k].size else 0.0)
                    for a, b in zip(c32, c64))
            print("float32 vs float64 reference, max |diff| %-9s %.3g" % (k, d))
    print("done in %.1f s" % (time.time() - t0))
    return 0


if __name__ == "__main__":
    sys.exit(main())
