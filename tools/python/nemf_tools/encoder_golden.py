"""Seeded small NeMF decoder plus local and global encoders (authors' structure, scaled down), converted into
one .nemf blob with LENC/GENC encoder programs, and golden encoder outputs from the PyTorch reference.

    /usr/bin/python3 -m nemf_tools.encoder_golden --seed S --out-dir DIR [--name NAME] [--config small|wide]

Writes DIR/NAME.nemf and DIR/NAME.encgolden. The golden mu values are the reference evaluated in float64
from the float32 weights and inputs (stored as float32). Input statistics (mean, std) are random so that
the standardisation is tested too.

Golden format "NMFE" version 1 (little-endian, no padding):
    u8[4] "NMFE"; u32 version = 1; u32 num_cases;
    u32 local_frames, local_channels, z_l; u32 global_frames, global_channels, z_g
    per case: f32 local_features[T][C_l] (frame-major, raw: before standardisation); f32 mu_l[z_l];
              f32 global_features[T][C_g]; f32 mu_g[z_g]
"""
import argparse
import copy
import os
import struct
import sys

import numpy as np
import torch

from . import golden as make_golden
from . import convert as nemf_convert
from . import encoders as ne

CONFIGS = {
    # per-edge channels of the local encoder (15 features per joint in), global encoder channels
    "small": {"local": (15, 4, 8, 8, 16), "global": (6, 16, 32, 32, 32), "cases": 3},
    "wide": {"local": (15, 30, 60, 120, 240), "global": (6, 128, 256, 512, 512), "cases": 2},
}
FRAMES = 128


def main(argv=None):
    p = argparse.ArgumentParser(prog="nemf_tools.encoder_golden", description=__doc__.splitlines()[0])
    p.add_argument("--seed", type=int, required=True)
    p.add_argument("--out-dir", required=True)
    p.add_argument("--name", default="encoders")
    p.add_argument("--config", choices=sorted(CONFIGS), default="small")
    a = p.parse_args(argv)
    c = CONFIGS[a.config]
    os.makedirs(a.out_dir, exist_ok=True)

    decoder = make_golden.build_model("small", a.seed)
    z_l, z_g = decoder.local_z, decoder.global_z
    torch.manual_seed(a.seed + 100)
    lenc = ne.LocalEncoder(c["local"], z=z_l, frames=FRAMES)
    genc = ne.GlobalEncoder(c["global"], z=z_g, frames=FRAMES)
    with torch.no_grad():  # GroupNorm affine parameters away from 1 / 0, so ignoring them cannot pass
        for m in lenc.modules():
            if isinstance(m, torch.nn.GroupNorm):
                m.weight.add_(0.3 * torch.randn_like(m.weight))
                m.bias.add_(0.3 * torch.randn_like(m.bias))
    cl, cg = c["local"][0] * 24, c["global"][0]
    g = torch.Generator().manual_seed(a.seed + 200)
    mean_l, std_l = torch.randn(cl, generator=g) * 0.5, torch.rand(cl, generator=g) + 0.5
    mean_g, std_g = torch.randn(cg, generator=g) * 0.5, torch.rand(cg, generator=g) + 0.5

    conv = nemf_convert.analyse_state_dict(decoder.state_dict(), 128, 30.0, "smpl-male")
    lprog, ltens = ne.local_encoder_program(lenc.state_dict(), z_l, FRAMES, mean=mean_l, std=std_l)
    gprog, gtens = ne.global_encoder_program(genc.state_dict(), z_g, FRAMES, mean=mean_g, std=std_g)
    tensors = conv.tensors + ne.as_numpy_tensors(ltens) + ne.as_numpy_tensors(gtens)
    blob = nemf_convert.nb.write_blob(conv.arch, tensors, conv.skeleton, {b"LENC": lprog, b"GENC": gprog})
    nemf_convert.nb.read_blob(blob)
    path = os.path.join(a.out_dir, a.name + ".nemf")
    with open(path, "wb") as f:
        f.write(blob)

    l64, g64 = copy.deepcopy(lenc).double().eval(), copy.deepcopy(genc).double().eval()
    parts = [struct.pack("<4s8I", b"NMFE", 1, c["cases"], FRAMES, cl, z_l, FRAMES, cg, z_g)]
    with torch.no_grad():
        for _ in range(c["cases"]):
            xl = torch.randn(FRAMES, cl, generator=g) * std_l + mean_l
            xg = torch.randn(FRAMES, cg, generator=g) * std_g + mean_g
            mu_l = l64((((xl - mean_l) / std_l).double().T)[None])[0][0]
            mu_g = g64((((xg - mean_g) / std_g).double().T)[None])[0][0]
            for arr in (xl, mu_l, xg, mu_g):
                parts.append(arr.to(torch.float32).numpy().astype("<f4").tobytes())
    gpath = os.path.join(a.out_dir, a.name + ".encgolden")
    with open(gpath, "wb") as f:
        f.write(b"".join(parts))
    print("wrote %s (%d bytes, %s tensors) and %s (%d cases)" % (path, len(blob), len(tensors), gpath, c["cases"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
