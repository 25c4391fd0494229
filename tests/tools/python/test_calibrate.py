"""Calibrated int8 / int16 quantization (nemf_tools.calibrate, weights_format.md §5.2): the blobs stay
ordinary §5.2 blobs, the calibration is deterministic, and on the shipped-size small model it beats plain
round to nearest on latents the calibration never saw.

    PYTHONPATH=tools/python /usr/bin/python3 -m unittest discover -s tests/tools/python -p test_calibrate.py
"""

import os
import unittest

import numpy as np
import torch

import tool_runner

from nemf_tools import golden as make_golden
from nemf_tools import blob as nb
from nemf_tools import calibrate as nc
from nemf_tools import convert as nemf_convert
from nemf_tools import quantize as nemf_quantize


def eval_cases(arch, seed, n_cases=4, n_t=128):
    g = torch.Generator().manual_seed(seed)
    ts = np.array([np.float32(k / n_t * 2.0 - 1.0) for k in range(n_t)], np.float32)
    return [(ts, torch.randn(arch["z_l_size"], generator=g).numpy(), torch.randn(arch["z_g_size"], generator=g).numpy())
            for _ in range(n_cases)]


class TestCalibrate(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        sd = make_golden.build_model("small", 7).state_dict()
        cls.conv = nemf_convert.build(sd, 128, 30.0, "smpl-male")
        cls.f32 = dict(cls.conv.tensors)

    def quantized(self, precision, method, **kw):
        return nemf_quantize.quantize_tensors(self.conv.arch, self.conv.tensors, precision, calibrate=method, samples=2048, **kw)

    def test_layout_and_ranges(self):
        names = set(nb.weight_tensor_names(self.conv.arch))
        for prec, qmax in (("int8", 127), ("int16", 32767)):
            for method in ("bias", "gptq"):
                out = self.quantized(prec, method)
                self.assertEqual([n for n, _ in out], [n for n, _ in self.conv.tensors])
                for n, a in out:
                    if n in names:
                        self.assertIsInstance(a, nb.StoredTensor)
                        self.assertEqual(a.precision, prec)
                        self.assertLessEqual(int(np.abs(a.raw.astype(np.int64)).max()), qmax)
                        self.assertTrue(np.all(np.isfinite(a.scales)) and np.all(a.scales > 0))
                        # the per-row max-abs scale of round to nearest
                        self.assertTrue(np.array_equal(a.scales, nb.quantize(self.f32[n], prec).scales))
                    else:
                        self.assertNotIsInstance(a, nb.StoredTensor)
                        self.assertEqual(a.dtype, np.float32)
                        if not n.endswith("fc.bias") and not n.endswith("linear.0.bias"):
                            self.assertTrue(np.array_equal(a, self.f32[n]), n)
                blob = nb.write_blob(self.conv.arch, out, self.conv.skeleton)
                info = nb.read_blob(blob)
                self.assertEqual(info["header"]["format_version"], 3)  # the converter's layout: latent columns apart

    def test_none_is_round_to_nearest_and_deterministic(self):
        rtn = nemf_quantize.quantize_tensors(self.conv.arch, self.conv.tensors, "int8")
        none = nemf_quantize.quantize_tensors(self.conv.arch, self.conv.tensors, "int8", calibrate="none")
        w = nb.write_blob(self.conv.arch, rtn, self.conv.skeleton)
        self.assertEqual(w, nb.write_blob(self.conv.arch, none, self.conv.skeleton))
        a = nb.write_blob(self.conv.arch, self.quantized("int8", "gptq"), self.conv.skeleton)
        b = nb.write_blob(self.conv.arch, self.quantized("int8", "gptq"), self.conv.skeleton)
        self.assertEqual(a, b)
        self.assertNotEqual(a, w)
        # the blob tool's calibrated path gives the same bytes as the converter's
        f32 = self.conv.blob
        self.assertEqual(nemf_quantize.requantize(f32, "int8", "gptq", samples=2048), a)

    def test_calibration_beats_round_to_nearest_on_unseen_latents(self):
        cases = eval_cases(self.conv.arch, 4242)
        skel = self.conv.skeleton

        def mre(out):
            q = {n: (a.dequantize() if isinstance(a, nb.StoredTensor) else a) for n, a in out}
            return nc.rotation_accuracy(self.conv.arch, skel, self.f32, q, cases)["mre_deg"]
        e_rtn = mre(nemf_quantize.quantize_tensors(self.conv.arch, self.conv.tensors, "int8"))
        e_bias = mre(self.quantized("int8", "bias"))
        e_gptq = mre(self.quantized("int8", "gptq"))
        print("small model int8 MRE: none %.4f, bias %.4f, gptq %.4f deg" % (e_rtn, e_bias, e_gptq))
        self.assertLess(e_bias, e_rtn)
        self.assertLess(e_gptq, e_rtn)

    def test_evaluation_command(self):
        import subprocess
        fixtures = str(tool_runner.REPO / "tests" / "fixtures")
        r = subprocess.run([*tool_runner.command("calibrate"), os.path.join(fixtures, "small_v1.nemf"),
                            os.path.join(fixtures, "small_v2_int8.nemf"), "--latents", "2", "--grid", "32"],
                           capture_output=True, text=True)
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertRegex(r.stdout, r"^MRE \d+\.\d+ deg \(max \d+\.\d+\), MPE \d+\.\d+ cm over 2 latents x 32 t")
        mre = float(r.stdout.split()[1])
        self.assertGreater(mre, 0.0)  # int8 differs from f32
        r = subprocess.run([*tool_runner.command("calibrate"), os.path.join(fixtures, "small_v1.nemf"), "/nonexistent.nemf"],
                           capture_output=True, text=True)
        self.assertEqual(r.returncode, 2)


if __name__ == "__main__":
    unittest.main()
