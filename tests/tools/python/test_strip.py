"""Tests of nemf_tools.strip: the decoder-only blob keeps the decoder's tensors byte for byte, the skeleton
and the other sections (FXPT), drops the encoders and their tensors, and refuses what is not a blob. That
the runtime decodes it to the same bits as the full model is checked end to end by the cli test."""

import subprocess
import unittest
from pathlib import Path

import numpy as np

from nemf_tools import blob as nb
from nemf_tools import strip as ns
from tool_runner import REPO, command

FIXTURES = REPO / "tests" / "fixtures"
SHIPPED = REPO / "models" / "default.nemf"


class Strip(unittest.TestCase):
    def test_blobs_without_encoders_strip_to_themselves(self):
        for name in ("small_v1.nemf", "small_v3.nemf", "small_v2_int8.nemf", "small_v2_int8_fxpt.nemf"):
            data = (FIXTURES / name).read_bytes()
            self.assertEqual(ns.strip(data), data, name)

    def test_shipped_model_loses_the_encoders_only(self):
        data = SHIPPED.read_bytes()
        full = nb.read_blob(data)
        self.assertEqual(sorted(full["encoders"]), ["GENC", "LENC"])
        out = ns.strip(data)
        dec = nb.read_blob(out)
        self.assertEqual(dec["encoders"], {})
        decoder = [name for name, _ in nb.decoder_tensor_shapes(full["arch"])]
        self.assertEqual(sorted(dec["stored"]), sorted(decoder))
        self.assertGreater(len(full["stored"]), len(decoder))  # the encoders' tensors are gone
        for name in decoder:
            self.assertEqual(dec["stored"][name].dtype, full["stored"][name].dtype, name)
            np.testing.assert_array_equal(dec["stored"][name].raw, full["stored"][name].raw)
        self.assertEqual(dec["arch"], full["arch"])
        self.assertEqual(dec["skeleton"]["names"], full["skeleton"]["names"])
        np.testing.assert_array_equal(dec["skeleton"]["offsets"], full["skeleton"]["offsets"])
        self.assertLess(len(out), len(data))
        self.assertIsNone(nb.read_blob(ns.strip(data, keep_skeleton=False))["skeleton"])

    def test_command_reports_sizes_and_refuses_bad_input(self):
        import tempfile
        with tempfile.TemporaryDirectory() as d:
            out = Path(d) / "s.nemf"
            r = subprocess.run(command("strip") + [str(FIXTURES / "small_v2_int8_fxpt.nemf"), "-o", str(out)],
                               capture_output=True, text=True)
            self.assertEqual(r.returncode, 0, r.stderr)
            self.assertIn("49152 bytes", r.stdout)
            bad = Path(d) / "bad.nemf"
            bad.write_bytes((FIXTURES / "small_v1.nemf").read_bytes()[:1000])
            r = subprocess.run(command("strip") + [str(bad), "-o", str(Path(d) / "x.nemf")], capture_output=True,
                               text=True)
            self.assertEqual(r.returncode, 1)
            self.assertIn("truncated", r.stderr)
            self.assertFalse((Path(d) / "x.nemf").exists())


if __name__ == "__main__":
    unittest.main()
