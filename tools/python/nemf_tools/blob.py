"""Writer and strict reader of the nemf weight blob (``.nemf``), format versions 1 to 3 (weights_format.md).

Stdlib + numpy only (no torch), so it can be imported anywhere.

    blob = write_blob(arch, tensors, skeleton)      # bytes
    info = read_blob(blob)                           # dict; raises BlobError on any violation

``arch`` is a dict with the ARCH fields (see ``ARCH_FIELDS``) plus
    layers        list of {"inputs": [codes], "flags": int}   (codes INPUT_H/PE/ZL/ZG)
    segments      list of {"head": 0|1, "meaning": int, "first": int, "count": int}
    joint_copies  list of (dst, src)
``tensors`` is a list of (name, numpy array) written as little-endian f32 in that order, or (name, StoredTensor)
for a tensor in another storage precision (``quantize(array, "f16" | "bf16" | "int8" | "int16")``; format
version 2, §5.2). A blob whose tensors are all f32 is written as version 1, byte for byte as before.
A layer whose flags have LAYER_LATENT_APART (``split_latent_columns(arch)`` sets it wherever it applies)
stores the latent columns of its weight matrix apart from the [h, PE] ones (format version 3, §4.1);
arrays given to and returned by this module are always the logical (out, in) matrices.
``skeleton`` is None or {"names": [...], "parents": [...], "offsets": [[x, y, z], ...], "up": "x"|"y"|"z"}.

Layout written: header (64) | section table (padded to 64) | ARCH | TENS | SKEL | tensor data, every
section and tensor 64-aligned, all padding zero, total size a multiple of 64, CRC-32 (zlib) over the
whole blob with the checksum field zeroed.

Run as a script to dump a blob: ``/usr/bin/python3 -m nemf_tools.blob MODEL.nemf``.
"""

import math
import struct
import sys
import zlib

import numpy as np

MAGIC = b"NEMF"
ENDIAN_TAG = 0x01020304
FORMAT_VERSION = 1            # what an all-f32 blob is written as
FORMAT_VERSION_PRECISIONS = 2  # the first version with f16 / bf16 / int8 / int16 tensors (§5.2)
FORMAT_VERSION_LATENT_APART = 3  # the first version with layer flag bit 2 (§4.1)
KNOWN_VERSIONS = (1, 2, 3)
HEADER_SIZE = 64
SECTION_ENTRY_SIZE = 32
MAX_SECTIONS = 64
ARCH_SIZE = 488
TENS_HEADER_SIZE = 16
TENS_ENTRY_SIZE = 96
TENSOR_NAME_SIZE = 48
MAX_TENSORS = 4096
SKEL_HEADER_SIZE = 16
JOINT_NAME_SIZE = 32
MAX_LAYERS = 32
MAX_SEGMENTS = 16
MAX_JOINT_COPIES = 8
MAX_JOINTS = 256
MAX_HIDDEN = 8192
MAX_BANDWIDTH = 16
ALIGN = 64

KIND_ARCH = b"ARCH"
KIND_TENS = b"TENS"
KIND_SKEL = b"SKEL"
KIND_SMAP = b"SMAP"  # skeleton map (weights_format.md §11): JSON text
SMAP_MAX_SIZE = 65536
KIND_PRIO = b"PRIO"  # latent prior (weights_format.md §12)
PRIO_HEADER_SIZE = 32
KNOWN_KINDS = (KIND_ARCH, KIND_TENS, KIND_SKEL, b"NORM", b"LENC", b"GENC", b"ROOT", KIND_SMAP, KIND_PRIO, b"LENM",
               b"GENM")

MODEL_GENERATIVE = 1
MODEL_SINGLE_MOTION = 2
NO_HEAD = 0xFFFFFFFF

INPUT_H, INPUT_PE, INPUT_ZL, INPUT_ZG = 1, 2, 3, 4
INPUT_NAMES = {INPUT_H: "h", INPUT_PE: "PE", INPUT_ZL: "z_l", INPUT_ZG: "z_g"}
LAYER_NORM = 1
LAYER_RELU = 2
LAYER_LATENT_APART = 4   # format v3: the weight matrix stores its latent columns after the others
ARCH_FLAG_ROOT_TRANSFORM = 1

HEAD_LOCAL, HEAD_GLOBAL = 0, 1
MEANING_UNUSED = 0
MEANING_JOINT_ROTATIONS_6D = 1
MEANING_ROOT_ORIENTATION_6D = 2
MEANING_ROOT_VELOCITY = 3
MEANING_ROOT_HEIGHT = 4
MEANING_CONTACT_LOGITS = 5
MEANING_NAMES = {0: "unused", 1: "joint_rotations_6d", 2: "root_orientation_6d", 3: "root_velocity",
                 4: "root_height", 5: "contact_logits"}

DTYPE_F32, DTYPE_F16, DTYPE_BF16, DTYPE_I8, DTYPE_I16 = 1, 2, 3, 4, 5
PRECISIONS = {"f32": DTYPE_F32, "f16": DTYPE_F16, "bf16": DTYPE_BF16, "int8": DTYPE_I8, "int16": DTYPE_I16}
DTYPE_NAMES = {v: k for k, v in PRECISIONS.items()}
DTYPE_SIZES = {DTYPE_F32: 4, DTYPE_F16: 2, DTYPE_BF16: 2, DTYPE_I8: 1, DTYPE_I16: 2}
_STORAGE = {DTYPE_F32: "<f4", DTYPE_F16: "<f2", DTYPE_BF16: "<u2", DTYPE_I8: "i1", DTYPE_I16: "<i2"}
_INT_MAX = {DTYPE_I8: 127, DTYPE_I16: 32767}
UP_AXES = {"x": 0, "y": 1, "z": 2}

# The fixed part of ARCH (offsets 0..71), in order.
ARCH_FIELDS = [
    ("model_kind", "I"), ("hidden", "I"), ("num_layers", "I"), ("pe_bandwidth", "I"), ("z_l_size", "I"),
    ("z_g_size", "I"), ("local_head_layer", "I"), ("global_head_layer", "I"), ("local_out", "I"),
    ("global_out", "I"), ("clip_length", "I"), ("fps", "f"), ("layer_norm_eps", "f"), ("num_joints", "I"),
    ("flags", "I"), ("num_segments", "I"), ("num_joint_copies", "I"), ("reserved", "I"),
]
_ARCH_FIXED = struct.Struct("<" + "".join(f for _, f in ARCH_FIELDS))
assert _ARCH_FIXED.size == 72
_HEADER = struct.Struct("<4sIIIQIIQI20s")
assert _HEADER.size == HEADER_SIZE
_SECTION = struct.Struct("<4sIQQQ")
assert _SECTION.size == SECTION_ENTRY_SIZE
_TENS_HEADER = struct.Struct("<IIQ")
_TENS_ENTRY = struct.Struct("<48sII4IQQQ")
assert _TENS_ENTRY.size == TENS_ENTRY_SIZE
_SKEL_HEADER = struct.Struct("<IIII")

# Encoder programs (weights_format.md §7).
KIND_LENC = b"LENC"
KIND_GENC = b"GENC"
# The in-betweening encoders (weights_format.md §13): LENC / GENC programs whose input has one more
# channel, the last, the per-frame observed mask (1 observed, 0 hidden).
KIND_LENM = b"LENM"
KIND_GENM = b"GENM"
ENCODER_KINDS = (KIND_LENC, KIND_GENC, KIND_LENM, KIND_GENM)
INBETWEEN_OF = {KIND_LENM: KIND_LENC, KIND_GENM: KIND_GENC}  # masked encoder -> its plain encoder
ENCODER_HEADER = struct.Struct("<8I")
ENCODER_OP = struct.Struct("<5I4I2fI")
assert ENCODER_HEADER.size == 32 and ENCODER_OP.size == 48
NO_TENSOR = 0xFFFFFFFF
ENCODER_OPCODES = {"conv1d": 1, "group_norm": 2, "tanh": 3, "relu": 4, "prelu": 5, "channel_mix": 6,
                   "avg_pool": 7, "axpby": 8, "copy": 9, "linear_out": 10}
ENCODER_OP_NAMES = {v: k for k, v in ENCODER_OPCODES.items()}


def pack_encoder(program, tensor_index):
    """Bytes of an encoder section. ``program``: dict input_channels, input_frames, num_buffers, output_size,
    input_mean / input_std (tensor names or None) and ops: list of dicts op (name), src, dst, weight / bias
    (tensor names or None), p (up to 4 ints), f (up to 2 floats). Names become tensor-table indices."""
    def index(name):
        if name is None:
            return NO_TENSOR
        if name not in tensor_index:
            raise BlobError("encoder refers to tensor %r, which is not in the table" % name)
        return tensor_index[name]
    ops = program["ops"]
    parts = [ENCODER_HEADER.pack(program["input_channels"], program["input_frames"], program["num_buffers"], len(ops),
                                 program["output_size"], index(program.get("input_mean")),
                                 index(program.get("input_std")), 0)]
    for op in ops:
        p = list(op.get("p", [])) + [0] * (4 - len(op.get("p", [])))
        f = list(op.get("f", [])) + [0.0] * (2 - len(op.get("f", [])))
        parts.append(ENCODER_OP.pack(ENCODER_OPCODES[op["op"]], op["src"], op["dst"], index(op.get("weight")),
                                     index(op.get("bias")), *p, *f, 0))
    return b"".join(parts)


def unpack_encoder(raw):
    """Inverse of pack_encoder, with tensor indices (NO_TENSOR = none) instead of names."""
    if len(raw) < ENCODER_HEADER.size:
        raise BlobError("encoder section smaller than its header")
    cin, tin, nbuf, nops, out, mean, std, res = ENCODER_HEADER.unpack_from(raw, 0)
    if res or len(raw) != ENCODER_HEADER.size + ENCODER_OP.size * nops:
        raise BlobError("encoder section size or reserved field is wrong")
    ops = []
    for i in range(nops):
        code, src, dst, w, b, p0, p1, p2, p3, f0, f1, r = ENCODER_OP.unpack_from(raw, ENCODER_HEADER.size + 48 * i)
        if code not in ENCODER_OP_NAMES or r:
            raise BlobError("encoder op %d is invalid" % i)
        ops.append({"op": ENCODER_OP_NAMES[code], "src": src, "dst": dst, "weight": w, "bias": b,
                    "p": [p0, p1, p2, p3], "f": [f0, f1]})
    return {"input_channels": cin, "input_frames": tin, "num_buffers": nbuf, "output_size": out,
            "input_mean": mean, "input_std": std, "ops": ops}


class BlobError(ValueError):
    """The bytes are not a valid nemf blob (or the writer was given an invalid description)."""


class StoredTensor:
    """A tensor in its storage precision (weights_format.md §5.2): ``dtype`` (DTYPE_*), ``raw`` (numpy
    array of the storage type: <f4, <f2, <u2 holding bf16 bits, i1, <i2) and, for int8 / int16, ``scales``
    (float32, one per row = per output channel, shape[0] of them)."""

    def __init__(self, dtype, raw, scales=None):
        self.dtype = int(dtype)
        self.raw = np.ascontiguousarray(raw, dtype=_STORAGE[self.dtype])
        self.scales = None if scales is None else np.ascontiguousarray(scales, dtype="<f4")
        if (self.scales is not None) != (self.dtype in _INT_MAX):
            raise BlobError("int8 / int16 tensors need row scales, the float types none")
        if self.scales is not None and self.scales.shape != (self.raw.shape[0],):
            raise BlobError("need %d row scales, got %s" % (self.raw.shape[0], self.scales.shape))

    @property
    def shape(self):
        return self.raw.shape

    @property
    def precision(self):
        return DTYPE_NAMES[self.dtype]

    def dequantize(self):
        """The float32 values the runtime computes with (kernels::dequantize): exact for f16 / bf16,
        q * scale rounded to float32 for int8 / int16."""
        if self.dtype == DTYPE_F32:
            return self.raw.astype(np.float32)
        if self.dtype == DTYPE_F16:
            return self.raw.astype(np.float32)
        if self.dtype == DTYPE_BF16:
            return (self.raw.astype(np.uint32) << 16).view(np.float32).reshape(self.raw.shape)
        rows = self.raw.shape[0]
        q = self.raw.reshape(rows, -1).astype(np.float32)
        return (q * self.scales[:, None]).astype(np.float32).reshape(self.raw.shape)


def quantize(array, precision):
    """float array -> StoredTensor of ``precision`` (f32, f16, bf16, int8, int16).

    f16: round to nearest even (numpy); values beyond the f16 range are refused. bf16: round to nearest
    even of the f32 bits. int8 / int16: per row (output channel) r, scale_r = max|W[r, :]| / Q with
    Q = 127 or 32767 (symmetric, no zero point), q = round-half-even(W / scale_r) in [-Q, Q]; an all-zero
    row gets scale 1."""
    if precision not in PRECISIONS:
        raise BlobError("unknown precision %r (choose %s)" % (precision, ", ".join(PRECISIONS)))
    dt = PRECISIONS[precision]
    a = np.ascontiguousarray(np.asarray(array, dtype=np.float32))
    if not np.all(np.isfinite(a)):
        raise BlobError("cannot quantize non-finite values")
    if dt == DTYPE_F32:
        return StoredTensor(dt, a)
    if dt == DTYPE_F16:
        if np.abs(a).max(initial=0.0) > 65504.0:
            raise BlobError("a value exceeds the f16 range (65504)")
        h = a.astype("<f2")
        if not np.all(np.isfinite(h)):
            raise BlobError("a value rounds to infinity in f16")
        return StoredTensor(dt, h)
    if dt == DTYPE_BF16:
        bits = a.view(np.uint32).astype(np.uint64)
        r = ((bits + 0x7FFF + ((bits >> 16) & 1)) >> 16).astype(np.uint16)
        if np.any(((r >> 7) & 0xFF) == 0xFF):
            raise BlobError("a value rounds to infinity in bf16")
        return StoredTensor(dt, r.reshape(a.shape))
    qmax = _INT_MAX[dt]
    if a.ndim < 1 or a.size == 0:
        raise BlobError("int tensors need at least one row")
    rows = a.shape[0]
    a2 = a.reshape(rows, -1).astype(np.float64)
    amax = np.abs(a2).max(axis=1)
    scales = (amax / qmax).astype(np.float32)
    tiny = ~(scales >= np.finfo(np.float32).tiny)          # zero rows (or rows below 1e-38 * Q)
    scales[tiny] = 1.0
    q = np.rint(a2 / scales.astype(np.float64)[:, None])
    q = np.clip(q, -qmax, qmax).astype(_STORAGE[dt])
    return StoredTensor(dt, q.reshape(a.shape), scales)


def weight_tensor_names(arch):
    """The tensors a --precision other than f32 stores quantized: the decoder's dense weight matrices
    (mlp.{i}.fc.weight, local_linear.0.weight, global_linear.0.weight). Biases, LayerNorm parameters,
    encoder tensors and everything else stay f32."""
    return [name for name, shape in decoder_tensor_shapes(arch) if len(shape) == 2]


def int16_head_tensors(arch):
    """The matrices ``int16_head`` keeps in int16 when the rest is int8: the local head and the block it reads,
    where rounding moves the joint rotations most (README: Storage precisions)."""
    return ["mlp.%d.fc.weight" % arch["local_head_layer"], "local_linear.0.weight"]


def round_to_nearest(arch, tensors, precision, int16_tensors=()):
    """(name, array) list -> the decoder weight matrices through ``quantize`` in ``precision`` (those named in
    int16_tensors in int16), everything else unchanged."""
    names = set(weight_tensor_names(arch))
    return [(n, quantize(a, "int16" if n in int16_tensors else precision) if n in names else a) for n, a in tensors]


def align(n, a=ALIGN):
    return (n + a - 1) // a * a


def pe_width(bandwidth):
    return 2 * bandwidth if bandwidth > 0 else 1


def input_width(code, arch):
    if code == INPUT_H:
        return arch["hidden"]
    if code == INPUT_PE:
        return pe_width(arch["pe_bandwidth"])
    if code == INPUT_ZL:
        return arch["z_l_size"]
    if code == INPUT_ZG:
        return arch["z_g_size"]
    raise BlobError("unknown input code %d" % code)


def layer_in_features(arch, i):
    return sum(input_width(c, arch) for c in arch["layers"][i]["inputs"])


def latent_column(arch, i):
    """First latent column of block i's weight matrix when its latents follow all its other inputs
    (what LAYER_LATENT_APART needs), else None (no latent, or h / PE after a latent)."""
    codes = arch["layers"][i]["inputs"]
    latent = [c in (INPUT_ZL, INPUT_ZG) for c in codes]
    if not any(latent) or latent != sorted(latent):
        return None
    return sum(input_width(c, arch) for c, z in zip(codes, latent) if not z)


def split_latent_columns(arch, apart=True):
    """A copy of arch with LAYER_LATENT_APART set (apart=True) on every block where it applies, or
    cleared everywhere (apart=False)."""
    out = dict(arch, layers=[dict(l) for l in arch["layers"]])
    for i, layer in enumerate(out["layers"]):
        layer["flags"] &= ~LAYER_LATENT_APART
        if apart and latent_column(arch, i) is not None:
            layer["flags"] |= LAYER_LATENT_APART
    return out


def _stored_order(raw, k):
    """The bytes order of an apart matrix: columns [0, k) row-major, then columns [k, in) row-major."""
    return np.concatenate([np.ascontiguousarray(raw[:, :k]).ravel(), np.ascontiguousarray(raw[:, k:]).ravel()])


def _logical_order(flat, rows, cols, k):
    lead = flat[:rows * k].reshape(rows, k)
    rest = flat[rows * k:].reshape(rows, cols - k)
    return np.concatenate([lead, rest], axis=1)


def apart_columns(arch):
    """{tensor name: first latent column} for the blocks that store their latent columns apart."""
    return {"mlp.%d.fc.weight" % i: latent_column(arch, i) for i, layer in enumerate(arch["layers"])
            if layer["flags"] & LAYER_LATENT_APART}


def decoder_tensor_shapes(arch):
    """The tensors of weights_format.md §5.1 the architecture implies: list of (name, shape), in the
    order the converter writes them."""
    out = []
    h = arch["hidden"]
    for i in range(arch["num_layers"]):
        out.append(("mlp.%d.fc.weight" % i, (h, layer_in_features(arch, i))))
        out.append(("mlp.%d.fc.bias" % i, (h,)))
        if arch["layers"][i]["flags"] & LAYER_NORM:
            out.append(("mlp.%d.norm_layer.weight" % i, (h,)))
            out.append(("mlp.%d.norm_layer.bias" % i, (h,)))
    out.append(("local_linear.0.weight", (arch["local_out"], h)))
    out.append(("local_linear.0.bias", (arch["local_out"],)))
    if arch["global_head_layer"] != NO_HEAD:
        out.append(("global_linear.0.weight", (arch["global_out"], h)))
        out.append(("global_linear.0.bias", (arch["global_out"],)))
    return out


# ----------------------------------------------------------------------------------------------------
# Architecture rules (§4), shared by the writer (to refuse writing garbage) and the reader.

_SEGMENT_COUNTS = {MEANING_ROOT_ORIENTATION_6D: 6, MEANING_ROOT_VELOCITY: 3, MEANING_ROOT_HEIGHT: 1}


def check_arch(arch):
    """Raise BlobError if the architecture dict breaks a rule of weights_format.md §4."""
    def bad(msg):
        raise BlobError("ARCH: " + msg)

    for name, _ in ARCH_FIELDS:
        if name not in ("num_segments", "num_joint_copies", "reserved") and name not in arch:
            bad("field %s missing" % name)
    if arch["model_kind"] not in (MODEL_GENERATIVE, MODEL_SINGLE_MOTION):
        bad("model_kind %r is not 1 or 2" % arch["model_kind"])
    if not 1 <= arch["hidden"] <= MAX_HIDDEN:
        bad("hidden %d out of range 1..8192" % arch["hidden"])
    L = arch["num_layers"]
    if not 1 <= L <= MAX_LAYERS:
        bad("num_layers %d out of range 1..32" % L)
    if not 0 <= arch["pe_bandwidth"] <= MAX_BANDWIDTH:
        bad("pe_bandwidth %d out of range 0..16" % arch["pe_bandwidth"])
    if arch["model_kind"] == MODEL_SINGLE_MOTION and (arch["z_l_size"] or arch["z_g_size"]):
        bad("a single-motion model has no latents")
    lh, gh = arch["local_head_layer"], arch["global_head_layer"]
    if not lh < L:
        bad("local_head_layer %d >= num_layers %d" % (lh, L))
    if gh != NO_HEAD:
        if not (lh < gh == L - 1):
            bad("with a global head, need local_head_layer < global_head_layer = num_layers - 1")
        if arch["global_out"] < 1:
            bad("global_out must be >= 1 with a global head")
    else:
        if L != lh + 1:
            bad("without a global head, num_layers must be local_head_layer + 1")
        if arch["global_out"] != 0:
            bad("global_out must be 0 without a global head")
    if not 1 <= arch["local_out"] <= 0xFFFF:
        bad("local_out %d out of range" % arch["local_out"])
    if arch["global_out"] > 0xFFFF:
        bad("global_out out of range")
    if arch["clip_length"] < 1:
        bad("clip_length must be >= 1")
    for k in ("fps", "layer_norm_eps"):
        v = float(np.float32(arch[k]))
        if not (math.isfinite(v) and v > 0):
            bad("%s must be finite and > 0" % k)
    J = arch["num_joints"]
    if not 1 <= J <= MAX_JOINTS:
        bad("num_joints %d out of range 1..256" % J)
    if arch["flags"] & ~ARCH_FLAG_ROOT_TRANSFORM:
        bad("unknown flag bits")
    layers = arch["layers"]
    if len(layers) != L:
        bad("%d layer records for num_layers %d" % (len(layers), L))
    for i, layer in enumerate(layers):
        codes = list(layer["inputs"])
        if not 1 <= len(codes) <= 4:
            bad("layer %d needs 1..4 inputs" % i)
        if len(set(codes)) != len(codes):
            bad("layer %d repeats an input" % i)
        for c in codes:
            if c not in INPUT_NAMES:
                bad("layer %d has unknown input code %r" % (i, c))
            if c == INPUT_H and i == 0:
                bad("layer 0 cannot take h")
            if c == INPUT_ZL and arch["z_l_size"] == 0:
                bad("layer %d takes z_l but z_l_size is 0" % i)
            if c == INPUT_ZG and arch["z_g_size"] == 0:
                bad("layer %d takes z_g but z_g_size is 0" % i)
        if layer["flags"] & ~(LAYER_NORM | LAYER_RELU | LAYER_LATENT_APART):
            bad("layer %d has unknown flag bits" % i)
        if layer["flags"] & LAYER_LATENT_APART and latent_column(arch, i) is None:
            bad("layer %d stores latent columns apart (flag bit 2) but takes no latent or takes h / PE after one" % i)
    segs = arch["segments"]
    if not 1 <= len(segs) <= MAX_SEGMENTS:
        bad("need 1..16 segments")
    joint_segments = 0
    seen = set()
    for i, s in enumerate(segs):
        head, meaning, first, count = s["head"], s["meaning"], s["first"], s["count"]
        if head not in (HEAD_LOCAL, HEAD_GLOBAL):
            bad("segment %d head %r" % (i, head))
        if meaning not in MEANING_NAMES:
            bad("segment %d meaning %r" % (i, meaning))
        width = arch["local_out"] if head == HEAD_LOCAL else arch["global_out"]
        if count < 1 or first + count > width or first > 0xFFFF or count > 0xFFFF:
            bad("segment %d [%d, %d) outside its head (width %d)" % (i, first, first + count, width))
        if meaning == MEANING_JOINT_ROTATIONS_6D:
            joint_segments += 1
            if count != 6 * J:
                bad("joint_rotations_6d segment has %d channels, need 6J = %d" % (count, 6 * J))
        elif meaning in _SEGMENT_COUNTS and count != _SEGMENT_COUNTS[meaning]:
            bad("segment %d (%s) has %d channels, need %d" % (i, MEANING_NAMES[meaning], count,
                                                              _SEGMENT_COUNTS[meaning]))
        if meaning != MEANING_UNUSED:
            if meaning in seen:
                bad("segment meaning %s repeated" % MEANING_NAMES[meaning])
            seen.add(meaning)
        for j in range(i):
            o = segs[j]
            if o["head"] == head and o["first"] < first + count and first < o["first"] + o["count"]:
                bad("segments %d and %d overlap" % (j, i))
    if joint_segments != 1:
        bad("need exactly one joint_rotations_6d segment")
    copies = arch["joint_copies"]
    if len(copies) > MAX_JOINT_COPIES:
        bad("at most 8 joint copies")
    for i, (dst, src) in enumerate(copies):
        if not (0 <= dst < J and 0 <= src < J):
            bad("joint copy %d (%d <- %d) names a joint >= num_joints" % (i, dst, src))


def check_skeleton(skel, num_joints=None):
    """Raise BlobError if a skeleton dict breaks §6."""
    def bad(msg):
        raise BlobError("SKEL: " + msg)

    names, parents, offsets = skel["names"], skel["parents"], skel["offsets"]
    J = len(parents)
    if not 1 <= J <= MAX_JOINTS:
        bad("number of joints %d out of range 1..256" % J)
    if len(names) != J or len(offsets) != J:
        bad("names (%d), parents (%d) and offsets (%d) differ in length" % (len(names), J, len(offsets)))
    if num_joints is not None and J != num_joints:
        bad("skeleton has %d joints, the architecture %d" % (J, num_joints))
    if skel.get("up") not in UP_AXES:
        bad("up axis must be 'x', 'y' or 'z', not %r" % (skel.get("up"),))
    if parents[0] != -1:
        bad("parents[0] must be -1")
    for j in range(1, J):
        if not (isinstance(parents[j], (int, np.integer)) and 0 <= parents[j] < j):
            bad("parents[%d] = %r: need 0 <= parent < %d (topological order)" % (j, parents[j], j))
    for j, o in enumerate(offsets):
        if len(o) != 3:
            bad("offset %d does not have 3 values" % j)
        for v in o:
            if not math.isfinite(float(np.float32(v))):
                bad("offset %d is not finite" % j)
    for j, n in enumerate(names):
        if not isinstance(n, str):
            bad("name %d is not a string" % j)
        if len(n) > JOINT_NAME_SIZE - 1 or not all(32 <= ord(c) <= 126 for c in n):
            bad("joint name %r must be printable ASCII of at most 31 characters" % (n,))


# ----------------------------------------------------------------------------------------------------
# Writer

def pack_arch(arch):
    check_arch(arch)
    fixed = []
    for name, _ in ARCH_FIELDS:
        if name == "num_segments":
            fixed.append(len(arch["segments"]))
        elif name == "num_joint_copies":
            fixed.append(len(arch["joint_copies"]))
        elif name == "reserved":
            fixed.append(0)
        elif name in ("fps", "layer_norm_eps"):
            fixed.append(float(arch[name]))
        else:
            fixed.append(int(arch[name]))
    out = bytearray(ARCH_SIZE)
    _ARCH_FIXED.pack_into(out, 0, *fixed)
    for i, layer in enumerate(arch["layers"]):
        codes = list(layer["inputs"]) + [0] * (4 - len(layer["inputs"]))
        struct.pack_into("<4BB3x", out, 72 + 8 * i, *codes, int(layer["flags"]))
    for i, s in enumerate(arch["segments"]):
        struct.pack_into("<BBHHH", out, 328 + 8 * i, s["head"], s["meaning"], s["first"], s["count"], 0)
    for i, (dst, src) in enumerate(arch["joint_copies"]):
        struct.pack_into("<HH", out, 456 + 4 * i, dst, src)
    return bytes(out)


def pack_skeleton(skel, num_joints):
    check_skeleton(skel, num_joints)
    J = len(skel["parents"])
    out = bytearray(SKEL_HEADER_SIZE + 48 * J)
    _SKEL_HEADER.pack_into(out, 0, J, UP_AXES[skel["up"]], JOINT_NAME_SIZE, 0)
    out[16:16 + 4 * J] = np.asarray(skel["parents"], dtype="<i4").tobytes()
    out[16 + 4 * J:16 + 16 * J] = np.asarray(skel["offsets"], dtype=np.float64).astype("<f4").reshape(J, 3).tobytes()
    base = 16 + 16 * J
    for j, n in enumerate(skel["names"]):
        b = n.encode("ascii")
        out[base + 32 * j:base + 32 * j + len(b)] = b
    return bytes(out)


def _check_tensor_name(name):
    if not (isinstance(name, str) and 1 <= len(name) <= TENSOR_NAME_SIZE - 1
            and all(32 <= ord(c) <= 126 for c in name)):
        raise BlobError("tensor name %r must be 1..47 printable ASCII characters" % (name,))
    return name.encode("ascii")


def check_skeleton_map_text(raw):
    """The SMAP rules of weights_format.md §11 (what nemf::model::create checks): 2..65536 bytes of UTF-8 without
    NUL or other control characters but tab, CR and LF, starting with '{' after optional whitespace. Returns
    the text (its JSON content is the tools' to check: nemf_tools.skeleton_map)."""
    raw = bytes(raw)
    if not 2 <= len(raw) <= SMAP_MAX_SIZE:
        raise BlobError("SMAP: size %d is not in 2..%d" % (len(raw), SMAP_MAX_SIZE))
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise BlobError("SMAP: not UTF-8")
    if any(ord(c) < 32 and c not in "\t\r\n" or ord(c) == 127 for c in text):
        raise BlobError("SMAP: control character")
    if not text.lstrip(" \t\r\n").startswith("{"):
        raise BlobError("SMAP: does not start with '{'")
    return text


def pack_prior(prior, arch):
    """The PRIO section (weights_format.md §12) of ``prior``, a dict with mean (dim,), scale (dim,) and factor
    (rank, dim) for z = [z_l, z_g]: z = mean + scale * e + factor^T u. Checked as nemf::model::create checks it."""
    zl, zg = int(arch["z_l_size"]), int(arch["z_g_size"])
    dim = zl + zg
    mean = np.asarray(prior["mean"], dtype="<f4").reshape(-1)
    scale = np.asarray(prior["scale"], dtype="<f4").reshape(-1)
    factor = np.asarray(prior.get("factor", np.zeros((0, dim))), dtype="<f4")
    if factor.ndim != 2:
        raise BlobError("PRIO: factor must be (rank, dim)")
    if dim == 0 or mean.shape != (dim,) or scale.shape != (dim,) or factor.shape[1] != dim or factor.shape[0] > dim:
        raise BlobError("PRIO: need mean and scale of %d values and a factor of (rank <= %d, %d)" % (dim, dim, dim))
    values = np.concatenate([mean, scale, factor.reshape(-1)])
    if not np.all(np.isfinite(values)) or np.any(scale < 0):
        raise BlobError("PRIO: values must be finite and the scales >= 0")
    return struct.pack("<4I16x", zl, zg, factor.shape[0], 0) + values.tobytes()


def unpack_prior(raw, arch):
    """The dict of pack_prior from a PRIO section's bytes (the rules of weights_format.md §12; BlobError)."""
    raw = bytes(raw)
    if len(raw) < PRIO_HEADER_SIZE:
        raise BlobError("PRIO: size %d is smaller than its 32-byte header" % len(raw))
    zl, zg, rank, flags = struct.unpack_from("<4I", raw, 0)
    if zl != arch["z_l_size"] or zg != arch["z_g_size"]:
        raise BlobError("PRIO: latent sizes %d + %d differ from ARCH's %d + %d" % (zl, zg, arch["z_l_size"],
                                                                                  arch["z_g_size"]))
    dim = zl + zg
    if dim == 0 or rank > dim:
        raise BlobError("PRIO: rank %d not in 0..%d" % (rank, dim))
    if flags or any(raw[16:32]):
        raise BlobError("PRIO: flags or reserved bytes are not zero")
    if len(raw) != PRIO_HEADER_SIZE + 4 * dim * (2 + rank):
        raise BlobError("PRIO: size %d is not 32 + 4 dim (2 + rank)" % len(raw))
    v = np.frombuffer(raw, dtype="<f4", offset=PRIO_HEADER_SIZE).astype(np.float32)
    if not np.all(np.isfinite(v)) or np.any(v[dim:2 * dim] < 0):
        raise BlobError("PRIO: values must be finite and the scales >= 0")
    return {"mean": v[:dim].copy(), "scale": v[dim:2 * dim].copy(), "factor": v[2 * dim:].reshape(rank, dim).copy()}


def write_blob(arch, tensors, skeleton=None, encoders=None, extra_sections=None, skeleton_map=None, prior=None):
    """Return the bytes of a blob. ``tensors``: list of (name, array-like) written as f32, or (name,
    StoredTensor), in the given order; version 3 when a layer stores its latent columns apart, else
    version 1 when every tensor is f32, else version 2.
    ``encoders``: optional {b"LENC" | b"GENC" | b"LENM" | b"GENM": program} (see pack_encoder). ``extra_sections``: optional
    list of (FourCC bytes, content bytes) written after them with layout version 1 (the optional FXPT
    section of nemf_tools.fixed). ``skeleton_map``: optional JSON text of the SMAP section (§11). ``prior``:
    optional latent prior of the PRIO section (§12), the dict of pack_prior.
    The architecture and skeleton are checked first (BlobError)."""
    arch_bytes = pack_arch(arch)
    smap_bytes = None
    if skeleton_map is not None:
        smap_bytes = skeleton_map.encode("utf-8") if isinstance(skeleton_map, str) else bytes(skeleton_map)
        check_skeleton_map_text(smap_bytes)
    skel_bytes = pack_skeleton(skeleton, arch["num_joints"]) if skeleton is not None else None
    prio_bytes = pack_prior(prior, arch) if prior is not None else None
    if not 1 <= len(tensors) <= MAX_TENSORS:
        raise BlobError("need 1..4096 tensors")
    arrays = []
    names = set()
    apart = apart_columns(arch)
    shapes = dict(decoder_tensor_shapes(arch))
    for name, arr in tensors:
        b = _check_tensor_name(name)
        if name in names:
            raise BlobError("tensor name %r appears twice" % name)
        names.add(name)
        st = arr if isinstance(arr, StoredTensor) else StoredTensor(DTYPE_F32, np.asarray(arr, dtype=np.float32))
        if not 1 <= st.raw.ndim <= 4 or any(d < 1 for d in st.raw.shape):
            raise BlobError("tensor %r has shape %s: need rank 1..4 with sizes >= 1" % (name, st.raw.shape))
        if name in apart and tuple(st.raw.shape) != tuple(shapes[name]):
            raise BlobError("tensor %r has shape %s, the architecture implies %s (its latent columns are stored apart)"
                            % (name, st.raw.shape, tuple(shapes[name])))
        arrays.append((b, st))
    version = FORMAT_VERSION if all(st.dtype == DTYPE_F32 for _, st in arrays) else FORMAT_VERSION_PRECISIONS
    if apart:
        version = FORMAT_VERSION_LATENT_APART

    sections = [(KIND_ARCH, arch_bytes), (KIND_TENS, TENS_HEADER_SIZE + TENS_ENTRY_SIZE * len(arrays))]
    if skel_bytes is not None:
        sections.append((KIND_SKEL, skel_bytes))
    tensor_index = {name: i for i, (name, _) in enumerate(tensors)}
    for kind in sorted((encoders or {}).keys()):
        if kind not in ENCODER_KINDS:
            raise BlobError("unknown encoder section %r" % kind)
        plain = INBETWEEN_OF.get(kind)
        if plain is not None:
            if plain not in encoders:
                raise BlobError("%s needs the %s section" % (kind.decode(), plain.decode()))
            check_inbetween_shape(kind.decode(), encoders[kind], encoders[plain])
        sections.append((kind, pack_encoder(encoders[kind], tensor_index)))
    if smap_bytes is not None:
        sections.append((KIND_SMAP, smap_bytes))
    if prio_bytes is not None:
        sections.append((KIND_PRIO, prio_bytes))
    for kind, content in extra_sections or ():
        if len(kind) != 4 or kind in (KIND_ARCH, KIND_TENS, KIND_SKEL, KIND_SMAP, KIND_PRIO) + ENCODER_KINDS \
                or not content:
            raise BlobError("extra section %r: need a new FourCC and non-empty content" % (kind,))
        sections.append((bytes(kind), bytes(content)))
    table_offset = HEADER_SIZE
    off = align(table_offset + SECTION_ENTRY_SIZE * len(sections))
    placed = []
    for kind, content in sections:
        size = content if isinstance(content, int) else len(content)
        placed.append((kind, off, size))
        off = align(off + size)
    data_offsets = []
    scale_offsets = []
    for _, st in arrays:
        data_offsets.append(off)
        off = align(off + st.raw.nbytes)
        if st.scales is not None:
            scale_offsets.append(off)
            off = align(off + st.scales.nbytes)
        else:
            scale_offsets.append(0)
    total = align(off)

    buf = bytearray(total)
    for i, (kind, soff, size) in enumerate(placed):
        _SECTION.pack_into(buf, table_offset + SECTION_ENTRY_SIZE * i, kind, 1, soff, size, 0)
    buf[placed[0][1]:placed[0][1] + ARCH_SIZE] = arch_bytes
    tens_off = placed[1][1]
    _TENS_HEADER.pack_into(buf, tens_off, len(arrays), TENS_ENTRY_SIZE, 0)
    for i, ((b, st), doff, soff) in enumerate(zip(arrays, data_offsets, scale_offsets)):
        a = st.raw
        shape = list(a.shape) + [0] * (4 - a.ndim)
        _TENS_ENTRY.pack_into(buf, tens_off + TENS_HEADER_SIZE + TENS_ENTRY_SIZE * i,
                              b, st.dtype, a.ndim, *shape, doff, a.nbytes, soff)
        k = apart.get(b.decode("ascii"))
        buf[doff:doff + a.nbytes] = (_stored_order(a, k) if k is not None else a).tobytes()
        if st.scales is not None:
            buf[soff:soff + st.scales.nbytes] = st.scales.tobytes()
    for (kind, content), (_, soff, size) in zip(sections, placed):
        if kind not in (KIND_ARCH, KIND_TENS):
            buf[soff:soff + size] = content
    _HEADER.pack_into(buf, 0, MAGIC, ENDIAN_TAG, version, HEADER_SIZE, total, 0, len(placed),
                      table_offset, 0, bytes(20))
    crc = zlib.crc32(buf) & 0xFFFFFFFF
    struct.pack_into("<I", buf, 24, crc)
    return bytes(buf)


def check_inbetween_shape(label, prog, plain):
    """The §13 rule: an in-betweening encoder (LENM / GENM) takes its plain encoder's input_frames and
    input_channels + 1 channels (the mask last) and has its output_size (BlobError)."""
    if (prog["input_channels"] != plain["input_channels"] + 1 or prog["input_frames"] != plain["input_frames"]
            or prog["output_size"] != plain["output_size"]):
        raise BlobError("%s: input %d x %d frames -> %d differs from its plain encoder's %d + 1 x %d -> %d" % (
            label, prog["input_channels"], prog["input_frames"], prog["output_size"], plain["input_channels"],
            plain["input_frames"], plain["output_size"]))


def rewrite_blob(info, tensors, extra_sections=None, prior=False, add_encoders=None):
    """A blob with the architecture, skeleton, encoder programs, skeleton map and (unless ``prior`` is given:
    a pack_prior dict, or None for no PRIO section) latent prior of ``info`` (a read_blob dict) and the
    given tensors (same names, any storage) and extra sections: what tools that re-store a blob's tensors
    (nemf_tools.quantize) or add a section (nemf_tools.fixed) write. ``add_encoders``: optional
    {kind: program with tensor names} added to (or replacing) the blob's encoder programs (nemf_tools.direct
    adds LENM / GENM; their tensors must be among ``tensors``)."""
    entries = info["tensor_entries"]

    def name_of(i):
        return None if i == NO_TENSOR else entries[i]["name"]

    encoders = {}
    for kind, prog in info["encoders"].items():
        encoders[kind.encode()] = {
            "input_channels": prog["input_channels"], "input_frames": prog["input_frames"],
            "num_buffers": prog["num_buffers"], "output_size": prog["output_size"],
            "input_mean": name_of(prog["input_mean"]), "input_std": name_of(prog["input_std"]),
            "ops": [{"op": op["op"], "src": op["src"], "dst": op["dst"], "weight": name_of(op["weight"]),
                     "bias": name_of(op["bias"]), "p": op["p"], "f": op["f"]} for op in prog["ops"]],
        }
    encoders.update(add_encoders or {})
    skel = info["skeleton"]
    if skel is not None:
        skel = dict(skel, offsets=[[float(v) for v in o] for o in skel["offsets"]])
    return write_blob(info["arch"], tensors, skel, encoders, extra_sections=extra_sections,
                      skeleton_map=info.get("skeleton_map"), prior=info.get("prior") if prior is False else prior)


def blob_crc(data, total_size=None):
    """CRC-32 of data[0:total_size] with bytes 24..27 taken as zero."""
    if total_size is None:
        total_size = len(data)
    mv = memoryview(data)
    crc = zlib.crc32(mv[:24])
    crc = zlib.crc32(b"\0\0\0\0", crc)
    crc = zlib.crc32(mv[28:total_size], crc)
    return crc & 0xFFFFFFFF


# ----------------------------------------------------------------------------------------------------
# Reader

def _name_from(raw, what):
    n = raw.find(b"\0")
    if n < 0:
        raise BlobError("%s is not NUL-terminated" % what)
    if any(c < 32 or c > 126 for c in raw[:n]):
        raise BlobError("%s has non-printable characters" % what)
    if any(raw[n:]):
        raise BlobError("%s is not NUL-padded" % what)
    return raw[:n].decode("ascii")


def unpack_arch(raw):
    if len(raw) != ARCH_SIZE:
        raise BlobError("ARCH must be %d bytes" % ARCH_SIZE)
    vals = _ARCH_FIXED.unpack_from(raw, 0)
    arch = {name: v for (name, _), v in zip(ARCH_FIELDS, vals)}
    if arch.pop("reserved") != 0:
        raise BlobError("ARCH: reserved field at 68 is not zero")
    L, S, C = arch["num_layers"], arch["num_segments"], arch["num_joint_copies"]
    if not 1 <= L <= MAX_LAYERS:
        raise BlobError("ARCH: num_layers %d out of range 1..32" % L)
    if not 1 <= S <= MAX_SEGMENTS:
        raise BlobError("ARCH: num_segments %d out of range 1..16" % S)
    if C > MAX_JOINT_COPIES:
        raise BlobError("ARCH: num_joint_copies %d out of range 0..8" % C)
    layers = []
    for i in range(MAX_LAYERS):
        rec = raw[72 + 8 * i:80 + 8 * i]
        if i >= L:
            if any(rec):
                raise BlobError("ARCH: unused layer record %d is not zero" % i)
            continue
        codes = list(rec[:4])
        if 0 in codes:
            k = codes.index(0)
            if any(codes[k:]):
                raise BlobError("ARCH: layer %d has an input code after the terminating 0" % i)
            codes = codes[:k]
        if any(rec[5:8]):
            raise BlobError("ARCH: layer %d reserved bytes are not zero" % i)
        layers.append({"inputs": codes, "flags": rec[4]})
    segments = []
    for i in range(MAX_SEGMENTS):
        rec = raw[328 + 8 * i:336 + 8 * i]
        if i >= S:
            if any(rec):
                raise BlobError("ARCH: unused segment record %d is not zero" % i)
            continue
        head, meaning, first, count, res = struct.unpack("<BBHHH", rec)
        if res:
            raise BlobError("ARCH: segment %d reserved field is not zero" % i)
        segments.append({"head": head, "meaning": meaning, "first": first, "count": count})
    copies = []
    for i in range(MAX_JOINT_COPIES):
        rec = raw[456 + 4 * i:460 + 4 * i]
        if i >= C:
            if any(rec):
                raise BlobError("ARCH: unused joint copy %d is not zero" % i)
            continue
        copies.append(struct.unpack("<HH", rec))
    arch["layers"] = layers
    arch["segments"] = segments
    arch["joint_copies"] = copies
    check_arch(arch)
    return arch


def read_blob(data, check_crc=True, check_padding=True):
    """Parse and validate a blob (weights_format.md §7, plus: every byte outside the header, table,
    sections and tensor data is zero when check_padding). Returns a dict with keys
    header, sections, arch, tensors (name -> float32 numpy array: a read-only view for f32 tensors, the
    dequantized values the runtime uses for the others), stored (name -> StoredTensor), tensor_entries,
    skeleton (dict or None), skeleton_map (text or None), prior (the PRIO dict of pack_prior or None),
    unknown_sections. Raises BlobError."""
    data = bytes(data) if not isinstance(data, (bytes, bytearray, memoryview)) else data
    mv = memoryview(data)
    if len(mv) < HEADER_SIZE:
        raise BlobError("buffer shorter than the 64-byte header")
    magic, endian, version, hsize, total, crc, nsec, table_off, flags, reserved = _HEADER.unpack_from(mv, 0)
    if magic != MAGIC:
        raise BlobError("bad magic %r" % (magic,))
    if endian != ENDIAN_TAG:
        raise BlobError("endian tag 0x%08x (not a little-endian blob)" % endian)
    if version not in KNOWN_VERSIONS:
        raise BlobError("format_version %d is not 1, 2 or 3" % version)
    if hsize != HEADER_SIZE:
        raise BlobError("header_size %d is not 64" % hsize)
    if total % ALIGN or total < HEADER_SIZE:
        raise BlobError("total_size %d is not a positive multiple of 64" % total)
    if total > len(mv):
        raise BlobError("truncated: total_size %d > buffer %d" % (total, len(mv)))
    if flags != 0 or any(reserved):
        raise BlobError("header flags/reserved bytes are not zero")
    if check_crc:
        actual = blob_crc(mv, total)
        if actual != crc:
            raise BlobError("checksum mismatch: stored 0x%08x, computed 0x%08x" % (crc, actual))
    if not 1 <= nsec <= MAX_SECTIONS:
        raise BlobError("section_count %d out of range 1..64" % nsec)
    table_size = SECTION_ENTRY_SIZE * nsec
    if table_off % ALIGN or table_off < HEADER_SIZE or table_off + table_size > total:
        raise BlobError("section table at %d is misaligned, overlaps the header or leaves the blob" % table_off)

    regions = [(0, HEADER_SIZE, "header"), (table_off, table_off + table_size, "section table")]
    sections = {}
    unknown = {}
    for i in range(nsec):
        kind, sver, off, size, res = _SECTION.unpack_from(mv, table_off + SECTION_ENTRY_SIZE * i)
        label = kind.decode("latin-1")
        if res:
            raise BlobError("section %s reserved field is not zero" % label)
        if off % ALIGN or off + size > total:
            raise BlobError("section %s at %d (+%d) is misaligned or leaves the blob" % (label, off, size))
        if kind in sections or kind in unknown:
            raise BlobError("section %s appears twice" % label)
        if kind in KNOWN_KINDS:
            if sver != 1:
                raise BlobError("section %s version %d is not 1" % (label, sver))
            sections[kind] = (off, size)
        else:
            unknown[kind] = (off, size, sver)
        if size:
            regions.append((off, off + size, "section " + label))
    for kind in (KIND_ARCH, KIND_TENS):
        if kind not in sections:
            raise BlobError("required section %s is missing" % kind.decode())

    aoff, asize = sections[KIND_ARCH]
    if asize != ARCH_SIZE:
        raise BlobError("ARCH size %d is not 488" % asize)
    arch = unpack_arch(bytes(mv[aoff:aoff + ARCH_SIZE]))
    apart = apart_columns(arch)
    if apart and version < FORMAT_VERSION_LATENT_APART:
        raise BlobError("ARCH: a layer stores its latent columns apart (flag bit 2), which needs format version 3")
    shapes = dict(decoder_tensor_shapes(arch))

    toff, tsize = sections[KIND_TENS]
    if tsize < TENS_HEADER_SIZE:
        raise BlobError("TENS too small")
    count, esize, tres = _TENS_HEADER.unpack_from(mv, toff)
    if esize != TENS_ENTRY_SIZE or tres:
        raise BlobError("TENS entry_size is not 96 or reserved is not zero")
    if not 1 <= count <= MAX_TENSORS:
        raise BlobError("TENS count %d out of range 1..4096" % count)
    if tsize != TENS_HEADER_SIZE + TENS_ENTRY_SIZE * count:
        raise BlobError("TENS size %d does not match %d entries" % (tsize, count))
    tensors = {}
    stored = {}
    entries = []
    for i in range(count):
        eoff = toff + TENS_HEADER_SIZE + TENS_ENTRY_SIZE * i
        rawname, dtype, rank, s0, s1, s2, s3, doff, dsize, scale = _TENS_ENTRY.unpack_from(mv, eoff)
        name = _name_from(rawname, "tensor %d name" % i)
        if not name:
            raise BlobError("tensor %d has an empty name" % i)
        if name in tensors:
            raise BlobError("tensor name %r appears twice" % name)
        if dtype not in DTYPE_SIZES:
            raise BlobError("tensor %r: dtype %d unknown" % (name, dtype))
        if version < FORMAT_VERSION_PRECISIONS and dtype != DTYPE_F32:
            raise BlobError("tensor %r: dtype %d needs format version 2 (a version-1 blob holds f32 only)"
                            % (name, dtype))
        if not 1 <= rank <= 4:
            raise BlobError("tensor %r: rank %d out of range" % (name, rank))
        shape = (s0, s1, s2, s3)
        if any(d < 1 for d in shape[:rank]) or any(shape[rank:]):
            raise BlobError("tensor %r: bad shape %s for rank %d" % (name, shape, rank))
        shape = shape[:rank]
        n = int(np.prod(shape))
        esize = DTYPE_SIZES[dtype]
        if dsize != esize * n:
            raise BlobError("tensor %r: data_size %d, shape implies %d" % (name, dsize, esize * n))
        scaled = dtype in _INT_MAX
        if not scaled and scale != 0:
            raise BlobError("tensor %r: scale_offset must be 0 for %s" % (name, DTYPE_NAMES[dtype]))
        if doff % ALIGN or doff + dsize > total:
            raise BlobError("tensor %r: data at %d is misaligned or leaves the blob" % (name, doff))
        regions.append((doff, doff + dsize, "tensor " + name))
        raw = np.frombuffer(mv, dtype=_STORAGE[dtype], count=n, offset=doff)
        if name in apart and shape == tuple(shapes[name]):  # back to the logical (out, in) matrix
            raw = _logical_order(raw, shape[0], shape[1], apart[name])
            raw.setflags(write=False)
        else:
            raw = raw.reshape(shape)
        scales = None
        if scaled:
            if scale == 0 or scale % ALIGN or scale + 4 * shape[0] > total:
                raise BlobError("tensor %r: %s needs %d row scales at a 64-aligned offset inside the blob"
                                % (name, DTYPE_NAMES[dtype], shape[0]))
            regions.append((scale, scale + 4 * shape[0], "scales of " + name))
            scales = np.frombuffer(mv, dtype="<f4", count=shape[0], offset=scale)
            if not np.all(np.isfinite(scales) & (scales > 0)):
                raise BlobError("tensor %r: a row scale is not finite and > 0" % name)
        if dtype == DTYPE_F32:
            st = StoredTensor.__new__(StoredTensor)
            st.dtype, st.raw, st.scales = dtype, raw, None
            tensors[name] = raw
        else:
            st = StoredTensor(dtype, raw, scales)
            tensors[name] = st.dequantize()
            tensors[name].setflags(write=False)
        stored[name] = st
        entries.append({"name": name, "dtype": dtype, "shape": shape, "data_offset": doff, "data_size": dsize,
                        "scale_offset": scale})

    regions.sort()
    for (a0, a1, an), (b0, b1, bn) in zip(regions, regions[1:]):
        if b0 < a1:
            raise BlobError("%s overlaps %s" % (an, bn))
    if check_padding:
        pos = 0
        for r0, r1, rn in regions + [(total, total, "end")]:
            if r0 > pos and any(mv[pos:r0]):
                raise BlobError("non-zero padding bytes in [%d, %d)" % (pos, r0))
            pos = max(pos, r1)

    for name, shape in decoder_tensor_shapes(arch):
        if name not in tensors:
            raise BlobError("tensor %r is missing" % name)
        if len(shape) == 1 and stored[name].dtype != DTYPE_F32:
            raise BlobError("tensor %r is %s; biases and LayerNorm parameters must be f32"
                            % (name, DTYPE_NAMES[stored[name].dtype]))
        if tensors[name].shape != tuple(shape):
            raise BlobError("tensor %r has shape %s, the architecture implies %s"
                            % (name, tensors[name].shape, tuple(shape)))
        if not np.all(np.isfinite(tensors[name])):
            raise BlobError("tensor %r holds non-finite values" % name)

    skeleton = None
    if KIND_SKEL in sections:
        soff, ssize = sections[KIND_SKEL]
        if ssize < SKEL_HEADER_SIZE:
            raise BlobError("SKEL too small")
        J, up, name_size, sres = _SKEL_HEADER.unpack_from(mv, soff)
        if J != arch["num_joints"]:
            raise BlobError("SKEL num_joints %d differs from ARCH %d" % (J, arch["num_joints"]))
        if up > 2:
            raise BlobError("SKEL up_axis %d" % up)
        if name_size != JOINT_NAME_SIZE or sres:
            raise BlobError("SKEL name_size is not 32 or reserved is not zero")
        if ssize != SKEL_HEADER_SIZE + 48 * J:
            raise BlobError("SKEL size %d is not 16 + 48J = %d" % (ssize, 16 + 48 * J))
        parents = np.frombuffer(mv, dtype="<i4", count=J, offset=soff + 16).tolist()
        offsets = np.frombuffer(mv, dtype="<f4", count=3 * J, offset=soff + 16 + 4 * J).reshape(J, 3)
        names = [_name_from(bytes(mv[soff + 16 + 16 * J + 32 * j:soff + 16 + 16 * J + 32 * (j + 1)]),
                            "joint %d name" % j) for j in range(J)]
        skeleton = {"names": names, "parents": parents, "offsets": offsets.copy(),
                    "up": "xyz"[up]}
        check_skeleton({"names": names, "parents": parents, "offsets": offsets.tolist(), "up": "xyz"[up]}, J)

    encoders = {}
    for kind in ENCODER_KINDS:
        if kind in sections:
            eoff, esize = sections[kind]
            encoders[kind.decode()] = unpack_encoder(bytes(mv[eoff:eoff + esize]))
            prog = encoders[kind.decode()]
            refs = [prog["input_mean"], prog["input_std"]] + [op[k] for op in prog["ops"] for k in ("weight", "bias")]
            for ref in refs:
                if ref != NO_TENSOR and ref < len(entries) and entries[ref]["dtype"] != DTYPE_F32:
                    raise BlobError("%s refers to tensor %r, which is %s; encoder tensors must be f32"
                                    % (kind.decode(), entries[ref]["name"], DTYPE_NAMES[entries[ref]["dtype"]]))

    for kind, plain in INBETWEEN_OF.items():
        if kind.decode() in encoders:
            if plain.decode() not in encoders:
                raise BlobError("%s needs the %s section" % (kind.decode(), plain.decode()))
            check_inbetween_shape(kind.decode(), encoders[kind.decode()], encoders[plain.decode()])

    skeleton_map = None
    if KIND_SMAP in sections:
        moff, msize = sections[KIND_SMAP]
        skeleton_map = check_skeleton_map_text(mv[moff:moff + msize])

    prior = None
    if KIND_PRIO in sections:
        poff, psize = sections[KIND_PRIO]
        prior = unpack_prior(mv[poff:poff + psize], arch)

    return {
        "prior": prior,
        "skeleton_map": skeleton_map,
        "encoders": encoders,
        "header": {"format_version": version, "total_size": total, "checksum": crc, "section_count": nsec,
                   "section_table_offset": table_off, "flags": flags},
        "sections": {k.decode(): v for k, v in sections.items()},
        "unknown_sections": {k.decode("latin-1"): v for k, v in unknown.items()},
        "arch": arch,
        "tensors": tensors,
        "stored": stored,
        "tensor_entries": entries,
        "skeleton": skeleton,
    }


def describe_layers(arch):
    """Layer input lists as strings, e.g. ['PE, z_l', 'h, PE, z_l', ...]."""
    return [", ".join(INPUT_NAMES[c] for c in layer["inputs"]) for layer in arch["layers"]]


def _main(argv):
    if len(argv) != 2 or argv[1] in ("-h", "--help"):
        print("usage: nemf_tools.blob MODEL.nemf   (validate and dump a nemf blob)")
        return 0 if len(argv) == 2 else 2
    with open(argv[1], "rb") as f:
        data = f.read()
    try:
        info = read_blob(data)
    except BlobError as e:
        print("invalid blob: %s" % e, file=sys.stderr)
        return 2
    a = info["arch"]
    print("valid nemf blob v%d, %d bytes, CRC-32 0x%08x" % (info["header"]["format_version"],
                                                          info["header"]["total_size"], info["header"]["checksum"]))
    for k, _ in ARCH_FIELDS:
        if k in a:
            print("  %-18s %s" % (k, a[k]))
    for i, d in enumerate(describe_layers(a)):
        print("  layer %-2d [%s] in %d flags %d" % (i, d, layer_in_features(a, i), a["layers"][i]["flags"]))
    for s in a["segments"]:
        print("  segment %s [%d, %d) %s" % ("local" if s["head"] == 0 else "global", s["first"],
                                            s["first"] + s["count"], MEANING_NAMES[s["meaning"]]))
    for dst, src in a["joint_copies"]:
        print("  copy %d <- %d" % (dst, src))
    for e in info["tensor_entries"]:
        print("  tensor %-28s %-14s %-5s @%d" % (e["name"], e["shape"], DTYPE_NAMES[e["dtype"]], e["data_offset"]))
    if info["skeleton"] is not None:
        print("  skeleton %d joints, up %s" % (len(info["skeleton"]["parents"]), info["skeleton"]["up"]))
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv))
