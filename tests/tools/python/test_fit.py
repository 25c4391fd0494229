"""nemf_tools.fit: a single-motion fit of a CMU clip is a single-motion blob with the clip's skeleton whose
decoded window approaches the clip; bad input exits 2 and writes nothing."""

import json
import subprocess
import tempfile
import unittest
from pathlib import Path

import tool_runner

from nemf_tools import blob as nb

CLIP = tool_runner.REPO.parent / "shared" / "data" / "mocap" / "cmu_mb" / "05_01.bvh"


@unittest.skipUnless(CLIP.exists(), "needs ../shared/data/mocap/cmu_mb/05_01.bvh")
class FitTest(unittest.TestCase):
    def run_fit(self, *args):
        return subprocess.run(tool_runner.command("fit") + [str(a) for a in args], capture_output=True, text=True)

    def test_a_short_fit_is_a_single_motion_blob_that_learns(self):
        with tempfile.TemporaryDirectory() as tmp:
            out, rep = Path(tmp) / "f.nemf", Path(tmp) / "r.json"
            reports = []
            for iters in (2, 150):
                r = self.run_fit(CLIP, "-o", out, "--frames", 32, "--start", 0.5, "--hidden", 32, "--iters", iters,
                                 "--report", rep)
                self.assertEqual(r.returncode, 0, r.stderr)
                reports.append(json.loads(rep.read_text()))
            info = nb.read_blob(out.read_bytes())
            a = info["arch"]
            self.assertEqual(a["model_kind"], nb.MODEL_SINGLE_MOTION)
            self.assertEqual((a["z_l_size"], a["z_g_size"], a["clip_length"], a["fps"]), (0, 0, 32, 30.0))
            self.assertEqual(a["local_out"], 6 * 21 + 10)
            self.assertEqual(len(info["skeleton"]["names"]), 21)
            self.assertEqual(info["skeleton"]["names"][0], "Hips")
            early, late = reports
            self.assertEqual((early["steps"], late["steps"], late["start_frame"]), (2, 150, 15))
            for k in ("mpe_cm", "mre_deg", "moe_deg", "mte_cm"):
                self.assertLess(late[k], early[k], k)
            self.assertLess(late["mpe_cm"], 0.5 * early["mpe_cm"])

    def test_bad_input_exits_2_and_writes_nothing(self):
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "f.nemf"
            r = self.run_fit(CLIP, "-o", out, "--frames", 200, "--iters", 1)  # 05_01 has 150 frames at 30 fps
            self.assertEqual(r.returncode, 2)
            self.assertIn("do not fit", r.stderr)
            bad = Path(tmp) / "bad.bvh"
            bad.write_text("HIERARCHY\nROOT x\n")
            r = self.run_fit(bad, "-o", out, "--iters", 1)
            self.assertEqual(r.returncode, 2)
            self.assertIn("bad.bvh", r.stderr)
            r = self.run_fit(CLIP, "-o", out, "--frames", 1)
            self.assertEqual(r.returncode, 2)
            r = self.run_fit(CLIP, "-o", out, "--start", -1)
            self.assertEqual(r.returncode, 2)
            self.assertFalse(out.exists())


if __name__ == "__main__":
    unittest.main()
