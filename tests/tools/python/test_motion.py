"""Tests of nemf_tools.motion (BVH, motion preparation, features) and its cross-check against
the C++ twin tools/motion/motion_prep.hpp.

    PYTHONPATH=tools/python /usr/bin/python3 -m unittest discover -s tests/tools/python -v      # CrossCheck skips without C++ output
CTest's motion_features_crosscheck runs CrossCheck with NEMF_CPP_FEATURES (the file written by
motion_features_dump) and NEMF_CPP_FEATURES_CLIP (the clip it was made from).
"""

import math
import os
import subprocess
import tempfile
import unittest
from pathlib import Path

import tool_runner

REPO = tool_runner.REPO

import numpy as np

from nemf_tools import motion as nm

SHARED = Path(os.environ.get("NEMF_SHARED_DIR", str(REPO.parent / "shared")))
MOCAP = SHARED / "data" / "mocap"

TINY = (
    "HIERARCHY\nROOT Hips\n{\n\tOFFSET 0 0 0\n"
    "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\n"
    "\tJOINT Chest\n\t{\n\t\tOFFSET 0 5.5 -0.25\n\t\tCHANNELS 3 Xrotation Zrotation Yrotation\n"
    "\t\tEnd Site\n\t\t{\n\t\t\tOFFSET 0 2 0\n\t\t}\n\t}\n"
    "\tJOINT Leg\n\t{\n\t\tOFFSET 1 -3 0\n\t\tCHANNELS 4 Yrotation Xposition Xrotation Zposition\n"
    "\t\tEnd Site\n\t\t{\n\t\t\tOFFSET 0 -4 .5\n\t\t}\n\t}\n}\n"
    "MOTION\nFrames: 2\nFrame Time: .0083333\n"
    "1 2 3 10 20 30 -1 -2 -3 4 5 6 7\n"
    "1.5 2.5 3.5 11 21 31 -1.5 -2.5 -3.5 4.5 5.5 6.5 7.5e-3\n")


def need_mocap(test):
    return unittest.skipUnless((MOCAP / "cmu_mb").is_dir(), "no %s (set NEMF_SHARED_DIR)" % MOCAP)(test)


def rz(deg):
    a = math.radians(deg)
    return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])


def rx(deg):
    a = math.radians(deg)
    return np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])


def ry(deg):
    a = math.radians(deg)
    return np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])


class BVH(unittest.TestCase):
    def check_tiny(self, c):
        self.assertEqual(c.names, ["Hips", "Chest", "Leg"])
        self.assertEqual(c.parents, [-1, 0, 0])
        self.assertEqual(c.offsets[1], [0, 5.5, -0.25])
        self.assertEqual(c.end_sites[2], [0, -4, 0.5])
        self.assertIsNone(c.end_sites[0])
        self.assertEqual(c.channels[2], [4, 0, 3, 2])
        self.assertEqual(c.motion.shape, (2, 13))
        self.assertEqual(c.motion[1, 12], 7.5e-3)
        self.assertEqual(c.frame_time, 0.0083333)

    def test_line_endings_and_tabs(self):
        mixed = "".join(("\r\n" if i % 2 else "\n") + l for i, l in enumerate(TINY.split("\n")))[1:]
        for text in (TINY, TINY.replace("\n", "\r\n"), TINY.replace("\n", "\r"), mixed,
                     TINY.replace("\t", " \t "), TINY.replace("Frames: 2", "Frames:\t2"), TINY + "\n\n"):
            self.check_tiny(nm.parse_bvh(text))

    def test_errors_name_the_line(self):
        cases = [(TINY.replace("Wrotation", "x").replace("CHANNELS 3 Xrotation", "CHANNELS 3 Wrotation"), 9),
                 (TINY.replace("Frames: 2", "Frames: 3"), 30), (TINY.replace("Frames: 2", "Frames: 1"), 29),
                 (TINY.replace(" 7\n", "\n"), 28), (TINY.replace(" 7\n", " nan\n"), 28), ("", 1)]
        for text, line in cases:
            with self.assertRaises(nm.BVHError) as cm:
                nm.parse_bvh(text)
            self.assertTrue(str(cm.exception).startswith("line %d:" % line), str(cm.exception))

    def test_round_trip(self):
        a = nm.parse_bvh(TINY)
        for precision in (9, 17):
            b = nm.parse_bvh(nm.write_bvh(a, precision))
            self.assertEqual((a.names, a.parents, a.channels), (b.names, b.parents, b.channels))
            np.testing.assert_allclose(b.motion, a.motion, rtol=10.0 ** (1 - precision), atol=0)
            np.testing.assert_allclose(b.offsets, a.offsets, rtol=10.0 ** (1 - precision), atol=0)

    @need_mocap
    def test_alt_skeletons_and_some_cmu_clips(self):
        a = nm.read_bvh(str(MOCAP / "alt_skeletons" / "131_03.bvh"))
        self.assertEqual((len(a.names), a.num_channels, a.motion.shape[0]), (31, 96, 1102))
        d = nm.read_bvh(str(MOCAP / "alt_skeletons" / "13_11.bvh"))
        self.assertEqual((len(d.names), d.num_channels, d.motion.shape[0]), (43, 132, 416))
        self.assertEqual(d.channels[1], [5, 3, 4])  # Z X Y
        for name in ("02_01", "09_01"):
            c = nm.read_bvh(str(MOCAP / "cmu_mb" / (name + ".bvh")))
            self.assertEqual((len(c.names), c.num_channels), (31, 96))
            b = nm.parse_bvh(nm.write_bvh(c, 17))
            np.testing.assert_array_equal(b.motion, c.motion)


class Prep(unittest.TestCase):
    def test_euler_order_and_resampling(self):
        c = nm.parse_bvh(TINY)
        p = nm.to_poses(c)
        self.assertEqual(p.fps, 120.0)
        np.testing.assert_allclose(p.rot[0, 0], rz(10) @ ry(20) @ rx(30), atol=1e-15)
        np.testing.assert_allclose(p.rot[0, 1], rx(-1) @ rz(-2) @ ry(-3), atol=1e-15)
        np.testing.assert_allclose(p.rot[0, 2], ry(4) @ rx(6), atol=1e-15)
        self.assertEqual(list(p.trans[0, 2]), [5, -3, 7])  # Xposition, OFFSET y, Zposition
        # Slerp midpoint and shortest arc.
        rot = np.stack([np.stack([np.eye(3), rz(0)]), np.stack([np.eye(3), rz(350)])])
        q = nm.Poses(["a", "b"], [-1, 0], [[0, 0, 0], [1, 0, 0]], 60.0, rot, np.zeros((2, 2, 3)))
        r = nm.resample(q, 120.0)
        self.assertEqual(r.frames, 3)
        np.testing.assert_allclose(r.rot[1, 1], rz(-5), atol=1e-14)
        np.testing.assert_array_equal(r.rot[2, 1], rot[1, 1])

    @need_mocap
    def test_subset_fk_reproduces_world_positions_and_refuses_animated_folds(self):
        c = nm.read_bvh(str(MOCAP / "cmu_mb" / "02_01.bvh"))
        full = nm.drop_frames(nm.to_poses(c), 1)
        sub = nm.select_joints(full, nm.CMU_SUBSET)
        self.assertEqual(len(sub.names), 21)
        wf, ws = nm.world_positions(full), nm.world_positions(sub)
        idx = [full.names.index(n) for n in sub.names]
        self.assertLess(np.abs(wf[:, idx] - ws).max(), 1e-9)
        for animated in ("LowerBack", "Neck"):
            with self.assertRaisesRegex(ValueError, "keep '%s'" % animated):
                nm.select_joints(full, [n for n in nm.CMU_SUBSET if n != animated])

    @need_mocap
    def test_features_invariants_and_stats(self):
        c = nm.read_bvh(str(MOCAP / "cmu_mb" / "02_01.bvh"))
        p, f = nm.prepare_cmu(c)
        self.assertEqual(f["pos"].shape, (86, 21, 3))
        self.assertEqual(f["contacts"].shape, (86, 8))
        self.assertTrue((f["pos"][:, 0] == 0).all())
        self.assertTrue((f["global_xform"][:, 0] == np.array([1, 0, 0, 0, 1, 0])).all())
        np.testing.assert_array_equal(f["height"][:, 0], f["trans"][:, 1])
        feet = f["contacts"][:, :4].mean()
        self.assertGreater(feet, 0.05)
        self.assertLess(feet, 0.8)
        mean, std = nm.normalisation_stats([f])
        self.assertEqual(std["pos"][0].tolist(), [1.0, 1.0, 1.0])
        np.testing.assert_array_equal(mean["global_xform"][0], [1, 0, 0, 0, 1, 0])

    @need_mocap
    def test_mirror_and_time_warp_augmentation(self):
        c = nm.read_bvh(str(MOCAP / "cmu_mb" / "02_01.bvh"))
        p, f = nm.prepare_cmu(c)
        m = nm.mirror_poses(p)
        # World positions of the mirror image: joint j sits at the mirror of its partner, exactly.
        partner = list(range(21))
        for a, b in nm.CMU_MIRROR_PAIRS:
            i, j = p.names.index(a), p.names.index(b)
            partner[i], partner[j] = j, i
        wp, wm = nm.world_positions(p), nm.world_positions(m)
        np.testing.assert_allclose(wm, wp[:, partner] * [-1, 1, 1], atol=1e-12)
        # Twice is the identity; the features of the mirrored clip are those of its poses.
        mm = nm.mirror_poses(m)
        np.testing.assert_allclose(mm.rot, p.rot, atol=1e-15)
        np.testing.assert_allclose(mm.trans, p.trans, atol=1e-15)
        _, fm = nm.prepare_cmu(c, mirror=True)
        np.testing.assert_allclose(fm["pos"], nm.compute_features(m)["pos"], atol=1e-12)
        self.assertEqual(fm["contacts"].sum(), nm.compute_features(m)["contacts"].sum())
        # On a left-right symmetric skeleton the features are exactly mirrored: root-frame positions are
        # the partners' with x negated and the contacts swap sides.
        off = p.offsets.copy()
        for j in range(21):
            off[j] = off[j] * [0, 1, 1] if partner[j] == j else off[j]
        for a, b in nm.CMU_MIRROR_PAIRS:
            off[p.names.index(b)] = off[p.names.index(a)] * [-1, 1, 1]
        sym = nm.Poses(p.names, p.parents, off, p.fps, p.rot, p.trans)
        fs, fsm = nm.compute_features(sym), nm.compute_features(nm.mirror_poses(sym))
        np.testing.assert_allclose(fsm["pos"], fs["pos"][:, partner] * [-1, 1, 1], atol=1e-12)
        np.testing.assert_array_equal(fsm["contacts"], fs["contacts"][:, [1, 0, 3, 2, 5, 4, 7, 6]])
        bad = [("LeftUpLeg", "RightArm")]
        with self.assertRaisesRegex(ValueError, "hierarchy"):
            nm.mirror_poses(p, bad)
        # Time warp: 1.25x faster has 1/1.25 of the frames at 30 fps and 1.25x the joint speeds.
        pw, fw = nm.prepare_cmu(c, speed=1.25)
        self.assertEqual(pw.fps, 30.0)
        self.assertLessEqual(abs(fw["pos"].shape[0] - f["pos"].shape[0] / 1.25), 1)
        ratio = np.abs(fw["root_vel"]).mean() / np.abs(f["root_vel"]).mean()
        self.assertAlmostEqual(ratio, 1.25, delta=0.05)
        with self.assertRaises(ValueError):
            nm.prepare_cmu(c, speed=0.0)

    def test_untwist_half_turns(self):
        # A chain root -> a -> b -> c (c a leaf): a carries a bend plus, on frames 5..14, a half turn about its
        # bone (the offset of b); b's local rotation is ordinary. The clean-up removes exactly that half turn,
        # keeps every position and leaves clean frames alone.
        names, parents = ["root", "a", "b", "c"], [-1, 0, 1, 2]
        offsets = np.array([[0, 0, 0], [0, -1, 0], [0, -1, 0.2], [0, -1, 0]], dtype=np.float64)
        F = 20
        axis = offsets[2] / np.linalg.norm(offsets[2])
        T = 2.0 * np.outer(axis, axis) - np.eye(3)
        rot = np.tile(np.eye(3), (F, 4, 1, 1))
        for f in range(F):
            rot[f, 1] = rx(20 + f) @ (T if 5 <= f < 15 else np.eye(3))
            rot[f, 2] = rz(10 + f)
            rot[f, 3] = rx(5)
        trans = np.zeros((F, 4, 3))
        p = nm.Poses(names, parents, offsets, 30.0, rot, trans)
        q, changed = nm.untwist_half_turns(p, joints=["a"])
        self.assertEqual(changed, {"a": 10})
        for f in range(F):
            np.testing.assert_allclose(q.rot[f, 1], rx(20 + f), atol=1e-12)
        # b has a child, so it keeps its world rotation: its local rotation takes T in front.
        np.testing.assert_allclose(q.rot[5:15, 2], T @ rot[5:15, 2], atol=1e-12)
        np.testing.assert_allclose(q.rot[:5], rot[:5], atol=0)
        np.testing.assert_allclose(nm.world_positions(q), nm.world_positions(p), atol=1e-12)
        # A leaf child turns with its parent (the toe under a turned foot); a clean clip is not changed.
        leaf = nm.Poses(names[:3], parents[:3], offsets[:3], 30.0, rot[:, :3].copy(), trans[:, :3])
        lq, lc = nm.untwist_half_turns(leaf, joints=["a"])
        self.assertEqual(lc, {"a": 10})
        np.testing.assert_allclose(lq.rot[:, 2], rot[:, 2], atol=0)
        np.testing.assert_allclose(nm.world_positions(lq), nm.world_positions(leaf), atol=1e-12)
        clean = nm.Poses(names, parents, offsets, 30.0, q.rot, trans)
        self.assertEqual(nm.untwist_half_turns(clean, joints=["a"])[1], {})

    @need_mocap
    def test_untwist_on_captured_clips(self):
        # 05_05's feet are turned about 180 deg about the ankle-to-toe axis on most frames (models/README.md);
        # 05_01 has no such frames. Positions stay exactly; the turned feet come back to ordinary angles.
        c = nm.read_bvh(str(MOCAP / "cmu_mb" / "05_05.bvh"))
        p, _ = nm.prepare_cmu(c)
        q, changed = nm.untwist_half_turns(p)
        self.assertGreater(changed.get("RightFoot", 0), 100)
        np.testing.assert_allclose(nm.world_positions(q), nm.world_positions(p), atol=1e-9)
        j = p.names.index("RightFoot")
        before = np.median(nm._geodesic_deg(np.eye(3), p.rot[:, j]))
        after = np.median(nm._geodesic_deg(np.eye(3), q.rot[:, j]))
        self.assertGreater(before, 150.0)
        self.assertLess(after, 60.0)
        _, fq = nm.prepare_cmu(c, untwist=True)
        np.testing.assert_allclose(fq["pos"], nm.compute_features(q)["pos"], atol=1e-12)
        p1, _ = nm.prepare_cmu(nm.read_bvh(str(MOCAP / "cmu_mb" / "05_01.bvh")))
        self.assertEqual(nm.untwist_half_turns(p1)[1], {})

    @need_mocap
    def test_cli_features(self):
        with tempfile.TemporaryDirectory() as d:
            out = os.path.join(d, "f.npz")
            subprocess.run([*tool_runner.command("motion"), "features",
                            str(MOCAP / "cmu_mb" / "09_01.bvh"), "-o", out], check=True, capture_output=True)
            z = np.load(out)
            self.assertEqual(z["pos"].shape[1:], (21, 3))
            bad = os.path.join(d, "bad.bvh")
            with open(bad, "w") as fh:
                fh.write(TINY.replace("Frames: 2", "Frames: 3"))
            r = subprocess.run([*tool_runner.command("motion"), "features", bad, "-o", out],
                               capture_output=True, text=True)
            self.assertEqual(r.returncode, 1)
            self.assertIn("line 30:", r.stderr)


class SkeletonMaps(unittest.TestCase):
    """nemf_tools.skeleton_map and prepare() with the committed maps; the --first-frame auto rule on every clip."""

    def test_committed_maps_load_and_name_their_joints(self):
        from nemf_tools import skeleton_map as sm
        cmu, bandai = sm.load("cmu"), sm.load("bandai")
        self.assertEqual(cmu.model, nm.CMU_SUBSET)
        self.assertEqual(cmu.contacts, nm.CMU_CONTACT_JOINTS)
        self.assertEqual(cmu.mirror_pairs, nm.CMU_MIRROR_PAIRS)
        self.assertAlmostEqual(cmu.unit, nm.CMU_UNIT_TO_METRES, places=15)
        self.assertEqual(len(bandai.model), 21)
        self.assertFalse(bandai.has_mirror)
        self.assertEqual(bandai.unit, 0.01)

    def test_bad_maps_name_the_fault(self):
        from nemf_tools import skeleton_map as sm
        good = sm.load("cmu").raw
        cases = [({"unit_to_metres": -1}, "unit_to_metres"), ({"up": "w"}, "up must"),
                 ({"contacts": ["Hips"]}, "8 model joints"), ({"feet": [["Hips"]]}, "feet must"),
                 ({"contacts": ["Nope"] * 8}, "'Nope', which is not a model joint"),
                 ({"joints": [["Hips", "Hips"], ["Hips", "Spine"]]}, "named twice"),
                 ({"mirror": {"axis": 0, "pairs": [["LeftLeg", "Nope"]]}}, "'Nope'")]
        for change, text in cases:
            with self.assertRaises(sm.MapError) as e:
                sm.SkeletonMap(dict(good, **change))
            self.assertIn(text, str(e.exception))
        with self.assertRaises(sm.MapError):
            sm.SkeletonMap({k: v for k, v in good.items() if k != "feet"})

    @need_mocap
    def test_first_frame_auto_drops_every_cmu_tpose_and_no_bandai_frame(self):
        for folder, expected in (("cmu_mb", True), ("bandai/dataset-1", False), ("bandai/dataset-2", False)):
            files = sorted((MOCAP / folder).glob("*.bvh"))
            if not files:
                self.skipTest("no %s" % (MOCAP / folder))
            flags = [nm.first_frame_is_rest(nm.read_bvh(str(f))) for f in files]
            self.assertEqual(sum(flags), len(files) if expected else 0, folder)
        c = nm.read_bvh(str(MOCAP / "cmu_mb" / "05_01.bvh"))
        c.motion = c.motion[1:]
        self.assertFalse(nm.first_frame_is_rest(c))
        p_auto, _ = nm.prepare(c, "cmu")
        p_motion, _ = nm.prepare(c, "cmu", first_frame="motion")
        np.testing.assert_array_equal(p_auto.rot, p_motion.rot)

    @need_mocap
    def test_bandai_clip_prepares_on_its_map(self):
        clip = MOCAP / "bandai" / "dataset-1" / "dataset-1_walk_normal_001.bvh"
        if not clip.exists():
            self.skipTest("no %s" % clip)
        c = nm.read_bvh(str(clip))
        p, f = nm.prepare(c, "bandai")
        self.assertEqual(p.names[0], "Hips")
        self.assertEqual(len(p.names), 21)
        self.assertEqual(p.frames, c.motion.shape[0])  # 30 fps, nothing dropped
        # joint_Root is static at the origin: the root translation is the Hips position channels, in metres
        np.testing.assert_allclose(f["trans"][0], c.motion[0, 6:9] * 0.01, atol=1e-12)
        # FK of the subset reproduces the full skeleton's world positions of the kept joints
        full = nm.world_positions(nm.to_poses(c)) * 0.01
        sub = nm.world_positions(p)
        idx = [c.names.index(n) for n in p.names]
        np.testing.assert_allclose(sub, full[:, idx], atol=1e-9)
        with self.assertRaises(ValueError):
            nm.prepare(c, "bandai", mirror=True)
        with self.assertRaises(ValueError):
            nm.prepare(c, "cmu")


class CrossCheck(unittest.TestCase):
    """C++ features (motion_features_dump) against the Python ones on the same clip: <= 1e-5."""

    def test_cpp_and_python_features_match(self):
        path = os.environ.get("NEMF_CPP_FEATURES")
        clip = os.environ.get("NEMF_CPP_FEATURES_CLIP")
        if not path or not clip:
            self.skipTest("run by CTest's motion_features_crosscheck (NEMF_CPP_FEATURES unset)")
        fps = float(os.environ.get("NEMF_CPP_FEATURES_FPS", "30"))
        mirror = os.environ.get("NEMF_CPP_FEATURES_MIRROR", "0") == "1"
        smap = os.environ.get("NEMF_CPP_FEATURES_MAP", "") or "cmu"
        cpp = nm.read_features_text(path)
        p, feats = nm.prepare(nm.read_bvh(clip), smap, fps, mirror=mirror)
        diffs = nm.compare(feats, nm.normalisation_stats([feats]), cpp)
        diffs["floor_height"] = abs(feats["floor_height"] - float(cpp["floor_height"][0]))
        for k, v in diffs.items():
            print("  %-22s max abs diff %.3g" % (k, v))
        worst = max(diffs.values())
        print("  C++ vs Python at %g fps%s, %d frames x %d joints: max abs difference %.3g"
              % (fps, " (mirror image)" if mirror else "", feats["pos"].shape[0], len(p.names), worst))
        for k in nm.FEATURE_KEYS:
            self.assertEqual(cpp[k].shape, feats[k].shape, k)
        self.assertLessEqual(worst, 1e-5)
        np.testing.assert_array_equal(cpp["contacts"], feats["contacts"])


if __name__ == "__main__":
    unittest.main()
