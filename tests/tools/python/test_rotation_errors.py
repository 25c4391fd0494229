"""nemf_tools.rotation_errors: swing-twist split of the local rotation errors of a reconstruction."""

import copy
import io
import os
import tempfile
import unittest
from contextlib import redirect_stderr

import numpy as np

import tool_runner

REPO = tool_runner.REPO

from nemf_tools import motion as nm
from nemf_tools import rotation_errors as re_

CLIP = REPO.parent / "shared" / "data" / "mocap" / "cmu_mb" / "05_01.bvh"


def rot(axis, deg):
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    t = np.radians(deg)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(t) * K + (1 - np.cos(t)) * K @ K


class SwingTwistTest(unittest.TestCase):
    def test_pure_twist_and_pure_swing(self):
        axis = np.array([0.3, -1.0, 0.2])
        perp = np.cross(axis, [1.0, 0.0, 0.0])
        total, twist, swing = re_.swing_twist_deg(np.stack([rot(axis, 30.0), rot(perp, 20.0), rot(axis, -50.0)]), axis)
        np.testing.assert_allclose(total, [30.0, 20.0, 50.0], atol=1e-9)
        np.testing.assert_allclose(twist, [30.0, 0.0, -50.0], atol=1e-9)
        np.testing.assert_allclose(swing, [0.0, 20.0, 0.0], atol=1e-9)

    def test_swing_after_twist_is_split_exactly(self):
        axis = np.array([0.0, 0.0, 2.0])
        E = rot([1.0, 0.5, 0.0], 25.0) @ rot(axis, 40.0)  # E = swing · twist, swing axis perpendicular to the bone
        total, twist, swing = re_.swing_twist_deg(E[None], axis)
        self.assertAlmostEqual(float(twist[0]), 40.0, places=9)
        self.assertAlmostEqual(float(swing[0]), 25.0, places=9)
        self.assertGreater(float(total[0]), 40.0)

    def test_zero_axis_is_refused(self):
        with self.assertRaises(ValueError):
            re_.swing_twist_deg(np.eye(3)[None], [0.0, 0.0, 0.0])


@unittest.skipUnless(CLIP.exists(), "needs ../shared/data/mocap")
class ClipTest(unittest.TestCase):
    def setUp(self):
        self.truth = nm.read_bvh(str(CLIP))
        self.recon = copy.deepcopy(self.truth)
        self.recon.motion = self.truth.motion[1:].copy()  # what reconstruct writes: no T-pose, same start

    def test_identical_motion_has_no_error(self):
        rows, frames = re_.rotation_errors(self.truth, self.recon)
        self.assertEqual(frames, self.truth.motion.shape[0] - 1)
        self.assertEqual(len(rows), len(nm.CMU_SUBSET) - 1)
        for name, r in rows.items():
            self.assertLess(r["mre_deg"], 1e-5, name)

    def test_a_spin_about_the_forearm_is_twist_of_the_forearm(self):
        # Rotating LeftForeArm's local rotation by 12 degrees about its own bone (the hand's offset) on every
        # frame: all of it is twist, with that sign as the bias; no other joint changes.
        p = nm.to_poses(self.truth)
        j = p.names.index("LeftForeArm")
        hand = p.names.index("LeftHand")
        spin = rot(p.offsets[hand], 12.0)
        rotated = p.rot[:, j] @ spin
        col = sum(len(c) for c in self.truth.channels[:j])
        chans = self.truth.channels[j]
        rot_chans = [c for c in chans if c >= 3]
        self.assertEqual(len(rot_chans), 3)
        first = col + [i for i, c in enumerate(chans) if c >= 3][0]
        axes = [c - 3 for c in rot_chans]
        motion = self.truth.motion.copy()
        for t in range(1, motion.shape[0]):
            motion[t, first:first + 3] = euler_from_matrix(rotated[t], axes, motion[t, first:first + 3])
        self.recon.motion = motion[1:]
        rows, _ = re_.rotation_errors(self.truth, self.recon)
        r = rows["LeftForeArm"]
        self.assertAlmostEqual(r["mre_deg"], 12.0, places=3)
        self.assertAlmostEqual(r["twist_deg"], 12.0, places=3)
        self.assertAlmostEqual(r["twist_bias_deg"], 12.0, places=3)
        self.assertLess(r["swing_deg"], 1e-3)
        for name, other in rows.items():
            if name != "LeftForeArm":
                self.assertLess(other["mre_deg"], 1e-4, name)

    def test_malformed_file_is_exit_code_2(self):
        with tempfile.TemporaryDirectory() as d:
            bad = os.path.join(d, "bad.bvh")
            with open(bad, "w", encoding="utf-8") as f:
                f.write("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n")
            err = io.StringIO()
            with redirect_stderr(err):
                self.assertEqual(re_.main([str(CLIP), bad]), 2)
            self.assertIn("rotation_errors:", err.getvalue())


def euler_from_matrix(R, axes, start):
    """Angles (degrees) a1 a2 a3 with R = R_axes[0](a1) R_axes[1](a2) R_axes[2](a3), found by a small
    Gauss-Newton fit from `start` (the clip's own angles, 12 degrees away)."""
    a = np.array(start, dtype=np.float64)
    for _ in range(50):
        M = nm.axis_rotation(axes[0], a[0]) @ nm.axis_rotation(axes[1], a[1]) @ nm.axis_rotation(axes[2], a[2])
        r = (M - R).reshape(9)
        if np.abs(r).max() < 1e-13:
            break
        J = np.zeros((9, 3))
        for k in range(3):
            d = a.copy()
            d[k] += 1e-6
            Md = nm.axis_rotation(axes[0], d[0]) @ nm.axis_rotation(axes[1], d[1]) @ nm.axis_rotation(axes[2], d[2])
            J[:, k] = (Md - M).reshape(9) / 1e-6
        a -= np.linalg.lstsq(J, r, rcond=None)[0]
    return a


if __name__ == "__main__":
    unittest.main()
