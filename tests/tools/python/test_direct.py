"""Tests of nemf_tools.direct (the in-betweening encoders, issue #22) and the LENM / GENM sections of
nemf_tools.blob (weights_format.md §13): the masks follow the stated rules, the masked encoder starts equal to
the plain one whatever the mask, the sections round-trip, rewrite_blob keeps them, a shape that does not fit
the plain encoder is refused, and the command trains a few iterations on the shipped model and writes a blob
whose decoder and plain encoders are unchanged."""

import json
import os
import tempfile
import unittest

import numpy as np
import torch

from nemf_tools import blob as nb
from nemf_tools import direct as nd
from nemf_tools import encoders as ne
from tool_runner import REPO

SHIPPED = REPO / "models" / "default.nemf"
CMU = REPO.parent / "shared" / "data" / "mocap" / "cmu_mb"
FIXTURES = REPO / "tests" / "fixtures"


def runs(row):
    """Lengths of the runs of hidden frames of a bool row."""
    out, n = [], 0
    for v in row.tolist() + [True]:
        if not v:
            n += 1
        elif n:
            out.append(n)
            n = 0
    return out


class Masks(unittest.TestCase):
    def test_rules(self):
        gen = torch.Generator().manual_seed(3)
        obs = nd.inbetween_masks(600, gen)
        self.assertEqual(obs.shape, (600, 128))
        self.assertTrue(bool((obs.sum(1) >= 2).all()))
        gaps = keys = mixed = 0
        for row in obs:
            r = runs(row)
            if len(r) == 1 and (not row[0] or not row[-1] or row.sum() >= 128 - 45):
                gaps += 1  # one gap
                self.assertTrue(5 <= r[0] <= 45, r)
            else:
                self.assertTrue(bool(row[0]) and bool(row[-1]))
                self.assertLessEqual(max(r), 29)
                if row[1]:
                    mixed += 1
                else:
                    keys += 1
        # a third each, roughly (the kinds are drawn uniformly)
        for n in (gaps, keys, mixed):
            self.assertGreater(n, 150)
        # gaps start anywhere, also in the first 8 frames (train.random_masks starts them at 8 or later)
        starts = [int((~row).nonzero()[0]) for row in obs if len(runs(row)) == 1 and row[-1] and row.sum() >= 83]
        self.assertLess(min(starts), 8)


class Encoder(unittest.TestCase):
    def test_starts_as_the_plain_encoder_whatever_the_mask(self):
        torch.manual_seed(0)
        plain = ne.GlobalEncoder((9, 8, 8, 8, 8), z=5, frames=128)
        enc = nd.masked_encoder(plain)
        x = torch.randn(3, 9, 128)
        mask = (torch.rand(3, 1, 128) < 0.5).float()
        np.testing.assert_allclose(enc(torch.cat([x, mask], 1))[0].detach(), plain(x)[0].detach(), atol=1e-6)
        self.assertEqual(tuple(enc.encoder[0].residual[0].weight.shape), (8, 10, 4))
        # once the mask weights move, the mask matters
        with torch.no_grad():
            enc.encoder[0].residual[0].weight[:, -1] = 0.5
        self.assertGreater(float((enc(torch.cat([x, mask], 1))[0] - enc(torch.cat([x, 1 - mask], 1))[0]).abs().max()),
                           1e-3)


def small_encoders(info, frames=16):
    """Tiny LENC / GENC / LENM / GENM programs and tensors for the fixture blob (channels of §13)."""
    arch = info["arch"]
    torch.manual_seed(5)
    progs, tensors = {}, []
    for kind, cin, z, prefix in ((nb.KIND_LENC, 6, arch["z_l_size"], "lenc."), (nb.KIND_GENC, 3, arch["z_g_size"], "genc."),
                                 (nb.KIND_LENM, 7, arch["z_l_size"], "lenm."), (nb.KIND_GENM, 4, arch["z_g_size"], "genm.")):
        enc = ne.GlobalEncoder((cin, 4, 4), z=z, frames=frames)
        prog, ts = ne.global_encoder_program(enc.state_dict(), z, frames, mean=torch.zeros(cin), std=torch.ones(cin),
                                             prefix=prefix)
        progs[kind] = prog
        tensors += [(n, t.numpy()) for n, t in ts]
    return progs, tensors


class Sections(unittest.TestCase):
    def setUp(self):
        self.info = nb.read_blob((FIXTURES / "small_v1.nemf").read_bytes())
        self.base = [(e["name"], self.info["stored"][e["name"]]) for e in self.info["tensor_entries"]]

    def test_round_trip_and_rewrite_keeps_them(self):
        progs, ts = small_encoders(self.info)
        raw = nb.rewrite_blob(self.info, self.base + ts, add_encoders=progs)
        got = nb.read_blob(raw)
        self.assertEqual(sorted(got["encoders"]), ["GENC", "GENM", "LENC", "LENM"])
        self.assertEqual(got["encoders"]["LENM"]["input_channels"], got["encoders"]["LENC"]["input_channels"] + 1)
        kept = nb.read_blob(nb.rewrite_blob(got, [(e["name"], got["stored"][e["name"]]) for e in got["tensor_entries"]]))
        self.assertEqual(sorted(kept["encoders"]), ["GENC", "GENM", "LENC", "LENM"])
        np.testing.assert_array_equal(kept["tensors"]["lenm.mu.weight"], got["tensors"]["lenm.mu.weight"])

    def test_refused_when_they_do_not_fit_the_plain_encoder(self):
        progs, ts = small_encoders(self.info)
        no_plain = {k: v for k, v in progs.items() if k != nb.KIND_LENC}
        with self.assertRaises(nb.BlobError):
            nb.rewrite_blob(self.info, self.base + ts, add_encoders=no_plain)
        raw = bytearray(nb.rewrite_blob(self.info, self.base + ts, add_encoders=progs))
        info = nb.read_blob(bytes(raw))
        off, _ = info["sections"]["LENM"]
        raw[off:off + 4] = (6).to_bytes(4, "little")  # input_channels = LENC's, not + 1
        raw[24:28] = nb.blob_crc(bytes(raw)).to_bytes(4, "little")
        with self.assertRaises(nb.BlobError):
            nb.read_blob(bytes(raw))


@unittest.skipUnless(CMU.is_dir(), "needs the CMU clips (../shared/data/mocap/cmu_mb)")
class Command(unittest.TestCase):
    def test_trains_a_few_iterations_on_the_shipped_model(self):
        with tempfile.TemporaryDirectory() as tmp:
            self.assertEqual(nd.main(["--blob", str(SHIPPED), "--out", tmp, "--data", str(CMU), "--smoke",
                                      "--iterations", "3", "--val-every", "3", "--threads", "1"]), 0)
            base = nb.read_blob(SHIPPED.read_bytes())
            got = nb.read_blob(open(os.path.join(tmp, "model.nemf"), "rb").read())
            for t in base["tensors"]:  # decoder and plain encoders unchanged
                np.testing.assert_array_equal(got["tensors"][t], base["tensors"][t])
            for k in ("LENC", "GENC"):
                self.assertEqual(got["encoders"][k]["ops"], base["encoders"][k]["ops"])
            self.assertEqual(got["encoders"]["LENM"]["input_channels"], base["encoders"]["LENC"]["input_channels"] + 1)
            self.assertEqual(got["encoders"]["GENM"]["input_channels"], base["encoders"]["GENC"]["input_channels"] + 1)
            # the mask channel's statistics are 0 / 1, the others the plain encoder's
            np.testing.assert_array_equal(got["tensors"]["lenm.input_std"].ravel()[:-1],
                                          base["tensors"]["lenc.input_std"].ravel())
            self.assertEqual(float(got["tensors"]["lenm.input_std"].ravel()[-1]), 1.0)
            self.assertEqual(float(got["tensors"]["lenm.input_mean"].ravel()[-1]), 0.0)
            r = json.load(open(os.path.join(tmp, "direct_report.json")))
            self.assertEqual(r["iterations"], 3)
            # iteration 0 is the plain encoders on the SLERP-filled window
            for s in ("gap30", "every20"):
                self.assertAlmostEqual(r["initial"]["%s_direct_cm" % s], r["initial"]["%s_plain_encoders_cm" % s],
                                       places=4)
                self.assertGreater(r["initial"]["%s_slerp_cm" % s], 0.0)
                self.assertAlmostEqual(r["initial"]["%s_direct_z_error" % s],
                                       r["initial"]["%s_plain_encoders_z_error" % s], places=5)
            self.assertEqual(r["kept"], "last")
            # quantizing the decoder keeps the in-betweening encoders as they are
            from nemf_tools import quantize as nq
            with open(os.path.join(tmp, "model.nemf"), "rb") as f:
                q = nb.read_blob(nq.requantize(f.read(), "int8"))
            for k in ("LENM", "GENM"):
                self.assertEqual(q["encoders"][k]["ops"], got["encoders"][k]["ops"])
            for t in ("lenm.mu.weight", "genm.encoder.0.residual.0.weight", "lenm.input_std"):
                np.testing.assert_array_equal(q["tensors"][t], got["tensors"][t])
            self.assertLessEqual(r["best"]["gap30_direct_cm"] + r["best"]["every20_direct_cm"],
                                 r["initial"]["gap30_direct_cm"] + r["initial"]["every20_direct_cm"])


    def test_refined_targets_decode_closer_than_the_oracle(self):
        with tempfile.TemporaryDirectory() as tmp:
            self.assertEqual(nd.main(["--blob", str(SHIPPED), "--out", tmp, "--data", str(CMU), "--smoke",
                                      "--iterations", "1", "--val-every", "1", "--threads", "1", "--refine", "5",
                                      "--stride", "64"]), 0)
            with open(os.path.join(tmp, "direct_report.json")) as f:
                r = json.load(f)
            self.assertEqual((r["config"]["refine"], r["config"]["stride"]), (5, 64))
            for s in ("gap30", "every20"):
                # the validation windows' refined targets decode nearer the true window than the encoders' z
                self.assertLess(r["initial"]["%s_target_cm" % s], r["initial"]["%s_oracle_cm" % s] - 0.05)
                # and iteration 0 (the plain encoders on the SLERP in-between) is measured against them
                self.assertGreater(r["initial"]["%s_direct_z_error" % s], 0.0)
        with tempfile.TemporaryDirectory() as tmp:  # --refine 0: the target is the oracle itself
            self.assertEqual(nd.main(["--blob", str(SHIPPED), "--out", tmp, "--data", str(CMU), "--smoke",
                                      "--iterations", "1", "--val-every", "1", "--threads", "1", "--refine", "0",
                                      "--stride", "64"]), 0)
            with open(os.path.join(tmp, "direct_report.json")) as f:
                r = json.load(f)
            for s in ("gap30", "every20"):
                self.assertAlmostEqual(r["initial"]["%s_target_cm" % s], r["initial"]["%s_oracle_cm" % s], places=5)

    def test_zeroed_hidden_input_is_a_measurement_only(self):
        with tempfile.TemporaryDirectory() as tmp:
            self.assertEqual(nd.main(["--blob", str(SHIPPED), "--out", tmp, "--data", str(CMU), "--smoke",
                                      "--iterations", "1", "--val-every", "1", "--threads", "1",
                                      "--hidden-input", "zero"]), 0)
            self.assertFalse(os.path.exists(os.path.join(tmp, "model.nemf")))
            with open(os.path.join(tmp, "direct_report.json")) as f:
                r = json.load(f)
            self.assertEqual(r["config"]["hidden_input"], "zero")
            self.assertIsNone(r["out_blob"])
            # zeroing the hidden frames changes iteration 0's z (the plain encoders on the SLERP in-between)
            self.assertNotAlmostEqual(r["initial"]["gap30_direct_z_error"],
                                      r["initial"]["gap30_plain_encoders_z_error"], places=4)


if __name__ == "__main__":
    unittest.main()
