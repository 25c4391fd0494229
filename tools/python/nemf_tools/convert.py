"""Convert the authors' NeMF decoder checkpoint (``nemf.pth``) into a nemf weight blob (format v1; v2 with --precision other than f32).

The architecture is inferred from the tensor shapes (weights_format.md, design/nemf_reference.md §1, §9.2):

* bandwidth n from ``positional_encoding.frequencies`` (must be exactly 2^0..2^(n-1));
* hidden and the block input widths from ``mlp.{i}.fc.weight``; LayerNorm from ``mlp.{i}.norm_layer.*``;
* z_l = in_0 - PE width; z_g from the first block wider than hidden + PE + z_l (the local head then reads
  the block before it; without such a block the local head reads block 7);
* generative (model kind 1) when z_l > 0, single motion (model kind 2) otherwise.

Output channel segments: generative: local [0,6J) joint_rotations_6d; global [0,6) root_orientation_6d
when global_out >= 6, plus root_velocity [6,9), root_height [9,10), contact_logits [10,18) when
global_out == 18 (other channels stay unused). Single motion: local_out = 6J + 10 holds joints [0,6J),
root_orientation_6d [6J,6J+6), root_velocity [6J+6,6J+9), root_height [6J+9].
Flags: root_transform; joint copies J-2 <- J-4 and J-1 <- J-3 (the authors' unconditional hand copy).

Single-motion ("basic") checkpoints: blocks 8..10 and global_linear exist in the state_dict but never run
in the authors' code (they stay at their random initialisation); they are checked but NOT written
(num_layers 8, no global head).

Anything unexpected is refused with exit code 2 and a message naming the key: missing or unexpected keys
(for example SIREN-style ``mlp.0.weight``), wrong shapes, non-float tensors, non-finite values, bad
frequencies, or a skeleton whose joint count does not match the local head.

--precision int8 / int16: the integers are chosen by --calibrate (nemf_tools.calibrate; default gptq:
error-compensating rounding on calibration activations of the decoder with t ~ U[-1, 1), z ~ N(0, I) from a
fixed seed, plus bias correction of the quantized matrices' f32 biases; bias: round to nearest plus bias
correction; none: plain round to nearest, blob.quantize). The library function ``build`` defaults to
calibrate="none".

Library use: ``convert_state_dict(state_dict, clip_length=128, fps=30.0, skeleton="auto", latent_columns="apart") -> bytes``.
"""

import argparse
import json
import math
import os
import re
import sys


import numpy as np  # noqa: E402

from . import blob as nb
from . import quantize as nemf_quantize

SKELETON_CHOICES = ("auto", "smpl-male", "smpl-female", "none")
DEFAULT_LOCAL_HEAD_LAYER = 7


class ConversionError(Exception):
    """The checkpoint (or the options) cannot be converted; the message names the reason."""


class Conversion:
    """Result of analysing a state_dict: arch dict, tensors to write, skeleton, notes, and the blob."""

    def __init__(self):
        self.arch = None
        self.tensors = []           # (name, float32 numpy array), in write order
        self.skeleton = None
        self.skeleton_label = "none"
        self.notes = []
        self.skipped_keys = []      # present in the checkpoint but not written (dead in the authors' code)
        self.precision = "f32"      # storage of the decoder weight matrices in the blob
        self.blob = None

    @property
    def parameter_count(self):
        return sum(int(a.size) for _, a in self.tensors)


# ----------------------------------------------------------------------------------------------------
# Loading

def load_checkpoint(path):
    """torch.load(map_location='cpu') of a flat state_dict; returns an OrderedDict name -> tensor."""
    import torch
    try:
        try:
            sd = torch.load(path, map_location="cpu", weights_only=True)
        except TypeError:  # torch without weights_only
            sd = torch.load(path, map_location="cpu")
    except FileNotFoundError:
        raise ConversionError("checkpoint %s does not exist" % path)
    except Exception as e:  # noqa: BLE001 - any unpickling problem is a refusal
        raise ConversionError("cannot load %s with torch.load: %s" % (path, e))
    if not isinstance(sd, dict):
        raise ConversionError("%s does not hold a state_dict (a flat dict of tensors) but a %s"
                              % (path, type(sd).__name__))
    return sd


def load_skeleton(spec):
    """spec: 'smpl-male' | 'smpl-female' | 'none' | path to a JSON file | dict. Returns (skeleton or None,
    label). 'auto' is resolved by the caller."""
    if spec is None or spec == "none":
        return None, "none"
    if isinstance(spec, dict):
        skel, label = spec, "custom"
    elif spec in ("smpl-male", "smpl-female"):
        from . import reference as ref  # needs torch; fine, the converter needs it anyway
        return ref.smpl_skeleton(spec.split("-")[1]), spec
    else:
        try:
            with open(spec, "r", encoding="utf-8") as f:
                skel = json.load(f)
        except (OSError, ValueError) as e:
            raise ConversionError("cannot read skeleton JSON %s: %s" % (spec, e))
        label = spec
        if not isinstance(skel, dict):
            raise ConversionError("skeleton JSON %s must be an object" % spec)
    for k in ("names", "parents", "offsets", "up"):
        if k not in skel:
            raise ConversionError("skeleton %s lacks the field %r (need names, parents, offsets, up)" % (label, k))
    try:
        skel = {"names": list(skel["names"]), "parents": [int(p) for p in skel["parents"]],
                "offsets": [[float(v) for v in o] for o in skel["offsets"]], "up": skel["up"]}
        nb.check_skeleton(skel)
    except (TypeError, ValueError) as e:
        raise ConversionError("skeleton %s is invalid: %s" % (label, e))
    return skel, label


# ----------------------------------------------------------------------------------------------------
# Analysis

_KEY_RE = re.compile(r"^(?:positional_encoding\.frequencies"
                     r"|mlp\.(\d+)\.(?:fc|norm_layer)\.(?:weight|bias)"
                     r"|(?:local|global)_linear\.0\.(?:weight|bias))$")
_SIREN_RE = re.compile(r"^mlp\.\d+\.(?:weight|bias)$")


def _shape(t):
    return tuple(int(d) for d in t.shape)


def _fmt_shape(s):
    return "(" + ", ".join(str(d) for d in s) + ("," if len(s) == 1 else "") + ")"


def _to_numpy(key, t):
    """Tensor -> float32 numpy array; refuses non-float dtypes and non-finite values."""
    import torch
    if not isinstance(t, torch.Tensor):
        raise ConversionError("key '%s' holds a %s, not a tensor" % (key, type(t).__name__))
    if not t.is_floating_point():
        raise ConversionError("tensor '%s' has dtype %s, expected a floating-point tensor (float32)"
                              % (key, str(t.dtype).replace("torch.", "")))
    a = t.detach().to("cpu", torch.float32).contiguous().numpy()
    if not np.all(np.isfinite(a)):
        bad = ~np.isfinite(a)
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ConversionError("tensor '%s' holds %d non-finite value(s) (%d NaN), first at index %s"
                              % (key, int(bad.sum()), int(np.isnan(a).sum()), idx))
    return a


def analyse_state_dict(state_dict, clip_length=128, fps=30.0, skeleton="auto"):
    """Infer the architecture and collect the tensors to write. Returns a Conversion (blob not built).
    Raises ConversionError naming the offending key."""
    import torch

    if not isinstance(clip_length, int) or clip_length < 1:
        raise ConversionError("--clip-length must be an integer >= 1, not %r" % (clip_length,))
    try:
        fps = float(fps)
    except (TypeError, ValueError):
        raise ConversionError("--fps must be a number, not %r" % (fps,))
    if not (math.isfinite(float(np.float32(fps))) and fps > 0):
        raise ConversionError("--fps must be finite and > 0, not %r" % (fps,))
    conv = Conversion()
    keys = list(state_dict.keys())

    # 1. Unexpected keys (checked first, so that e.g. a SIREN checkpoint is named as such).
    for k in keys:
        if not isinstance(k, str) or not _KEY_RE.match(k):
            hint = ""
            if isinstance(k, str) and _SIREN_RE.match(k):
                hint = " (a SIREN-style layer key; only siren: False decoders are supported)"
            elif isinstance(k, str) and k.startswith("module."):
                hint = " (a DataParallel prefix; strip 'module.')"
            elif isinstance(k, str) and ("." not in k):
                hint = " (is this a wrapped checkpoint rather than the nemf.pth state_dict?)"
            raise ConversionError("unexpected key '%s'%s" % (k, hint))

    def need(key, shape_hint=None):
        if key not in state_dict:
            raise ConversionError("missing key '%s'%s" % (key, "" if shape_hint is None else
                                                          " (expected shape %s)" % _fmt_shape(shape_hint)))
        return state_dict[key]

    # 2. Values: tensors, floating point, finite (every key, dead ones included).
    arrays = {k: _to_numpy(k, state_dict[k]) for k in keys}
    converted = [k for k in keys if state_dict[k].dtype != torch.float32]
    if converted:
        conv.notes.append("converted to float32: %s" % ", ".join(converted))

    # 3. Positional encoding.
    fk = "positional_encoding.frequencies"
    need(fk)
    freq = arrays[fk]
    if freq.ndim != 1:
        raise ConversionError("tensor '%s' has shape %s, expected a vector (n,)" % (fk, _fmt_shape(freq.shape)))
    n = int(freq.shape[0])
    if n > nb.MAX_BANDWIDTH:
        raise ConversionError("tensor '%s' has %d frequencies; the format allows at most 16" % (fk, n))
    expected_freq = np.array([2.0 ** i for i in range(n)], dtype=np.float32)
    if not np.array_equal(freq, expected_freq):
        raise ConversionError("tensor '%s' must hold exactly 2^i = %s, found %s"
                              % (fk, expected_freq.tolist(), freq.tolist()))
    pe = nb.pe_width(n)

    # 4. Blocks: contiguous indices 0..L-1, fc always, norm_layer for all or none.
    idx = sorted({int(m.group(1)) for m in (_KEY_RE.match(k) for k in keys) if m.group(1) is not None})
    if not idx:
        raise ConversionError("missing key 'mlp.0.fc.weight' (no decoder blocks found)")
    L = idx[-1] + 1
    norm = ("mlp.0.norm_layer.weight" in state_dict) or ("mlp.0.norm_layer.bias" in state_dict)
    if not norm:
        for i in idx:
            for s in ("weight", "bias"):
                if "mlp.%d.norm_layer.%s" % (i, s) in state_dict:
                    raise ConversionError("missing key 'mlp.0.norm_layer.%s' (block %d has a LayerNorm, "
                                          "block 0 does not)" % (s, i))
    w0 = need("mlp.0.fc.weight")
    if arrays["mlp.0.fc.weight"].ndim != 2:
        raise ConversionError("tensor 'mlp.0.fc.weight' has shape %s, expected (hidden, in)"
                              % _fmt_shape(_shape(w0)))
    hidden, in0 = _shape(w0)
    if not 1 <= hidden <= nb.MAX_HIDDEN:
        raise ConversionError("tensor 'mlp.0.fc.weight' has %d rows; hidden must be 1..8192" % hidden)
    if L > nb.MAX_LAYERS:
        raise ConversionError("key 'mlp.%d.fc.weight': %d blocks, the format allows at most 32" % (L - 1, L))
    z_l = in0 - pe
    if z_l < 0:
        raise ConversionError("tensor 'mlp.0.fc.weight' has shape %s, but the positional encoding alone is "
                              "%d wide (expected (%d, %d + z_l))" % (_fmt_shape((hidden, in0)), pe, hidden, pe))
    base = hidden + pe + z_l

    for i in range(L):
        need("mlp.%d.fc.weight" % i)
    in_widths = []
    for i in range(L):
        a = arrays["mlp.%d.fc.weight" % i]
        if a.ndim != 2 or a.shape[0] != hidden:
            raise ConversionError("tensor 'mlp.%d.fc.weight' has shape %s, expected (%d, in)"
                                  % (i, _fmt_shape(a.shape), hidden))
        in_widths.append(int(a.shape[1]))
    # The rule: z_g from the first block wider than base; the local head reads the block before it.
    z_g = 0
    local_head = DEFAULT_LOCAL_HEAD_LAYER
    for i in range(1, L):
        if in_widths[i] > base:
            z_g = in_widths[i] - base
            local_head = i - 1
            break

    # For a useful message on a broken checkpoint, the rule's answer is replaced by the split that explains
    # strictly more block widths (a valid checkpoint matches the rule with no mismatch, so it is unaffected).
    def mismatches(lh, zg):
        return sum(1 for i in range(1, L) if in_widths[i] != (base if i <= lh else base + zg))

    best = mismatches(local_head, z_g)
    for lh in range(0, L - 1):
        tail = in_widths[lh + 1:]
        mode = max(sorted(set(tail)), key=tail.count)
        if mode - base > 0 and mismatches(lh, mode - base) < best:
            best, local_head, z_g = mismatches(lh, mode - base), lh, mode - base
    generative = z_l > 0
    if not generative and z_g > 0:
        raise ConversionError("tensor 'mlp.%d.fc.weight' has shape %s: a z_g input without z_l "
                              "(single-motion model with a global latent) is not supported"
                              % (local_head + 1, _fmt_shape((hidden, in_widths[local_head + 1]))))
    if local_head >= L:
        raise ConversionError("missing key 'mlp.%d.fc.weight': the local head reads block %d, the checkpoint "
                              "has only %d blocks" % (local_head, local_head, L))

    def expected_inputs(i):
        codes = [] if i == 0 else [nb.INPUT_H]
        codes.append(nb.INPUT_PE)
        if z_l:
            codes.append(nb.INPUT_ZL)
        if i > local_head and z_g:
            codes.append(nb.INPUT_ZG)
        return codes

    def describe(codes):
        w = {nb.INPUT_H: hidden, nb.INPUT_PE: pe, nb.INPUT_ZL: z_l, nb.INPUT_ZG: z_g}
        return "[" + ", ".join("%s %d" % (nb.INPUT_NAMES[c], w[c]) for c in codes) + "]"

    widths_of = {nb.INPUT_H: hidden, nb.INPUT_PE: pe, nb.INPUT_ZL: z_l, nb.INPUT_ZG: z_g}
    for i in range(L):
        codes = expected_inputs(i)
        want = sum(widths_of[c] for c in codes)
        key = "mlp.%d.fc.weight" % i
        if in_widths[i] != want:
            raise ConversionError("tensor '%s' has shape %s, expected %s = %s"
                                  % (key, _fmt_shape((hidden, in_widths[i])), _fmt_shape((hidden, want)),
                                     describe(codes)))
        if want == hidden:
            raise ConversionError("tensor '%s' has shape %s: a block whose input width equals its output "
                                  "width would be residual, which the format does not describe"
                                  % (key, _fmt_shape((hidden, want))))
        vec_keys = ["mlp.%d.fc.bias" % i]
        if norm:
            vec_keys += ["mlp.%d.norm_layer.weight" % i, "mlp.%d.norm_layer.bias" % i]
        for vk in vec_keys:
            need(vk, (hidden,))
            if arrays[vk].shape != (hidden,):
                raise ConversionError("tensor '%s' has shape %s, expected %s"
                                      % (vk, _fmt_shape(arrays[vk].shape), _fmt_shape((hidden,))))

    # 5. Heads.
    def head(prefix):
        wk, bk = prefix + ".0.weight", prefix + ".0.bias"
        need(wk, ("out", hidden))
        w = arrays[wk]
        if w.ndim != 2 or w.shape[1] != hidden or w.shape[0] < 1:
            raise ConversionError("tensor '%s' has shape %s, expected (out, %d)" % (wk, _fmt_shape(w.shape), hidden))
        out = int(w.shape[0])
        need(bk, (out,))
        if arrays[bk].shape != (out,):
            raise ConversionError("tensor '%s' has shape %s, expected %s"
                                  % (bk, _fmt_shape(arrays[bk].shape), _fmt_shape((out,))))
        return out

    local_out = head("local_linear")
    global_out = head("global_linear")

    # 6. Output meaning.
    if generative:
        if local_out % 6:
            raise ConversionError("tensor 'local_linear.0.weight' has shape %s: a generative local head must "
                                  "be 6J wide" % _fmt_shape((local_out, hidden)))
        J = local_out // 6
        segments = [{"head": nb.HEAD_LOCAL, "meaning": nb.MEANING_JOINT_ROTATIONS_6D, "first": 0, "count": 6 * J}]
        if global_out >= 6:
            segments.append({"head": nb.HEAD_GLOBAL, "meaning": nb.MEANING_ROOT_ORIENTATION_6D, "first": 0, "count": 6})
        if global_out == 18:
            segments += [
                {"head": nb.HEAD_GLOBAL, "meaning": nb.MEANING_ROOT_VELOCITY, "first": 6, "count": 3},
                {"head": nb.HEAD_GLOBAL, "meaning": nb.MEANING_ROOT_HEIGHT, "first": 9, "count": 1},
                {"head": nb.HEAD_GLOBAL, "meaning": nb.MEANING_CONTACT_LOGITS, "first": 10, "count": 8},
            ]
        if global_out not in (6, 18):
            conv.notes.append("global head has %d channels; channels not covered by a segment are unused"
                              % global_out)
        if L - 1 <= local_head:
            raise ConversionError("missing key 'mlp.%d.fc.weight': a generative model needs global blocks after "
                                  "the local head (block %d)" % (local_head + 1, local_head))
        written_layers = L
        global_head = L - 1
        model_kind = nb.MODEL_GENERATIVE
    else:
        if local_out < 16 or (local_out - 10) % 6:
            raise ConversionError("tensor 'local_linear.0.weight' has shape %s: a single-motion local head must "
                                  "be 6J + 10 wide" % _fmt_shape((local_out, hidden)))
        J = (local_out - 10) // 6
        segments = [
            {"head": nb.HEAD_LOCAL, "meaning": nb.MEANING_JOINT_ROTATIONS_6D, "first": 0, "count": 6 * J},
            {"head": nb.HEAD_LOCAL, "meaning": nb.MEANING_ROOT_ORIENTATION_6D, "first": 6 * J, "count": 6},
            {"head": nb.HEAD_LOCAL, "meaning": nb.MEANING_ROOT_VELOCITY, "first": 6 * J + 6, "count": 3},
            {"head": nb.HEAD_LOCAL, "meaning": nb.MEANING_ROOT_HEIGHT, "first": 6 * J + 9, "count": 1},
        ]
        written_layers = local_head + 1
        global_head = nb.NO_HEAD
        model_kind = nb.MODEL_SINGLE_MOTION
        dead = ["mlp.%d.*" % i for i in range(written_layers, L)] + ["global_linear.0.*"]
        conv.skipped_keys = [k for k in keys if k != fk and (
            k.startswith("global_linear.") or
            (k.startswith("mlp.") and int(k.split(".")[1]) >= written_layers))]
        conv.notes.append("single-motion model: %s never run in the authors' code (they stay at their random "
                          "initialisation) and were not written; num_layers %d, no global head"
                          % (", ".join(dead), written_layers))
    if not 4 <= J <= nb.MAX_JOINTS:
        raise ConversionError("tensor 'local_linear.0.weight' has shape %s, giving J = %d joints; need 4..256 "
                              "(the authors' hand copy J-2 <- J-4 needs at least 4)"
                              % (_fmt_shape((local_out, hidden)), J))

    # 7. Skeleton.
    if skeleton == "auto":
        skeleton = "smpl-male" if J == 24 else "none"
    skel, label = load_skeleton(skeleton)
    if skel is not None and len(skel["parents"]) != J:
        raise ConversionError("skeleton %s has %d joints but the local head ('local_linear.0.weight', shape %s) "
                              "predicts J = %d" % (label, len(skel["parents"]), _fmt_shape((local_out, hidden)), J))
    conv.skeleton, conv.skeleton_label = skel, label

    layer_flags = nb.LAYER_RELU | (nb.LAYER_NORM if norm else 0)
    conv.arch = {
        "model_kind": model_kind, "hidden": hidden, "num_layers": written_layers, "pe_bandwidth": n,
        "z_l_size": z_l, "z_g_size": z_g, "local_head_layer": local_head, "global_head_layer": global_head,
        "local_out": local_out, "global_out": global_out if generative else 0, "clip_length": clip_length,
        "fps": float(fps), "layer_norm_eps": 1e-5, "num_joints": J, "flags": nb.ARCH_FLAG_ROOT_TRANSFORM,
        "layers": [{"inputs": expected_inputs(i), "flags": layer_flags} for i in range(written_layers)],
        "segments": segments,
        "joint_copies": [(J - 2, J - 4), (J - 1, J - 3)],
    }
    for name, shape in nb.decoder_tensor_shapes(conv.arch):
        a = arrays[name]
        assert a.shape == tuple(shape), (name, a.shape, shape)
        conv.tensors.append((name, a))
    return conv


def build(state_dict, clip_length=128, fps=30.0, skeleton="auto", local_encoder=None, global_encoder=None,
          encoder_frames=None, joint_copies="auto", local_stats=None, global_stats=None, precision="f32",
          calibrate="none", calibration=None, latent_columns="apart", int16_head=False, skeleton_map=None):
    """analyse_state_dict + write the blob + read it back through the strict reader. local_encoder /
    global_encoder: optional state_dicts of the authors' LocalEncoder / GlobalEncoder (nemf_tools.encoders;
    a local encoder may also use the GlobalEncoder's residual-block structure), written as LENC / GENC encoder
    programs over windows of encoder_frames (default clip_length) frames, with optional input statistics
    local_stats / global_stats = (mean, std) per channel. joint_copies: "auto" (the authors' SMPL hand copy)
    or a list of (dst, src) pairs, [] for none (skeletons without SMPL's hand joints). precision: storage
    of the decoder's dense weight matrices (blob.weight_tensor_names): f32 (default, format v1), f16,
    bf16, int16 or int8 (per-row scales; format v2, weights_format.md §5.2); everything else stays f32.
    calibrate (int8 / int16): "none" (default here: round to nearest, blob.quantize), "bias" or "gptq"
    (nemf_tools.calibrate: integers chosen on calibration activations of the decoder, biases of the
    quantized matrices corrected); calibration: its options (samples, seed, damp, log) or None.
    latent_columns: "apart" (default; format v3, weights_format.md §4.1 flag bit 2: each block's z_l / z_g
    columns stored after its [h, PE] rows, which the per-frame products then read contiguously) or
    "inline" (the authors' (out, in) rows as they are; format v1 / v2). The values are the same.
    int16_head (precision int8): the local head and the block it reads stored in int16 (a mixed blob).
    skeleton_map: the JSON text of the model's skeleton map (nemf_tools.skeleton_map), written as SMAP."""
    if latent_columns not in ("apart", "inline"):
        raise ConversionError("latent_columns must be apart or inline, not %r" % (latent_columns,))
    if precision not in nb.PRECISIONS:
        raise ConversionError("--precision must be one of %s, not %r" % (", ".join(nb.PRECISIONS), precision))
    conv = analyse_state_dict(state_dict, clip_length, fps, skeleton)
    conv.precision = precision
    if int16_head:
        if precision != "int8":
            raise ConversionError("--int16-head needs --precision int8, not %s" % precision)
        conv.precision = "int8, with %s in int16" % " and ".join(nb.int16_head_tensors(conv.arch))
    if joint_copies != "auto":
        J = conv.arch["num_joints"]
        copies = [(int(d), int(s)) for d, s in joint_copies]
        if len(copies) > nb.MAX_JOINT_COPIES or any(not (0 <= d < J and 0 <= s < J) for d, s in copies):
            raise ConversionError("joint copies %s do not fit %d joints (at most 8 pairs)" % (copies, J))
        conv.arch["joint_copies"] = copies
    from . import encoders as ne  # torch-based; only needed here

    encoders = {}
    frames = encoder_frames or clip_length
    try:
        for kind, sd, size, stats in ((nb.KIND_LENC, local_encoder, conv.arch["z_l_size"], local_stats),
                                      (nb.KIND_GENC, global_encoder, conv.arch["z_g_size"], global_stats)):
            if sd is None:
                continue
            if size == 0:
                raise ConversionError("the decoder has no %s latent, so it takes no %s encoder"
                                      % ("z_l" if kind == nb.KIND_LENC else "z_g", kind.decode()))
            mean, std = stats if stats is not None else (None, None)
            prefix = "lenc." if kind == nb.KIND_LENC else "genc."
            if "encoder.0.residual.0.weight" in sd:  # residual-block (GlobalEncoder) structure
                program, tensors = ne.global_encoder_program(sd, size, frames, mean=mean, std=std, prefix=prefix)
            else:
                program, tensors = ne.local_encoder_program(sd, size, frames, mean=mean, std=std, prefix=prefix)
            encoders[kind] = program
            conv.tensors += ne.as_numpy_tensors(tensors)
            conv.notes.append("%s: %d ops over %d x %d input features" % (
                kind.decode(), len(program["ops"]), program["input_frames"], program["input_channels"]))
    except ne.EncoderError as e:
        raise ConversionError(str(e))
    try:
        if calibrate != "none" and precision in ("int8", "int16"):
            conv.notes.append("%s weights: %s calibration (nemf_tools.calibrate)" % (precision, calibrate))
        conv.arch = nb.split_latent_columns(conv.arch, latent_columns == "apart")
        conv.blob = nb.write_blob(conv.arch, nemf_quantize.quantize_tensors(conv.arch, conv.tensors, precision, calibrate,
                                                                 int16_head=int16_head,
                                                                 **(calibration or {})),
                                  conv.skeleton, encoders, skeleton_map=skeleton_map)
        nb.read_blob(conv.blob)
    except nb.BlobError as e:
        raise ConversionError(str(e))
    return conv


def convert_state_dict(state_dict, clip_length=128, fps=30.0, skeleton="auto", latent_columns="apart"):
    """state_dict (name -> tensor) -> blob bytes. skeleton: 'auto' (smpl-male when J = 24, else none),
    'smpl-male', 'smpl-female', 'none' or None, a JSON path, or a dict {names, parents, offsets, up}.
    latent_columns: "apart" (format v3) or "inline" (v1), as in build."""
    return build(state_dict, clip_length, fps, skeleton, latent_columns=latent_columns).blob


# ----------------------------------------------------------------------------------------------------
# Summary and command line

def _group_layers(arch):
    groups = []
    for i, layer in enumerate(arch["layers"]):
        d = ", ".join(nb.INPUT_NAMES[c] for c in layer["inputs"])
        if groups and groups[-1][2] == d:
            groups[-1][1] = i
        else:
            groups.append([i, i, d, nb.layer_in_features(arch, i)])
    return groups


def format_summary(conv, source=None, dest=None):
    a = conv.arch
    lines = []
    if source or dest:
        lines.append("nemf_convert: %s -> %s" % (source, dest))
    kind = "generative (latent-conditioned)" if a["model_kind"] == nb.MODEL_GENERATIVE else "single motion (basic)"
    lines.append("  model kind       %d = %s" % (a["model_kind"], kind))
    lines.append("  hidden           %d, blocks Linear -> %sReLU" % (
        a["hidden"], "LayerNorm (eps 1e-5) -> " if a["layers"][0]["flags"] & nb.LAYER_NORM else ""))
    lines.append("  positional enc.  bandwidth %d (width %d)" % (a["pe_bandwidth"], nb.pe_width(a["pe_bandwidth"])))
    lines.append("  latents          z_l %d, z_g %d" % (a["z_l_size"], a["z_g_size"]))
    lines.append("  blocks written   %d" % a["num_layers"])
    for first, last, d, width in _group_layers(a):
        r = "%d" % first if first == last else "%d-%d" % (first, last)
        lines.append("    %-6s [%s]  in %d" % (r, d, width))
    lines.append("  local head       block %d -> %d channels" % (a["local_head_layer"], a["local_out"]))
    if a["global_head_layer"] == nb.NO_HEAD:
        lines.append("  global head      none")
    else:
        lines.append("  global head      block %d -> %d channels" % (a["global_head_layer"], a["global_out"]))
    for s in a["segments"]:
        lines.append("  segment          %-6s [%d, %d) %s" % ("local" if s["head"] == 0 else "global", s["first"],
                                                            s["first"] + s["count"], nb.MEANING_NAMES[s["meaning"]]))
    lines.append("  joints           %d; root_transform on; copies %s" % (
        a["num_joints"], ", ".join("%d <- %d" % c for c in a["joint_copies"])))
    lines.append("  time             clip_length %d frames, %g fps" % (a["clip_length"], a["fps"]))
    if conv.skeleton is None:
        lines.append("  skeleton         none")
    else:
        lines.append("  skeleton         %s (%d joints, up %s)" % (conv.skeleton_label, len(conv.skeleton["parents"]),
                                                                 conv.skeleton["up"]))
    lines.append("  parameters       {:,} in {} tensors".format(conv.parameter_count, len(conv.tensors)))
    if conv.blob is not None:
        lines.append("  blob             {:,} bytes (format v{}, weight matrices {})".format(
            len(conv.blob), conv.blob[8], conv.precision))
    for note in conv.notes:
        lines.append("  note: " + note)
    return "\n".join(lines)


def _parse_args(argv):
    p = argparse.ArgumentParser(
        prog="nemf_tools.convert",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Convert the authors' NeMF decoder checkpoint (nemf.pth state_dict) into a .nemf blob "
                    "(format version 3 by default; 1, or 2 with --precision other than f32, with --latent-columns inline; "
                    "see weights_format.md).",
        epilog="Single-motion ('basic') checkpoints: blocks 8-10 and global_linear are never executed by the "
               "authors' code and are NOT written (num_layers 8, no global head).\n"
               "Exit codes: 0 converted, 2 refused (the message on stderr names the offending key).")
    p.add_argument("checkpoint", help="the authors' nemf.pth (torch.save of NeuralMotionField.state_dict())")
    p.add_argument("-o", "--output", required=True, help="the .nemf file to write")
    p.add_argument("--clip-length", type=int, default=128,
                   help="frames in the training window (t = k / clip_length * 2 - 1); default 128")
    p.add_argument("--fps", type=float, default=30.0, help="frame rate of the training data; default 30")
    p.add_argument("--skeleton", default="auto",
                   help="smpl-male | smpl-female | none | PATH.json ({names, parents, offsets, up}); "
                        "default: smpl-male when the model has 24 joints, otherwise none")
    p.add_argument("--local-encoder", help="the authors' local_encoder.pth (LocalEncoder state_dict) -> LENC")
    p.add_argument("--global-encoder", help="the authors' global_encoder.pth (GlobalEncoder state_dict) -> GENC")
    p.add_argument("--encoder-frames", type=int, default=None, help="encoder window in frames; default clip length")
    p.add_argument("--precision", default="f32", choices=("f32", "f16", "bf16", "int16", "int8"),
                   help="storage of the decoder's dense weight matrices (mlp.*.fc.weight and the heads): f32 "
                        "(default, format v1), f16, bf16, or int16 / int8 with one f32 scale per output row "
                        "(format v2); biases, LayerNorm and encoders stay f32")
    p.add_argument("--calibrate", default="gptq", choices=("none", "bias", "gptq"),
                   help="int8 / int16: how the integers are chosen (nemf_tools.calibrate): gptq (default) "
                        "error-compensating rounding on calibration activations plus bias correction, bias "
                        "round to nearest plus bias correction, none plain round to nearest")
    p.add_argument("--calibration-samples", type=int, default=None, help="calibration points (t, z); default 8192")
    p.add_argument("--calibration-seed", type=int, default=None, help="seed of the calibration points")
    p.add_argument("--int16-head", action="store_true",
                   help="with --precision int8: store the local head and the block it reads (the two matrices "
                        "whose rounding moves the joint rotations most) in int16; a blob of mixed precision")
    p.add_argument("--latent-columns", default="apart", choices=("apart", "inline"),
                   help="apart (default, format v3): each block's z_l / z_g weight columns stored after its "
                        "[h, PE] rows, so that a frame's products read contiguous rows (bind reads the latent "
                        "ones once per clip); inline: the checkpoint's rows as they are (format v1 / v2, for "
                        "readers before v3)")
    return p.parse_args(argv)


def main(argv=None):
    args = _parse_args(argv)
    try:
        sd = load_checkpoint(args.checkpoint)
        lenc = load_checkpoint(args.local_encoder) if args.local_encoder else None
        genc = load_checkpoint(args.global_encoder) if args.global_encoder else None
        calibration = {k: v for k, v in (("samples", args.calibration_samples), ("seed", args.calibration_seed))
                       if v is not None}
        conv = build(sd, args.clip_length, args.fps, args.skeleton, lenc, genc, args.encoder_frames,
                     precision=args.precision, calibrate=args.calibrate, calibration=calibration,
                     latent_columns=args.latent_columns, int16_head=args.int16_head)
    except ConversionError as e:
        print("nemf_convert: error: %s" % e, file=sys.stderr)
        return 2
    tmp = args.output + ".tmp"
    try:
        with open(tmp, "wb") as f:
            f.write(conv.blob)
        os.replace(tmp, args.output)
    except OSError as e:
        print("nemf_convert: error: cannot write %s: %s" % (args.output, e), file=sys.stderr)
        return 2
    print(format_summary(conv, args.checkpoint, args.output))
    return 0


if __name__ == "__main__":
    sys.exit(main())
