"""``python3 -m nemf_tools COMMAND ARGS...`` runs ``python3 -m nemf_tools.COMMAND ARGS...``."""

import runpy
import sys

COMMANDS = ("blob", "blob_to_c", "calibrate", "convert", "direct", "encoder_golden", "export_onnx", "fit", "fixed", "golden",
            "latent", "maps", "motion", "plot", "prior", "quantize", "renavigate", "rotation_errors", "soft_dtw", "strip", "summary", "train")


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in COMMANDS:
        print("usage: python3 -m nemf_tools {%s} ..." % ",".join(COMMANDS),
              file=sys.stdout if argv and argv[0] in ("-h", "--help") else sys.stderr)
        return 0 if argv and argv[0] in ("-h", "--help") else 2
    sys.argv = ["nemf_tools." + argv[0]] + argv[1:]
    runpy.run_module("nemf_tools." + argv[0], run_name="__main__", alter_sys=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
