"""Tests of nemf_tools.encoders: the authors' encoder structure (keys, shapes, topology of the authors' src/nemf/prior.py and
Appendix B) and its conversion into blob encoder programs."""
import os
import subprocess
import tempfile
import unittest

import tool_runner

import torch

from nemf_tools import blob as nb
from nemf_tools import convert as nemf_convert
from nemf_tools import encoders as ne


class TopologyTest(unittest.TestCase):
    def test_levels_match_appendix_b(self):
        levels = ne.skeleton_topology(distance=2)
        self.assertEqual(levels[1][0], [(0, 24), (0, 4), (4, 10), (0, 5), (5, 11), (0, 3), (3, 9), (9, 15), (9, 13),
                                        (13, 18), (18, 22), (9, 14), (14, 19), (19, 23)])
        self.assertEqual(levels[2][0], [(0, 24), (0, 10), (0, 11), (0, 9), (9, 15), (9, 13), (13, 22), (9, 14), (14, 23)])
        self.assertEqual(levels[3][0], [(0, 24), (0, 10), (0, 11), (0, 9), (9, 15), (9, 22), (9, 23)])
        n0 = levels[0][1]
        self.assertEqual(n0[0], [0, 1, 2, 3, 4, 5, 6])
        self.assertEqual(n0[6], [0, 1, 2, 3, 6, 9, 12, 13, 14])
        self.assertEqual(n0[23], [19, 21, 23])
        self.assertEqual(levels[1][1][2], [0, 1, 2, 3, 5])
        self.assertEqual(levels[3][1][4], list(range(7)))
        gmp = ne.skeleton_topology(distance=1)
        self.assertEqual(gmp[0][1][9], [6, 9, 12, 13, 14])

    def test_pool_rows_sum_to_one(self):
        P = ne.pool_matrix(ne.SMPL_POOL_GROUPS[0], 24, 3)
        self.assertEqual(tuple(P.shape), (42, 72))
        self.assertTrue(torch.allclose(P.sum(1), torch.ones(42)))


class AuthorsShapesTest(unittest.TestCase):
    def test_paper_size_keys_and_shapes(self):
        lenc = ne.LocalEncoder()
        sd = lenc.state_dict()
        self.assertEqual(len(sd), 39)
        self.assertEqual(tuple(sd["layers.0.0.residual.0.weight"].shape), (720, 360, 4))
        self.assertEqual(tuple(sd["layers.2.0.common.0.weight"].shape), (840, 1080))
        self.assertNotIn("layers.3.0.common.0.weight", sd)
        self.assertEqual(tuple(sd["mu.weight"].shape), (1024, 13440))
        w = sd["layers.1.0.residual.0.weight"]
        self.assertTrue(torch.equal(w * (1 - sd["layers.1.0.residual.0.mask"]), torch.zeros_like(w)))
        genc = ne.GlobalEncoder()
        gsd = genc.state_dict()
        self.assertEqual(len(gsd), 20)
        self.assertEqual(tuple(gsd["encoder.3.shortcut.1.weight"].shape), (512, 512, 1))
        self.assertEqual(tuple(gsd["mu.weight"].shape), (256, 4096))
        program, tensors = ne.global_encoder_program(gsd, 256)
        self.assertEqual([op["op"] for op in program["ops"][:5]], ["conv1d", "tanh", "avg_pool", "conv1d", "axpby"])
        self.assertAlmostEqual(program["ops"][4]["f"][0], 0.5)
        self.assertAlmostEqual(program["ops"][9]["f"][0], 1.0 / 3.0)


class ConversionTest(unittest.TestCase):
    def small(self):
        torch.manual_seed(0)
        return ne.LocalEncoder((15, 4, 8, 8, 16), z=16), ne.GlobalEncoder((6, 16, 32, 32, 32), z=8)

    def test_program_round_trips_through_the_blob(self):
        from nemf_tools import golden as make_golden
        lenc, genc = self.small()
        dec = make_golden.build_model("small", 1)
        conv = nemf_convert.build(dec.state_dict(), local_encoder=lenc.state_dict(), global_encoder=genc.state_dict())
        back = nb.read_blob(conv.blob)
        self.assertEqual(set(back["encoders"]), {"LENC", "GENC"})
        l = back["encoders"]["LENC"]
        self.assertEqual((l["input_channels"], l["input_frames"], l["output_size"]), (360, 128, 16))
        self.assertEqual(l["ops"][-1]["op"], "linear_out")
        names = [e["name"] if isinstance(e, dict) else e for e in back["tensors"]]
        self.assertIn("lenc.layers.0.0.residual.0.weight", names)
        # The mask is folded: the stored weight equals W * M.
        stored = back["tensors"]["lenc.layers.0.0.residual.0.weight"]
        sd = lenc.state_dict()
        folded = (sd["layers.0.0.residual.0.weight"] * sd["layers.0.0.residual.0.mask"]).numpy()
        self.assertTrue((stored == folded).all())

    def test_refusals_name_the_key(self):
        lenc, genc = self.small()
        sd = lenc.state_dict()
        del sd["layers.1.0.shortcut.bias"]
        with self.assertRaises(ne.EncoderError) as e:
            ne.local_encoder_program(sd, 16)
        self.assertIn("layers.1.0.shortcut.bias", str(e.exception))
        with self.assertRaises(ne.EncoderError) as e:
            ne.global_encoder_program(genc.state_dict(), 9)
        self.assertIn("mu.weight", str(e.exception))

    def test_command_line(self):
        from nemf_tools import golden as make_golden
        lenc, genc = self.small()
        with tempfile.TemporaryDirectory() as d:
            torch.save(make_golden.build_model("small", 1).state_dict(), os.path.join(d, "nemf.pth"))
            torch.save(lenc.state_dict(), os.path.join(d, "local_encoder.pth"))
            bad = genc.state_dict()
            bad["encoder.0.residual.0.weight"] = bad["encoder.0.residual.0.weight"][:, :5]
            torch.save(bad, os.path.join(d, "global_encoder.pth"))
            cmd = [*tool_runner.command("convert"), os.path.join(d, "nemf.pth"),
                   "-o", os.path.join(d, "m.nemf"), "--local-encoder", os.path.join(d, "local_encoder.pth")]
            ok = subprocess.run(cmd, capture_output=True, text=True)
            self.assertEqual(ok.returncode, 0, ok.stderr)
            self.assertIn("LENC", ok.stdout)
            refused = subprocess.run(cmd + ["--global-encoder", os.path.join(d, "global_encoder.pth")],
                                     capture_output=True, text=True)
            self.assertEqual(refused.returncode, 2)
            self.assertIn("encoder.0", refused.stderr)


if __name__ == "__main__":
    unittest.main()
