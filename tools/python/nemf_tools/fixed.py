"""The integer-only decoder: its FXPT blob section (weights_format.md §10) and its reference evaluator.

    /usr/bin/python3 -m nemf_tools.fixed IN.nemf -o OUT.nemf          # add FXPT to an int8 / int16 blob
    /usr/bin/python3 -m nemf_tools.fixed OUT.nemf --golden G.bin [--cases 3 --frames 64 --golden-seed 1]
    /usr/bin/python3 -m nemf_tools.fixed OUT.nemf --accuracy [--reference F32.nemf]

The integer-only path (include/nemf/fixed_point.hpp) decodes with no floating point at all: the int8 or
int16 weight matrices the blob already stores, int16 activations, int32 / int64 accumulation, an integer
LayerNorm with an integer square root, and a fixed-point positional encoding. Everything it needs besides
the weights (per-row requantization multipliers and shifts, biases, LayerNorm gamma / beta, exponents) is
in the FXPT section, chosen here by calibration: the float network (the blob's own dequantized weights)
runs over a t-grid for latents drawn from the prior N(0, I), and every fixed-point exponent is set so the
largest value seen, times a headroom factor, fits its integer type. Values beyond it saturate.

This file is also the reference of the integer arithmetic: ``FixedDecoder.decode_heads`` does, with Python
and numpy integers, exactly what the C++ does, so the C++ must match it bit for bit on every platform
(tests/lib/test_fixed_point.cpp, run on x86-64 and under qemu on aarch64). Rounding is "add half, shift
right" (floor shift of two's complement numbers); divisions round half away from zero; sqrt is floor.

Stdlib + numpy only.
"""

import argparse
import math
import os
import struct
import sys

import numpy as np


from . import blob as nb

KIND_FXPT = b"FXPT"
HEADER = struct.Struct("<IIiIIIQ")          # num_layers, hidden, latent_exponent, layer/head record sizes, flags, reserved
LAYER_RECORD = struct.Struct("<bbbBBxxxI5I")  # s_in, s_y, s_out, x_pre, z_pre, eps, 5 array offsets
HEAD_RECORD = struct.Struct("<bbBx3II")     # s_in, s_out, pre, 3 array offsets, reserved
assert HEADER.size == 32 and LAYER_RECORD.size == 32 and HEAD_RECORD.size == 20

T_EXPONENT = 24          # t is passed as int32 Q24
PE_EXPONENT = 30         # sin / cos in Q30 before each layer takes them at its own exponent
XHAT_EXPONENT = 12       # normalised LayerNorm values (x - mean) / std in Q12
GAMMA_EXPONENT = 16      # LayerNorm gamma in Q16
Y_LIMIT = (1 << 23) - 1  # pre-LayerNorm values saturate here (keeps the variance sum inside int64)
ACT_LIMIT = 32767        # int16 activations
HEAD_LIMIT = (1 << 30) - 1
ACC_LIMIT = (1 << 31) - 1  # the pre-shifted accumulator, before the 31-bit multiplier
# 2^33 / (2 pi), rounded: t (Q24) times this is the phase in 2^-25 turns.
PHASE_MULTIPLIER = 1367130551
# sin(pi/2 x) on [0, 1] ~ x (c1 + x^2 (c3 + x^2 (c5 + x^2 (c7 + x^2 c9)))), Q30 (max error 5e-9).
SIN_COEFFS = (1686629674, -693597876, 85564855, -5016767, 161942)

MAX_EXP = {"s_in": 14, "s_y": 30, "s_out": 27, "s_z": 14, "s_head": 30}


def rs(v, s):
    """Round-half-up right shift (s >= 0) of Python ints or int64 numpy arrays."""
    if s == 0:
        return v
    return (v + (1 << (s - 1))) >> s


def div_round(a, b):
    """a / b (b > 0) rounded half away from zero, as C++ does it with truncating division."""
    return (a + b // 2) // b if a >= 0 else -((-a + b // 2) // b)


def sin_quarter(x):
    """sin(pi/2 x) for x in Q30, 0 <= x <= 2^30, as Q30 clamped to [0, 2^30] (int or int64 array)."""
    x2 = rs(x * x, 30)
    p = SIN_COEFFS[4]
    for c in SIN_COEFFS[3::-1]:
        p = c + rs(p * x2, 30)
    return np.clip(rs(p * x, 30), 0, 1 << 30)


def sin_turns(phase):
    """sin of a uint32 phase (2^32 = one turn), Q30, for int64 arrays of phases."""
    phase = np.asarray(phase, dtype=np.int64)
    quadrant = phase >> 30
    f = phase & ((1 << 30) - 1)
    x = np.where((quadrant & 1) == 1, (1 << 30) - f, f)
    s = sin_quarter(x)
    return np.where(quadrant >= 2, -s, s)


def positional_encoding_q30(t_q, bandwidth):
    """PE(t) in Q30 (int64 array of width 2n, sin / cos interleaved), t_q in Q24; n = 0: raw t in Q30."""
    t_q = int(t_q)
    if bandwidth == 0:
        return np.array([t_q << (PE_EXPONENT - T_EXPONENT)], dtype=np.int64)
    p = t_q * PHASE_MULTIPLIER
    out = np.zeros(2 * bandwidth, dtype=np.int64)
    for i in range(bandwidth):
        phase = (p >> (25 - i)) & 0xFFFFFFFF
        out[2 * i] = sin_turns(phase)
        out[2 * i + 1] = sin_turns((phase + (1 << 30)) & 0xFFFFFFFF)
    return out


def isqrt(v):
    return math.isqrt(int(v))


def multiplier_and_shift(m):
    """Positive real m -> (M, n) with M in [2^30, 2^31) and m ~ M 2^-n; m == 0 -> (0, 1)."""
    if m <= 0:
        return 0, 1
    f, e = math.frexp(m)           # m = f 2^e, f in [0.5, 1)
    M = int(round(f * (1 << 31)))
    if M == 1 << 31:
        M, e = 1 << 30, e + 1
    return M, 31 - e


def exponent_for(max_abs, limit, headroom, cap):
    """The largest s <= cap with max_abs * headroom * 2^s <= limit."""
    v = max(float(max_abs) * headroom, 1e-30)
    return int(min(cap, math.floor(math.log2(limit / v))))


def bit_length(v):
    return int(v).bit_length()


# ----------------------------------------------------------------------------------------------------
# The float network of the blob (calibration and accuracy), float64 numpy.

def columns(arch, i):
    """{input code: (first column, width)} of block i."""
    out, col = {}, 0
    for code in arch["layers"][i]["inputs"]:
        w = nb.input_width(code, arch)
        out[code] = (col, w)
        col += w
    return out


def float_pe(t, bandwidth):
    if bandwidth == 0:
        return np.array([t])
    out = np.zeros(2 * bandwidth)
    for i in range(bandwidth):
        out[2 * i] = math.sin(t * 2.0 ** i)
        out[2 * i + 1] = math.cos(t * 2.0 ** i)
    return out


def float_forward(info, z_l, z_g, ts, record=None):
    """Heads (local (T, local_out), global (T, global_out) or None) of the float network on the blob's
    dequantized weights; ``record``: dict filled with the max |value| of every stage per block."""
    a = info["arch"]
    tens = info["tensors"]
    H = a["hidden"]
    T = len(ts)
    pe = np.stack([float_pe(float(t), a["pe_bandwidth"]) for t in ts])       # (T, pe_w)
    z = {nb.INPUT_ZL: np.broadcast_to(np.asarray(z_l, np.float64), (T, len(z_l))),
         nb.INPUT_ZG: np.broadcast_to(np.asarray(z_g, np.float64), (T, len(z_g)))}
    h = None
    last = a["num_layers"] - 1 if a["global_head_layer"] != nb.NO_HEAD else a["local_head_layer"]
    local = glob = None
    for i in range(last + 1):
        flags = a["layers"][i]["flags"]
        W = np.asarray(tens["mlp.%d.fc.weight" % i], np.float64)
        parts = []
        for code in a["layers"][i]["inputs"]:
            parts.append(h if code == nb.INPUT_H else pe if code == nb.INPUT_PE else z[code])
        x = np.concatenate(parts, axis=1)
        y = x @ W.T + np.asarray(tens["mlp.%d.fc.bias" % i], np.float64)
        if record is not None:
            r = record.setdefault(i, {"x": 0.0, "y": 0.0, "out": 0.0})
            act = [p for code, p in zip(a["layers"][i]["inputs"], parts) if code in (nb.INPUT_H, nb.INPUT_PE)]
            r["x"] = max(r["x"], float(np.abs(np.concatenate(act, axis=1)).max()))
            r["y"] = max(r["y"], float(np.abs(y).max()))
        if flags & nb.LAYER_NORM:
            mu = y.mean(axis=1, keepdims=True)
            var = ((y - mu) ** 2).mean(axis=1, keepdims=True)
            y = (y - mu) / np.sqrt(var + float(np.float32(a["layer_norm_eps"])))
            y = y * np.asarray(tens["mlp.%d.norm_layer.weight" % i], np.float64) + \
                np.asarray(tens["mlp.%d.norm_layer.bias" % i], np.float64)
        if flags & nb.LAYER_RELU:
            y = np.maximum(y, 0.0)
        h = y
        if record is not None:
            record[i]["out"] = max(record[i]["out"], float(np.abs(h).max()))
        if i == a["local_head_layer"]:
            local = h @ np.asarray(tens["local_linear.0.weight"], np.float64).T + \
                np.asarray(tens["local_linear.0.bias"], np.float64)
        if i == a["global_head_layer"]:
            glob = h @ np.asarray(tens["global_linear.0.weight"], np.float64).T + \
                np.asarray(tens["global_linear.0.bias"], np.float64)
    if record is not None:
        record["local"] = max(record.get("local", 0.0), float(np.abs(local).max()))
        if glob is not None:
            record["global"] = max(record.get("global", 0.0), float(np.abs(glob).max()))
    return local, glob


# ----------------------------------------------------------------------------------------------------
# Building the program.

def _weight_q(info, name):
    st = info["stored"][name]
    if st.dtype not in (nb.DTYPE_I8, nb.DTYPE_I16):
        raise nb.BlobError("tensor %r is %s: the integer-only path needs int8 or int16 weights (quantize first)"
                           % (name, nb.DTYPE_NAMES[st.dtype]))
    return np.asarray(st.raw, np.int64), np.asarray(st.scales, np.float64)


def _requant_rows(q, scales, s_from, s_to, act_limit):
    """Per row: (M, n, pre) for acc (units scale 2^-s_from) -> Q s_to; pre is the one pre-shift of the
    whole matrix that keeps the worst-case accumulator within 31 bits."""
    worst = int(np.abs(q).sum(axis=1).max(initial=0)) * act_limit
    pre = max(0, bit_length(worst) - 31)
    Ms, ns = [], []
    for sc in scales:
        M, n = multiplier_and_shift(float(sc) * 2.0 ** (s_to - s_from + pre))
        Ms.append(M)
        ns.append(n)
    return np.array(Ms, np.int64), np.array(ns, np.int64), pre


def build_program(info, latents=16, grid=256, seed=0, headroom=2.0, latent_exponent=12):
    """The FXPT program (a dict) of an int8 / int16 blob (read_blob dict), calibrated as the module says."""
    a = info["arch"]
    if a["model_kind"] != nb.MODEL_GENERATIVE and (a["z_l_size"] or a["z_g_size"]):
        raise nb.BlobError("unexpected latent sizes for a single-motion model")
    H = a["hidden"]
    rng = np.random.default_rng(seed)
    ts = [k / grid * 2.0 - 1.0 for k in range(grid)]
    record = {}
    for _ in range(latents if (a["z_l_size"] or a["z_g_size"]) else 1):
        float_forward(info, rng.standard_normal(a["z_l_size"]), rng.standard_normal(a["z_g_size"]), ts, record)
    last = a["num_layers"] - 1 if a["global_head_layer"] != nb.NO_HEAD else a["local_head_layer"]
    s_z = latent_exponent
    layers = []
    prev_out = None
    for i in range(a["num_layers"]):
        flags = a["layers"][i]["flags"]
        r = record.get(i, {"x": 1.0, "y": 1.0, "out": 1.0})  # blocks past the last one used: any valid values
        has_h = nb.INPUT_H in a["layers"][i]["inputs"]
        s_in = prev_out if (has_h and prev_out is not None) else exponent_for(r["x"], ACT_LIMIT, headroom, MAX_EXP["s_in"])
        s_y = exponent_for(r["y"], Y_LIMIT >> 2, headroom, MAX_EXP["s_y"])
        s_out = exponent_for(r["out"], ACT_LIMIT, headroom, MAX_EXP["s_out"])
        if not flags & nb.LAYER_NORM:
            s_out = min(s_out, s_y)
        q, scales = _weight_q(info, "mlp.%d.fc.weight" % i)
        cols = columns(a, i)
        act_cols = [cols[c] for c in (nb.INPUT_H, nb.INPUT_PE) if c in cols]
        z_cols = [cols[c] for c in (nb.INPUT_ZL, nb.INPUT_ZG) if c in cols]
        qx = np.concatenate([q[:, c0:c0 + w] for c0, w in act_cols], axis=1)
        M, n, x_pre = _requant_rows(qx, scales, s_in, s_y, ACT_LIMIT)
        z_pre = 0
        if z_cols:
            qz = np.concatenate([q[:, c0:c0 + w] for c0, w in z_cols], axis=1)
            worst = int(np.abs(qz).sum(axis=1).max(initial=0)) * ACT_LIMIT
            z_pre = max(0, bit_length(worst) - 31)
        bias = np.asarray(info["tensors"]["mlp.%d.fc.bias" % i], np.float64)
        layer = {"s_in": s_in, "s_y": s_y, "s_out": s_out, "x_pre": x_pre, "z_pre": z_pre,
                 "eps": max(1, int(round(float(np.float32(a["layer_norm_eps"])) * 2.0 ** (2 * s_y)))),
                 "multiplier": M, "shift": n,
                 "bias": np.clip(np.rint(bias * 2.0 ** s_y), -Y_LIMIT, Y_LIMIT).astype(np.int64),
                 "gamma": np.zeros(H, np.int64), "beta": np.zeros(H, np.int64)}
        if flags & nb.LAYER_NORM:
            g = np.asarray(info["tensors"]["mlp.%d.norm_layer.weight" % i], np.float64)
            b = np.asarray(info["tensors"]["mlp.%d.norm_layer.bias" % i], np.float64)
            layer["gamma"] = np.clip(np.rint(g * 2.0 ** GAMMA_EXPONENT), -ACC_LIMIT, ACC_LIMIT).astype(np.int64)
            layer["beta"] = np.clip(np.rint(b * 2.0 ** s_out), -ACC_LIMIT, ACC_LIMIT).astype(np.int64)
        if z_cols and not 1 <= int(np.min(z_shift(layer, s_z))) <= int(np.max(z_shift(layer, s_z))) <= 62:
            raise nb.BlobError("block %d: latent exponent %d does not suit its weights" % (i, s_z))
        if not 1 <= int(n.min()) <= int(n.max()) <= 62:
            raise nb.BlobError("block %d: a requantization shift leaves 1..62" % i)
        layers.append(layer)
        prev_out = s_out
    heads = {}
    for key, name, li in (("local", "local_linear.0", a["local_head_layer"]),
                          ("global", "global_linear.0", a["global_head_layer"])):
        if li == nb.NO_HEAD:
            continue
        q, scales = _weight_q(info, name + ".weight")
        s_in = layers[li]["s_out"]
        s_out = exponent_for(record.get(key, 1.0), HEAD_LIMIT >> 2, headroom, MAX_EXP["s_head"])
        M, n, pre = _requant_rows(q, scales, s_in, s_out, ACT_LIMIT)
        bias = np.asarray(info["tensors"][name + ".bias"], np.float64)
        heads[key] = {"s_in": s_in, "s_out": s_out, "pre": pre, "multiplier": M, "shift": n,
                      "bias": np.clip(np.rint(bias * 2.0 ** s_out), -HEAD_LIMIT, HEAD_LIMIT).astype(np.int64)}
    return {"latent_exponent": s_z, "layers": layers, "heads": heads, "last_layer": last}


def pack_program(arch, prog):
    """FXPT section bytes (weights_format.md §10)."""
    L, H = arch["num_layers"], arch["hidden"]
    head_keys = ["local", "global"]
    off = HEADER.size + LAYER_RECORD.size * L + HEAD_RECORD.size * 2
    off = (off + 15) // 16 * 16
    arrays = bytearray()
    layer_bytes = bytearray()
    for layer in prog["layers"]:
        offs = []
        for key in ("multiplier", "shift", "bias", "gamma", "beta"):
            a = np.asarray(layer[key], np.int64)
            assert a.shape == (H,) and np.all(np.abs(a) <= ACC_LIMIT)
            offs.append(off + len(arrays))
            arrays += a.astype("<i4").tobytes()
        layer_bytes += LAYER_RECORD.pack(layer["s_in"], layer["s_y"], layer["s_out"], layer["x_pre"],
                                         layer["z_pre"], layer["eps"], *offs)
    head_bytes = bytearray()
    for key in head_keys:
        h = prog["heads"].get(key)
        if h is None:
            head_bytes += bytes(HEAD_RECORD.size)
            continue
        offs = []
        for k in ("multiplier", "shift", "bias"):
            offs.append(off + len(arrays))
            arrays += np.asarray(h[k], np.int64).astype("<i4").tobytes()
        head_bytes += HEAD_RECORD.pack(h["s_in"], h["s_out"], h["pre"], *offs, 0)
    out = HEADER.pack(L, H, prog["latent_exponent"], LAYER_RECORD.size, HEAD_RECORD.size, 0, 0)
    out += bytes(layer_bytes) + bytes(head_bytes)
    out += bytes(off - len(out))
    return out + bytes(arrays)


def unpack_program(arch, raw):
    L, H, s_z, lrs, hrs, flags, _ = HEADER.unpack_from(raw, 0)
    if L != arch["num_layers"] or H != arch["hidden"] or lrs != LAYER_RECORD.size or hrs != HEAD_RECORD.size:
        raise nb.BlobError("FXPT header does not match the architecture")

    def arr(o, n):
        return np.frombuffer(raw, "<i4", n, o).astype(np.int64)

    layers = []
    for i in range(L):
        s_in, s_y, s_out, x_pre, z_pre, eps, *offs = LAYER_RECORD.unpack_from(raw, HEADER.size + LAYER_RECORD.size * i)
        layer = {"s_in": s_in, "s_y": s_y, "s_out": s_out, "x_pre": x_pre, "z_pre": z_pre, "eps": eps}
        for key, o in zip(("multiplier", "shift", "bias", "gamma", "beta"), offs):
            layer[key] = arr(o, H)
        layers.append(layer)
    heads = {}
    base = HEADER.size + LAYER_RECORD.size * L
    for j, (key, li, rows) in enumerate((("local", arch["local_head_layer"], arch["local_out"]),
                                         ("global", arch["global_head_layer"], arch["global_out"]))):
        if li == nb.NO_HEAD:
            continue
        s_in, s_out, pre, o1, o2, o3, _ = HEAD_RECORD.unpack_from(raw, base + HEAD_RECORD.size * j)
        heads[key] = {"s_in": s_in, "s_out": s_out, "pre": pre, "multiplier": arr(o1, rows),
                      "shift": arr(o2, rows), "bias": arr(o3, rows)}
    last = L - 1 if arch["global_head_layer"] != nb.NO_HEAD else arch["local_head_layer"]
    return {"latent_exponent": s_z, "layers": layers, "heads": heads, "last_layer": last}


def read_fixed(data):
    """(read_blob dict, program) of a blob with an FXPT section."""
    info = nb.read_blob(data)
    if "FXPT" not in info["unknown_sections"]:
        raise nb.BlobError("the blob has no FXPT section (make one with nemf_tools.fixed IN -o OUT)")
    off, size, _ = info["unknown_sections"]["FXPT"]
    return info, unpack_program(info["arch"], bytes(memoryview(data)[off:off + size]))


# ----------------------------------------------------------------------------------------------------
# The reference integer evaluator.

def z_shift(layer, s_z):
    """Row shifts of the latent columns: they share the row multiplier M (M 2^-n is the scale of the
    [h, PE] columns, whose inputs are Q s_in after a pre-shift x_pre; z is Q s_z after z_pre)."""
    return layer["shift"] - layer["s_in"] + s_z - layer["z_pre"] + layer["x_pre"]


class FixedDecoder:
    def __init__(self, info, prog):
        self.info, self.prog, self.arch = info, prog, info["arch"]
        self.q = {}
        for i in range(self.arch["num_layers"]):
            self.q[i] = np.asarray(info["stored"]["mlp.%d.fc.weight" % i].raw, np.int64)
        for key, name in (("local", "local_linear.0"), ("global", "global_linear.0")):
            if key in prog["heads"]:
                self.q[key] = np.asarray(info["stored"][name + ".weight"].raw, np.int64)

    def bind(self, z_l_q, z_g_q):
        """Per block, the int32 constants c = bias + requant(W_z z) (Q s_y)."""
        a, out = self.arch, []
        z = {nb.INPUT_ZL: np.asarray(z_l_q, np.int64), nb.INPUT_ZG: np.asarray(z_g_q, np.int64)}
        s_z = self.prog["latent_exponent"]
        for i, layer in enumerate(self.prog["layers"]):
            cols = columns(a, i)
            acc = np.zeros(a["hidden"], np.int64)
            has_z = False
            for code in (nb.INPUT_ZL, nb.INPUT_ZG):
                if code in cols and cols[code][1] > 0:
                    c0, w = cols[code]
                    acc = acc + self.q[i][:, c0:c0 + w] @ z[code]
                    has_z = True
            c = layer["bias"].copy()
            if has_z:
                c = c + _requant_rows_apply(acc, layer["z_pre"], layer["multiplier"], z_shift(layer, s_z))
            out.append(np.clip(c, -Y_LIMIT, Y_LIMIT))
        return out

    def decode_heads(self, binding, t_q):
        """(local int32 array, global int32 array or None) at t (Q24)."""
        a, prog = self.arch, self.prog
        H = a["hidden"]
        pe30 = positional_encoding_q30(t_q, a["pe_bandwidth"])
        h = None
        local = glob = None
        for i in range(prog["last_layer"] + 1):
            layer = prog["layers"][i]
            cols = columns(a, i)
            s_in = layer["s_in"]
            acc = np.zeros(H, np.int64)
            if nb.INPUT_H in cols:
                c0, w = cols[nb.INPUT_H]
                acc = acc + self.q[i][:, c0:c0 + w] @ h
            if nb.INPUT_PE in cols:
                c0, w = cols[nb.INPUT_PE]
                x_pe = np.clip(rs(pe30, PE_EXPONENT - s_in), -ACT_LIMIT, ACT_LIMIT)
                acc = acc + self.q[i][:, c0:c0 + w] @ x_pe
            y = _requant_rows_apply(acc, layer["x_pre"], layer["multiplier"], layer["shift"]) + binding[i]
            y = np.clip(y, -Y_LIMIT, Y_LIMIT)
            flags = a["layers"][i]["flags"]
            if flags & nb.LAYER_NORM:
                mean = div_round(int(y.sum()), H)
                d = y - mean
                var = div_round(int((d * d).sum()), H)
                std = isqrt(var + layer["eps"])
                r = ((1 << (32 + XHAT_EXPONENT)) + std // 2) // std
                xhat = rs(d * r, 32)
                out = rs(layer["gamma"] * xhat, GAMMA_EXPONENT + XHAT_EXPONENT - layer["s_out"]) + layer["beta"]
            else:
                out = rs(y, layer["s_y"] - layer["s_out"])
            if flags & nb.LAYER_RELU:
                out = np.maximum(out, 0)
            h = np.clip(out, -ACT_LIMIT, ACT_LIMIT)
            for key, li in (("local", a["local_head_layer"]), ("global", a["global_head_layer"])):
                if li == i and key in prog["heads"]:
                    hd = prog["heads"][key]
                    v = _requant_rows_apply(self.q[key] @ h, hd["pre"], hd["multiplier"], hd["shift"]) + hd["bias"]
                    v = np.clip(v, -HEAD_LIMIT, HEAD_LIMIT)
                    if key == "local":
                        local = v
                    else:
                        glob = v
        return local, glob


def _requant_rows_apply(acc, pre, M, n):
    """Row-wise _requant with per-row shifts n (int64 arrays)."""
    a = np.clip(rs(acc, pre), -ACC_LIMIT, ACC_LIMIT)
    prod = a * M
    half = np.left_shift(np.int64(1), n - 1)
    return (prod + half) >> n


def to_fixed(x, exponent, limit):
    return int(np.clip(np.rint(float(x) * 2.0 ** exponent), -limit, limit))


def frame_to_t_q(k, clip_length):
    """t of (integer) frame k in Q24: k / clip_length * 2 - 1, rounded half away from zero."""
    return div_round(k * (2 << T_EXPONENT), clip_length) - (1 << T_EXPONENT)


# ----------------------------------------------------------------------------------------------------
# Golden file: what tests/lib/test_fixed_point.cpp compares the C++ with.
GOLDEN_MAGIC = b"NFXG"
GOLDEN_HEADER = struct.Struct("<4s7I")  # magic, version, cases, frames, z_l, z_g, local_out, global_out


def make_cases(info, prog, cases, frames, seed):
    a = info["arch"]
    rng = np.random.default_rng(seed)
    s_z = prog["latent_exponent"]
    out = []
    for c in range(cases):
        z_l = [to_fixed(v, s_z, ACT_LIMIT) for v in rng.standard_normal(a["z_l_size"])]
        z_g = [to_fixed(v, s_z, ACT_LIMIT) for v in rng.standard_normal(a["z_g_size"])]
        # t: integer frames of the window, fractional frames and a few outside it (extrapolation).
        ts = [frame_to_t_q(k, a["clip_length"]) for k in range(0, a["clip_length"], max(1, a["clip_length"] // frames))]
        ts = ts[:frames]
        ts += [int(v) for v in rng.integers(-(3 << T_EXPONENT), 3 << T_EXPONENT, size=frames - len(ts))]
        out.append((np.array(z_l, np.int64), np.array(z_g, np.int64), np.array(ts, np.int64)))
    return out


def write_golden(path, info, prog, cases, frames, seed):
    a = info["arch"]
    dec = FixedDecoder(info, prog)
    gout = a["global_out"] if "global" in prog["heads"] else 0
    buf = bytearray(GOLDEN_HEADER.pack(GOLDEN_MAGIC, 1, cases, frames, a["z_l_size"], a["z_g_size"],
                                       a["local_out"], gout))
    for z_l, z_g, ts in make_cases(info, prog, cases, frames, seed):
        b = dec.bind(z_l, z_g)
        buf += z_l.astype("<i2").tobytes() + z_g.astype("<i2").tobytes() + ts.astype("<i4").tobytes()
        locs, globs = [], []
        for t in ts:
            lo, gl = dec.decode_heads(b, int(t))
            locs.append(lo)
            if gout:
                globs.append(gl)
        buf += np.concatenate(locs).astype("<i4").tobytes()
        if gout:
            buf += np.concatenate(globs).astype("<i4").tobytes()
    tmp = path + ".tmp"
    with open(tmp, "wb") as f:
        f.write(bytes(buf))
    os.replace(tmp, path)


# ----------------------------------------------------------------------------------------------------
# Accuracy against a float network.

def _rot6d(d):
    a1, a2 = d[..., 0:3], d[..., 3:6]
    b1 = a1 / np.maximum(np.linalg.norm(a1, axis=-1, keepdims=True), 1e-12)
    b2 = a2 - (b1 * a2).sum(-1, keepdims=True) * b1
    b2 = b2 / np.maximum(np.linalg.norm(b2, axis=-1, keepdims=True), 1e-12)
    return np.stack([b1, b2, np.cross(b1, b2)], axis=-2)


def accuracy(info, prog, reference_info, cases=4, frames=128, seed=11):
    """Mean / max angle (degrees) between the joint rotations (local head as rows-6D) of the integer path
    and the float network of ``reference_info``, and the mean absolute error of the global head."""
    a = info["arch"]
    dec = FixedDecoder(info, prog)
    rng = np.random.default_rng(seed)
    s_z = prog["latent_exponent"]
    angles, gerr = [], []
    for _ in range(cases):
        z_l = rng.standard_normal(a["z_l_size"])
        z_g = rng.standard_normal(a["z_g_size"])
        zq_l = np.array([to_fixed(v, s_z, ACT_LIMIT) for v in z_l], np.int64)
        zq_g = np.array([to_fixed(v, s_z, ACT_LIMIT) for v in z_g], np.int64)
        b = dec.bind(zq_l, zq_g)
        t_q = [frame_to_t_q(k, a["clip_length"]) for k in range(frames)]
        ts = [v / float(1 << T_EXPONENT) for v in t_q]
        loc_f, glob_f = float_forward(reference_info, z_l, z_g, ts)
        for k, t in enumerate(t_q):
            lo, gl = dec.decode_heads(b, t)
            lo = lo / 2.0 ** prog["heads"]["local"]["s_out"]
            J = a["local_out"] // 6
            Ri = _rot6d(lo[:6 * J].reshape(J, 6))
            Rf = _rot6d(loc_f[k, :6 * J].reshape(J, 6))
            c = np.clip((np.einsum("jab,jab->j", Ri, Rf) - 1) / 2, -1, 1)
            used = np.linalg.norm(loc_f[k, :6 * J].reshape(J, 6), axis=1) > 1e-6  # constant-zero channels (the root's)
            angles.append(np.degrees(np.arccos(c[used])))
            if gl is not None:
                gerr.append(np.abs(gl / 2.0 ** prog["heads"]["global"]["s_out"] - glob_f[k]))
    ang = np.concatenate(angles)
    res = {"mean_angle_deg": float(ang.mean()), "max_angle_deg": float(ang.max())}
    if gerr:
        res["global_head_mean_abs"] = float(np.concatenate(gerr).mean())
    return res


def add_fixed_section(data, **kw):
    info = nb.read_blob(data)
    if info["unknown_sections"]:
        raise nb.BlobError("the blob already has sections this tool does not copy: %s"
                           % ", ".join(sorted(info["unknown_sections"])))
    prog = build_program(info, **kw)
    tensors = [(e["name"], info["stored"][e["name"]]) for e in info["tensor_entries"]]
    out = nb.rewrite_blob(info, tensors, extra_sections=[(KIND_FXPT, pack_program(info["arch"], prog))])
    read_fixed(out)
    return out


def main(argv=None):
    p = argparse.ArgumentParser(prog="nemf_tools.fixed", description=__doc__.split("\n")[1],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("input", help="an int8 / int16 .nemf blob (or, with --golden / --accuracy, one with FXPT)")
    p.add_argument("-o", "--output", help="write the blob with its FXPT section here")
    p.add_argument("--latents", type=int, default=16, help="calibration latents from N(0, I) (default 16)")
    p.add_argument("--grid", type=int, default=256, help="calibration t-grid size over [-1, 1) (default 256)")
    p.add_argument("--seed", type=int, default=0, help="calibration seed (default 0)")
    p.add_argument("--headroom", type=float, default=2.0, help="range headroom factor (default 2)")
    p.add_argument("--golden", help="write the reference outputs of the integer path here")
    p.add_argument("--cases", type=int, default=3)
    p.add_argument("--frames", type=int, default=64)
    p.add_argument("--golden-seed", type=int, default=1)
    p.add_argument("--accuracy", action="store_true", help="print the error against the float network")
    p.add_argument("--reference", help="float blob to compare with (default: the input's own dequantized weights)")
    args = p.parse_args(argv)
    try:
        with open(args.input, "rb") as f:
            data = f.read()
        if args.output:
            data = add_fixed_section(data, latents=args.latents, grid=args.grid, seed=args.seed,
                                     headroom=args.headroom)
            tmp = args.output + ".tmp"
            with open(tmp, "wb") as f:
                f.write(data)
            os.replace(tmp, args.output)
        info, prog = read_fixed(data)
        if args.golden:
            write_golden(args.golden, info, prog, args.cases, args.frames, args.golden_seed)
        if args.accuracy:
            ref_info = info
            if args.reference:
                with open(args.reference, "rb") as f:
                    ref_info = nb.read_blob(f.read())
            res = accuracy(info, prog, ref_info)
            print(" ".join("%s %.5f" % kv for kv in res.items()))
    except (OSError, nb.BlobError) as e:
        print("nemf_fixed: error: %s" % e, file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
