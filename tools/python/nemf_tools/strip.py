"""A decoder-only blob: the sections and tensors a device that only decodes reads.

    PYTHONPATH=tools/python /usr/bin/python3 -m nemf_tools.strip MODEL.nemf -o DEVICE.nemf [--drop-skeleton]

Keeps the architecture (ARCH), the decoder's tensors (weights_format.md §5.1: blocks, LayerNorms, heads) in
their storage precision, byte for byte, the skeleton (SKEL; --drop-skeleton removes it too: the device then
decodes heads and joint rotations but no local rotations or positions) and every other section, such as
the integer decoder's FXPT. Drops the encoder programs (LENC, GENC) and every tensor that is not the
decoder's (the encoders' weights and input statistics). The runtime decodes the result exactly as the
original: nemf's decoder never reads what is dropped. Prints the sizes before and after.
"""

import argparse
import sys

from . import blob as nb


def strip(data, keep_skeleton=True):
    """Blob bytes -> decoder-only blob bytes (see the module docstring). Raises BlobError."""
    info = nb.read_blob(data)
    mv = memoryview(data)
    decoder = [name for name, _ in nb.decoder_tensor_shapes(info["arch"])]
    missing = [name for name in decoder if name not in info["stored"]]
    if missing:
        raise nb.BlobError("the blob lacks decoder tensors: %s" % ", ".join(missing))
    tensors = [(name, info["stored"][name]) for name in decoder]
    extra = [(kind.encode("latin-1"), bytes(mv[off:off + size]))
             for kind, (off, size, _version) in sorted(info["unknown_sections"].items())]
    stripped = dict(info, encoders={}, skeleton=info["skeleton"] if keep_skeleton else None)
    out = nb.rewrite_blob(stripped, tensors, extra_sections=extra)
    nb.read_blob(out)
    return out


def _main(argv):
    p = argparse.ArgumentParser(prog="python3 -m nemf_tools.strip", description=__doc__.split("\n\n")[0])
    p.add_argument("input", help="a .nemf blob")
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--drop-skeleton", action="store_true",
                   help="drop SKEL too (no local rotations or positions on the device)")
    a = p.parse_args(argv)
    try:
        with open(a.input, "rb") as f:
            data = f.read()
        out = strip(data, keep_skeleton=not a.drop_skeleton)
        with open(a.output, "wb") as f:
            f.write(out)
    except (OSError, nb.BlobError) as e:
        print("strip: %s: %s" % (a.input, e), file=sys.stderr)
        return 1
    print("%s: %d bytes -> %s: %d bytes (decoder only)" % (a.input, len(data), a.output, len(out)))
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
