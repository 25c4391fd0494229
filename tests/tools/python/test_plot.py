"""nemf_tools.plot: onion skins and root paths of BVH files, with a `nemf renavigate` report's target path."""

import json
import subprocess
import tempfile
import unittest
from pathlib import Path

import tool_runner

CLIP = tool_runner.REPO.parent / "shared" / "data" / "mocap" / "cmu_mb" / "05_01.bvh"

try:
    import matplotlib  # noqa: F401
    HAVE_MPL = True
except ImportError:
    HAVE_MPL = False


@unittest.skipUnless(HAVE_MPL and CLIP.exists(), "needs python3-matplotlib and ../shared/data/mocap/cmu_mb/05_01.bvh")
class PlotTest(unittest.TestCase):
    def run_plot(self, *args):
        return subprocess.run(tool_runner.command("plot") + [str(a) for a in args], capture_output=True, text=True)

    def test_target_paths_from_reports(self):
        with tempfile.TemporaryDirectory() as tmp:
            report = Path(tmp) / "r.json"
            report.write_text(json.dumps({"path": {"points": [[0.1 * i, 0.0] for i in range(40)]}}))
            out = Path(tmp) / "p.png"
            r = self.run_plot(CLIP, CLIP, "-o", out, "--paths", "," + str(report), "--seconds", "1")
            self.assertEqual(r.returncode, 0, r.stderr)
            self.assertTrue(out.stat().st_size > 1000)
            self.assertEqual(out.read_bytes()[:8], b"\x89PNG\r\n\x1a\n")

    def test_bad_paths_are_refused(self):
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "p.png"
            r = self.run_plot(CLIP, "-o", out, "--paths", "a.json,b.json")  # two reports, one file
            self.assertEqual(r.returncode, 2)
            self.assertIn("--paths", r.stderr)
            bad = Path(tmp) / "bad.json"
            bad.write_text(json.dumps({"path": {"points": [[0, 0], [1]]}}))
            r = self.run_plot(CLIP, "-o", out, "--paths", bad)
            self.assertEqual(r.returncode, 1)
            self.assertIn("bad.json", r.stderr)
            r = self.run_plot(CLIP, "-o", out, "--paths", Path(tmp) / "missing.json")
            self.assertEqual(r.returncode, 1)
            self.assertFalse(out.exists())


if __name__ == "__main__":
    unittest.main()
