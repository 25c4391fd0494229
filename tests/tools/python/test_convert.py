"""Tests of the Python side: reference decoder, blob writer/reader, converter, golden fixture.

Run from the repository root (or anywhere):
    PYTHONPATH=tools/python /usr/bin/python3 -m unittest discover -s tests/tools/python -v
"""

import concurrent.futures
import json
import math
import os
import shutil
import struct
import subprocess
import tempfile
import unittest
import zlib
from pathlib import Path

import tool_runner

REPO = tool_runner.REPO
FIXTURES = REPO / "tests" / "fixtures"

import numpy as np
import torch

from nemf_tools import golden as make_golden
from nemf_tools import blob as nb
from nemf_tools import convert as nemf_convert
from nemf_tools import reference as ref


def small_model(seed=3, local_z=16, global_z=8, local_output=144, global_output=6, hidden=32):
    torch.manual_seed(seed)
    return ref.NeuralMotionField(hidden=hidden, local_z=local_z, global_z=global_z, bandwidth=7,
                                 local_output=local_output, global_output=global_output).eval()


def clone_sd(sd):
    return {k: v.clone() for k, v in sd.items()}


# ----------------------------------------------------------------------------------------------------
# An independent float64 numpy decoder that reads only the parsed blob (checks that the blob's layer
# descriptions reproduce the reference), and independent post-processing.

def np_decode(info, t, z_l, z_g):
    a, T = info["arch"], info["tensors"]
    t = np.asarray(t, np.float64).reshape(-1, 1)
    n = a["pe_bandwidth"]
    f = t * (2.0 ** np.arange(n))
    pe = np.stack([np.sin(f), np.cos(f)], axis=-1).reshape(len(t), 2 * n)
    feeds = {nb.INPUT_PE: pe,
             nb.INPUT_ZL: np.broadcast_to(np.asarray(z_l, np.float64), (len(t), len(z_l))),
             nb.INPUT_ZG: np.broadcast_to(np.asarray(z_g, np.float64), (len(t), len(z_g)))}
    h, outs = None, []
    for i, layer in enumerate(a["layers"]):
        x = np.concatenate([h if c == nb.INPUT_H else feeds[c] for c in layer["inputs"]], axis=1)
        y = x @ T["mlp.%d.fc.weight" % i].astype(np.float64).T + T["mlp.%d.fc.bias" % i]
        if layer["flags"] & nb.LAYER_NORM:
            mu = y.mean(1, keepdims=True)
            var = ((y - mu) ** 2).mean(1, keepdims=True)
            y = (y - mu) / np.sqrt(var + np.float64(np.float32(a["layer_norm_eps"])))
            y = y * T["mlp.%d.norm_layer.weight" % i] + T["mlp.%d.norm_layer.bias" % i]
        if layer["flags"] & nb.LAYER_RELU:
            y = np.maximum(y, 0.0)
        h = y
        outs.append(h)
    local = outs[a["local_head_layer"]] @ T["local_linear.0.weight"].astype(np.float64).T + T["local_linear.0.bias"]
    glob = None
    if a["global_head_layer"] != nb.NO_HEAD:
        glob = outs[a["global_head_layer"]] @ T["global_linear.0.weight"].astype(np.float64).T + T["global_linear.0.bias"]
    return local, glob


def np_positions(local, arch, skel):
    """rows-6D -> R, root := I, copies, local = G_p^T G_j (orthonormal), FK p_j = p_p + G_p o_j."""
    J = arch["num_joints"]
    seg = [s for s in arch["segments"] if s["meaning"] == nb.MEANING_JOINT_ROTATIONS_6D][0]
    d6 = local[:, seg["first"]:seg["first"] + 6 * J].reshape(-1, J, 6)
    a1, a2 = d6[..., :3], d6[..., 3:]
    b1 = a1 / np.linalg.norm(a1, axis=-1, keepdims=True)
    b2 = a2 - (b1 * a2).sum(-1, keepdims=True) * b1
    b2 = b2 / np.linalg.norm(b2, axis=-1, keepdims=True)
    G = np.stack([b1, b2, np.cross(b1, b2)], axis=-2)
    if arch["flags"] & nb.ARCH_FLAG_ROOT_TRANSFORM:
        G[:, 0] = np.eye(3)
    for dst, src in arch["joint_copies"]:
        G[:, dst] = G[:, src]
    par, off = skel["parents"], np.asarray(skel["offsets"], np.float64)
    # Recompose through local rotations exactly as FK would; for orthonormal G this reproduces G.
    Gfk = [G[:, 0]]
    pos = [np.zeros((len(d6), 3))]
    for j in range(1, J):
        Lj = np.swapaxes(G[:, par[j]], -1, -2) @ G[:, j]
        pos.append(pos[par[j]] + np.einsum("nab,b->na", Gfk[par[j]], off[j]))
        Gfk.append(Gfk[par[j]] @ Lj)
    return np.stack(pos, axis=1)


# ----------------------------------------------------------------------------------------------------

class TestReference(unittest.TestCase):
    def test_positional_encoding_interleaved(self):
        pe = ref.PositionalEncoding(7)
        self.assertEqual(pe.frequencies.tolist(), [1, 2, 4, 8, 16, 32, 64])
        t = torch.tensor([[[0.3], [-1.7], [2.9]]])
        out = pe(t)
        self.assertEqual(tuple(out.shape), (1, 3, 14))
        for k, tv in enumerate([0.3, -1.7, 2.9]):
            tv = float(np.float32(tv))
            want = []
            for i in range(7):
                want += [math.sin(tv * 2 ** i), math.cos(tv * 2 ** i)]
            np.testing.assert_allclose(out[0, k].numpy(), want, atol=2e-6)
        raw = ref.PositionalEncoding(0)
        self.assertTrue(torch.equal(raw(t), t))

    def test_state_dict_keys_match_authors(self):
        sd = small_model().state_dict()
        self.assertEqual(len(sd), 49)  # the authors' nemf.pth keys: 49 entries for the generative decoder
        self.assertEqual(list(sd)[:5], ["positional_encoding.frequencies", "mlp.0.fc.weight", "mlp.0.fc.bias",
                                        "mlp.0.norm_layer.weight", "mlp.0.norm_layer.bias"])
        self.assertEqual(list(sd)[-4:], ["local_linear.0.weight", "local_linear.0.bias",
                                         "global_linear.0.weight", "global_linear.0.bias"])
        self.assertEqual(tuple(sd["mlp.0.fc.weight"].shape), (32, 30))
        self.assertEqual(tuple(sd["mlp.7.fc.weight"].shape), (32, 62))
        self.assertEqual(tuple(sd["mlp.8.fc.weight"].shape), (32, 70))
        basic = ref.NeuralMotionField(hidden=32, local_z=0, global_z=0, local_output=154, global_output=1)
        bsd = basic.state_dict()
        self.assertEqual(len(bsd), 49)
        self.assertEqual(tuple(bsd["mlp.0.fc.weight"].shape), (32, 14))
        self.assertEqual(tuple(bsd["mlp.10.fc.weight"].shape), (32, 46))

    def test_forward_uses_layer7_for_local_and_zg_only_in_global(self):
        m = small_model()
        t = torch.linspace(-1, 1, 5).reshape(1, 5, 1)
        zl, zg = torch.randn(1, 16), torch.randn(1, 8)
        loc1, glo1 = m(t, zl, zg)
        loc2, glo2 = m(t, zl, zg + 1.0)
        self.assertTrue(torch.equal(loc1, loc2))          # z_g does not reach the local head
        self.assertFalse(torch.allclose(glo1, glo2))
        loc3, glo3 = m(t, zl, None)
        self.assertTrue(torch.equal(loc1, loc3))
        self.assertIsNone(glo3)
        with torch.no_grad():
            m.mlp[10].fc.weight.add_(1.0)
        loc4, glo4 = m(t, zl, zg)
        self.assertTrue(torch.equal(loc1, loc4))
        self.assertFalse(torch.allclose(glo1, glo4))

    def test_rotation_6d_to_matrix_orthonormal_rows(self):
        g = torch.Generator().manual_seed(0)
        d6 = torch.randn(2000, 6, generator=g)
        R = ref.rotation_6d_to_matrix(d6)
        eye = torch.eye(3).expand(2000, 3, 3)
        self.assertLess(float((R @ R.transpose(-1, -2) - eye).abs().max()), 1e-5)
        self.assertLess(float((torch.linalg.det(R) - 1).abs().max()), 1e-5)
        # ROWS convention: first row is a1 normalised, second row lies in span(a1, a2).
        a1 = d6[:, :3] / d6[:, :3].norm(dim=-1, keepdim=True)
        self.assertLess(float((R[:, 0, :] - a1).abs().max()), 1e-6)
        n = torch.cross(d6[:, :3], d6[:, 3:], dim=-1)
        self.assertLess(float(((R[:, 1, :] * n).sum(-1) / n.norm(dim=-1)).abs().max()), 1e-5)
        # A column-convention implementation would put a1 in the first column instead.
        self.assertGreater(float((R[:, :, 0] - a1).abs().max()), 0.1)

    def test_matrix_6d_round_trip(self):
        g = torch.Generator().manual_seed(1)
        R = ref.rotation_6d_to_matrix(torch.randn(500, 6, generator=g))
        d6 = ref.matrix_to_rotation_6d(R)
        self.assertTrue(torch.equal(d6[:, :3], R[:, 0, :]))
        self.assertTrue(torch.equal(d6[:, 3:], R[:, 1, :]))
        R2 = ref.rotation_6d_to_matrix(d6)
        self.assertLess(float((R2 - R).abs().max()), 4e-6)

    def test_fk_identity_gives_summed_offsets(self):
        par, off = ref.SMPL_PARENTS, np.asarray(ref.SMPL_MALE_OFFSETS, np.float64)
        R = torch.eye(3).expand(2, 24, 3, 3).clone()
        pos, G = ref.forward_kinematics(R, par, ref.SMPL_MALE_OFFSETS)
        for j in range(24):
            want = np.zeros(3)
            k = j
            while k > 0:
                want += off[k]
                k = par[k]
            np.testing.assert_allclose(pos[1, j].numpy(), want, atol=1e-6, err_msg="joint %d" % j)
        self.assertTrue(torch.equal(pos[:, 0], torch.zeros(2, 3)))   # root offset forced to 0
        np.testing.assert_allclose(pos[0, 15].numpy(), off[[3, 6, 9, 12, 15]].sum(0), atol=1e-6)

    def test_fk_rotated_parent(self):
        # Rotating the root by 90 degrees about z rotates every offset below it.
        Rz = torch.tensor([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
        R = torch.eye(3).expand(24, 3, 3).clone()
        R[0] = Rz
        pos, _ = ref.forward_kinematics(R, ref.SMPL_PARENTS, ref.SMPL_MALE_OFFSETS)
        pos0, _ = ref.forward_kinematics(torch.eye(3).expand(24, 3, 3), ref.SMPL_PARENTS, ref.SMPL_MALE_OFFSETS)
        self.assertLess(float((pos - pos0 @ Rz.T).abs().max()), 1e-6)

    def test_global_to_local_round_trip(self):
        g = torch.Generator().manual_seed(2)
        G = ref.rotation_6d_to_matrix(torch.randn(3, 24, 6, generator=g))
        L = ref.global_to_local(G, ref.SMPL_PARENTS)
        self.assertTrue(torch.equal(L[:, 0], G[:, 0]))
        _, T = ref.forward_kinematics(L, ref.SMPL_PARENTS, ref.SMPL_MALE_OFFSETS)
        self.assertLess(float((T[..., :3, :3] - G).abs().max()), 1e-5)

    def test_decode_pose_root_and_hands(self):
        g = torch.Generator().manual_seed(3)
        raw = torch.randn(4, 7, 144, generator=g)
        pos = ref.decode_pose(raw, 24)
        self.assertEqual(tuple(pos.shape), (4, 7, 24, 3))
        self.assertTrue(torch.equal(pos[..., 0, :], torch.zeros(4, 7, 3)))  # the authors' Architecture.decode
        # Root channels 0..5 and hand channels 132..143 are ignored.
        raw2 = raw.clone()
        raw2[..., 0:6] = torch.randn(4, 7, 6, generator=g)
        raw2[..., 132:144] = torch.randn(4, 7, 12, generator=g)
        self.assertTrue(torch.equal(ref.decode_pose(raw2, 24), pos))
        # Joint 1 (L_Hip) sits at the root's identity rotation times its offset.
        np.testing.assert_allclose(pos[..., 1, :].numpy(),
                                   np.broadcast_to(np.float32(ref.SMPL_MALE_OFFSETS[1]), (4, 7, 3)), atol=1e-6)
        # Hands: p_22 = p_20 + G_20 o_22 with G_20 the decoded wrist rotation.
        G = ref.rotation_6d_to_matrix(raw.reshape(4, 7, 24, 6))
        o22 = torch.tensor(ref.SMPL_MALE_OFFSETS[22])
        np.testing.assert_allclose(pos[..., 22, :].numpy(), (pos[..., 20, :] + G[..., 20, :, :] @ o22).numpy(),
                                   atol=2e-6)
        ind = np_positions(raw.reshape(-1, 144).double().numpy(),
                           {"num_joints": 24, "flags": 1, "joint_copies": [(22, 20), (23, 21)],
                            "segments": [{"meaning": 1, "first": 0, "count": 144}]},
                           ref.smpl_skeleton("male"))
        np.testing.assert_allclose(pos.reshape(-1, 24, 3).numpy(), ind, atol=1e-5)

    def test_skeleton_tables(self):
        for gender, offs in (("male", ref.SMPL_MALE_OFFSETS), ("female", ref.SMPL_FEMALE_OFFSETS)):
            s = ref.smpl_skeleton(gender)
            self.assertEqual(len(s["names"]), 24)
            self.assertEqual(len(offs), 24)
            self.assertEqual(s["up"], "z")
            self.assertEqual(s["names"][22], "L_Hand")
        self.assertEqual(ref.SMPL_MALE_OFFSETS[18], (0.255332, -0.015649, -0.022946))
        self.assertEqual(ref.SMPL_FEMALE_OFFSETS[20], (0.238019, 0.009007, 0.000044))


class TestBlob(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.sd = small_model().state_dict()
        # The v1 layout, byte by byte (the v3 one: TestLatentColumnsApart).
        cls.blob = nemf_convert.convert_state_dict(cls.sd, 128, 30.0, "smpl-male", latent_columns="inline")
        cls.info = nb.read_blob(cls.blob)

    def test_round_trip_tensors(self):
        written = set(self.info["tensors"])
        self.assertEqual(written, set(self.sd) - {"positional_encoding.frequencies"})
        for name, arr in self.info["tensors"].items():
            self.assertEqual(arr.dtype, np.float32)
            self.assertTrue(np.array_equal(arr, self.sd[name].numpy()), name)
        order = [e["name"] for e in self.info["tensor_entries"]]
        self.assertEqual(order, [k for k in self.sd if k != "positional_encoding.frequencies"])

    def test_header_and_crc(self):
        b = self.blob
        self.assertEqual(b[0:4], b"NEMF")
        self.assertEqual(b[4:8], b"\x04\x03\x02\x01")
        version, hsize, total, crc, nsec, table = struct.unpack_from("<IIQIIQ", b, 8)
        self.assertEqual((version, hsize, nsec, table), (1, 64, 3, 64))
        self.assertEqual(total, len(b))
        self.assertEqual(total % 64, 0)
        self.assertEqual(b[40:64], bytes(24))
        zeroed = b[:24] + bytes(4) + b[28:]
        self.assertEqual(crc, zlib.crc32(zeroed) & 0xFFFFFFFF)

    def test_sections_tensors_aligned_and_disjoint(self):
        b = self.blob
        regions = [(0, 64), (64, 64 + 3 * 32)]
        sizes = {}
        for i in range(3):
            kind, ver, off, size, res = struct.unpack_from("<4sIQQQ", b, 64 + 32 * i)
            self.assertEqual((ver, res, off % 64), (1, 0, 0))
            sizes[kind] = (off, size)
            regions.append((off, off + size))
        self.assertEqual(sizes[b"ARCH"][1], 488)
        toff, tsize = sizes[b"TENS"]
        count, esize, res = struct.unpack_from("<IIQ", b, toff)
        self.assertEqual((count, esize, res), (48, 96, 0))
        self.assertEqual(tsize, 16 + 96 * 48)
        self.assertEqual(sizes[b"SKEL"][1], 16 + 48 * 24)
        for i in range(count):
            e = toff + 16 + 96 * i
            dtype, rank = struct.unpack_from("<II", b, e + 48)
            shape = struct.unpack_from("<4I", b, e + 56)
            doff, dsize, scale = struct.unpack_from("<QQQ", b, e + 72)
            self.assertEqual((dtype, scale, doff % 64), (1, 0, 0))
            self.assertEqual(dsize, 4 * int(np.prod(shape[:rank])))
            self.assertEqual(shape[rank:], (0,) * (4 - rank))
            regions.append((doff, doff + dsize))
        regions.sort()
        for (a0, a1), (b0, b1) in zip(regions, regions[1:]):
            self.assertLessEqual(a1, b0)
        self.assertLessEqual(regions[-1][1], len(b))

    def test_arch_record_bytes(self):
        b = self.blob
        aoff = struct.unpack_from("<Q", b, 64 + 8)[0]
        self.assertEqual(b[64:68], b"ARCH")
        arch = b[aoff:aoff + 488]
        fixed = struct.unpack_from("<11I2f5I", arch, 0)
        self.assertEqual(fixed[:11], (1, 32, 11, 7, 16, 8, 7, 10, 144, 6, 128))
        self.assertEqual(fixed[11], 30.0)
        self.assertEqual(fixed[12], np.float32(1e-5))
        self.assertEqual(fixed[13:], (24, 1, 2, 2, 0))
        self.assertEqual(arch[72:80], bytes([2, 3, 0, 0, 3, 0, 0, 0]))
        self.assertEqual(arch[80:88], bytes([1, 2, 3, 0, 3, 0, 0, 0]))
        self.assertEqual(arch[72 + 8 * 8:72 + 8 * 9], bytes([1, 2, 3, 4, 3, 0, 0, 0]))
        self.assertEqual(arch[72 + 8 * 11:328], bytes(328 - 72 - 88))
        self.assertEqual(struct.unpack_from("<BBHHH", arch, 328), (0, 1, 0, 144, 0))
        self.assertEqual(struct.unpack_from("<BBHHH", arch, 336), (1, 2, 0, 6, 0))
        self.assertEqual(arch[344:456], bytes(112))
        self.assertEqual(struct.unpack_from("<4H", arch, 456), (22, 20, 23, 21))
        self.assertEqual(arch[464:488], bytes(24))

    def test_skeleton_section(self):
        s = self.info["skeleton"]
        self.assertEqual(s["parents"], ref.SMPL_PARENTS)
        self.assertEqual(s["names"], ref.SMPL_JOINT_NAMES)
        self.assertEqual(s["up"], "z")
        self.assertTrue(np.array_equal(s["offsets"], np.asarray(ref.SMPL_MALE_OFFSETS, np.float32)))

    def _patched(self, offset, data, fix_crc=True):
        b = bytearray(self.blob)
        b[offset:offset + len(data)] = data
        if fix_crc:
            struct.pack_into("<I", b, 24, nb.blob_crc(b))
        return bytes(b)

    def test_reader_rejects_corruption(self):
        e0 = self.info["tensor_entries"][0]
        with self.assertRaisesRegex(nb.BlobError, "checksum"):
            nb.read_blob(self._patched(e0["data_offset"], b"\x01", fix_crc=False))
        nb.read_blob(self.blob[:24] + b"\0\0\0\0" + self.blob[28:], check_crc=False)
        with self.assertRaisesRegex(nb.BlobError, "reserved"):
            nb.read_blob(self._patched(50, b"\x01"))
        aoff = self.info["sections"]["ARCH"][0]
        with self.assertRaisesRegex(nb.BlobError, "reserved"):
            nb.read_blob(self._patched(aoff + 68, b"\x01"))
        with self.assertRaisesRegex(nb.BlobError, "unused layer"):
            nb.read_blob(self._patched(aoff + 72 + 8 * 20, b"\x01"))
        toff = self.info["sections"]["TENS"][0]
        with self.assertRaisesRegex(nb.BlobError, "misaligned"):
            nb.read_blob(self._patched(toff + 16 + 72, struct.pack("<Q", e0["data_offset"] + 4)))
        e1 = self.info["tensor_entries"][1]
        with self.assertRaisesRegex(nb.BlobError, "overlaps"):
            nb.read_blob(self._patched(toff + 16 + 96 + 72, struct.pack("<Q", e0["data_offset"])))
        with self.assertRaisesRegex(nb.BlobError, "truncated"):
            nb.read_blob(self.blob[:-64])
        with self.assertRaisesRegex(nb.BlobError, "padding"):
            nb.read_blob(self._patched(aoff + 488, b"\x07"))   # between ARCH (488 bytes) and the next section
        last = self.info["tensor_entries"][-1]
        self.assertNotEqual((last["data_offset"] + last["data_size"]) % 64, 0)
        with self.assertRaisesRegex(nb.BlobError, "padding"):
            nb.read_blob(self._patched(last["data_offset"] + last["data_size"], b"\x07"))
        nan = self._patched(e0["data_offset"], struct.pack("<f", float("nan")))
        with self.assertRaisesRegex(nb.BlobError, "non-finite"):
            nb.read_blob(nan)

    def test_writer_output_is_deterministic(self):
        self.assertEqual(self.blob, nemf_convert.convert_state_dict(clone_sd(self.sd), 128, 30.0, "smpl-male",
                                                                    latent_columns="inline"))


class TestInference(unittest.TestCase):
    def test_small_generative(self):
        conv = nemf_convert.build(small_model().state_dict())
        a = conv.arch
        self.assertEqual((a["model_kind"], a["hidden"], a["num_layers"], a["pe_bandwidth"]), (1, 32, 11, 7))
        self.assertEqual((a["z_l_size"], a["z_g_size"], a["local_head_layer"], a["global_head_layer"]), (16, 8, 7, 10))
        self.assertEqual(nb.describe_layers(a), ["PE, z_l"] + ["h, PE, z_l"] * 7 + ["h, PE, z_l, z_g"] * 3)
        self.assertEqual(conv.skeleton_label, "smpl-male")
        self.assertEqual(conv.parameter_count, 27574)

    def test_evaluation_ae_global18(self):
        conv = nemf_convert.build(small_model(global_output=18).state_dict())
        segs = [(s["head"], s["meaning"], s["first"], s["count"]) for s in conv.arch["segments"]]
        self.assertEqual(segs, [(0, 1, 0, 144), (1, 2, 0, 6), (1, 3, 6, 3), (1, 4, 9, 1), (1, 5, 10, 8)])

    def test_small_single_motion_and_other_joint_count(self):
        sd = small_model(local_z=0, global_z=0, local_output=6 * 10 + 10, global_output=1).state_dict()
        conv = nemf_convert.build(sd)
        a = conv.arch
        self.assertEqual((a["model_kind"], a["num_layers"], a["global_head_layer"], a["global_out"]),
                         (2, 8, nb.NO_HEAD, 0))
        self.assertEqual(a["num_joints"], 10)
        self.assertEqual(a["joint_copies"], [(8, 6), (9, 7)])
        self.assertIsNone(conv.skeleton)          # default skeleton only for 24 joints
        segs = [(s["head"], s["meaning"], s["first"], s["count"]) for s in a["segments"]]
        self.assertEqual(segs, [(0, 1, 0, 60), (0, 2, 60, 6), (0, 3, 66, 3), (0, 4, 69, 1)])
        info = nb.read_blob(conv.blob)
        self.assertNotIn("SKEL", info["sections"])
        self.assertEqual(sorted(conv.skipped_keys)[:2], ["global_linear.0.bias", "global_linear.0.weight"])
        self.assertEqual(len(conv.skipped_keys), 2 + 3 * 4)

    def test_paper_and_basic_shapes(self):
        torch.manual_seed(0)
        paper = ref.NeuralMotionField(hidden=1024, local_z=1024, global_z=256, local_output=144, global_output=6)
        conv = nemf_convert.build(paper.state_dict())
        del paper
        a = conv.arch
        self.assertEqual(conv.parameter_count, 23151766)
        self.assertEqual(len(conv.tensors), 48)
        self.assertEqual(nb.describe_layers(a), ["PE, z_l"] + ["h, PE, z_l"] * 7 + ["h, PE, z_l, z_g"] * 3)
        self.assertEqual([nb.layer_in_features(a, i) for i in range(11)], [1038] + [2062] * 7 + [2318] * 3)
        self.assertEqual((a["z_l_size"], a["z_g_size"], a["local_head_layer"], a["global_head_layer"]), (1024, 256, 7, 10))
        self.assertEqual(nb.read_blob(conv.blob)["header"]["total_size"], len(conv.blob))
        summary = nemf_convert.format_summary(conv)
        self.assertIn("23,151,766", summary)
        del conv

        torch.manual_seed(0)
        basic = ref.NeuralMotionField(hidden=1024, local_z=0, global_z=0, local_output=154, global_output=1)
        conv = nemf_convert.build(basic.state_dict())
        a = conv.arch
        self.assertEqual(conv.parameter_count, 7637146)
        self.assertEqual((a["model_kind"], a["num_layers"], a["global_head_layer"], a["global_out"]),
                         (2, 8, nb.NO_HEAD, 0))
        self.assertEqual(nb.describe_layers(a), ["PE"] + ["h, PE"] * 7)
        self.assertEqual([nb.layer_in_features(a, i) for i in range(8)], [14] + [1038] * 7)
        names = {n for n, _ in conv.tensors}
        self.assertNotIn("mlp.8.fc.weight", names)
        self.assertNotIn("global_linear.0.weight", names)
        self.assertIn("mlp.7.norm_layer.bias", names)
        segs = [(s["head"], s["meaning"], s["first"], s["count"]) for s in a["segments"]]
        self.assertEqual(segs, [(0, 1, 0, 144), (0, 2, 144, 6), (0, 3, 150, 3), (0, 4, 153, 1)])
        self.assertIn("not written", nemf_convert.format_summary(conv))

    def test_refusals_in_process(self):
        sd = small_model().state_dict()
        bad = clone_sd(sd)
        bad["mlp.8.fc.weight"] = torch.zeros(32, 71)
        with self.assertRaisesRegex(nemf_convert.ConversionError, r"'mlp\.8\.fc\.weight'.*\(32, 71\).*\(32, 70\)"):
            nemf_convert.convert_state_dict(bad)
        bad = clone_sd(sd)
        del bad["mlp.10.fc.bias"]
        with self.assertRaisesRegex(nemf_convert.ConversionError, r"missing key 'mlp\.10\.fc\.bias'"):
            nemf_convert.convert_state_dict(bad)
        bad = clone_sd(sd)
        bad["mlp.5.norm_layer.weight"][3] = float("inf")
        with self.assertRaisesRegex(nemf_convert.ConversionError, r"'mlp\.5\.norm_layer\.weight'.*non-finite"):
            nemf_convert.convert_state_dict(bad)
        bad = clone_sd(sd)
        bad["positional_encoding.frequencies"] = torch.tensor([1.0, 2, 4, 8, 16, 32, 65])
        with self.assertRaisesRegex(nemf_convert.ConversionError, "positional_encoding.frequencies"):
            nemf_convert.convert_state_dict(bad)
        with self.assertRaisesRegex(nemf_convert.ConversionError, "smpl-female has 24 joints"):
            nemf_convert.convert_state_dict(small_model(local_output=60).state_dict(), skeleton="smpl-female")


class TestCommandLine(unittest.TestCase):
    """Refusals through the command line: exit code 2 and the offending key on stderr."""

    CASES = {}

    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.mkdtemp(prefix="nemf_cli_")
        sd = small_model().state_dict()

        def variant(name, edit, extra=()):
            v = clone_sd(sd)
            edit(v)
            path = os.path.join(cls.tmp, name + ".pth")
            torch.save(v, path)
            return [path, "-o", os.path.join(cls.tmp, name + ".nemf")] + list(extra)

        def drop(key):
            return lambda v: v.pop(key)

        def setk(key, value):
            return lambda v: v.__setitem__(key, value)

        def nan(v):
            v["mlp.1.fc.weight"][0, 5] = float("nan")

        skel23 = ref.smpl_skeleton("male")
        skel23 = {k: (v[:23] if isinstance(v, list) else v) for k, v in skel23.items()}
        skel23_path = os.path.join(cls.tmp, "skel23.json")
        with open(skel23_path, "w") as f:
            json.dump(skel23, f)
        skel24_path = os.path.join(cls.tmp, "skel24.json")
        with open(skel24_path, "w") as f:
            json.dump(ref.smpl_skeleton("female"), f)

        jobs = {
            "ok": variant("ok", lambda v: None, ["--clip-length", "64", "--fps", "60"]),
            "ok_json": variant("ok_json", lambda v: None, ["--skeleton", skel24_path]),
            "missing": variant("missing", drop("mlp.3.norm_layer.bias")),
            "shape": variant("shape", setk("mlp.2.fc.weight", torch.zeros(32, 63))),
            "siren": variant("siren", setk("mlp.0.weight", torch.zeros(32, 30))),
            "freq": variant("freq", setk("positional_encoding.frequencies",
                                         torch.tensor([2.0 ** i for i in range(7)]) * math.pi)),
            "nan": variant("nan", nan),
            "int": variant("int", setk("local_linear.0.bias", torch.zeros(144, dtype=torch.int64))),
            "skel": variant("skel", lambda v: None, ["--skeleton", skel23_path]),
            "skel_smpl": variant("skel_smpl", lambda v: (v.__setitem__("local_linear.0.weight", torch.zeros(60, 32)),
                                                         v.__setitem__("local_linear.0.bias", torch.zeros(60))),
                                 ["--skeleton", "smpl-male"]),
        }

        def run(args):
            return subprocess.run(tool_runner.command("convert") + args, cwd=cls.tmp,
                                  capture_output=True, text=True, timeout=300)

        with concurrent.futures.ThreadPoolExecutor(max_workers=2) as ex:
            futures = {k: ex.submit(run, a) for k, a in jobs.items()}
            cls.results = {k: f.result() for k, f in futures.items()}

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def assert_refused(self, case, *needles):
        r = self.results[case]
        self.assertEqual(r.returncode, 2, "exit code %d; stderr: %s" % (r.returncode, r.stderr))
        for n in needles:
            self.assertIn(n, r.stderr)
        self.assertFalse(os.path.exists(os.path.join(self.tmp, case + ".nemf")))

    def test_accepts_valid_checkpoint(self):
        r = self.results["ok"]
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertIn("27,574", r.stdout)
        with open(os.path.join(self.tmp, "ok.nemf"), "rb") as f:
            info = nb.read_blob(f.read())
        self.assertEqual((info["arch"]["clip_length"], info["arch"]["fps"]), (64, 60.0))
        r = self.results["ok_json"]
        self.assertEqual(r.returncode, 0, r.stderr)
        with open(os.path.join(self.tmp, "ok_json.nemf"), "rb") as f:
            info = nb.read_blob(f.read())
        self.assertTrue(np.array_equal(info["skeleton"]["offsets"], np.float32(ref.SMPL_FEMALE_OFFSETS)))

    def test_missing_key(self):
        self.assert_refused("missing", "'mlp.3.norm_layer.bias'", "missing")

    def test_wrong_shape(self):
        self.assert_refused("shape", "'mlp.2.fc.weight'", "(32, 63)", "(32, 62)")

    def test_siren_key(self):
        self.assert_refused("siren", "'mlp.0.weight'", "unexpected")

    def test_bad_frequencies(self):
        self.assert_refused("freq", "positional_encoding.frequencies")

    def test_nan(self):
        self.assert_refused("nan", "'mlp.1.fc.weight'", "non-finite")

    def test_non_float(self):
        self.assert_refused("int", "'local_linear.0.bias'", "int64")

    def test_skeleton_mismatch(self):
        self.assert_refused("skel", "23 joints", "J = 24")
        self.assert_refused("skel_smpl", "smpl-male", "24 joints", "J = 10", "local_linear.0.weight")

    def test_help_mentions_dead_layers(self):
        r = subprocess.run([*tool_runner.command("convert"), "--help"], capture_output=True, text=True,
                           timeout=120)
        self.assertEqual(r.returncode, 0)
        self.assertIn("NOT written", r.stdout)


class TestFixture(unittest.TestCase):
    BLOB = FIXTURES / "small_v1.nemf"
    GOLDEN = FIXTURES / "small_v1.golden"

    @classmethod
    def setUpClass(cls):
        cls.blob = cls.BLOB.read_bytes()
        cls.golden = make_golden.read_golden(str(cls.GOLDEN))
        cls.info = nb.read_blob(cls.blob)

    def test_sizes(self):
        self.assertLess(len(self.blob) + self.GOLDEN.stat().st_size, 300 * 1000)
        self.assertFalse((FIXTURES / "small_v1.pth").exists())

    def test_golden_header(self):
        g = self.golden
        self.assertEqual((g["z_l_size"], g["z_g_size"], g["local_out"], g["global_out"], g["J"]), (16, 8, 144, 6, 24))
        self.assertEqual(len(g["cases"]), 4)
        ts = np.concatenate([c["t"] for c in g["cases"]])
        self.assertEqual(len(ts), 200)
        self.assertEqual(len(set(ts.tolist())), 200)
        self.assertLess(ts.min(), -1.5)
        self.assertGreater(ts.max(), 2.5)
        grid = [t for t in ts.tolist() if float(np.float32((t + 1) * 64)).is_integer() and -1 <= t < 1]
        self.assertGreater(len(grid), 40)
        self.assertIn(-1.0, ts.tolist())

    def test_fixture_regenerates(self):
        with tempfile.TemporaryDirectory() as d:
            r = subprocess.run([*tool_runner.command("golden"), "--config", "small", "--seed", "7",
                                "--out-dir", d, "--name", "small_v1", "--no-checkpoint"],
                               cwd=d, capture_output=True, text=True, timeout=300)
            self.assertEqual(r.returncode, 0, r.stderr)
            self.assertFalse(os.path.exists(os.path.join(d, "small_v1.pth")))
            with open(os.path.join(d, "small_v1.nemf"), "rb") as f:
                self.assertEqual(f.read(), self.blob)
            g2 = make_golden.read_golden(os.path.join(d, "small_v1.golden"))
        g = self.golden
        self.assertEqual(len(g2["cases"]), len(g["cases"]))
        for c1, c2 in zip(g["cases"], g2["cases"]):
            for k in ("z_l", "z_g", "t"):
                self.assertTrue(np.array_equal(c1[k], c2[k]), k)
            for k in ("local", "global", "positions"):
                self.assertEqual(c1[k].shape, c2[k].shape)
                self.assertLessEqual(float(np.abs(c1[k] - c2[k]).max()), 1e-6, k)

    def test_golden_matches_independent_decoder_of_the_blob(self):
        a = self.info["arch"]
        self.assertEqual(nb.describe_layers(a), ["PE, z_l"] + ["h, PE, z_l"] * 7 + ["h, PE, z_l, z_g"] * 3)
        # The fixture's LayerNorm affine parameters are not the default 1 / 0.
        self.assertGreater(float(np.abs(self.info["tensors"]["mlp.3.norm_layer.weight"] - 1).max()), 0.1)
        for c in self.golden["cases"]:
            local, glob = np_decode(self.info, c["t"], c["z_l"], c["z_g"])
            self.assertLess(float(np.abs(local - c["local"]).max()), 1e-5)
            self.assertLess(float(np.abs(glob - c["global"]).max()), 1e-5)
            pos = np_positions(local, a, self.info["skeleton"])
            self.assertLess(float(np.abs(pos - c["positions"]).max()), 1e-5)
            self.assertTrue(np.all(c["positions"][:, 0] == 0))

    def test_golden_matches_reference_in_process(self):
        model = make_golden.build_model("small", 7)
        with torch.no_grad():
            c = self.golden["cases"][1]
            t = torch.from_numpy(c["t"].copy()).reshape(1, -1, 1)
            local, glob = model(t, torch.from_numpy(c["z_l"].copy())[None], torch.from_numpy(c["z_g"].copy())[None])
        self.assertLessEqual(float(np.abs(local[0].numpy() - c["local"]).max()), 1e-6)
        self.assertLessEqual(float(np.abs(glob[0].numpy() - c["global"]).max()), 1e-6)



# ----------------------------------------------------------------------------------------------------
# Storage precisions (weights_format.md §5.2): quantizer, v2 writer/reader, converter --precision,
# nemf_tools.quantize.

class TestPrecisions(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.sd = small_model().state_dict()
        cls.f32 = nemf_convert.convert_state_dict(cls.sd, 128, 30.0, "smpl-male", latent_columns="inline")

    def test_quantize_rules(self):
        rng = np.random.default_rng(1)
        w = rng.uniform(-0.3, 0.3, size=(5, 37)).astype(np.float32)
        w[3] = 0.0
        q = nb.quantize(w, "int8")
        self.assertEqual(q.raw.dtype, np.int8)
        self.assertEqual(float(q.scales[3]), 1.0)          # all-zero row
        for r in (0, 1, 2, 4):
            self.assertEqual(int(np.abs(q.raw[r]).max()), 127)   # absmax maps to +-127
            self.assertAlmostEqual(float(q.scales[r]), float(np.abs(w[r]).max()) / 127, delta=1e-9)
        err = np.abs(q.dequantize() - w)
        self.assertTrue(np.all(err <= q.scales[:, None] * 0.5 + 1e-7))
        q16 = nb.quantize(w, "int16")
        self.assertTrue(np.all(np.abs(q16.dequantize() - w) <= q16.scales[:, None] * 0.5 + 1e-9))
        h = nb.quantize(w, "f16")
        self.assertTrue(np.array_equal(h.dequantize(), w.astype(np.float16).astype(np.float32)))
        b = nb.quantize(np.array([1.0, 1.00390625, 1.005859375, -3.0, 1e-40], np.float32), "bf16")
        # 1.00390625 = 1 + 2^-8 is a tie between bf16 1 and 1 + 2^-7: to even (1.0); 1.005859375 rounds up.
        self.assertEqual(b.dequantize().tolist()[:4], [1.0, 1.0, 1.0078125, -3.0])
        with self.assertRaises(nb.BlobError):
            nb.quantize(np.array([70000.0], np.float32), "f16")
        with self.assertRaises(nb.BlobError):
            nb.quantize(np.array([np.nan], np.float32), "int8")

    def test_f32_is_unchanged_and_v1(self):
        conv = nemf_convert.build(self.sd, 128, 30.0, "smpl-male", precision="f32", latent_columns="inline")
        self.assertEqual(conv.blob, self.f32)
        self.assertEqual(struct.unpack_from("<I", conv.blob, 8)[0], 1)

    def test_every_precision_round_trips_through_the_reader(self):
        names = set(nb.weight_tensor_names(nb.read_blob(self.f32)["arch"]))
        self.assertEqual(len(names), 13)  # 11 blocks + 2 heads
        for prec, code in (("f16", 2), ("bf16", 3), ("int16", 5), ("int8", 4)):
            conv = nemf_convert.build(self.sd, 128, 30.0, "smpl-male", precision=prec, latent_columns="inline")
            self.assertEqual(struct.unpack_from("<I", conv.blob, 8)[0], 2, prec)
            info = nb.read_blob(conv.blob)
            for e in info["tensor_entries"]:
                want = code if e["name"] in names else nb.DTYPE_F32
                self.assertEqual(e["dtype"], want, (prec, e["name"]))
                self.assertEqual(e["scale_offset"] != 0, want in (4, 5))
                self.assertEqual(e["data_offset"] % 64, 0)
                self.assertEqual(e["scale_offset"] % 64, 0)
                st = nb.quantize(self.sd[e["name"]].numpy(), prec) if e["name"] in names else None
                if st is not None:
                    self.assertTrue(np.array_equal(info["stored"][e["name"]].raw, st.raw))
                    self.assertTrue(np.array_equal(info["tensors"][e["name"]], st.dequantize()))
                else:
                    self.assertTrue(np.array_equal(info["tensors"][e["name"]], self.sd[e["name"]].numpy()))
            # the requantize tool gives the same bytes as the converter
            from nemf_tools import quantize as nemf_quantize
            self.assertEqual(nemf_quantize.requantize(self.f32, prec), conv.blob, prec)

    def test_int16_head_keeps_the_local_head_and_its_block_in_int16(self):
        from nemf_tools import quantize as nemf_quantize
        conv = nemf_convert.build(self.sd, 128, 30.0, "smpl-male", precision="int8", int16_head=True)
        info = nb.read_blob(conv.blob)
        wide = set(nb.int16_head_tensors(info["arch"]))
        self.assertEqual(wide, {"mlp.7.fc.weight", "local_linear.0.weight"})
        names = set(nb.weight_tensor_names(info["arch"]))
        for e in info["tensor_entries"]:
            if e["name"] in names:
                self.assertEqual(nb.DTYPE_NAMES[e["dtype"]], "int16" if e["name"] in wide else "int8", e["name"])
                st = nb.quantize(self.sd[e["name"]].numpy(), "int16" if e["name"] in wide else "int8")
                self.assertTrue(np.array_equal(info["stored"][e["name"]].raw, st.raw), e["name"])
        self.assertIn("in int16", nemf_convert.format_summary(conv))
        # the re-storing tool writes the same bytes from the f32 blob
        f32 = nemf_convert.build(self.sd, 128, 30.0, "smpl-male").blob
        self.assertEqual(nemf_quantize.requantize(f32, "int8", int16_head=True), conv.blob)
        with self.assertRaises(nemf_convert.ConversionError):
            nemf_convert.build(self.sd, 128, 30.0, "smpl-male", precision="f16", int16_head=True)
        with self.assertRaises(nb.BlobError):
            nemf_quantize.requantize(f32, "int16", int16_head=True)

    def test_reader_rejects_bad_v2_blobs(self):
        blob = nemf_convert.build(self.sd, 128, 30.0, "smpl-male", precision="int8", latent_columns="inline").blob
        info = nb.read_blob(blob)
        toff = info["sections"]["TENS"][0]
        e = next(i for i, x in enumerate(info["tensor_entries"]) if x["name"] == "mlp.1.fc.weight")
        entry = toff + 16 + 96 * e
        soff = info["tensor_entries"][e]["scale_offset"]

        def patched(off, data):
            b = bytearray(blob)
            b[off:off + len(data)] = data
            struct.pack_into("<I", b, 24, nb.blob_crc(b))
            return bytes(b)
        with self.assertRaisesRegex(nb.BlobError, "row scale"):
            nb.read_blob(patched(soff + 8, struct.pack("<f", 0.0)))
        with self.assertRaisesRegex(nb.BlobError, "row scales"):
            nb.read_blob(patched(entry + 88, struct.pack("<Q", 0)))
        with self.assertRaisesRegex(nb.BlobError, "version 2"):
            nb.read_blob(patched(8, struct.pack("<I", 1)))
        bias = next(i for i, x in enumerate(info["tensor_entries"]) if x["name"] == "mlp.1.fc.bias")
        with self.assertRaisesRegex(nb.BlobError, "must be f32"):
            nb.read_blob(patched_bias_f16(blob, toff + 16 + 96 * bias), check_padding=False)

    def test_command_line_precision_and_quantize_tool(self):
        with tempfile.TemporaryDirectory() as d:
            pth = os.path.join(d, "m.pth")
            torch.save(self.sd, pth)
            out = os.path.join(d, "m.nemf")
            r = subprocess.run([*tool_runner.command("convert"), pth, "-o", out, "--precision", "int8"],
                               capture_output=True, text=True)
            self.assertEqual(r.returncode, 0, r.stderr)
            self.assertIn("format v3, weight matrices int8", r.stdout)  # latent columns apart by default
            r2 = subprocess.run([*tool_runner.command("convert"), pth, "-o", out + ".v2", "--precision", "int8",
                                 "--latent-columns", "inline"], capture_output=True, text=True)
            self.assertEqual(r2.returncode, 0, r2.stderr)
            self.assertIn("format v2, weight matrices int8", r2.stdout)
            f32 = os.path.join(d, "f.nemf")
            self.assertEqual(subprocess.run([*tool_runner.command("convert"), pth, "-o", f32]).returncode, 0)
            q = os.path.join(d, "q.nemf")
            r = subprocess.run([*tool_runner.command("quantize"), f32, "-o", q, "--precision", "int8"],
                               capture_output=True, text=True)
            self.assertEqual(r.returncode, 0, r.stderr)
            self.assertEqual(Path(q).read_bytes(), Path(out).read_bytes())
            r = subprocess.run([*tool_runner.command("quantize"), q, "-o", os.path.join(d, "qq.nemf"),
                                "--precision", "f16"], capture_output=True, text=True)
            self.assertEqual(r.returncode, 2)
            self.assertIn("already int8", r.stderr)


def patched_bias_f16(blob, entry):
    """The blob with one bias re-typed as f16 (data_size halved), resealed."""
    b = bytearray(blob)
    size = struct.unpack_from("<Q", b, entry + 80)[0]
    struct.pack_into("<I", b, entry + 48, 2)
    struct.pack_into("<Q", b, entry + 80, size // 2)
    struct.pack_into("<I", b, 24, nb.blob_crc(b))
    return bytes(b)


class TestLatentColumnsApart(unittest.TestCase):
    """Format version 3 (weights_format.md §4.1, layer flag bit 2): the committed v3 fixtures, the byte
    layout, the writer's and reader's refusals, and the tools' options."""

    V1 = FIXTURES / "small_v1.nemf"
    V3 = FIXTURES / "small_v3.nemf"

    def test_fixture_is_the_v1_model_with_the_latent_columns_apart(self):
        v1, v3 = nb.read_blob(self.V1.read_bytes()), nb.read_blob(self.V3.read_bytes())
        self.assertEqual(v3["header"]["format_version"], 3)
        self.assertEqual([l["flags"] for l in v3["arch"]["layers"]], [7] * 11)
        for name, a in v1["tensors"].items():
            self.assertTrue(np.array_equal(a, v3["tensors"][name]), name)
        # The stored bytes follow §4.1: columns [0, k) row-major, then [k, in) row-major.
        data = self.V3.read_bytes()
        for e in v3["tensor_entries"]:
            if e["name"] == "mlp.3.fc.weight":
                rows, cols = e["shape"]
                flat = np.frombuffer(data, "<f4", rows * cols, e["data_offset"])
        w, k = v1["tensors"]["mlp.3.fc.weight"], 32 + 14
        for r, c in ((0, 0), (5, 45), (5, 46), (31, 61), (17, 50)):
            i = r * k + c if c < k else rows * k + r * (cols - k) + (c - k)
            self.assertEqual(flat[i], w[r, c], (r, c))
        # Inline again: the v1 fixture, byte for byte.
        from nemf_tools import quantize as nemf_quantize
        self.assertEqual(nemf_quantize.requantize(self.V3.read_bytes(), "f32", latent_columns="inline"),
                         self.V1.read_bytes())
        self.assertEqual(nemf_quantize.requantize(self.V1.read_bytes(), "f32", latent_columns="apart"),
                         self.V3.read_bytes())

    def test_v3_fixtures_regenerate(self):
        with tempfile.TemporaryDirectory() as d:
            for name, extra, twin in (("small_v3", [], "small_v1"),
                                      ("small_v3_int8", ["--precision", "int8", "--calibrate", "none"], "small_v2_int8")):
                r = subprocess.run([*tool_runner.command("golden"), "--config", "small", "--seed", "7",
                                    "--latent-columns", "apart", "--out-dir", d, "--name", name, "--no-checkpoint"]
                                   + extra, cwd=d, capture_output=True, text=True, timeout=300)
                self.assertEqual(r.returncode, 0, r.stderr)
                with open(os.path.join(d, name + ".nemf"), "rb") as f:
                    self.assertEqual(f.read(), (FIXTURES / (name + ".nemf")).read_bytes(), name)
                # The same values as the v1 / v2 twin, so the same golden (both from the PyTorch reference).
                g3 = make_golden.read_golden(os.path.join(d, name + ".golden"))
                g1 = make_golden.read_golden(str(FIXTURES / (twin + ".golden")))
                for c1, c3 in zip(g1["cases"], g3["cases"]):
                    for key in ("local", "global", "positions"):
                        self.assertLessEqual(float(np.abs(c1[key] - c3[key]).max()), 1e-6, (name, key))

    def test_refusals(self):
        info = nb.read_blob(self.V1.read_bytes())
        tensors = [(e["name"], np.array(info["tensors"][e["name"]])) for e in info["tensor_entries"]]
        bad = nb.split_latent_columns(info["arch"])
        bad["layers"][0] = {"inputs": [nb.INPUT_ZL, nb.INPUT_PE], "flags": 7}
        with self.assertRaisesRegex(nb.BlobError, "apart"):
            nb.write_blob(bad, tensors)
        bad["layers"][0] = {"inputs": [nb.INPUT_PE], "flags": 7}
        with self.assertRaisesRegex(nb.BlobError, "apart"):
            nb.write_blob(bad, tensors)
        # A v3 blob relabelled as version 2 is refused by the reader.
        b = bytearray(self.V3.read_bytes())
        struct.pack_into("<I", b, 8, 2)
        struct.pack_into("<I", b, 24, nb.blob_crc(b))
        with self.assertRaisesRegex(nb.BlobError, "version 3"):
            nb.read_blob(bytes(b))
        struct.pack_into("<I", b, 8, 4)
        struct.pack_into("<I", b, 24, nb.blob_crc(b))
        with self.assertRaisesRegex(nb.BlobError, "format_version 4"):
            nb.read_blob(bytes(b))

    def test_converter_writes_v3_by_default_and_inline_on_request(self):
        sd = small_model().state_dict()
        apart = nemf_convert.build(sd, 128, 30.0, "none", joint_copies=[])
        inline = nemf_convert.build(sd, 128, 30.0, "none", joint_copies=[], latent_columns="inline")
        self.assertEqual(nb.read_blob(apart.blob)["header"]["format_version"], 3)
        self.assertEqual(nb.read_blob(inline.blob)["header"]["format_version"], 1)
        a, i = nb.read_blob(apart.blob)["tensors"], nb.read_blob(inline.blob)["tensors"]
        for name in i:
            self.assertTrue(np.array_equal(a[name], i[name]), name)
        self.assertNotEqual(apart.blob, inline.blob)
        with self.assertRaises(nemf_convert.ConversionError):
            nemf_convert.build(sd, 128, 30.0, "none", joint_copies=[], latent_columns="sideways")


if __name__ == "__main__":
    unittest.main()
