"""Smoke test of nemf_tools.train on real CMU clips: it trains a few iterations, writes every output,
converts a valid blob, and is deterministic under a seed."""
import csv
import json
import os
import subprocess
import tempfile
import unittest

import tool_runner

REPO = str(tool_runner.REPO)
DATA = os.path.join(REPO, "..", "shared", "data", "mocap", "cmu_mb")


class TrainingInputsTest(unittest.TestCase):
    """The encoder inputs and the window store of the training tool (no data needed)."""

    def setUp(self):
        import numpy as np
        from nemf_tools import train as nemf_train
        self.np, self.nt = np, nemf_train

    def test_folded_decoder_forward_matches_the_reference(self):
        import torch
        from nemf_tools import reference as ref
        torch.manual_seed(3)
        dec = ref.NeuralMotionField(64, 48, 16, 7, 6 * 5, 18)
        # non-zero LayerNorm affine parameters, so that every parameter takes part
        for m in dec.mlp:
            m.norm_layer.weight.data.uniform_(0.5, 1.5)
            m.norm_layer.bias.data.uniform_(-0.2, 0.2)
        B, T = 3, 40
        t = (torch.arange(T, dtype=torch.float32) / T * 2 - 1).reshape(1, T, 1).expand(B, -1, -1)
        z_l, z_g = torch.randn(B, 48), torch.randn(B, 16)
        want_l, want_g = dec(t, z_l, z_g)
        got_l, got_g = self.nt.decoder_forward_folded(dec, t, z_l, z_g)
        self.assertLess(float((got_l - want_l).abs().max()), 1e-5)
        self.assertLess(float((got_g - want_g).abs().max()), 1e-5)
        # the gradients agree too (what training uses)
        g_ref = torch.autograd.grad((want_l.square().sum() + want_g.sum()), list(dec.parameters()))
        got_l, got_g = self.nt.decoder_forward_folded(dec, t, z_l, z_g)
        g_fold = torch.autograd.grad((got_l.square().sum() + got_g.sum()), list(dec.parameters()))
        for a, b in zip(g_ref, g_fold):
            self.assertLess(float((a - b).abs().max()), 1e-4 * (1 + float(a.abs().max())))
        # bfloat16 products: close to float32 (8-bit mantissas, float32 accumulation), not equal
        bl, bg = self.nt.decoder_forward_folded(dec, t, z_l, z_g, torch.bfloat16)
        self.assertEqual(bl.dtype, torch.float32)
        err = float((bl - want_l).abs().max()) / float(want_l.abs().max())
        self.assertGreater(err, 0.0)
        self.assertLess(err, 0.05)

    def test_heading_velocity_removes_the_yaw(self):
        # The cases of tests/tools/test_reconstruct.cpp (C++ window_features with 9 global channels).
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

    def test_quaternions_match_nemf_motion(self):
        # The torch rotation helpers (torch_rotations) against nemf_motion's numpy ones (which motion_prep.hpp mirrors).
        np, nt = self.np, self.nt
        from nemf_tools import motion as nm
        from nemf_tools import torch_rotations as trot
        rng = np.random.default_rng(3)
        q = rng.normal(size=(64, 4))
        q /= np.linalg.norm(q, axis=-1, keepdims=True)
        m = nm.quat_to_mat(q)
        # Branch edge cases: identity, half turns about each axis, a near-half turn.
        m = np.concatenate([m, np.eye(3)[None], np.diag([1.0, -1, -1])[None], np.diag([-1.0, 1, -1])[None],
                            np.diag([-1.0, -1, 1])[None], nm.quat_to_mat(np.array([[1e-4, 0.6, 0.8, 0.0]]) /
                                                                        np.linalg.norm([1e-4, 0.6, 0.8, 0.0]))])
        qt = trot.mat_to_quat(nt.torch.tensor(m)).numpy()
        np.testing.assert_allclose(qt, nm.mat_to_quat(m), atol=1e-9)
        np.testing.assert_allclose(nt.quat_to_mat(nt.torch.tensor(qt)).numpy(), m, atol=1e-9)
        a, b = qt[:-1], qt[1:]
        for u in (0.0, 0.3, 1.0):
            uu = np.full(a.shape[:-1], u)
            got = trot.quat_slerp(nt.torch.tensor(a), nt.torch.tensor(b), nt.torch.tensor(uu)).numpy()
            want = nm.slerp(a, b, uu[..., None])
            np.testing.assert_allclose(np.abs((got * want).sum(-1)), 1.0, atol=1e-9)  # same rotation

    def test_random_masks(self):
        gen = self.nt.torch.Generator().manual_seed(1)
        obs = self.nt.random_masks(200, gen)
        W = self.nt.WINDOW
        self.assertEqual(tuple(obs.shape), (200, W))
        self.assertTrue(bool(obs[:, 0].all()) and bool(obs[:, -1].all()))
        hidden = (~obs).sum(1)
        self.assertTrue(int(hidden.min()) >= 5 and int(hidden.max()) < W - 2)

    def test_clip_balanced_draw_weights(self):
        torch = self.nt.torch
        clip_of = torch.tensor([1, 1, 1, 1, 2, 3, 3])  # clips of 4, 1 and 2 windows
        w = self.nt.window_draw_weights(clip_of, 1.0)
        share = [float(w[clip_of == c].sum() / w.sum()) for c in (1, 2, 3)]
        for x in share:
            self.assertAlmostEqual(x, 1.0 / 3.0, places=12)
        w0 = self.nt.window_draw_weights(clip_of, 0.0)
        self.assertTrue(bool((w0 == 1.0).all()))
        w5 = self.nt.window_draw_weights(clip_of, 0.5)
        self.assertAlmostEqual(float(w5[0]), 0.5, places=12)
        self.assertAlmostEqual(float(w5[4]), 1.0, places=12)
        gen = torch.Generator().manual_seed(3)
        draws = torch.multinomial(w, 30000, replacement=True, generator=gen)
        counts = torch.bincount(clip_of[draws], minlength=4)[1:].double() / 30000
        self.assertTrue(bool(((counts - 1.0 / 3.0).abs() < 0.02).all()), counts)


@unittest.skipUnless(os.path.isdir(DATA), "needs ../shared/data/mocap/cmu_mb beside the repository")
class InbetweenInputsTest(unittest.TestCase):
    """slerp_inputs (the encoder input of a SLERP in-between, what nemf inbetween feeds the encoders) against the
    numpy pipeline: nemf_motion.slerp on the observed frames, then nemf_motion.compute_features of the window."""

    def test_against_nemf_motion(self):
        import numpy as np
        from nemf_tools import motion as nm
        from nemf_tools import torch_rotations as trot
        from nemf_tools import train as nt
        torch = nt.torch
        clips = nt.load_clips(DATA, ["07_05"])
        poses, feats = clips["07_05"]
        ws = nt.WindowSet(clips, ["07_05"], 64, "orient_vel")
        b = ws.batch(torch.tensor([0]))
        W = nt.WINDOW
        gap = np.ones(W, bool)
        gap[49:79] = False
        keys = np.zeros(W, bool)
        keys[0::20] = True
        keys[-1] = True
        for obs_np in (np.ones(W, bool), gap, keys):
            obs = torch.tensor(obs_np)[None]
            x_l, x_g = nt.slerp_inputs(b, obs, poses.parents, "orient_vel")
            # The same in numpy: local rotations and root orientation slerped, translation lerped, features.
            rot = feats["rotmat"][:W].copy()
            rot[:, 0] = trot.six_to_mat(torch.tensor(feats["root_orient"][:W])).numpy()  # the world root rotation
            trans = feats["trans"][:W].copy()
            seen = np.flatnonzero(obs_np)
            for f in range(W):
                if obs_np[f]:
                    continue
                a, c = seen[seen < f].max(), seen[seen > f].min()
                u = (f - a) / (c - a)
                q = nm.slerp(nm.mat_to_quat(rot[a]), nm.mat_to_quat(rot[c]), np.full((rot.shape[1], 1), u))
                rot[f] = nm.quat_to_mat(q)
                trans[f] = (1 - u) * trans[a] + u * trans[c]
            T3 = np.tile(poses.offsets, (W, 1, 1))
            T3[:, 0] = trans
            p = nm.Poses(poses.names, poses.parents, poses.offsets, 30.0, rot, T3)
            ref = nm.compute_features(p, floor_height=0.0)
            want_l = nt.local_input(ref)
            want_g = nt.global_input(ref, "orient_vel")
            np.testing.assert_allclose(x_l[0].numpy(), want_l, atol=2e-4)
            np.testing.assert_allclose(x_g[0].numpy(), want_g, atol=2e-4)
            if obs_np.all():  # and on frames 0..W-2 the clip's own features (the last uses a one-sided difference)
                np.testing.assert_allclose(x_l[0, :-1].numpy(), b["x_l"][0, :-1].numpy(), atol=2e-4)


@unittest.skipUnless(os.path.isdir(DATA), "needs ../shared/data/mocap/cmu_mb beside the repository")
class TrainSmokeTest(unittest.TestCase):
    def run_smoke(self, out, seed, extra=()):
        r = subprocess.run([*tool_runner.command("train"), "--smoke", "--out", out,
                            "--seed", str(seed), "--data", DATA] + list(extra), capture_output=True, text=True)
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
            for name in ("nemf.pth", "local_encoder.pth", "global_encoder.pth"):
                self.assertTrue(os.path.exists(os.path.join(d, "a", "last", name)), name)
            report = json.load(open(os.path.join(d, "a", "train_report.json")))
            self.assertEqual(report["iterations"], 4)
            self.assertEqual(report["last"]["iteration"], 4)
            self.assertIn("mre_deg", report["last"])
            self.assertFalse(report["config"]["bf16"])
            # --bf16 trains too, deterministically, and differently from float32 products
            e = self.run_smoke(os.path.join(d, "e"), 5, ["--bf16"])
            f = self.run_smoke(os.path.join(d, "f"), 5, ["--bf16"])
            self.assertEqual(strip(e), strip(f))
            self.assertNotEqual(strip(e), strip(a))
            self.assertTrue(json.load(open(os.path.join(d, "e", "train_report.json")))["config"]["bf16"])
            self.assertTrue(set(report["validation_clips"]).isdisjoint(report["train_clips"]))
            from nemf_tools import blob as nb
            blob = nb.read_blob(open(os.path.join(d, "a", "model.nemf"), "rb").read())
            self.assertEqual(set(blob["encoders"]), {"LENC", "GENC"})
            self.assertEqual(blob["arch"]["global_out"], 18)
            self.assertEqual(blob["arch"]["joint_copies"], [])

    def test_encoder_stage_from_a_blob_keeps_the_decoder(self):
        # --init-blob + --encoders-only + --inbetween-fraction: a few iterations from the shipped model; the
        # decoder tensors of the result are the blob's exactly, the encoders changed.
        import numpy as np
        from nemf_tools import blob as nb
        model = os.path.join(REPO, "models", "default.nemf")
        with tempfile.TemporaryDirectory() as d:
            r = subprocess.run([*tool_runner.command("train"), "--smoke", "--out", d,
                                "--data", DATA, "--init-blob", model, "--encoders-only", "--inbetween-fraction", "0.5",
                                "--kl-warmup", "0", "--lr", "1e-3"], capture_output=True, text=True)
            self.assertEqual(r.returncode, 0, r.stderr[-2000:])
            new = nb.read_blob(open(os.path.join(d, "model.nemf"), "rb").read())
            old = nb.read_blob(open(model, "rb").read())
            self.assertEqual(new["arch"]["hidden"], old["arch"]["hidden"])
            for name, _ in nb.decoder_tensor_shapes(old["arch"]):
                np.testing.assert_array_equal(np.asarray(new["tensors"][name]), np.asarray(old["tensors"][name]), name)
            for name in ("lenc.input_mean", "lenc.input_std", "genc.input_std"):
                np.testing.assert_array_equal(np.asarray(new["tensors"][name]), np.asarray(old["tensors"][name]), name)
            self.assertFalse(np.array_equal(np.asarray(new["tensors"]["lenc.mu.weight"]),
                                            np.asarray(old["tensors"]["lenc.mu.weight"])))
            report = json.load(open(os.path.join(d, "train_report.json")))
            self.assertIn("inbetween_gap30_mpe_cm", report["best"])
            self.assertEqual(report["config"]["inbetween_fraction"], 0.5)

    def test_evaluate_blob_reproduces_the_shipped_numbers(self):
        # --evaluate-blob on models/default.nemf gives the MPE / MRE its report records (the authors' src/evaluation.py), and the
        # mirror average is better on both (the figures of models/README.md).
        model = os.path.join(REPO, "models", "default.nemf")
        report = json.load(open(os.path.join(REPO, "models", "default_train_report.json")))
        with tempfile.TemporaryDirectory() as d:
            r = subprocess.run([*tool_runner.command("train"), "--evaluate-blob", model,
                                "--data", DATA, "--threads", "1", "--out", d], capture_output=True, text=True)
            self.assertEqual(r.returncode, 0, r.stderr[-2000:])
            ev = json.load(open(os.path.join(d, "evaluation.json")))
        # The report's `reevaluated` block when it has one (a model scored again after a metric changed),
        # else what the training measured (`best`), as tests/CMakeLists.txt reads it for model_default.
        want = report["reevaluated"]["validation"] if "reevaluated" in report else report["best"]
        self.assertEqual(ev["validation_windows"], report["validation_windows"])
        self.assertAlmostEqual(ev["validation"]["mpe_cm"], want["mpe_cm"], places=3)
        self.assertAlmostEqual(ev["validation"]["mre_deg"], want["mre_deg"], places=3)
        self.assertLess(ev["mirror_average"]["mpe_cm"], ev["validation"]["mpe_cm"])
        self.assertLess(ev["mirror_average"]["mre_deg"], ev["validation"]["mre_deg"])


if __name__ == "__main__":
    unittest.main()
