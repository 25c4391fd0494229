"""Motion preparation in Python (numpy, float64): the twin of tools/motion/motion_prep.hpp.

BVH reading, Euler channels to rotation matrices (file channel order), T-pose frame drop,
resampling (slerp rotations, linear translations, at t = i / fps), the CMU joint subset with exact
folding of constant joints, metres, and the authors' encoder features (dump_amass2pytroch) with their normalisation statistics.
tools/motion/README.md documents the choices; tests/tools/python/test_motion.py checks this module
against the C++ one.

    /usr/bin/python3 -m nemf_tools.motion features CLIP.bvh -o features.npz [--fps 30]
    /usr/bin/python3 -m nemf_tools.motion compare CLIP.bvh features_cpp.txt [--tol 1e-5]
"""

import argparse
import math
import sys

import numpy as np

CMU_SUBSET = ["Hips", "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase", "RightUpLeg", "RightLeg",
              "RightFoot", "RightToeBase", "LowerBack", "Spine", "Spine1", "Neck", "Neck1", "Head",
              "LeftArm", "LeftForeArm", "LeftHand", "RightArm", "RightForeArm", "RightHand"]
# Reference CONTACTS_IDX order: L_Ankle, R_Ankle, L_Foot, R_Foot, L_Wrist, R_Wrist, L_Knee, R_Knee.
CMU_CONTACT_JOINTS = ["LeftFoot", "RightFoot", "LeftToeBase", "RightToeBase", "LeftHand", "RightHand",
                      "LeftLeg", "RightLeg"]
# Left/right partners of the subset (mirroring across the body's x = 0 plane: +x is toward the left hip).
CMU_MIRROR_PAIRS = [("LeftUpLeg", "RightUpLeg"), ("LeftLeg", "RightLeg"), ("LeftFoot", "RightFoot"),
                    ("LeftToeBase", "RightToeBase"), ("LeftArm", "RightArm"), ("LeftForeArm", "RightForeArm"),
                    ("LeftHand", "RightHand")]
CONTACT_HEIGHTS = [0.08, 0.08, 0.04, 0.04, 0.08, 0.08, 0.10, 0.10]
CONTACT_SPEED = 0.15  # m/s
CMU_UNIT_TO_METRES = 0.0254 / 0.45  # CMU ASF "units: length 0.45" (inches / 0.45)
FEATURE_KEYS = ["root_orient", "rotmat", "rot6d", "angular", "pos", "global_xform", "velocity",
                "trans", "root_vel", "height", "contacts"]
CHANNELS = ["xposition", "yposition", "zposition", "xrotation", "yrotation", "zrotation"]


class BVHError(ValueError):
    pass


class Clip:
    """A parsed BVH file: joints (name, parent, offset, channels, end_site), frame_time, motion."""

    def __init__(self):
        self.names, self.parents, self.offsets, self.channels, self.end_sites = [], [], [], [], []
        self.frame_time = 0.0
        self.motion = np.zeros((0, 0))

    @property
    def num_channels(self):
        return sum(len(c) for c in self.channels)


def parse_bvh(text):
    """Parses BVH text; raises BVHError("line N: ...") on malformed input."""
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")
    toks = [(no, t) for no, line in enumerate(lines, 1) for t in line.split()]
    pos = [0]

    def nxt():
        if pos[0] >= len(toks):
            raise BVHError("line %d: unexpected end of file" % (len(lines)))
        pos[0] += 1
        return toks[pos[0] - 1]

    def num(tok):
        no, t = tok
        try:
            v = float(t)
        except ValueError:
            raise BVHError("line %d: bad number '%s'" % (no, t))
        if not math.isfinite(v):
            raise BVHError("line %d: bad number '%s'" % (no, t))
        return v

    clip = Clip()
    no, t = nxt()
    if t.upper() != "HIERARCHY":
        raise BVHError("line %d: expected HIERARCHY" % no)
    stack = []
    no, t = nxt()
    while True:
        u = t.upper()
        if not stack and u == "MOTION":
            break
        if u in ("ROOT", "JOINT"):
            if (not stack) != (u == "ROOT"):
                raise BVHError("line %d: misplaced %s" % (no, t))
            if stack and stack[-1] == -2:
                raise BVHError("line %d: joint inside an End Site" % no)
            _, name = nxt()
            clip.names.append(name)
            clip.parents.append(stack[-1] if stack else -1)
            clip.end_sites.append(None)
            no, t = nxt()
            if t != "{":
                raise BVHError("line %d: expected '{'" % no)
            no, t = nxt()
            if t.upper() != "OFFSET":
                raise BVHError("line %d: expected OFFSET" % no)
            clip.offsets.append([num(nxt()) for _ in range(3)])
            chans = []
            no, t = nxt()
            if t.upper() == "CHANNELS":
                cno, c = nxt()
                if not c.isdigit() or int(c) > 6:
                    raise BVHError("line %d: bad CHANNELS count" % cno)
                for _ in range(int(c)):
                    cno, c = nxt()
                    if c.lower() not in CHANNELS or CHANNELS.index(c.lower()) in chans:
                        raise BVHError("line %d: bad channel '%s'" % (cno, c))
                    chans.append(CHANNELS.index(c.lower()))
                no, t = nxt()
            clip.channels.append(chans)
            stack.append(len(clip.names) - 1)
            continue
        if not stack:
            raise BVHError("line %d: expected ROOT or MOTION" % no)
        if u == "END":
            j = stack[-1]
            if j == -2 or nxt()[1].upper() != "SITE" or nxt()[1] != "{" or nxt()[1].upper() != "OFFSET":
                raise BVHError("line %d: bad End Site" % no)
            e = [num(nxt()) for _ in range(3)]
            if clip.end_sites[j] is None:
                clip.end_sites[j] = e
            stack.append(-2)
            no, t = nxt()
            continue
        if t == "}":
            stack.pop()
            no, t = nxt()
            continue
        raise BVHError("line %d: unexpected '%s'" % (no, t))
    if not clip.names:
        raise BVHError("line %d: no joints" % no)
    no, t = nxt()
    if t.lower() == "frames:":
        no, t = nxt()
    elif t.lower().startswith("frames:"):
        t = t[7:]
    else:
        raise BVHError("line %d: expected Frames:" % no)
    if not t.isdigit():
        raise BVHError("line %d: bad frame count" % no)
    frames = int(t)
    if nxt()[1].lower() != "frame":
        raise BVHError("line %d: expected Frame Time:" % no)
    no, t = nxt()
    if t.lower() == "time:":
        no, t = nxt()
    elif t.lower().startswith("time:"):
        t = t[5:]
    else:
        raise BVHError("line %d: expected Time:" % no)
    clip.frame_time = num((no, t))
    if clip.frame_time < 0:
        raise BVHError("line %d: bad frame time" % no)
    nc = clip.num_channels
    rows = []
    for line_no in range(no + 1, len(lines) + 1):
        fields = lines[line_no - 1].split()
        if not fields:
            continue
        if len(rows) == frames:
            raise BVHError("line %d: more motion data than Frames: %d" % (line_no, frames))
        if len(fields) != nc:
            raise BVHError("line %d: frame %d has %d values, expected %d" % (line_no, len(rows), len(fields), nc))
        rows.append([num((line_no, f)) for f in fields])
    if len(rows) != frames:
        raise BVHError("line %d: end of file after %d of %d frames" % (len(lines), len(rows), frames))
    clip.motion = np.array(rows, dtype=np.float64).reshape(frames, nc)
    return clip


def read_bvh(path):
    with open(path, "rb") as f:
        return parse_bvh(f.read().decode("latin-1"))


def write_bvh(clip, precision=9):
    out = ["HIERARCHY"]
    g = lambda v: "%.*g" % (precision, v)  # noqa: E731
    children = {j: [] for j in range(-1, len(clip.names))}
    for j, p in enumerate(clip.parents):
        children[p].append(j)

    def emit(j, d):
        ind = "\t" * d
        out.append(ind + ("ROOT " if clip.parents[j] < 0 else "JOINT ") + clip.names[j])
        out.append(ind + "{")
        out.append(ind + "\tOFFSET " + " ".join(g(v) for v in clip.offsets[j]))
        if clip.channels[j]:
            out.append(ind + "\tCHANNELS %d " % len(clip.channels[j]) +
                       " ".join(CHANNELS[c].capitalize() for c in clip.channels[j]))
        for c in children[j]:
            emit(c, d + 1)
        if clip.end_sites[j] is not None:
            out.extend([ind + "\tEnd Site", ind + "\t{", ind + "\t\tOFFSET " + " ".join(g(v) for v in clip.end_sites[j]),
                        ind + "\t}"])
        out.append(ind + "}")

    for r in children[-1]:
        emit(r, 0)
    out += ["MOTION", "Frames: %d" % clip.motion.shape[0], "Frame Time: " + g(clip.frame_time)]
    out += [" ".join(g(v) for v in row) for row in clip.motion]
    return "\n".join(out) + "\n"


# ---------------------------------------------------------------------------------------------
def axis_rotation(axis, deg):
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    m = np.zeros(np.shape(deg) + (3, 3))
    m[..., axis, axis] = 1.0
    i, j = (axis + 1) % 3, (axis + 2) % 3
    m[..., i, i] = c
    m[..., i, j] = -s
    m[..., j, i] = s
    m[..., j, j] = c
    return m


def frame_rate(frame_time):
    f = 1.0 / frame_time
    r = round(f)
    return float(r) if r > 0 and abs(f - r) < 1e-3 * r else f


class Poses:
    """Local rotations (T,J,3,3) and translations (T,J,3) on a skeleton (names, parents, offsets)."""

    def __init__(self, names, parents, offsets, fps, rot, trans):
        self.names, self.parents = list(names), list(parents)
        self.offsets = np.asarray(offsets, dtype=np.float64)
        self.fps, self.rot, self.trans = fps, rot, trans

    @property
    def frames(self):
        return self.rot.shape[0]


def to_poses(clip):
    """R = R_c1(a1) R_c2(a2) R_c3(a3) for the rotation channels in file order (degrees); position
    channels replace the matching OFFSET components."""
    T, J = clip.motion.shape[0], len(clip.names)
    rot = np.tile(np.eye(3), (T, J, 1, 1))
    trans = np.tile(np.asarray(clip.offsets, dtype=np.float64), (T, 1, 1))
    col = 0
    for j, chans in enumerate(clip.channels):
        for c in chans:
            v = clip.motion[:, col]
            col += 1
            if c >= 3:
                rot[:, j] = rot[:, j] @ axis_rotation(c - 3, v)
            else:
                trans[:, j, c] = v
    return Poses(clip.names, clip.parents, clip.offsets, frame_rate(clip.frame_time), rot, trans)


def drop_frames(p, first):
    return Poses(p.names, p.parents, p.offsets, p.fps, p.rot[first:], p.trans[first:])


def mat_to_quat(m):
    """Shepperd's method, w-first, w >= 0: the same branches as motion_prep.hpp."""
    q = np.zeros(m.shape[:-2] + (4,))
    for idx in np.ndindex(m.shape[:-2]):
        r = m[idx].reshape(9)
        tr = r[0] + r[4] + r[8]
        if tr > 0.0:
            s = math.sqrt(tr + 1.0) * 2.0
            w, x, y, z = 0.25 * s, (r[7] - r[5]) / s, (r[2] - r[6]) / s, (r[3] - r[1]) / s
        elif r[0] > r[4] and r[0] > r[8]:
            s = math.sqrt(1.0 + r[0] - r[4] - r[8]) * 2.0
            w, x, y, z = (r[7] - r[5]) / s, 0.25 * s, (r[1] + r[3]) / s, (r[2] + r[6]) / s
        elif r[4] > r[8]:
            s = math.sqrt(1.0 + r[4] - r[0] - r[8]) * 2.0
            w, x, y, z = (r[2] - r[6]) / s, (r[1] + r[3]) / s, 0.25 * s, (r[5] + r[7]) / s
        else:
            s = math.sqrt(1.0 + r[8] - r[0] - r[4]) * 2.0
            w, x, y, z = (r[3] - r[1]) / s, (r[2] + r[6]) / s, (r[5] + r[7]) / s, 0.25 * s
        n = math.sqrt(w * w + x * x + y * y + z * z) * (-1.0 if w < 0 else 1.0)
        q[idx] = (w / n, x / n, y / n, z / n)
    return q


def quat_to_mat(q):
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    m = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                  2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                  2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1)
    return m.reshape(q.shape[:-1] + (3, 3))


def slerp(a, b, u):
    """Shortest-arc slerp of unit quaternions (..., 4); nlerp when dot > 0.9999."""
    d = np.sum(a * b, axis=-1, keepdims=True)
    b = np.where(d < 0, -b, b)
    d = np.abs(d)
    th = np.arccos(np.clip(d, -1.0, 1.0))
    s = np.sin(th)
    near = d > 0.9999
    safe = np.where(near, 1.0, s)
    wa = np.where(near, 1.0 - u, np.sin((1.0 - u) * th) / safe)
    wb = np.where(near, u, np.sin(u * th) / safe)
    q = wa * a + wb * b
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def resample(p, fps):
    """t_i = i / fps; x = i * src_fps / fps; slerp rotations / lerp translations between floor(x)
    and floor(x) + 1; u = 0 copies the frame."""
    T = p.frames
    duration = (T - 1) / p.fps
    n = int(math.floor(duration * fps + 1e-9)) + 1
    rot = np.zeros((n,) + p.rot.shape[1:])
    trans = np.zeros((n,) + p.trans.shape[1:])
    for i in range(n):
        x = i * p.fps / fps
        k = int(math.floor(x))
        u = x - k
        if k >= T - 1:
            k, u = T - 1, 0.0
        if u == 0.0:
            rot[i], trans[i] = p.rot[k], p.trans[k]
            continue
        q = slerp(mat_to_quat(p.rot[k]), mat_to_quat(p.rot[k + 1]), u)
        rot[i] = quat_to_mat(q)
        trans[i] = (1.0 - u) * p.trans[k] + u * p.trans[k + 1]
    return Poses(p.names, p.parents, p.offsets, fps, rot, trans)


def select_joints(p, keep, rename=None):
    """Keeps the joints `keep`, in that order (a kept joint's nearest kept ancestor must come before it,
    and exactly one kept joint has none: the new root); folds the dropped joints between a kept joint and
    its kept ancestor (or above the new root) into it; raises ValueError naming a missing joint, or a
    dropped joint that makes a kept joint's offset vary over frames. rename: the new names (default keep)."""
    for n in keep:
        if n not in p.names:
            raise ValueError("the clip has no joint '%s'" % n)
    idx = [p.names.index(n) for n in keep]
    new = {j: i for i, j in enumerate(idx)}
    scale = max(1.0, float(np.abs(p.offsets).max()))
    rot = np.zeros((p.frames, len(idx), 3, 3))
    trans = np.zeros((p.frames, len(idx), 3))
    parents, offsets = [], []
    for k, j in enumerate(idx):
        path = []
        a = p.parents[j]
        while a >= 0 and a not in new:
            path.insert(0, a)
            a = p.parents[a]
        if a >= 0 and new[a] >= k:
            raise ValueError("joint '%s' is listed before its parent '%s'" % (p.names[j], p.names[a]))
        if a < 0 and k != 0:
            raise ValueError("joint '%s' has no kept ancestor: the first joint must be the root of the others"
                             % p.names[j])
        R = np.tile(np.eye(3), (p.frames, 1, 1))
        t = np.zeros((p.frames, 3))
        for d in path + [j]:
            t = t + np.einsum("fij,fj->fi", R, p.trans[:, d])
            R = R @ p.rot[:, d]
        rot[:, k], trans[:, k] = R, t
        parents.append(new[a] if a >= 0 else -1)
        if k == 0:
            offsets.append([0.0, 0.0, 0.0])
        else:
            if np.abs(t - t[0]).max() > 1e-9 * scale:
                if not path:
                    raise ValueError("joint '%s' has position channels that change: only the root may move; the map "
                                     "expects a fixed offset" % p.names[j])
                raise ValueError("joint '%s' moves relative to its kept parent: keep '%s'" % (p.names[j], p.names[path[-1]]))
            offsets.append(list(t[0]))
    names = list(rename) if rename is not None else [p.names[j] for j in idx]
    return Poses(names, parents, offsets, p.fps, rot, trans)


def scale_lengths(p, factor):
    return Poses(p.names, p.parents, p.offsets * factor, p.fps, p.rot, p.trans * factor)


def world_positions(p):
    T, J = p.rot.shape[:2]
    G = np.zeros((T, J, 3, 3))
    P = np.zeros((T, J, 3))
    for j, a in enumerate(p.parents):
        if a < 0:
            G[:, j], P[:, j] = p.rot[:, j], p.trans[:, j]
        else:
            G[:, j] = G[:, a] @ p.rot[:, j]
            P[:, j] = P[:, a] + np.einsum("fij,fj->fi", G[:, a], p.trans[:, j])
    return P


def linear_velocity(x, dt):
    """Forward difference at frame 0, central in the middle, backward at the end (the authors' dump_amass2pytroch)."""
    v = np.zeros_like(x)
    if x.shape[0] < 2:
        return v
    v[0] = (x[1] - x[0]) / dt
    v[-1] = (x[-1] - x[-2]) / dt
    v[1:-1] = (x[2:] - x[:-2]) / (2 * dt)
    return v


def compute_features(p, up_axis=1, contact_joints=CMU_CONTACT_JOINTS, contact_heights=CONTACT_HEIGHTS,
                     contact_speed=CONTACT_SPEED, floor_height=None, floor_joints=("LeftToeBase", "RightToeBase")):
    """The authors' encoder features (dump_amass2pytroch). floor_height None: estimated per clip as the 5th percentile (lower
    nearest rank) of the floor joints' heights over all frames (motion_prep.hpp does the same)."""
    T, J = p.rot.shape[:2]
    dt = 1.0 / p.fps
    Rr = p.rot[:, 0]
    tr = p.trans[:, 0]
    rotmat = p.rot.copy()
    rotmat[:, 0] = np.eye(3)  # unified orientation
    G = np.zeros((T, J, 3, 3))
    pos = np.zeros((T, J, 3))
    for j, a in enumerate(p.parents):
        if a < 0:
            G[:, j] = rotmat[:, j]
        else:
            G[:, j] = G[:, a] @ rotmat[:, j]
            pos[:, j] = pos[:, a] + G[:, a] @ p.offsets[j]
    world = np.einsum("fij,fkj->fki", Rr, pos) + tr[:, None, :]
    dR = linear_velocity(rotmat, dt)
    W = dR @ np.swapaxes(rotmat, -1, -2)
    angular = np.stack([(W[..., 2, 1] - W[..., 1, 2]) / 2, (W[..., 0, 2] - W[..., 2, 0]) / 2,
                        (W[..., 1, 0] - W[..., 0, 1]) / 2], axis=-1)
    height = world[..., up_axis]
    if floor_height is None:
        hs = np.sort(np.concatenate([height[:, p.names.index(n)] for n in floor_joints]))
        floor_height = float(hs[int(math.floor(0.05 * (hs.size - 1)))])
    cj = [p.names.index(n) for n in contact_joints]
    speed = np.linalg.norm(linear_velocity(world, dt)[:, cj], axis=-1)
    contacts = ((speed < contact_speed) & (height[:, cj] - floor_height < np.asarray(contact_heights))).astype(np.float64)
    six = lambda m: m[..., :2, :].reshape(m.shape[:-2] + (6,))  # noqa: E731  rows-6D
    return {
        "root_orient": six(Rr), "rotmat": rotmat, "rot6d": six(rotmat), "angular": angular, "pos": pos,
        "global_xform": six(G), "velocity": linear_velocity(pos, dt), "trans": tr.copy(),
        "root_vel": linear_velocity(tr, dt), "height": height, "contacts": contacts,
        "floor_height": floor_height,
    }


def normalisation_stats(feature_sets):
    """Per key: mean and population std over all frames of all clips; std exactly 0 -> 1."""
    mean, std = {}, {}
    for k in FEATURE_KEYS:
        x = np.concatenate([f[k] for f in feature_sets], axis=0)
        m = x.mean(axis=0)
        s = np.sqrt(((x - m) ** 2).mean(axis=0))
        s[s == 0.0] = 1.0
        mean[k], std[k] = m, s
    return mean, std


def mirror_poses(p, pairs=CMU_MIRROR_PAIRS, axis=0):
    """Left-right mirror image of a motion (data augmentation): the world and body plane `axis` = 0 is
    flipped, M = diag(±1) with -1 on `axis`; joint j takes its partner's rotation conjugated by M
    (R'_j = M R_m(j) M) and translation M t_m(j). The skeleton offsets stay the clip's own, so features
    computed from the result are those of a consistent motion on this skeleton (exactly the mirror image
    when the skeleton is symmetric). Raises ValueError when the pairs do not map the hierarchy onto itself."""
    partner = list(range(len(p.names)))
    for a, b in pairs:
        i, j = p.names.index(a), p.names.index(b)
        partner[i], partner[j] = j, i
    for j, par in enumerate(p.parents):
        if (par < 0) != (p.parents[partner[j]] < 0) or (par >= 0 and p.parents[partner[j]] != partner[par]):
            raise ValueError("mirror pairs do not preserve the hierarchy at joint '%s'" % p.names[j])
    sign = np.ones(3)
    sign[axis] = -1.0
    M = np.diag(sign)
    rot = M @ p.rot[:, partner] @ M
    trans = p.trans[:, partner] * sign
    return Poses(p.names, p.parents, p.offsets, p.fps, rot, trans)


def _geodesic_deg(A, B):
    """Angle (degrees) of A^T B for stacks of rotation matrices."""
    c = (np.einsum("...ij,...ij->...", A, B) - 1.0) * 0.5
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


# Joints that cannot turn half a turn about their own bone (ankles, wrists): untwist_half_turns' default.
CMU_UNTWIST_JOINTS = ["LeftFoot", "RightFoot", "LeftHand", "RightHand"]


def untwist_half_turns(p, joints=CMU_UNTWIST_JOINTS):
    """Removes half turns about a joint's own bone that some captures carry (a foot turned about 180 deg about
    its ankle-to-toe axis: the joint positions are the same either way, the rotations are not). For each of
    `joints` with one child (axis: the child's offset) or none (axis: its own offset), and
    for every frame, the local rotation is either kept or multiplied by T, the half turn about that axis.
    A child that is a leaf (the toe under an ankle) turns with it: in these captures the whole end segment is
    turned, its local rotation is ordinary. A child with descendants gets T^-1 (= T) in front of its local
    rotation, so that it keeps its world rotation. Either way every joint position stays exactly as it was.
    The choice per frame minimises (a two-state Viterbi pass) the sum over frames of the rotation's angle
    from the rest pose plus the angle between consecutive frames' rotations, so a clip is changed only where a half turn makes the joint's rotation much smaller
    and the motion no less continuous. Returns (poses, {joint name: frames changed})."""
    rot = p.rot.copy()
    J = len(p.names)
    children = [[c for c in range(J) if p.parents[c] == j] for j in range(J)]
    changed = {}
    for j in sorted(p.names.index(n) for n in joints):
        if j == 0 or len(children[j]) > 1:
            continue
        axis = np.asarray(p.offsets[children[j][0]] if children[j] else p.offsets[j], dtype=np.float64)
        n = np.linalg.norm(axis)
        if not n > 0:
            continue
        axis = axis / n
        T = 2.0 * np.outer(axis, axis) - np.eye(3)
        cand = np.stack([rot[:, j], rot[:, j] @ T], axis=1)          # (F, 2, 3, 3)
        unary = _geodesic_deg(np.eye(3), cand)                       # (F, 2)
        F_ = cand.shape[0]
        cost = unary[0].copy()
        back = np.zeros((F_, 2), dtype=np.int64)
        for f in range(1, F_):
            pair = _geodesic_deg(cand[f - 1][:, None], cand[f][None, :])   # (2 prev, 2 cur)
            tot = cost[:, None] + pair
            back[f] = np.argmin(tot, axis=0)
            cost = tot[back[f], [0, 1]] + unary[f]
        state = np.zeros(F_, dtype=np.int64)
        state[-1] = int(np.argmin(cost))
        for f in range(F_ - 1, 0, -1):
            state[f - 1] = back[f, state[f]]
        flip = state == 1
        if flip.any():
            rot[flip, j] = rot[flip, j] @ T
            for c in children[j]:
                if children[c]:  # a child with descendants keeps its world rotation (their positions depend on it)
                    rot[flip, c] = T @ rot[flip, c]
            changed[p.names[j]] = int(flip.sum())
    return Poses(p.names, p.parents, p.offsets, p.fps, rot, p.trans), changed


FIRST_FRAME_CHOICES = ("auto", "motion", "rest")
REST_JUMP_MIN_DEG = 10.0  # auto: a rest frame differs from frame 1 by at least this much at some joint


def frame_steps_deg(p):
    """(T-1,) the largest joint-rotation change (degrees, over every joint's local rotation) between
    consecutive frames."""
    return _geodesic_deg(p.rot[:-1], p.rot[1:]).max(axis=1) if p.frames > 1 else np.zeros(0)


def first_frame_is_rest(clip):
    """The --first-frame auto rule (motion_prep.hpp has the same): frame 0 of a BVH clip is a rest pose written
    before the motion (as the CMU conversions' T-pose) when every rotation channel of frame 0 is a whole number
    of degrees, the root's rotation channels are all 0, and some joint's rotation differs from frame 1 by at
    least REST_JUMP_MIN_DEG. A captured frame has fractional angles; a hand-set rest pose does not. Clips of
    fewer than 2 frames never qualify."""
    if clip.motion.shape[0] < 2:
        return False
    rot_cols, root_cols, col = [], [], 0
    for j, chans in enumerate(clip.channels):
        for c in chans:
            if c >= 3:
                rot_cols.append(col)
                if clip.parents[j] < 0:
                    root_cols.append(col)
            col += 1
    f0 = clip.motion[0]
    if not np.all(f0[rot_cols] == np.round(f0[rot_cols])) or np.any(f0[root_cols] != 0):
        return False
    two = Clip()
    two.names, two.parents, two.offsets, two.channels = clip.names, clip.parents, clip.offsets, clip.channels
    two.frame_time, two.motion = clip.frame_time, clip.motion[:2]
    return bool(frame_steps_deg(to_poses(two))[0] >= REST_JUMP_MIN_DEG)


def prepare(clip, smap, fps=30.0, speed=1.0, mirror=False, untwist=False, first_frame="auto", **feature_options):
    """A BVH clip on the model skeleton of skeleton map `smap` (nemf_tools.skeleton_map): Euler channels to
    matrices, frame 0 dropped per `first_frame` ("rest": always, "motion": never, "auto": first_frame_is_rest),
    resampled to `fps`, the map's joints (renamed to the model's names; the others folded or dropped), metres,
    then the encoder features. speed != 1 time-warps the clip (data augmentation): it is resampled at fps / speed
    frames per second of capture time and then played at fps, so speed 1.25 is 25 % faster."""
    from . import skeleton_map as sm
    smap = sm.load(smap)
    if first_frame not in FIRST_FRAME_CHOICES:
        raise ValueError("first_frame must be one of %s" % ", ".join(FIRST_FRAME_CHOICES))
    p = to_poses(clip)
    if not speed > 0:
        raise ValueError("speed must be > 0")
    drop = first_frame == "rest" or (first_frame == "auto" and first_frame_is_rest(clip))
    if p.frames < 1 + int(drop) + 1:
        raise ValueError("need at least two frames%s" % (" after the rest-pose frame" if drop else ""))
    if drop:
        p = drop_frames(p, 1)
    p = resample(p, fps / speed)
    if speed != 1.0:
        p = Poses(p.names, p.parents, p.offsets, fps, p.rot, p.trans)
    p = select_joints(p, smap.source, rename=smap.model)
    p = scale_lengths(p, smap.unit)
    if untwist:  # training-data clean-up (untwist_half_turns); the C++ preparation has no such step
        p, _ = untwist_half_turns(p, smap.untwist)
    if mirror:
        if not smap.has_mirror:
            raise ValueError("skeleton map %s has no mirror plane" % (smap.name or "?"))
        p = mirror_poses(p, smap.mirror_pairs, smap.mirror_axis)
    opts = dict(up_axis=smap.up_axis, contact_joints=smap.contacts, floor_joints=smap.floor_joints)
    opts.update(feature_options)
    return p, compute_features(p, **opts)


def prepare_cmu(clip, fps=30.0, speed=1.0, mirror=False, untwist=False, first_frame="auto", **feature_options):
    """prepare() with the CMU cgspeed map (models/maps/cmu_cgspeed.json)."""
    from . import skeleton_map as sm
    return prepare(clip, sm.CMU_MAP, fps, speed, mirror, untwist, first_frame, **feature_options)


def read_features_text(path):
    """Reads the text exchange format of motion_prep.hpp (features_to_text)."""
    out = {}
    with open(path) as f:
        lines = f.read().split("\n")
    i = 0
    while i < len(lines) and lines[i]:
        head = lines[i].split()
        name, frames, shape = head[0], int(head[1]), [int(d) for d in head[2:]]
        vals = np.array(" ".join(lines[i + 1:i + 1 + frames]).split(), dtype=np.float64)
        out[name] = vals.reshape([frames] + shape)
        i += 1 + frames
    return out


def compare(features, stats, cpp):
    """Max abs difference per key between Python features/stats and the C++ file's arrays."""
    mean, std = stats
    diffs = {}
    for k in FEATURE_KEYS:
        diffs[k] = float(np.abs(features[k] - cpp[k]).max())
        diffs["mean/" + k] = float(np.abs(mean[k] - cpp["mean/" + k][0]).max())
        diffs["std/" + k] = float(np.abs(std[k] - cpp["std/" + k][0]).max())
    return diffs


def main(argv=None):
    ap = argparse.ArgumentParser(prog="nemf_tools.motion", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("features", help="prepare a CMU clip and write its features and stats (.npz)")
    a.add_argument("bvh")
    a.add_argument("-o", "--output", required=True)
    a.add_argument("--fps", type=float, default=30.0)
    c = sub.add_parser("compare", help="compare with the C++ features file of the same clip")
    c.add_argument("bvh")
    c.add_argument("cpp_features")
    c.add_argument("--tol", type=float, default=1e-5)
    args = ap.parse_args(argv)
    try:
        clip = read_bvh(args.bvh)
    except (OSError, BVHError) as e:
        print("error: %s: %s" % (args.bvh, e), file=sys.stderr)
        return 1
    p, feats = prepare_cmu(clip, getattr(args, "fps", 30.0))
    mean, std = normalisation_stats([feats])
    if args.cmd == "features":
        np.savez(args.output, joint_names=np.array(p.names), parents=np.array(p.parents), offsets=p.offsets,
                 fps=p.fps, **feats, **{"mean_" + k: v for k, v in mean.items()},
                 **{"std_" + k: v for k, v in std.items()})
        print("%s: %d frames at %g fps, %d joints -> %s" % (args.bvh, p.frames, p.fps, len(p.names), args.output))
        return 0
    diffs = compare(feats, (mean, std), read_features_text(args.cpp_features))
    worst = max(diffs.values())
    for k, v in diffs.items():
        print("%-20s %.3g" % (k, v))
    print("max abs difference %.3g (tolerance %g)" % (worst, args.tol))
    return 0 if worst <= args.tol else 1


if __name__ == "__main__":
    sys.exit(main())
