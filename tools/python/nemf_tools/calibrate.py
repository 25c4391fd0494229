"""Calibrated int8 / int16 quantization of the nemf decoder's weight matrices (weights_format.md §5.2).

The blob format fixes only the stored values (integers with one f32 scale per row, f32 biases); within it
a writer may choose the integers, the scales and the biases. Plain round-to-nearest (``blob.quantize``,
``method="none"``) rounds every weight independently. This module uses calibration activations instead:

    samples   N points (t, z_l, z_g): t ~ U[-1, 1), z_l, z_g ~ N(0, I) (the prior), from a torch generator
              seeded with ``seed`` (default CALIBRATION_SEED; nemf_tools.golden's evaluation latents come from
              other seeds). Every sample has its own latent, so the z columns of the Hessian are estimated
              from N latents, not from a few clips.
    network   the decoder of the architecture dict, run in float64 twice: the f32 network (the target) and
              the network quantized so far (sequential calibration: each layer is quantized on the inputs
              the already-quantized layers before it produce). A block's input is [h, PE(t), z_l, (z_g)] in
              the ARCH input order, so the statistics cover every column, the z columns included.
    per layer (each mlp.{i}.fc.weight, then a head right after the block it reads):
      method "bias"  round to nearest (per-row max-abs scales), then bias correction (Nagel et al. 2019):
                     b' = mean over samples of (W X_f + b - W_q X_q), i.e. the mean output shift of the
                     rounding (and of the error the quantized inputs carry) is removed from the f32 bias.
      method "gptq"  error-compensating rounding (GPTQ, Frantar et al. 2022) with H = X_q^T X_q / N plus
                     ``damp`` * mean(diag H) on the diagonal, columns in descending diag(H) order, the
                     per-row max-abs scale of round to nearest; then the bias correction above.
                     (A least-squares refit of the row scales against the f32 pre-activations was tried
                     and made the paper model's rotations worse; it is not done. Nor is weighting the
                     samples of the Hessian by how strongly each one's rotations react to the layer's
                     output (the Frobenius norm of the rotation-error Jacobian, Hutchinson-estimated):
                     on the paper model's int8 MRE it went from 0.44 to 0.53 deg on the test latents and
                     from 0.627 to 0.630 deg on 16 others. Finer scales would need a new dtype; before
                     adding one they were simulated: GPTQ with one scale per row and 64 columns (max-abs
                     of the group, the same bias correction) measured 0.621 deg on those 16 latents
                     against 0.627 per row, so the paper model's int8 error is the 8-bit rounding
                     itself, not outliers that a row-wide scale would magnify. Nor does matching the f32
                     network's outputs instead of the layer's own (asymmetric calibration, the idea of
                     GPTAQ, Li et al. 2025, here as a ridge least-squares correction of W towards
                     Y_f - b on X_q before GPTQ) reach the goal: 0.562-0.600 deg on those latents,
                     depending on its damping (0.01 / 0.001) and sample count, against 0.627. Nor do
                     clipped scales: choosing per row alpha * max|W| / Q, alpha in 0.8-1.0, by the round-to-
                     nearest output error under H picked alpha = 1 for every row of the paper model: at 8
                     bits the max-abs grid is already the best one.)
      method "none"  plain round to nearest, biases unchanged (= blob.quantize).
The integers stay in [-Q, Q] (Q = 127 / 32767) and every scale finite and > 0, so the result is an
ordinary §5.2 blob; only the tensors blob.weight_tensor_names lists and their biases change.

Deterministic for given weights, arguments and torch thread count (float64 throughout).

    quantize_calibrated(arch, tensors, "int8", method="gptq")   # -> (name, array | StoredTensor) list

Also a measure of the accuracy of a quantized decoder against the f32 one over given cases
(``rotation_accuracy``: MRE of the parent-relative joint rotations in degrees, MPE in cm), the metric
tests/lib/test_precision.cpp uses, for the tools' reports and the Python tests. Requires PyTorch.
"""

import math
import sys
import time


import numpy as np  # noqa: E402
import torch  # noqa: E402
import torch.nn.functional as F  # noqa: E402

from . import blob as nb

METHODS = ("none", "bias", "gptq")
DEFAULT_METHOD = "gptq"
CALIBRATION_SEED = 20240613   # not one of nemf_tools.golden's seeds (its latents: generator seed * 2 + 2)
DEFAULT_SAMPLES = 8192
DEFAULT_DAMP = 0.1
_QMAX = {"int8": 127, "int16": 32767}


# ----------------------------------------------------------------------------------------------------
# The decoder of an architecture dict, in torch (the same network as nemf_tools.reference).

def positional_encoding(t, bandwidth):
    """t (N,) -> (N, 2n) interleaved [sin(t 2^0), cos(t 2^0), ...], or t itself (N, 1) for n = 0."""
    if bandwidth == 0:
        return t[:, None]
    f = t[:, None] * (2.0 ** torch.arange(bandwidth, dtype=t.dtype))
    return torch.stack((torch.sin(f), torch.cos(f)), dim=-1).flatten(-2)


def layer_input(arch, i, h, pe, z_l, z_g):
    """The input of block i: its ARCH inputs concatenated in order."""
    parts = {nb.INPUT_H: h, nb.INPUT_PE: pe, nb.INPUT_ZL: z_l, nb.INPUT_ZG: z_g}
    return torch.cat([parts[c] for c in arch["layers"][i]["inputs"]], dim=1)


def block_activation(arch, i, pre, params):
    """Pre-activation of block i -> its output (LayerNorm and ReLU as its flags say)."""
    flags = arch["layers"][i]["flags"]
    y = pre
    if flags & nb.LAYER_NORM:
        y = F.layer_norm(y, (y.shape[1],), params["mlp.%d.norm_layer.weight" % i],
                         params["mlp.%d.norm_layer.bias" % i], float(arch["layer_norm_eps"]))
    if flags & nb.LAYER_RELU:
        y = torch.relu(y)
    return y


def forward(arch, params, t, z_l, z_g):
    """The decoder on N samples (t (N,), z_l (N, z_l), z_g (N, z_g)) with params (name -> tensor).
    Returns (local (N, local_out), global (N, global_out) or None)."""
    pe = positional_encoding(t, arch["pe_bandwidth"])
    h = None
    local = glob = None
    for i in range(arch["num_layers"]):
        x = layer_input(arch, i, h, pe, z_l, z_g)
        h = block_activation(arch, i, x @ params["mlp.%d.fc.weight" % i].T + params["mlp.%d.fc.bias" % i], params)
        if i == arch["local_head_layer"]:
            local = h @ params["local_linear.0.weight"].T + params["local_linear.0.bias"]
        if i == arch["global_head_layer"]:
            glob = h @ params["global_linear.0.weight"].T + params["global_linear.0.bias"]
    return local, glob


def calibration_samples(arch, samples=DEFAULT_SAMPLES, seed=CALIBRATION_SEED, dtype=torch.float64):
    """(t, z_l, z_g) of the calibration set: t ~ U[-1, 1), z ~ N(0, I), one latent per sample."""
    g = torch.Generator().manual_seed(int(seed))
    t = torch.rand(samples, generator=g, dtype=torch.float64) * 2.0 - 1.0
    z_l = torch.randn(samples, arch["z_l_size"], generator=g, dtype=torch.float64)
    z_g = torch.randn(samples, arch["z_g_size"], generator=g, dtype=torch.float64)
    return t.to(dtype), z_l.to(dtype), z_g.to(dtype)


# ----------------------------------------------------------------------------------------------------
# One layer.

def rtn(W, scales, qmax):
    """Round to nearest even of W / scale per row, clamped to [-Q, Q]."""
    return torch.clamp(torch.round(W / scales[:, None]), -qmax, qmax)


def gptq(W, H, scales, qmax, block=128, act_order=True):
    """GPTQ (Frantar et al. 2022, Algorithm 1 with lazy batch updates), vectorised over the rows.
    W (rows, cols) float64, H (cols, cols) float64 (already dampened), scales (rows,) float64 (fixed).
    Returns the integer matrix (float64 holding integers in [-Q, Q])."""
    W = W.clone()
    cols = W.shape[1]
    perm = torch.argsort(torch.diag(H), descending=True) if act_order else torch.arange(cols)
    W = W[:, perm]
    H = H[perm][:, perm]
    L = torch.linalg.cholesky(H)
    Hinv = torch.cholesky_inverse(L)
    Hinv = torch.linalg.cholesky(Hinv, upper=True)        # the upper Cholesky factor of H^-1
    Q = torch.zeros_like(W)
    s = scales[:, None]
    for i1 in range(0, cols, block):
        i2 = min(i1 + block, cols)
        W1 = W[:, i1:i2].clone()
        Err1 = torch.zeros_like(W1)
        Hinv1 = Hinv[i1:i2, i1:i2]
        for i in range(i2 - i1):
            w = W1[:, i:i + 1]
            q = torch.clamp(torch.round(w / s), -qmax, qmax)
            Q[:, i1 + i:i1 + i + 1] = q
            err = (w - q * s) / Hinv1[i, i]
            W1[:, i:] -= err * Hinv1[i:i + 1, i:]
            Err1[:, i:i + 1] = err
        W[:, i2:] -= Err1 @ Hinv[i1:i2, i2:]
    out = torch.empty_like(Q)
    out[:, perm] = Q
    return out


def max_abs_scales(W, qmax):
    """The f32 per-row scales of blob.quantize (max |W[r, :]| / Q; 1 for an all-zero row)."""
    scales = (W.abs().amax(dim=1) / qmax).to(torch.float32)
    scales[~(scales >= np.finfo(np.float32).tiny)] = 1.0
    return scales


def quantize_layer(W, b, X_q, Y_f, precision, method, damp=DEFAULT_DAMP):
    """One weight matrix W (rows, cols) float64 with bias b (rows,), given the quantized network's inputs
    X_q (N, cols) and the f32 network's pre-activations Y_f = X_f W^T + b (N, rows), float64.
    Returns (StoredTensor, bias float32 numpy)."""
    qmax = _QMAX[precision]
    scales = max_abs_scales(W, qmax)
    s64 = scales.to(torch.float64)
    if method == "gptq":
        H = X_q.T @ X_q / X_q.shape[0]
        d = torch.diag(H)
        H += torch.eye(H.shape[0], dtype=H.dtype) * (damp * float(d.mean()) + 1e-12)
        q = gptq(W, H, s64, qmax)
    else:
        q = rtn(W, s64, qmax)
    if method in ("bias", "gptq"):
        # bias correction: b' = mean over samples of (Y_f - X_q W_q^T), W_q as the runtime has it
        # (q * scale rounded to f32)
        Wq = (q.to(torch.float32) * scales[:, None]).to(torch.float64)
        b_new = (Y_f - X_q @ Wq.T).mean(0)
    else:
        b_new = b
    dt = nb.PRECISIONS[precision]
    st = nb.StoredTensor(dt, q.numpy().astype(nb._STORAGE[dt]), scales.numpy())
    return st, b_new.to(torch.float32).numpy()


# ----------------------------------------------------------------------------------------------------
# The whole decoder.

def quantize_calibrated(arch, tensors, precision, method=DEFAULT_METHOD, samples=DEFAULT_SAMPLES,
                        seed=CALIBRATION_SEED, damp=DEFAULT_DAMP, log=None, int16_tensors=()):
    """(name, array) list (the converter's / a blob's f32 tensors) -> the same list with the decoder weight
    matrices as int8 / int16 StoredTensors chosen by ``method`` (see the module docstring) and their
    biases corrected. precision other than int8 / int16, or method "none": quantize.quantize_tensors.
    int16_tensors: names of matrices stored in int16 whatever ``precision`` says (blob.int16_head_tensors).
    log: optional callable(str) for progress lines."""
    if method not in METHODS:
        raise ValueError("unknown calibration method %r (choose %s)" % (method, ", ".join(METHODS)))
    if precision not in _QMAX or method == "none":
        return nb.round_to_nearest(arch, tensors, precision, int16_tensors)
    t0 = time.time()
    arrays = dict(tensors)
    names = [n for n, _ in nb.decoder_tensor_shapes(arch)]
    P = {n: torch.from_numpy(np.array(arrays[n], dtype=np.float32)).to(torch.float64) for n in names}
    t, z_l, z_g = calibration_samples(arch, samples, seed)
    pe = positional_encoding(t, arch["pe_bandwidth"])
    new = {}
    heads = [("local_linear.0", arch["local_head_layer"])]
    if arch["global_head_layer"] != nb.NO_HEAD:
        heads.append(("global_linear.0", arch["global_head_layer"]))
    Pq = dict(P)   # the quantized network's parameters so far (dequantized weights, corrected biases)

    def do(prefix, X_f, X_q):
        W, b = P[prefix + ".weight"], P[prefix + ".bias"]
        Y_f = X_f @ W.T + b
        prec = "int16" if prefix + ".weight" in int16_tensors else precision
        st, bq = quantize_layer(W, b, X_q, Y_f, prec, method, damp)
        new[prefix + ".weight"] = st
        new[prefix + ".bias"] = bq
        Pq[prefix + ".weight"] = torch.from_numpy(st.dequantize()).to(torch.float64)
        Pq[prefix + ".bias"] = torch.from_numpy(bq).to(torch.float64)
        pre_q = X_q @ Pq[prefix + ".weight"].T + Pq[prefix + ".bias"]
        if log:
            e = (pre_q - Y_f).pow(2).mean().sqrt() / Y_f.std()
            log("  %-22s %s %-4s rel. output error %.3e  (%.1f s)" % (prefix, prec, method, float(e),
                                                                        time.time() - t0))
        return Y_f, pre_q

    h_f = h_q = None
    with torch.no_grad():
        for i in range(arch["num_layers"]):
            X_f = layer_input(arch, i, h_f, pe, z_l, z_g)
            X_q = layer_input(arch, i, h_q, pe, z_l, z_g)
            Y_f, pre_q = do("mlp.%d.fc" % i, X_f, X_q)
            del X_f, X_q
            h_f = block_activation(arch, i, Y_f, P)
            h_q = block_activation(arch, i, pre_q, Pq)
            del Y_f, pre_q
            for prefix, layer in heads:
                if layer == i:
                    do(prefix, h_f, h_q)
    if log:
        log("calibrated %s (%s, %d samples, seed %d) in %.1f s" % (precision, method, samples, seed, time.time() - t0))
    return [(n, new.get(n, a)) for n, a in tensors]


# ----------------------------------------------------------------------------------------------------
# Accuracy of a quantized decoder against the f32 one (the metric of tests/lib/test_precision.cpp).

def _rows_6d_to_matrix(d6):
    a1, a2 = d6[..., 0:3], d6[..., 3:6]
    b1 = a1 / a1.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    b2 = a2 - (b1 * a2).sum(-1, keepdim=True) * b1
    b2 = b2 / b2.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    return torch.stack((b1, b2, torch.cross(b1, b2, dim=-1)), dim=-2)


def local_rotations(arch, parents, local):
    """Local head (N, local_out) -> parent-relative rotations (N, J, 3, 3): rows-6D, root := I (when the
    architecture says so), joint copies, L_j = G_parent^T G_j."""
    J = arch["num_joints"]
    seg = next(s for s in arch["segments"] if s["head"] == nb.HEAD_LOCAL and s["meaning"] == nb.MEANING_JOINT_ROTATIONS_6D)
    G = _rows_6d_to_matrix(local[:, seg["first"]:seg["first"] + 6 * J].reshape(-1, J, 6)).clone()
    if arch["flags"] & nb.ARCH_FLAG_ROOT_TRANSFORM:
        G[:, 0] = torch.eye(3, dtype=G.dtype)
    for dst, src in arch["joint_copies"]:
        G[:, dst] = G[:, src]
    L = G.clone()
    par = list(parents[1:J])
    L[:, 1:] = G[:, par].transpose(-1, -2) @ G[:, 1:]
    return L


def rotation_accuracy(arch, skeleton, f32_tensors, q_tensors, cases):
    """MRE (deg) and MPE (cm) of the decoder with q_tensors (name -> array, dequantized) against f32_tensors
    over cases [(t (T,), z_l, z_g)], evaluated in float64. Returns dict mre_deg, max_re_deg, mpe_cm."""
    from . import reference as ref
    parents = list(skeleton["parents"])
    offsets = np.asarray(skeleton["offsets"], dtype=np.float64)
    J = arch["num_joints"]
    names = [n for n, _ in nb.decoder_tensor_shapes(arch)]
    pf = {n: torch.from_numpy(np.array(f32_tensors[n], np.float32)).double() for n in names}
    pq = {n: torch.from_numpy(np.array(q_tensors[n], np.float32)).double() for n in names}
    re, pe_ = [], []
    with torch.no_grad():
        for t, z_l, z_g in cases:
            t = torch.as_tensor(np.asarray(t, np.float32)).double()
            n = t.shape[0]
            zl = torch.as_tensor(np.asarray(z_l, np.float32)).double().expand(n, -1)
            zg = torch.as_tensor(np.asarray(z_g, np.float32)).double().expand(n, -1)
            lf, _ = forward(arch, pf, t, zl, zg)
            lq, _ = forward(arch, pq, t, zl, zg)
            Rf, Rq = local_rotations(arch, parents, lf), local_rotations(arch, parents, lq)
            d = (Rf - Rq)[:, 1:].flatten(-2).norm(dim=-1)
            re.append(2.0 * torch.asin(torch.clamp(d / (2.0 * math.sqrt(2.0)), max=1.0)) * 180.0 / math.pi)
            pf_, _ = ref.forward_kinematics(Rf, parents, offsets)
            pq_, _ = ref.forward_kinematics(Rq, parents, offsets)
            pe_.append(100.0 * (pf_ - pq_).norm(dim=-1))
    re, pe_ = torch.cat([r.flatten() for r in re]), torch.cat([p.flatten() for p in pe_])
    return {"mre_deg": float(re.mean()), "max_re_deg": float(re.max()), "mpe_cm": float(pe_.mean())}


def main(argv=None):
    """Accuracy of a quantized blob against its f32 original on latents of a seed of your choice:

        /usr/bin/python3 -m nemf_tools.calibrate F32.nemf QUANTIZED.nemf [--latents 16] [--grid 256] [--seed 99]

    prints MRE (deg), its maximum and MPE (cm) over a dense t-grid (t = k / grid * 2 - 1) for --latents latents
    z ~ N(0, I) drawn from numpy's default_rng(seed): the test's metric on latents it never used."""
    import argparse
    p = argparse.ArgumentParser(prog="nemf_tools.calibrate", description=main.__doc__.split("\n")[0])
    p.add_argument("reference", help="the f32 blob")
    p.add_argument("quantized", help="the same model in another storage precision")
    p.add_argument("--latents", type=int, default=16)
    p.add_argument("--grid", type=int, default=256)
    p.add_argument("--seed", type=int, default=99)
    args = p.parse_args(argv)
    try:
        with open(args.reference, "rb") as f:
            ref_info = nb.read_blob(f.read())
        with open(args.quantized, "rb") as f:
            q_info = nb.read_blob(f.read())
    except (OSError, nb.BlobError) as e:
        print("nemf_calibrate: error: %s" % e, file=sys.stderr)
        return 2
    arch = ref_info["arch"]
    if ref_info["skeleton"] is None:
        print("nemf_calibrate: error: the reference blob has no skeleton", file=sys.stderr)
        return 2
    rng = np.random.default_rng(args.seed)
    ts = np.array([k / args.grid * 2.0 - 1.0 for k in range(args.grid)], np.float32)
    cases = [(ts, rng.standard_normal(arch["z_l_size"]), rng.standard_normal(arch["z_g_size"]))
             for _ in range(args.latents)]
    res = rotation_accuracy(arch, ref_info["skeleton"], ref_info["tensors"], q_info["tensors"], cases)
    print("MRE %.4f deg (max %.2f), MPE %.4f cm over %d latents x %d t (seed %d)"
          % (res["mre_deg"], res["max_re_deg"], res["mpe_cm"], args.latents, args.grid, args.seed))
    return 0


if __name__ == "__main__":
    sys.exit(main())
