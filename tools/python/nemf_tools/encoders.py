"""NeMF encoders (the authors' src/nemf/prior.py) in PyTorch, with the authors' module names, and their conversion into the
blob's encoder programs (weights_format.md §7).

* LocalEncoder: layers of SkeletonResidual, out = tanh(pool(GroupNorm(SkConv_k,s(x)) + SkConv_1,s(x))),
  masked convolutions with reflect padding, skeleton pooling matrices, then mu/logvar Linear over the
  channel-major flatten (the authors' SkeletonConv and LocalEncoder). Keys: layers.L.0.residual.0.{weight,mask,bias},
  layers.L.0.residual.1.{weight,bias}, layers.L.0.shortcut.{weight,mask,bias}, layers.L.0.common.0.weight,
  mu.*, logvar.*.
* GlobalEncoder: blocks out = r·tanh(Conv_k4,s2,p1(x)) + (1−r)·Conv_1(AvgPool_2(x)), r = 1/(k+2) for block k
  (the authors' GlobalEncoder). Keys: encoder.k.residual.0.*, encoder.k.shortcut.1.*, mu.*, logvar.*.
* skeleton_topology(): edge neighbour lists (distance ≤ d) and the SMPL pooling groups of the authors' src/nemf/skeleton.py.

Library use: local_encoder_program(state_dict, ...) / global_encoder_program(state_dict, ...) return
(program, tensors) for blob.write_blob(..., encoders={b"LENC": program, ...}).
"""

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

SMPL_PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21]

# SMPL pooling groups of the authors' src/nemf/skeleton.py (edge indices of each level's input topology).
SMPL_POOL_GROUPS = [
    [[0], [1, 4], [7, 10], [2, 5], [8, 11], [3], [6, 9], [12, 15], [13], [16, 18], [20, 22], [14], [17, 19], [21, 23]],
    [[0], [1, 2], [3, 4], [5, 6], [7], [8], [9, 10], [11], [12, 13]],
    [[0], [1], [2], [3], [4], [5, 6], [7, 8]],
]


class EncoderError(ValueError):
    """A state_dict that does not describe a supported encoder; the message names the key."""


# ----------------------------------------------------------------------------------------------- topology

def skeleton_topology(parents=SMPL_PARENTS, pool_groups=SMPL_POOL_GROUPS, distance=2):
    """Edge lists and neighbour lists per level. Level 0: edge 0 = (0, J) virtual, edge i = (parent[i], i).
    Each pooling group becomes an edge from its first edge's parent joint to its last edge's child joint.
    Returns a list of (edges, neighbours) for level 0 .. len(pool_groups)."""
    J = len(parents)
    edges = [(0, J)] + [(parents[i], i) for i in range(1, J)]
    levels = []
    for level in range(len(pool_groups) + 1):
        E = len(edges)
        inf = 10 ** 6
        d = [[0 if i == j else (1 if set(edges[i]) & set(edges[j]) else inf) for j in range(E)] for i in range(E)]
        for k in range(E):
            for i in range(E):
                for j in range(E):
                    if d[i][k] + d[k][j] < d[i][j]:
                        d[i][j] = d[i][k] + d[k][j]
        levels.append((list(edges), [[j for j in range(E) if d[i][j] <= distance] for i in range(E)]))
        if level < len(pool_groups):
            edges = [(edges[g[0]][0], edges[g[-1]][1]) for g in pool_groups[level]]
    return levels


def neighbour_mask(neighbours, in_per_edge, out_per_edge, kernel):
    """Mask (E·out, E·in, kernel): 1 where the input edge is a neighbour of the output edge (the authors' SkeletonConv)."""
    E = len(neighbours)
    m = torch.zeros(E * out_per_edge, E * in_per_edge, kernel)
    for o in range(E):
        for i in neighbours[o]:
            m[o * out_per_edge:(o + 1) * out_per_edge, i * in_per_edge:(i + 1) * in_per_edge, :] = 1.0
    return m


def pool_matrix(groups, num_edges, per_edge):
    """Mean-pooling matrix (len(groups)·C, E·C): row g·C + c averages channel c of the group's edges."""
    P = torch.zeros(len(groups) * per_edge, num_edges * per_edge)
    for g, group in enumerate(groups):
        for c in range(per_edge):
            for e in group:
                P[g * per_edge + c, e * per_edge + c] = 1.0 / len(group)
    return P


# ----------------------------------------------------------------------------------------------- modules

class SkeletonConv(nn.Module):
    """Masked Conv1d with explicit padding (the authors' SkeletonConv). Weight, mask and bias are parameters."""

    def __init__(self, mask, stride, padding, padding_mode="reflect"):
        super().__init__()
        cout, cin, k = mask.shape
        self.weight = nn.Parameter(torch.empty(cout, cin, k))
        nn.init.kaiming_uniform_(self.weight, a=5 ** 0.5)
        self.mask = nn.Parameter(mask.clone(), requires_grad=False)
        with torch.no_grad():
            self.weight.mul_(self.mask)
        self.bias = nn.Parameter(torch.empty(cout).uniform_(-1.0 / (cin * k) ** 0.5, 1.0 / (cin * k) ** 0.5))
        self.stride, self.padding, self.padding_mode = stride, padding, padding_mode

    def forward(self, x):
        if self.padding:
            mode = "constant" if self.padding_mode == "zeros" else self.padding_mode
            x = F.pad(x, (self.padding, self.padding), mode=mode)
        return F.conv1d(x, self.weight * self.mask, self.bias, self.stride)


class SkeletonPool(nn.Module):
    """Fixed mean-pooling over edges, applied over the channel axis: y = W·x per frame."""

    def __init__(self, matrix):
        super().__init__()
        self.weight = nn.Parameter(matrix.clone(), requires_grad=False)

    def forward(self, x):
        return torch.einsum("pc,bct->bpt", self.weight, x)


class SkeletonResidual(nn.Module):
    def __init__(self, mask, shortcut_mask, stride, kernel, pool=None, groups=8, padding_mode="reflect"):
        super().__init__()
        self.residual = nn.Sequential(SkeletonConv(mask, stride, (kernel - 1) // 2, padding_mode),
                                      nn.GroupNorm(groups, mask.shape[0]))
        self.shortcut = SkeletonConv(shortcut_mask, stride, 0, padding_mode)
        self.common = nn.Sequential(SkeletonPool(pool), nn.Tanh()) if pool is not None else nn.Sequential(nn.Tanh())

    def forward(self, x):
        return self.common(self.residual(x) + self.shortcut(x))


class LocalEncoder(nn.Module):
    """Body-motion encoder (the authors' LocalEncoder), any channel widths. Input (B, E0·C0, T), output (mu, logvar)."""

    def __init__(self, per_edge_channels=(15, 30, 60, 120, 240), z=1024, frames=128, kernel=4, stride=2, groups=8,
                 parents=SMPL_PARENTS, pool_groups=SMPL_POOL_GROUPS, distance=2):
        super().__init__()
        levels = skeleton_topology(parents, pool_groups, distance)
        layers = []
        level = 0
        t = frames
        for L in range(len(per_edge_channels) - 1):
            edges, neigh = levels[level]
            E = len(edges)
            cin, cout = per_edge_channels[L], per_edge_channels[L + 1]
            pool = None
            if level < len(pool_groups):
                pool = pool_matrix(pool_groups[level], E, cout)
            layers.append(nn.Sequential(SkeletonResidual(neighbour_mask(neigh, cin, cout, kernel),
                                                         neighbour_mask(neigh, cin, cout, 1), stride, kernel, pool,
                                                         groups)))
            if pool is not None:
                level += 1
            t = (t + 2 * ((kernel - 1) // 2) - kernel) // stride + 1
        self.layers = nn.ModuleList(layers)
        flat = len(levels[level][0]) * per_edge_channels[-1] * t
        self.mu = nn.Linear(flat, z)
        self.logvar = nn.Linear(flat, z)

    def forward(self, x):
        for layer in self.layers:
            x = layer(x)
        x = x.reshape(x.shape[0], -1)
        return self.mu(x), self.logvar(x)


class ResidualBlock(nn.Module):
    def __init__(self, cin, cout, ratio, kernel=4, stride=2):
        super().__init__()
        self.residual = nn.Sequential(nn.Conv1d(cin, cout, kernel, stride, (kernel - 1) // 2), nn.Tanh())
        self.shortcut = nn.Sequential(nn.AvgPool1d(stride), nn.Conv1d(cin, cout, 1))
        self.ratio = ratio

    def forward(self, x):
        return self.ratio * self.residual(x) + (1 - self.ratio) * self.shortcut(x)


class GlobalEncoder(nn.Module):
    """Root-orientation encoder (the authors' GlobalEncoder). Input (B, C0, T), output (mu, logvar)."""

    def __init__(self, channels=(6, 128, 256, 512, 512), z=256, frames=128, kernel=4, dropout=0.0):
        super().__init__()
        self.dropout = float(dropout)  # on the flattened features before mu/logvar, training only (no weights)
        self.encoder = nn.Sequential(*[ResidualBlock(channels[k], channels[k + 1], 1.0 / (k + 2), kernel)
                                       for k in range(len(channels) - 1)])
        t = frames
        for _ in range(len(channels) - 1):
            t = t // 2
        self.mu = nn.Linear(channels[-1] * t, z)
        self.logvar = nn.Linear(channels[-1] * t, z)

    def forward(self, x):
        x = self.encoder(x).reshape(x.shape[0], -1)
        if self.dropout > 0.0:
            x = F.dropout(x, self.dropout, self.training)
        return self.mu(x), self.logvar(x)


# ----------------------------------------------------------------------------------------------- conversion

def _get(sd, key, rank=None):
    if key not in sd:
        raise EncoderError("encoder state_dict lacks the key '%s'" % key)
    v = sd[key]
    if not torch.is_tensor(v) or not v.is_floating_point():
        raise EncoderError("encoder key '%s' is not a floating-point tensor" % key)
    v = v.detach().to(torch.float32).cpu()
    if rank is not None and v.dim() != rank:
        raise EncoderError("encoder key '%s' has shape %s, expected rank %d" % (key, tuple(v.shape), rank))
    if not torch.isfinite(v).all():
        raise EncoderError("encoder key '%s' has non-finite values" % key)
    return v


def _linear_out(sd, prefix, src, z_size, ops, tensors):
    w = _get(sd, "mu.weight", 2)
    b = _get(sd, "mu.bias", 1)
    if w.shape[0] != z_size or b.shape[0] != z_size:
        raise EncoderError("encoder key 'mu.weight' has %d rows, the decoder's latent has %d" % (w.shape[0], z_size))
    tensors += [(prefix + "mu.weight", w), (prefix + "mu.bias", b)]
    ops.append({"op": "linear_out", "src": src, "dst": src, "weight": prefix + "mu.weight", "bias": prefix + "mu.bias"})


def _input_stats(prefix, mean, std, channels, tensors):
    if mean is None:
        return None, None
    mean = torch.as_tensor(mean, dtype=torch.float32).reshape(-1)
    std = torch.as_tensor(std, dtype=torch.float32).reshape(-1)
    if mean.numel() != channels or std.numel() != channels or not (std > 0).all():
        raise EncoderError("input statistics need %d values and std > 0" % channels)
    tensors += [(prefix + "input_mean", mean), (prefix + "input_std", std)]
    return prefix + "input_mean", prefix + "input_std"


def _check_flatten(w_mu, channels, frames, what):
    if w_mu.shape[1] != channels * frames:
        raise EncoderError("encoder key 'mu.weight' has %d columns but %s gives %d channels x %d frames"
                           % (w_mu.shape[1], what, channels, frames))


def local_encoder_program(sd, z_size, frames=128, stride=2, padding_mode="reflect", groups=8, eps=1e-5,
                          mean=None, std=None, prefix="lenc."):
    """Converts a LocalEncoder state_dict. Masks are folded into the weights (exact: they are 0/1)."""
    tensors, ops = [], []
    num_layers = 0
    while "layers.%d.0.residual.0.weight" % num_layers in sd:
        num_layers += 1
    if num_layers == 0:
        raise EncoderError("encoder state_dict lacks the key 'layers.0.0.residual.0.weight'")
    w0 = _get(sd, "layers.0.0.residual.0.weight", 3)
    cin = w0.shape[1]
    mean_name, std_name = _input_stats(prefix, mean, std, cin, tensors)
    reflect = 1 if padding_mode == "reflect" else 0
    cur, t, c = 0, frames, cin
    for L in range(num_layers):
        base = "layers.%d.0." % L
        w = _get(sd, base + "residual.0.weight", 3)
        if w.shape[1] != c:
            raise EncoderError("encoder key '%sresidual.0.weight' takes %d channels, the previous layer gives %d"
                               % (base, w.shape[1], c))
        k = w.shape[2]
        mask = sd.get(base + "residual.0.mask")
        wm = w * _get(sd, base + "residual.0.mask", 3) if mask is not None else w
        sw = _get(sd, base + "shortcut.weight", 3)
        smask = sd.get(base + "shortcut.mask")
        swm = sw * _get(sd, base + "shortcut.mask", 3) if smask is not None else sw
        a, b2, d = [x for x in range(4) if x != cur][:3]
        names = {n: prefix + base + n for n in ("residual.0.weight", "residual.0.bias", "residual.1.weight",
                                                 "residual.1.bias", "shortcut.weight", "shortcut.bias")}
        tensors += [(names["residual.0.weight"], wm), (names["residual.0.bias"], _get(sd, base + "residual.0.bias", 1)),
                    (names["residual.1.weight"], _get(sd, base + "residual.1.weight", 1)),
                    (names["residual.1.bias"], _get(sd, base + "residual.1.bias", 1)),
                    (names["shortcut.weight"], swm), (names["shortcut.bias"], _get(sd, base + "shortcut.bias", 1))]
        pad = (k - 1) // 2
        ops += [{"op": "conv1d", "src": cur, "dst": a, "weight": names["residual.0.weight"],
                 "bias": names["residual.0.bias"], "p": [stride, pad, pad, reflect]},
                {"op": "group_norm", "src": a, "dst": a, "weight": names["residual.1.weight"],
                 "bias": names["residual.1.bias"], "p": [groups], "f": [eps]},
                {"op": "conv1d", "src": cur, "dst": b2, "weight": names["shortcut.weight"],
                 "bias": names["shortcut.bias"], "p": [stride, 0, 0, reflect]},
                {"op": "axpby", "src": b2, "dst": a, "f": [1.0, 1.0]}]
        c = w.shape[0]
        t = (t + 2 * pad - k) // stride + 1
        out = a
        if base + "common.0.weight" in sd:
            pool = _get(sd, base + "common.0.weight", 2)
            if pool.shape[1] != c:
                raise EncoderError("encoder key '%scommon.0.weight' pools %d channels, the layer gives %d"
                                   % (base, pool.shape[1], c))
            tensors.append((prefix + base + "common.0.weight", pool))
            ops.append({"op": "channel_mix", "src": a, "dst": d, "weight": prefix + base + "common.0.weight"})
            c = pool.shape[0]
            out = d
        ops.append({"op": "tanh", "src": out, "dst": out})
        cur = out
    _check_flatten(_get(sd, "mu.weight", 2), c, t, "the last layer")
    _linear_out(sd, prefix, cur, z_size, ops, tensors)
    program = {"input_channels": cin, "input_frames": frames, "num_buffers": 4, "output_size": z_size,
               "input_mean": mean_name, "input_std": std_name, "ops": ops}
    return program, tensors


def global_encoder_program(sd, z_size, frames=128, mean=None, std=None, prefix="genc."):
    """Converts a GlobalEncoder state_dict (block k mixes with r = 1/(k+2), the authors' GlobalEncoder)."""
    tensors, ops = [], []
    blocks = 0
    while "encoder.%d.residual.0.weight" % blocks in sd:
        blocks += 1
    if blocks == 0:
        raise EncoderError("encoder state_dict lacks the key 'encoder.0.residual.0.weight'")
    cin = _get(sd, "encoder.0.residual.0.weight", 3).shape[1]
    mean_name, std_name = _input_stats(prefix, mean, std, cin, tensors)
    cur, t, c = 0, frames, cin
    for k in range(blocks):
        base = "encoder.%d." % k
        w = _get(sd, base + "residual.0.weight", 3)
        sw = _get(sd, base + "shortcut.1.weight", 3)
        if w.shape[1] != c or sw.shape[1] != c or sw.shape[2] != 1 or sw.shape[0] != w.shape[0]:
            raise EncoderError("encoder key '%sresidual.0.weight' / 'shortcut.1.weight' do not chain (%s, %s)"
                               % (base, tuple(w.shape), tuple(sw.shape)))
        kernel = w.shape[2]
        a, b2, d = [x for x in range(4) if x != cur][:3]
        n = {s: prefix + base + s for s in ("residual.0.weight", "residual.0.bias", "shortcut.1.weight",
                                             "shortcut.1.bias")}
        tensors += [(n["residual.0.weight"], w), (n["residual.0.bias"], _get(sd, base + "residual.0.bias", 1)),
                    (n["shortcut.1.weight"], sw), (n["shortcut.1.bias"], _get(sd, base + "shortcut.1.bias", 1))]
        r = 1.0 / (k + 2)
        pad = (kernel - 1) // 2
        ops += [{"op": "conv1d", "src": cur, "dst": a, "weight": n["residual.0.weight"], "bias": n["residual.0.bias"],
                 "p": [2, pad, pad, 0]},
                {"op": "tanh", "src": a, "dst": a},
                {"op": "avg_pool", "src": cur, "dst": b2, "p": [2]},
                {"op": "conv1d", "src": b2, "dst": d, "weight": n["shortcut.1.weight"], "bias": n["shortcut.1.bias"],
                 "p": [1, 0, 0, 0]},
                {"op": "axpby", "src": d, "dst": a, "f": [r, 1.0 - r]}]
        c = w.shape[0]
        t_res = (t + 2 * pad - kernel) // 2 + 1
        if t_res != t // 2:
            raise EncoderError("encoder key '%sresidual.0.weight': kernel %d does not halve %d frames" % (base, kernel, t))
        t = t_res
        cur = a
    _check_flatten(_get(sd, "mu.weight", 2), c, t, "the last block")
    _linear_out(sd, prefix, cur, z_size, ops, tensors)
    program = {"input_channels": cin, "input_frames": frames, "num_buffers": 4, "output_size": z_size,
               "input_mean": mean_name, "input_std": std_name, "ops": ops}
    return program, tensors


def as_numpy_tensors(tensors):
    return [(name, t.numpy() if torch.is_tensor(t) else np.asarray(t)) for name, t in tensors]
