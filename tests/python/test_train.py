"""Smoke test of tools/nemf_train.py on real CMU clips: it trains a few iterations, writes every output,
converts a valid blob, and is deterministic under a seed."""
import csv
import json
import os
import subprocess
import tempfile
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
TOOLS = os.path.join(HERE, "..", "..", "tools")
DATA = os.path.join(HERE, "..", "..", "..", "shared", "data", "mocap", "cmu_mb")


class TrainingInputsTest(unittest.TestCase):
    """The encoder inputs and the window store of the training tool (no data needed)."""

    def setUp(self):
        import sys
        sys.path.insert(0, TOOLS)
        import numpy as np
        import nemf_train
        self.np, self.nt = np, nemf_train

    def test_heading_velocity_removes_the_yaw(self):
        # The cases of tests/test_reconstruct.cpp (C++ window_features with 9 global channels).
        np = self.np
        a, b, c = 0.7, -0.2, 1.3
        for yaw in (0.0, 0.5, -1.2, 2.9, -3.1):
            for pitch in (0.0, 0.3, -1.0):
                cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
                R = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]]) @ np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])
                v = np.array([[cy * a + sy * c, b, -sy * a + cy * c]])
                h = self.nt.heading_velocity(R[:2].reshape(1, 6), v)
                np.testing.assert_allclose(h[0], [a, b, c], atol=1e-12)
        # Forward axis vertical: yaw 0.
        h = self.nt.heading_velocity(np.array([[1.0, 0, 0, 0, 0, -1]]), np.array([[a, b, c]]))
        np.testing.assert_allclose(h[0], [a, b, c], atol=1e-12)
        f = {"root_orient": np.tile([1.0, 0, 0, 0, 1, 0], (3, 1)), "root_vel": np.ones((3, 3))}
        self.assertEqual(self.nt.global_input(f, "orient").shape, (3, 6))
        self.assertEqual(self.nt.global_input(f, "orient_vel").shape, (3, 9))

    def test_short_clips_are_padded_with_a_mask(self):
        np = self.np
        W, J = self.nt.WINDOW, 2

        def clip(T):
            rotmat = np.tile(np.eye(3), (T, J, 1, 1))
            return None, {"pos": np.random.rand(T, J, 3), "velocity": np.zeros((T, J, 3)),
                          "global_xform": np.tile([1.0, 0, 0, 0, 1, 0], (T, J, 1)), "angular": np.zeros((T, J, 3)),
                          "root_orient": np.tile([1.0, 0, 0, 0, 1, 0], (T, 1)), "root_vel": np.random.rand(T, 3),
                          "height": np.random.rand(T, J), "contacts": np.zeros((T, 8)), "rotmat": rotmat}
        clips = {"short": clip(40), "long": clip(W + 16)}
        ws = self.nt.WindowSet(clips, ["short", "long"], 8, "orient_vel", pad=True)
        self.assertEqual(len(ws), 1 + 3)
        b = ws.batch(self.nt.torch.arange(4))
        self.assertEqual(tuple(b["x_g"].shape), (4, W, 9))
        self.assertEqual(float(b["mask"][0].sum()), 40.0)
        self.assertEqual(float(b["mask"][1:].sum()), 3.0 * W)
        # Padded frames repeat the last real frame (as the C++ reconstruction clamps).
        np.testing.assert_array_equal(b["pos"][0, 40:].numpy(), np.broadcast_to(b["pos"][0, 39].numpy(), (W - 40, J, 3)))
        np.testing.assert_allclose(b["pos"][1].numpy(), clips["long"][1]["pos"][:W], atol=1e-6)
        np.testing.assert_allclose(b["pos"][3].numpy(), clips["long"][1]["pos"][16:], atol=1e-6)
        skip = self.nt.WindowSet(clips, ["short", "long"], 8, "orient", pad=False)
        self.assertEqual(skip.skipped, ["short"])
        self.assertEqual(len(skip), 3)
        # The masked mean ignores what the mask removes.
        x = self.nt.torch.ones(2, W, 3)
        x[0, 40:] = 100.0
        self.assertAlmostEqual(float(self.nt.masked_mean(x, b["mask"][:2])), 1.0, places=6)


@unittest.skipUnless(os.path.isdir(DATA), "needs ../shared/data/mocap/cmu_mb beside the repository")
class TrainSmokeTest(unittest.TestCase):
    def run_smoke(self, out, seed):
        r = subprocess.run(["/usr/bin/python3", os.path.join(TOOLS, "nemf_train.py"), "--smoke", "--out", out,
                            "--seed", str(seed), "--data", DATA], capture_output=True, text=True)
        self.assertEqual(r.returncode, 0, r.stderr[-2000:])
        with open(os.path.join(out, "loss_log.csv")) as f:
            rows = list(csv.reader(f))
        return rows

    def test_smoke_outputs_and_determinism(self):
        with tempfile.TemporaryDirectory() as d:
            a = self.run_smoke(os.path.join(d, "a"), 5)
            b = self.run_smoke(os.path.join(d, "b"), 5)
            c = self.run_smoke(os.path.join(d, "c"), 6)
            strip = lambda rows: [r[:1] + r[2:] for r in rows]  # noqa: E731  (column 1 is wall time)
            self.assertEqual(strip(a), strip(b))
            self.assertNotEqual(strip(a), strip(c))
            for name in ("nemf.pth", "local_encoder.pth", "global_encoder.pth", "stats.npz", "skeleton.json",
                         "model.nemf", "train_report.json"):
                self.assertTrue(os.path.exists(os.path.join(d, "a", name)), name)
            report = json.load(open(os.path.join(d, "a", "train_report.json")))
            self.assertEqual(report["iterations"], 4)
            self.assertTrue(set(report["validation_clips"]).isdisjoint(report["train_clips"]))
            import sys
            sys.path.insert(0, TOOLS)
            import nemf_blob as nb
            blob = nb.read_blob(open(os.path.join(d, "a", "model.nemf"), "rb").read())
            self.assertEqual(set(blob["encoders"]), {"LENC", "GENC"})
            self.assertEqual(blob["arch"]["global_out"], 18)
            self.assertEqual(blob["arch"]["joint_copies"], [])


if __name__ == "__main__":
    unittest.main()
