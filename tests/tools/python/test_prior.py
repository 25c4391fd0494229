"""Tests of nemf_tools.prior and the PRIO section of nemf_tools.blob (weights_format.md §12): the fits recover
a known Gaussian, the section round-trips and is refused when malformed, rewrite_blob keeps or drops it, and
the command fits the shipped model's latents on a few CMU clips and writes a blob with the same tensors."""

import os
import tempfile
import unittest

import numpy as np

from nemf_tools import blob as nb
from nemf_tools import prior as npr
from tool_runner import REPO

FIXTURES = REPO / "tests" / "fixtures"
SHIPPED = REPO / "models" / "default.nemf"
CMU = REPO.parent / "shared" / "data" / "mocap" / "cmu_mb"


def covariance(p):
    f = np.asarray(p["factor"], dtype=np.float64)
    return np.diag(np.asarray(p["scale"], dtype=np.float64) ** 2) + f.T @ f


class Fit(unittest.TestCase):
    def setUp(self):
        rng = np.random.default_rng(1)
        self.dim = 12
        A = rng.standard_normal((3, self.dim))  # rank-3 structure plus small independent noise
        self.Z = 1.5 + rng.standard_normal((20000, 3)) @ A + 0.1 * rng.standard_normal((20000, self.dim))
        self.C = np.cov(self.Z, rowvar=False, bias=True)

    def test_each_kind_matches_the_sample_moments(self):
        for kind in npr.KINDS:
            p = npr.fit(self.Z, kind, rank=3)
            np.testing.assert_allclose(p["mean"], self.Z.mean(0), atol=1e-12, err_msg=kind)
            # every kind keeps the marginal variances (full up to its 1e-6 ridge)
            np.testing.assert_allclose(np.diag(covariance(p)), np.diag(self.C), rtol=1e-5, err_msg=kind)
        np.testing.assert_allclose(covariance(npr.fit(self.Z, "full")), self.C, atol=2e-6)
        low = covariance(npr.fit(self.Z, "lowrank", rank=3))
        self.assertLess(np.abs(low - self.C).max(), 0.05 * np.abs(self.C).max())
        diag = covariance(npr.fit(self.Z, "diag"))
        self.assertGreater(np.abs(diag - self.C).max(), 0.3 * np.abs(self.C).max())  # ignores the correlations

    def test_draws_follow_the_prior(self):
        p = npr.fit(self.Z, "lowrank", rank=3)
        X = npr.draw(p, 40000, np.random.default_rng(2))
        np.testing.assert_allclose(X.mean(0), p["mean"], atol=0.08)
        np.testing.assert_allclose(np.cov(X, rowvar=False), covariance(p), atol=0.15 * np.abs(self.C).max())

    def test_bad_arguments(self):
        with self.assertRaises(ValueError):
            npr.fit(self.Z, "mixture")
        with self.assertRaises(ValueError):
            npr.fit(self.Z[:1], "diag")
        with self.assertRaises(ValueError):
            npr.fit(self.Z, "lowrank", rank=self.dim + 1)


class Section(unittest.TestCase):
    def test_fixture_reads_back(self):
        info = nb.read_blob((FIXTURES / "small_v1_prio.nemf").read_bytes())
        d = info["arch"]["z_l_size"] + info["arch"]["z_g_size"]
        p = info["prior"]
        self.assertEqual(p["factor"].shape, (2, d))
        np.testing.assert_allclose(p["mean"], np.arange(d) / d - 0.5, rtol=1e-6)
        self.assertIsNone(nb.read_blob((FIXTURES / "small_v1.nemf").read_bytes())["prior"])

    def test_round_trip_keep_and_drop(self):
        info = nb.read_blob((FIXTURES / "small_v1.nemf").read_bytes())
        arch = info["arch"]
        d = arch["z_l_size"] + arch["z_g_size"]
        prior = {"mean": np.linspace(-1, 1, d), "scale": np.full(d, 0.5), "factor": np.ones((4, d))}
        raw = nb.pack_prior(prior, arch)
        self.assertEqual(len(raw), 32 + 4 * d * 6)
        back = nb.unpack_prior(raw, arch)
        np.testing.assert_array_equal(back["mean"], np.float32(prior["mean"]))
        tensors = [(e["name"], info["stored"][e["name"]]) for e in info["tensor_entries"]]
        with_prior = nb.read_blob(nb.rewrite_blob(info, tensors, prior=prior))
        np.testing.assert_array_equal(with_prior["prior"]["factor"], np.ones((4, d), dtype=np.float32))
        kept = nb.read_blob(nb.rewrite_blob(with_prior, tensors))  # rewrite_blob keeps a blob's prior
        np.testing.assert_array_equal(kept["prior"]["scale"], with_prior["prior"]["scale"])
        self.assertIsNone(nb.read_blob(nb.rewrite_blob(with_prior, tensors, prior=None))["prior"])
        for t in with_prior["tensors"]:
            np.testing.assert_array_equal(with_prior["tensors"][t], info["tensors"][t])

    def test_malformed_priors_are_refused(self):
        arch = nb.read_blob((FIXTURES / "small_v1.nemf").read_bytes())["arch"]
        d = arch["z_l_size"] + arch["z_g_size"]
        good = {"mean": np.zeros(d), "scale": np.ones(d), "factor": np.zeros((1, d))}
        for change in ({"scale": -np.ones(d)}, {"mean": np.full(d, np.nan)}, {"mean": np.zeros(d + 1)},
                       {"factor": np.zeros((d + 1, d))}, {"factor": np.zeros((1, d - 1))}):
            with self.assertRaises(nb.BlobError, msg=str(change)):
                nb.pack_prior(dict(good, **change), arch)
        raw = bytearray(nb.pack_prior(good, arch))
        for at, value in ((0, arch["z_l_size"] + 1), (8, 2), (12, 1)):
            bad = bytearray(raw)
            bad[at:at + 4] = int(value).to_bytes(4, "little")
            with self.assertRaises(nb.BlobError, msg=str(at)):
                nb.unpack_prior(bytes(bad), arch)
        with self.assertRaises(nb.BlobError):
            nb.unpack_prior(bytes(raw[:-4]), arch)


@unittest.skipUnless(CMU.is_dir(), "needs the CMU clips (../shared/data/mocap/cmu_mb)")
class Command(unittest.TestCase):
    def test_fits_the_shipped_model_on_a_few_clips(self):
        with tempfile.TemporaryDirectory() as tmp:
            data = os.path.join(tmp, "data")
            os.mkdir(data)
            for n in ("02_05", "02_07", "05_02"):  # 05_02 is left out by --validation
                os.symlink(CMU / (n + ".bvh"), os.path.join(data, n + ".bvh"))
            out = os.path.join(tmp, "prior.nemf")
            summary = os.path.join(tmp, "prior.json")
            self.assertEqual(npr.main([str(SHIPPED), "--data", data, "--validation", "05_02*", "--rank", "4",
                                       "--stride", "32", "-o", out, "--json", summary]), 0)
            base = nb.read_blob(SHIPPED.read_bytes())
            got = nb.read_blob(open(out, "rb").read())
            d = base["arch"]["z_l_size"] + base["arch"]["z_g_size"]
            self.assertEqual(got["prior"]["factor"].shape, (4, d))
            self.assertEqual(sorted(got["tensors"]), sorted(base["tensors"]))
            for t in base["tensors"]:
                np.testing.assert_array_equal(got["tensors"][t], base["tensors"][t])
            self.assertEqual(got["skeleton_map"], base["skeleton_map"])
            # the prior is the encoders' latents' (far narrower than N(0, I) for this model)
            import json
            s = json.load(open(summary))
            self.assertEqual(s["clips"], 2)
            self.assertLess(float(np.mean(covariance(got["prior"]).diagonal())), 0.5)
            with self.assertRaises(SystemExit):
                npr.main([str(SHIPPED), "--data", data, "--validation", "05_02*", "--max-bytes", "100", "-o", out])


if __name__ == "__main__":
    unittest.main()
