"""Re-store an f32 nemf blob's decoder weights in another precision (weights_format.md §5.2).

    /usr/bin/python3 -m nemf_tools.quantize IN.nemf -o OUT.nemf --precision {f32,f16,bf16,int16,int8}
                                            [--calibrate {none,bias,gptq}] [--calibration-samples N]
                                            [--calibration-seed S] [--latent-columns {keep,apart,inline}]

For blobs whose training checkpoint is not at hand (models/default.nemf): the same quantization as
``nemf_tools.convert --precision``, applied to the tensors blob.weight_tensor_names lists: the dense
weight matrices mlp.{i}.fc.weight, local_linear.0.weight and global_linear.0.weight. f16 / bf16:
blob.quantize (round to nearest even). int8 / int16: --calibrate (default gptq) says how the integers
are chosen (nemf_tools.calibrate; per-row max-abs scales in every case):
    gptq   error-compensating rounding (GPTQ) on calibration activations of the decoder itself (t ~ U[-1, 1),
           z ~ N(0, I) from a fixed seed, not the test latents), then bias correction;
    bias   round to nearest, then bias correction (the mean output shift of the rounding leaves the bias);
    none   plain round to nearest (blob.quantize), biases unchanged: the quantizer of the committed
           fixtures and of the library function requantize's default.
With bias / gptq the f32 biases of the quantized matrices are rewritten. LayerNorm parameters, encoder
tensors (the in-betweening encoders LENM / GENM too), the skeleton, the skeleton map (SMAP) and the latent prior
(PRIO) are copied unchanged (the biases too
with --calibrate none); a blob with any other section (FXPT, which depends on the weights) is refused.
``--precision f32`` rewrites the blob unchanged (byte for byte for a blob written by nemf_blob).
``--int16-head`` (with int8) keeps the local head and the block it reads in int16 (a blob of mixed precision).
``--latent-columns apart`` stores each block's latent weight columns apart from its [h, PE] rows (format v3,
weights_format.md §4.1), ``inline`` in the plain (out, in) rows (v1 / v2); ``keep`` (default) keeps the input's.
Exit codes: 0 written, 2 refused (message on stderr).
"""

import argparse
import os
import sys


from . import blob as nb


def quantize_tensors(arch, tensors, precision, calibrate="none", int16_head=False, **options):
    """(name, array) list -> the same list with the decoder weight matrices stored in ``precision``.
    int16_head (precision int8 only): the matrices of ``int16_head_tensors`` in int16 instead (a blob of
    mixed precision).

    calibrate "none" (default): every matrix through ``quantize`` (round to nearest). "bias" / "gptq" (int8
    and int16 only; ignored for the float precisions): calibrate.quantize_calibrated chooses the
    integers (and corrects the matrices' f32 biases) on calibration activations of the decoder itself; it
    needs PyTorch, imported only then. ``options``: its samples, seed, damp, log."""
    if precision == "f32":
        return list(tensors)
    if int16_head and precision != "int8":
        raise nb.BlobError("int16_head needs precision int8, not %s" % precision)
    wide = set(nb.int16_head_tensors(arch)) if int16_head else set()
    if calibrate not in ("none", "bias", "gptq"):
        raise nb.BlobError("unknown calibration %r (choose none, bias, gptq)" % (calibrate,))
    if calibrate != "none" and precision in ("int8", "int16"):
        from . import calibrate as nemf_calibrate  # needs PyTorch: imported only here
        return nemf_calibrate.quantize_calibrated(arch, tensors, precision, method=calibrate,
                                                  int16_tensors=wide, **options)
    return nb.round_to_nearest(arch, tensors, precision, wide)


def requantize(data, precision, calibrate="none", latent_columns="keep", int16_head=False, **options):
    """Blob bytes -> blob bytes with the decoder weights stored in ``precision``. Raises BlobError.
    calibrate: "none" (round to nearest, the default here), "bias" or "gptq" (int8 / int16 only;
    quantize_tensors); options: calibrate.quantize_calibrated's samples, seed, damp, log."""
    info = nb.read_blob(data)
    # The skeleton map and the latent prior do not depend on the decoder's weights: copied as they are.
    # Anything else (the integer decoder's FXPT, unknown sections) would go stale: refused.
    kept = {"ARCH", "TENS", "SKEL", "LENC", "GENC", "LENM", "GENM", "SMAP", "PRIO"}
    if info["unknown_sections"] or set(info["sections"]) - kept:
        extra = sorted(set(info["unknown_sections"]) | (set(info["sections"]) - kept))
        raise nb.BlobError("the blob has sections this tool does not copy: %s" % ", ".join(extra))
    if latent_columns not in ("keep", "apart", "inline"):
        raise nb.BlobError("latent_columns must be keep, apart or inline, not %r" % (latent_columns,))
    if latent_columns != "keep":
        info = dict(info, arch=nb.split_latent_columns(info["arch"], latent_columns == "apart"))
    arch = info["arch"]
    entries = info["tensor_entries"]
    for e in entries:
        if e["dtype"] != nb.DTYPE_F32:
            raise nb.BlobError("tensor %r is already %s; quantize from the f32 blob"
                               % (e["name"], nb.DTYPE_NAMES[e["dtype"]]))
    tensors = [(e["name"], info["tensors"][e["name"]]) for e in entries]
    # f32: unchanged; f16 / bf16 and --calibrate none: round to nearest; int8 / int16: calibrated
    tensors = quantize_tensors(arch, tensors, precision, calibrate=calibrate, int16_head=int16_head, **options)

    out = nb.rewrite_blob(info, tensors)
    nb.read_blob(out)
    return out


DEFAULT_SAMPLES = 8192  # calibrate.DEFAULT_SAMPLES (not imported here: that module needs torch)


def calibration_options(args):
    """--calibration-samples / --calibration-seed -> keyword options of calibrate.quantize_calibrated."""
    opts = {}
    if args.calibration_samples is not None:
        opts["samples"] = args.calibration_samples
    if args.calibration_seed is not None:
        opts["seed"] = args.calibration_seed
    return opts


def main(argv=None):
    p = argparse.ArgumentParser(prog="nemf_tools.quantize", description=__doc__.split("\n")[1],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("input", help="an f32 .nemf blob")
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--precision", required=True, choices=sorted(nb.PRECISIONS))
    p.add_argument("--calibrate", choices=("none", "bias", "gptq"), default="gptq",
                   help="int8 / int16: how the integers are chosen (default gptq; none = plain round to nearest)")
    p.add_argument("--calibration-samples", type=int, default=None,
                   help="calibration points (t, z) (default %d)" % DEFAULT_SAMPLES)
    p.add_argument("--calibration-seed", type=int, default=None, help="seed of the calibration points")
    p.add_argument("--int16-head", action="store_true",
                   help="with --precision int8: store the local head and the block it reads in int16 (a mixed "
                        "blob; README: Storage precisions)")
    p.add_argument("--latent-columns", choices=("keep", "apart", "inline"), default="keep",
                   help="layout of the blocks' latent weight columns: keep the input's (default), apart "
                        "(format v3) or inline (v1 / v2)")
    args = p.parse_args(argv)
    try:
        with open(args.input, "rb") as f:
            data = f.read()
        out = requantize(data, args.precision, args.calibrate, args.latent_columns, args.int16_head,
                         **calibration_options(args))
    except (OSError, nb.BlobError) as e:
        print("nemf_quantize: error: %s" % e, file=sys.stderr)
        return 2
    tmp = args.output + ".tmp"
    with open(tmp, "wb") as f:
        f.write(out)
    os.replace(tmp, args.output)
    cal = (", %s calibration" % args.calibrate) if args.precision in ("int8", "int16") else ""
    if args.int16_head:
        cal = " (the local head and the block it reads int16)" + cal
    print("nemf_quantize: %s -> %s: %s weights%s, %d -> %d bytes (format v%d)"
          % (args.input, args.output, args.precision, cal, len(data), len(out), out[8]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
