"""Our own PyTorch reference of the NeMF decoder (He et al., NeurIPS 2022) and its post-processing.

Written from the specification in design/nemf_reference.md (sections 0, 1, 6.1, 9.2, 11.1, Appendix A);
it contains none of the authors' code. Module and attribute names are the authors' ones, so that
``NeuralMotionField(...).state_dict()`` has exactly the keys of the authors' ``nemf.pth``
(``positional_encoding.frequencies``, ``mlp.{i}.fc.*``, ``mlp.{i}.norm_layer.*``,
``local_linear.0.*``, ``global_linear.0.*``).

Everything is float32 and CPU-only (the authors' hard-coded ``.cuda()`` is not reproduced).

Requires PyTorch; run with /usr/bin/python3 on this project's machines.
"""

import torch
import torch.nn as nn
import torch.nn.functional as F

__all__ = [
    "PositionalEncoding", "FCBlock", "NeuralMotionField",
    "rotation_6d_to_matrix", "matrix_to_rotation_6d", "global_to_local", "forward_kinematics", "decode_pose",
    "SMPL_JOINT_NAMES", "SMPL_PARENTS", "SMPL_MALE_OFFSETS", "SMPL_FEMALE_OFFSETS", "smpl_skeleton",
    "pe_width",
]

# ----------------------------------------------------------------------------------------------------
# Skeletons (the authors' conventions and Appendix A). SMPL joint order, metres, SMPL body frame (y up, +z facing).
# Row 0 is the BVH root offset; forward kinematics ignores it (root offset forced to 0).

SMPL_JOINT_NAMES = [
    "Pelvis", "L_Hip", "R_Hip", "Spine1", "L_Knee", "R_Knee", "Spine2", "L_Ankle", "R_Ankle", "Spine3",
    "L_Foot", "R_Foot", "Neck", "L_Collar", "R_Collar", "Head", "L_Shoulder", "R_Shoulder", "L_Elbow",
    "R_Elbow", "L_Wrist", "R_Wrist", "L_Hand", "R_Hand",
]

SMPL_PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21]

SMPL_MALE_OFFSETS = [
    (-0.002174, 0.972724, 0.028584),    # 0 Pelvis (ignored by FK)
    (0.058581, -0.082280, -0.017664),   # 1 L_Hip
    (-0.060310, -0.090513, -0.013543),  # 2 R_Hip
    (0.004439, 0.124404, -0.038385),    # 3 Spine1
    (0.043451, -0.386469, 0.008037),    # 4 L_Knee
    (-0.043257, -0.383688, -0.004843),  # 5 R_Knee
    (0.004488, 0.137956, 0.026820),     # 6 Spine2
    (-0.014790, -0.426874, -0.037428),  # 7 L_Ankle
    (0.019056, -0.420046, -0.034562),   # 8 R_Ankle
    (-0.002265, 0.056032, 0.002855),    # 9 Spine3
    (0.041054, -0.060286, 0.122042),    # 10 L_Foot
    (-0.034840, -0.062106, 0.130323),   # 11 R_Foot
    (-0.013390, 0.211635, -0.033468),   # 12 Neck
    (0.071702, 0.114000, -0.018898),    # 13 L_Collar
    (-0.082954, 0.112472, -0.023707),   # 14 R_Collar
    (0.010113, 0.088937, 0.050410),     # 15 Head
    (0.122921, 0.045205, -0.019046),    # 16 L_Shoulder
    (-0.113228, 0.046853, -0.008472),   # 17 R_Shoulder
    (0.255332, -0.015649, -0.022946),   # 18 L_Elbow
    (-0.260127, -0.014369, -0.031269),  # 19 R_Elbow
    (0.265709, 0.012698, -0.007375),    # 20 L_Wrist
    (-0.269108, 0.006794, -0.006027),   # 21 R_Wrist
    (0.086691, -0.010636, -0.015594),   # 22 L_Hand
    (-0.088754, -0.008652, -0.010107),  # 23 R_Hand
]

SMPL_FEMALE_OFFSETS = [
    (-0.000876, 0.909315, 0.027821),    # 0 Pelvis (ignored by FK)
    (0.071361, -0.089584, -0.008046),   # 1 L_Hip
    (-0.069012, -0.088960, -0.004796),  # 2 R_Hip
    (-0.002508, 0.103257, -0.022185),   # 3 Spine1
    (0.030669, -0.364209, -0.006689),   # 4 L_Knee
    (-0.036152, -0.370650, -0.009185),  # 5 R_Knee
    (0.003581, 0.127658, -0.001713),    # 6 Spine2
    (-0.011554, -0.383348, -0.043502),  # 7 L_Ankle
    (0.014029, -0.383638, -0.041892),   # 8 R_Ankle
    (0.002027, 0.049072, 0.027867),     # 9 Spine3
    (0.023338, -0.054645, 0.114370),    # 10 L_Foot
    (-0.022043, -0.046410, 0.117900),   # 11 R_Foot
    (-0.001963, 0.208243, -0.049765),   # 12 Neck
    (0.075298, 0.117780, -0.036875),    # 13 L_Collar
    (-0.077033, 0.115606, -0.041811),   # 14 R_Collar
    (0.003517, 0.062322, 0.050205),     # 15 Head
    (0.085317, 0.031739, -0.007293),    # 16 L_Shoulder
    (-0.089203, 0.032785, -0.009802),   # 17 R_Shoulder
    (0.251247, -0.011967, -0.027518),   # 18 L_Elbow
    (-0.245990, -0.013152, -0.020162),  # 19 R_Elbow
    (0.238019, 0.009007, 0.000044),     # 20 L_Wrist
    (-0.245177, 0.008622, -0.003532),   # 21 R_Wrist
    (0.079668, -0.009683, -0.013206),   # 22 L_Hand
    (-0.080400, -0.007248, -0.010419),  # 23 R_Hand
]


def smpl_skeleton(gender="male"):
    """The SMPL skeleton as a dict {names, parents, offsets, up} (up = 'z': AMASS world up axis)."""
    if gender == "male":
        offsets = SMPL_MALE_OFFSETS
    elif gender == "female":
        offsets = SMPL_FEMALE_OFFSETS
    else:
        raise ValueError("gender must be 'male' or 'female', not %r" % (gender,))
    return {
        "names": list(SMPL_JOINT_NAMES),
        "parents": list(SMPL_PARENTS),
        "offsets": [list(o) for o in offsets],
        "up": "z",
    }


# ----------------------------------------------------------------------------------------------------
# The field (the authors' PositionalEncoding and src/nemf/neural_motion.py).

def pe_width(bandwidth):
    """Width of the positional encoding: 2n, or 1 (raw t) when n = 0."""
    return 2 * bandwidth if bandwidth > 0 else 1


class PositionalEncoding(nn.Module):
    """PE(t) = [sin(t 2^0), cos(t 2^0), sin(t 2^1), cos(t 2^1), ...]: interleaved, no pi, t not included.

    ``frequencies`` is a persistent buffer (it is in the authors' state_dict). bandwidth 0 returns t itself.
    """

    def __init__(self, bandwidth=7):
        super().__init__()
        if bandwidth < 0:
            raise ValueError("bandwidth must be >= 0")
        self.bandwidth = int(bandwidth)
        self.register_buffer("frequencies", torch.tensor([2.0 ** i for i in range(self.bandwidth)],
                                                         dtype=torch.float32))

    @property
    def out_features(self):
        return pe_width(self.bandwidth)

    def forward(self, t):
        # t: (..., 1)
        if self.bandwidth == 0:
            return t
        f = t * self.frequencies                                    # (..., n); exact: powers of two
        return torch.stack((torch.sin(f), torch.cos(f)), dim=-1).flatten(-2)   # (..., 2n) interleaved


class FCBlock(nn.Module):
    """Linear -> [LayerNorm] -> ReLU. The authors' block adds its input only when in == out; NeMF's skip
    configurations never have that, and this reference refuses it."""

    def __init__(self, in_features, out_features, norm=True):
        super().__init__()
        assert in_features != out_features, "residual FCBlock (in == out) is not supported by this reference"
        self.fc = nn.Linear(in_features, out_features)
        if norm:
            self.norm_layer = nn.LayerNorm(out_features, eps=1e-5)
        else:
            self.norm_layer = None
        self.activation = nn.ReLU()

    def forward(self, x):
        x = self.fc(x)
        if self.norm_layer is not None:
            x = self.norm_layer(x)
        return self.activation(x)


class NeuralMotionField(nn.Module):
    """The NeMF decoder with skip connections (the authors' src/nemf/neural_motion.py).

    Layer 0 takes [PE, z_l]; layers 1..local_layer take [h, PE, z_l]; layers local_layer+1..num_layers-1
    take [h, PE, z_l, z_g]. The local head reads layer ``local_layer``, the global head the last layer.
    With local_z = global_z = 0 (single-motion "basic" model) the z terms vanish and only layers
    0..local_layer and the local head run; global is None.
    """

    def __init__(self, hidden, local_z, global_z, bandwidth=7, local_output=144, global_output=6,
                 norm_layer=True, num_layers=11, local_layer=7):
        super().__init__()
        if not (0 <= local_layer < num_layers):
            raise ValueError("need 0 <= local_layer < num_layers")
        self.hidden = int(hidden)
        self.local_z = int(local_z)
        self.global_z = int(global_z)
        self.num_layers = int(num_layers)
        self.local_layer = int(local_layer)
        self.positional_encoding = PositionalEncoding(bandwidth)
        pe = self.positional_encoding.out_features
        skip_in = pe + self.local_z
        layers = []
        for i in range(self.num_layers):
            if i == 0:
                width = skip_in
            elif i <= self.local_layer:
                width = hidden + skip_in
            else:
                width = hidden + skip_in + self.global_z
            layers.append(FCBlock(width, hidden, norm=norm_layer))
        self.mlp = nn.ModuleList(layers)
        self.local_linear = nn.Sequential(nn.Linear(hidden, local_output))
        self.global_linear = nn.Sequential(nn.Linear(hidden, global_output))

    def layer_inputs(self):
        """Per block, the input names in concatenation order (for documentation and tests)."""
        out = []
        for i in range(self.num_layers):
            names = [] if i == 0 else ["h"]
            names.append("PE")
            if self.local_z > 0:
                names.append("z_l")
            if i > self.local_layer and self.global_z > 0:
                names.append("z_g")
            out.append(names)
        return out

    def forward(self, t, z_l=None, z_g=None):
        """t: (B, T, 1); z_l: (B, local_z) or None; z_g: (B, global_z) or None.
        Returns (local (B, T, local_output), global (B, T, global_output) or None)."""
        if t.dim() != 3 or t.shape[-1] != 1:
            raise ValueError("t must have shape (B, T, 1)")
        B, T = t.shape[0], t.shape[1]
        pe = self.positional_encoding(t)
        if self.local_z > 0:
            if z_l is None:
                raise ValueError("this field needs z_l")
            skip_in = torch.cat([pe, z_l.unsqueeze(1).expand(B, T, z_l.shape[-1])], dim=-1)
        else:
            skip_in = pe
        h = self.mlp[0](skip_in)
        for i in range(1, self.local_layer + 1):
            h = self.mlp[i](torch.cat([h, skip_in], dim=-1))
        local = self.local_linear(h)
        if z_g is None:
            return local, None
        zg = z_g.unsqueeze(1).expand(B, T, z_g.shape[-1])
        g = h
        for i in range(self.local_layer + 1, self.num_layers):
            g = self.mlp[i](torch.cat([g, skip_in, zg], dim=-1))
        return local, self.global_linear(g)


# ----------------------------------------------------------------------------------------------------
# Post-processing (the authors' Architecture.decode and ForwardKinematicsLayer).

def rotation_6d_to_matrix(d6):
    """(..., 6) rows-6D -> (..., 3, 3). Gram-Schmidt with F.normalize (eps 1e-12); R has ROWS b1, b2, b3."""
    a1, a2 = d6[..., 0:3], d6[..., 3:6]
    b1 = F.normalize(a1, dim=-1)
    b2 = a2 - (b1 * a2).sum(-1, keepdim=True) * b1
    b2 = F.normalize(b2, dim=-1)
    b3 = torch.cross(b1, b2, dim=-1)
    return torch.stack((b1, b2, b3), dim=-2)


def matrix_to_rotation_6d(m):
    """(..., 3, 3) -> (..., 6): the first two rows, row-major [R00 R01 R02 R10 R11 R12]."""
    return m[..., :2, :].clone().reshape(m.shape[:-2] + (6,))


def global_to_local(G, parents):
    """Global (root-frame) rotations (..., J, 3, 3) -> local: L0 = G0, Lj = inv(G_parent(j)) @ Gj
    (a general matrix inverse, as the reference)."""
    J = G.shape[-3]
    if J == 1:
        return G.clone()
    par = list(parents[1:J])
    Lrest = torch.linalg.inv(G[..., par, :, :]) @ G[..., 1:, :, :]
    return torch.cat([G[..., :1, :, :], Lrest], dim=-3)


def forward_kinematics(R, parents, offsets):
    """Local rotations (..., J, 3, 3) -> (positions (..., J, 3), global transforms (..., J, 4, 4)).

    Homogeneous transforms as the reference: L_j = [[R_j, o_j], [0, 1]] with o_0 = 0; G_0 = L_0,
    G_j = G_parent(j) @ L_j; positions = G[:3, 3] / G[3, 3]."""
    J = R.shape[-3]
    off = torch.as_tensor(offsets, dtype=R.dtype).reshape(J, 3).clone()
    off[0] = 0.0
    batch = R.shape[:-3]
    L = torch.zeros(batch + (J, 4, 4), dtype=R.dtype)
    L[..., :3, :3] = R
    L[..., :3, 3] = off.expand(batch + (J, 3))
    L[..., 3, 3] = 1.0
    G = [L[..., 0, :, :]]
    for j in range(1, J):
        p = parents[j]
        if not (0 <= p < j):
            raise ValueError("parents must be topologically sorted")
        G.append(G[p] @ L[..., j, :, :])
    G = torch.stack(G, dim=-3)
    pos = G[..., :3, 3] / G[..., 3:4, 3]
    return pos, G


def decode_pose(local_raw, num_joints, root_transform=True, copies=None, parents=None, offsets=None):
    """Local-head output (..., C >= 6J) -> joint positions (..., J, 3) in the root-aligned body frame.

    Steps of the authors' Architecture.decode: rows-6D -> matrices; joint 0 := identity (root_transform); joint copies
    dst := src in order (default: J-2 <- J-4, J-1 <- J-3, the SMPL hands); global_to_local; FK.
    Default skeleton: SMPL male."""
    J = int(num_joints)
    if parents is None:
        parents = SMPL_PARENTS
    if offsets is None:
        offsets = SMPL_MALE_OFFSETS
    if copies is None:
        copies = [(J - 2, J - 4), (J - 1, J - 3)]
    if local_raw.shape[-1] < 6 * J:
        raise ValueError("local output has fewer than 6J channels")
    d6 = local_raw[..., : 6 * J].reshape(local_raw.shape[:-1] + (J, 6))
    G = rotation_6d_to_matrix(d6)
    if root_transform:
        G = G.clone()
        G[..., 0, :, :] = torch.eye(3, dtype=G.dtype)
    for dst, src in copies:
        G = G.clone()
        G[..., dst, :, :] = G[..., src, :, :]
    L = global_to_local(G, parents)
    pos, _ = forward_kinematics(L, parents, offsets)
    return pos
