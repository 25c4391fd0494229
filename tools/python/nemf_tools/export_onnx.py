"""Export a NeMF decoder checkpoint (the authors' nemf.pth state_dict) as an ONNX graph, for the
ONNX Runtime peer of benchmarks/run.

    /usr/bin/python3 -m nemf_tools.export_onnx nemf.pth -o decoder.onnx [--opset 13]

The graph is our PyTorch reference (nemf_tools.reference) traced by torch.onnx.export: inputs
``t`` (1, T, 1) float32 with T dynamic, ``z_l`` (1, z_l_size) and ``z_g`` (1, z_g_size) when the model has
latents; outputs ``local`` (1, T, local_out) and, for a generative model, ``global`` (1, T, global_out).
It is the naive network (every layer multiplies its whole [h, PE, z_l, z_g] input), which is what a
generic runtime runs. Requires PyTorch (run with /usr/bin/python3).
"""

import argparse
import sys


import torch  # noqa: E402

from . import convert as nemf_convert
from . import reference as ref


def load_reference(path):
    """The checkpoint as an eval-mode reference NeuralMotionField and its architecture dict."""
    sd = nemf_convert.load_checkpoint(path)
    conv = nemf_convert.analyse_state_dict(sd, skeleton="none")
    a = conv.arch
    num_layers = len({k.split(".")[1] for k in sd if k.startswith("mlp.") and k.endswith(".fc.weight")})
    global_out = int(sd["global_linear.0.weight"].shape[0]) if "global_linear.0.weight" in sd else 1
    norm = any(k.endswith("norm_layer.weight") for k in sd)
    model = ref.NeuralMotionField(hidden=a["hidden"], local_z=a["z_l_size"], global_z=a["z_g_size"],
                                  bandwidth=a["pe_bandwidth"], local_output=a["local_out"], global_output=global_out,
                                  norm_layer=norm, num_layers=num_layers, local_layer=a["local_head_layer"])
    model.load_state_dict(sd, strict=True)
    return model.eval(), a


def example_inputs(arch, frames=4):
    t = torch.linspace(-1.0, 0.9, frames).reshape(1, frames, 1)
    inputs, names = [t], ["t"]
    if arch["z_l_size"] > 0:
        inputs.append(torch.randn(1, arch["z_l_size"]))
        names.append("z_l")
    if arch["z_g_size"] > 0:
        inputs.append(torch.randn(1, arch["z_g_size"]))
        names.append("z_g")
    return inputs, names


class _Wrapper(torch.nn.Module):
    def __init__(self, field, has_global):
        super().__init__()
        self.field = field
        self.has_global = has_global

    def forward(self, t, *z):
        z_l = z[0] if len(z) > 0 else None
        z_g = z[1] if len(z) > 1 else None
        local, glob = self.field(t, z_l, z_g)
        return (local, glob) if self.has_global else local


def export_onnx(model, arch, out_path, opset=13):
    has_global = arch["z_g_size"] > 0
    inputs, names = example_inputs(arch)
    outputs = ["local", "global"] if has_global else ["local"]
    axes = {"t": {1: "frames"}, "local": {1: "frames"}}
    if has_global:
        axes["global"] = {1: "frames"}
    with torch.no_grad():
        torch.onnx.export(_Wrapper(model, has_global), tuple(inputs), out_path, input_names=names,
                          output_names=outputs, dynamic_axes=axes, opset_version=opset, do_constant_folding=True)
    return names, outputs


def main(argv=None):
    p = argparse.ArgumentParser(prog="nemf_tools.export_onnx", description=__doc__.splitlines()[0])
    p.add_argument("checkpoint")
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--opset", type=int, default=13)
    args = p.parse_args(argv)
    try:
        model, arch = load_reference(args.checkpoint)
    except nemf_convert.ConversionError as e:
        print("nemf_export_onnx: %s" % e, file=sys.stderr)
        return 1
    names, outputs = export_onnx(model, arch, args.output, args.opset)
    print("wrote %s: inputs %s, outputs %s (opset %d)" % (args.output, ", ".join(names), ", ".join(outputs), args.opset))
    return 0


if __name__ == "__main__":
    sys.exit(main())
