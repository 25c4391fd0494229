"""nemf_tools.fixed: the FXPT writer and the integer reference evaluator (weights_format.md §10).

The C++ side is held to this reference bit for bit by tests/lib/test_fixed_point.cpp; here: the committed
fixtures regenerate byte for byte, the arithmetic helpers are right, bad input is refused.
"""

import math
import os
import subprocess
import tempfile
import unittest
from pathlib import Path

import tool_runner

REPO = tool_runner.REPO
FIXTURES = REPO / "tests" / "fixtures"

import numpy as np

from nemf_tools import blob as nb
from nemf_tools import fixed as fx


class FixtureTest(unittest.TestCase):
    def test_committed_int8_fixture_regenerates_byte_for_byte(self):
        with tempfile.TemporaryDirectory() as d:
            out, gold = os.path.join(d, "f.nemf"), os.path.join(d, "f.fxgolden")
            r = subprocess.run([*tool_runner.command("fixed"), str(FIXTURES / "small_v2_int8.nemf"),
                                "-o", out, "--golden", gold], capture_output=True, text=True)
            self.assertEqual(r.returncode, 0, r.stderr)
            self.assertEqual(Path(out).read_bytes(), (FIXTURES / "small_v2_int8_fxpt.nemf").read_bytes())
            self.assertEqual(Path(gold).read_bytes(), (FIXTURES / "small_v2_int8_fxpt.fxgolden").read_bytes())

    def test_program_round_trips_and_decodes_close_to_float(self):
        info, prog = fx.read_fixed((FIXTURES / "small_v2_int16_fxpt.nemf").read_bytes())
        raw = fx.pack_program(info["arch"], prog)
        self.assertEqual(fx.unpack_program(info["arch"], raw)["layers"][3]["s_out"], prog["layers"][3]["s_out"])
        res = fx.accuracy(info, prog, info, cases=1, frames=32)
        self.assertLess(res["mean_angle_deg"], 0.1)  # measured 0.025 on the committed fixture

    def test_refuses_float_weights_and_blobs_without_fxpt(self):
        data = (FIXTURES / "small_v1.nemf").read_bytes()
        with self.assertRaises(nb.BlobError):
            fx.add_fixed_section(data)
        with self.assertRaises(nb.BlobError):
            fx.read_fixed((FIXTURES / "small_v2_int8.nemf").read_bytes())
        with self.assertRaises(nb.BlobError):  # already has the section
            fx.add_fixed_section((FIXTURES / "small_v2_int8_fxpt.nemf").read_bytes())


class ArithmeticTest(unittest.TestCase):
    def test_rounding_helpers(self):
        self.assertEqual(fx.rs(-3, 1), -1)
        self.assertEqual(fx.rs(3, 1), 2)
        self.assertEqual(fx.div_round(7, 2), 4)
        self.assertEqual(fx.div_round(-7, 2), -4)
        self.assertEqual(fx.div_round(-5, 3), -2)

    def test_sine_and_cosine_of_phases(self):
        phases = np.arange(0, 1 << 32, 1 << 20, dtype=np.int64) + 777
        s = fx.sin_turns(phases) / 2.0 ** 30
        self.assertLess(np.abs(s - np.sin(phases / 2.0 ** 32 * 2 * math.pi)).max(), 1e-7)

    def test_positional_encoding(self):
        for t in (-1.0, -0.3, 0.0, 0.7, 2.5):
            tq = int(round(t * 2 ** 24))
            pe = fx.positional_encoding_q30(tq, 7) / 2.0 ** 30
            tt = tq / 2.0 ** 24
            ref = np.array([f(tt * 2.0 ** i) for i in range(7) for f in (math.sin, math.cos)])
            self.assertLess(np.abs(pe - ref).max(), 1e-7)

    def test_multiplier_and_shift(self):
        for m in (1e-7, 0.3, 1.0, 7.5, 1234.5):
            M, n = fx.multiplier_and_shift(m)
            self.assertTrue((1 << 30) <= M < (1 << 31))
            self.assertAlmostEqual(M * 2.0 ** -n / m, 1.0, places=8)


if __name__ == "__main__":
    unittest.main()
