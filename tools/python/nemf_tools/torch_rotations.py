"""Rotation arithmetic on torch tensors shared by the trainers and the PyTorch references (train, direct, fit,
latent): rows-6D to matrices, the geodesic angle, matrices <-> w-first unit quaternions, shortest-arc slerp.
The numpy twins for data preparation are in motion.py; the C++ runtime's are include/nemf/rotations.hpp."""
import torch

from . import reference as ref


def six_to_mat(x):
    """(..., 6) rows-6D -> (..., 3, 3) (reference.rotation_6d_to_matrix: the authors' Gram-Schmidt)."""
    return ref.rotation_6d_to_matrix(x)


def geodesic(a, b):
    """Angle (radians) between rotation batches (..., 3, 3): acos((tr(a b^T) - 1) / 2), the argument clamped at
    ±(1 − 1e-7) as the authors' src/nemf/losses.py."""
    c = ((a * b).sum((-1, -2)) - 1.0) * 0.5
    return torch.acos(c.clamp(-1 + 1e-7, 1 - 1e-7))


def mat_to_quat(m):
    """Rotation matrices (..., 3, 3) -> unit quaternions (..., 4), w-first, w >= 0 (Shepperd's four branches,
    chosen per element as motion.mat_to_quat)."""
    r = m.reshape(m.shape[:-2] + (9,))
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = [r[..., k] for k in range(9)]
    tr = r00 + r11 + r22
    def branch(s, w, x, y, z):
        return torch.stack([w, x, y, z], dim=-1) / s.unsqueeze(-1)
    s0 = torch.sqrt((tr + 1.0).clamp(min=1e-12)) * 2.0
    s1 = torch.sqrt((1.0 + r00 - r11 - r22).clamp(min=1e-12)) * 2.0
    s2 = torch.sqrt((1.0 + r11 - r00 - r22).clamp(min=1e-12)) * 2.0
    s3 = torch.sqrt((1.0 + r22 - r00 - r11).clamp(min=1e-12)) * 2.0
    q0 = branch(s0, 0.25 * s0 * s0, r21 - r12, r02 - r20, r10 - r01)
    q1 = branch(s1, r21 - r12, 0.25 * s1 * s1, r01 + r10, r02 + r20)
    q2 = branch(s2, r02 - r20, r01 + r10, 0.25 * s2 * s2, r12 + r21)
    q3 = branch(s3, r10 - r01, r02 + r20, r12 + r21, 0.25 * s3 * s3)
    c0 = (tr > 0).unsqueeze(-1)
    c1 = ((r00 > r11) & (r00 > r22)).unsqueeze(-1)
    c2 = (r11 > r22).unsqueeze(-1)
    q = torch.where(c0, q0, torch.where(c1, q1, torch.where(c2, q2, q3)))
    q = q / q.norm(dim=-1, keepdim=True)
    return torch.where(q[..., :1] < 0, -q, q)


def quat_to_mat(q):
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    m = torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                     2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                     2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], dim=-1)
    return m.reshape(q.shape[:-1] + (3, 3))


def quat_slerp(a, b, u):
    """Shortest-arc slerp of unit quaternions (..., 4), u (...,); nlerp when |dot| > 0.9999."""
    d = (a * b).sum(-1, keepdim=True)
    b = torch.where(d < 0, -b, b)
    d = d.abs().clamp(max=1.0)
    u = u.unsqueeze(-1)
    th = torch.acos(d)
    near = d > 0.9999
    sn = torch.where(near, torch.ones_like(th), torch.sin(th))
    wa = torch.where(near, 1.0 - u, torch.sin((1.0 - u) * th) / sn)
    wb = torch.where(near, u, torch.sin(u * th) / sn)
    q = wa * a + wb * b
    return q / q.norm(dim=-1, keepdim=True)
