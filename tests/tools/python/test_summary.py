"""nemf_tools.summary: the demo's table of nemf reconstruct reports (means of the clips)."""

import json
import os
import subprocess
import tempfile
import unittest

import tool_runner

from nemf_tools import summary as rs


def write_report(folder, clip, mpe, mre, moe, skating=0.5):
    path = os.path.join(folder, clip + ".json")
    with open(path, "w", encoding="utf-8") as f:
        json.dump({"input": f"/data/{clip}.bvh", "errors": {"mpe_cm": mpe, "mre_deg": mre, "moe_deg": moe},
                   "foot_skating": {"reconstruction_cm": skating, "input_cm": 0.4}}, f)
    return path


class SummaryTest(unittest.TestCase):
    def test_mean_is_over_clips(self):
        with tempfile.TemporaryDirectory() as d:
            paths = [write_report(d, "a", 4.0, 10.0, 5.0, 0.2), write_report(d, "b", 6.5, 13.0, 7.0, 0.6)]
            rows, mean = rs.summarise(paths)
            self.assertEqual([c for c, _ in rows], ["a", "b"])
            self.assertAlmostEqual(mean["mpe_cm"], 5.25)
            self.assertAlmostEqual(mean["mre_deg"], 11.5)
            self.assertAlmostEqual(mean["moe_deg"], 6.0)
            self.assertAlmostEqual(mean["foot_skating_cm"], 0.4)
            table = rs.format_table(rows, mean, "x")
            self.assertIn("| mean of 2 clips | 5.250 | 11.500 | 6.000 | 0.400 |", table)

    def test_report_without_errors_is_refused_with_its_name(self):
        with tempfile.TemporaryDirectory() as d:
            bad = os.path.join(d, "sample.json")
            with open(bad, "w", encoding="utf-8") as f:
                json.dump({"decode": {}}, f)
            with self.assertRaisesRegex(ValueError, "sample.json: no 'errors' block"):
                rs.summarise([bad])
            broken = os.path.join(d, "broken.json")
            with open(broken, "w", encoding="utf-8") as f:
                f.write("{not json")
            r = subprocess.run([*tool_runner.command("summary"), broken],
                               capture_output=True, text=True)
            self.assertEqual(r.returncode, 2)
            self.assertIn("broken.json: cannot read a JSON report", r.stderr)
            as_text = write_report(d, "c", "4.0", 10.0, 5.0)  # a number written as a string
            with self.assertRaisesRegex(ValueError, "errors.mpe_cm is missing or not a number"):
                rs.summarise([as_text])


if __name__ == "__main__":
    unittest.main()
