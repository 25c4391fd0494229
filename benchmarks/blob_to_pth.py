#!/usr/bin/env -S /usr/bin/python3
"""The decoder of an f32 .nemf blob as the authors' state_dict (torch.save), so that the PyTorch and ONNX
Runtime peers of benchmarks/run can run a model whose training checkpoint is not at hand (the shipped
models/default.nemf): the tensor names of the blob are the state_dict keys (weights_format.md §5.1).

    PYTHONPATH=tools/python /usr/bin/python3 benchmarks/blob_to_pth.py MODEL.nemf -o MODEL.pth
"""
import sys

import numpy as np
import torch

from nemf_tools import blob as nb


def main(argv):
    if len(argv) != 4 or argv[2] != "-o":
        print(__doc__.strip().splitlines()[-1].strip(), file=sys.stderr)
        return 2
    with open(argv[1], "rb") as f:
        info = nb.read_blob(f.read())
    a = info["arch"]
    sd = {"positional_encoding.frequencies": torch.tensor([2.0 ** i for i in range(a["pe_bandwidth"])])}
    for name, _ in nb.decoder_tensor_shapes(a):
        sd[name] = torch.from_numpy(np.array(info["tensors"][name], dtype=np.float32))
    torch.save(sd, argv[3])
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
