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
