"""Skeleton maps: which source joints a model was trained on, and what the tools need to know about them.

A map is a small JSON object (models/maps/*.json; weights_format.md §11 stores it in a blob's SMAP section):
    name            short label
    unit_to_metres  the BVH's length unit in metres (CMU 0.0254 / 0.45, Bandai Namco 0.01)
    up              "x" | "y" | "z": the world up axis of the BVH
    joints          [[model joint, source joint], ...]: the model's joints in its order, each with the BVH joint
                    it reads; a parent comes before its children. Source joints not named are folded into
                    their nearest kept descendant when they lie between kept joints (their offset and rotation
                    must then be constant, else the tools name them) and dropped when below every kept joint.
    contacts        8 model joints in the reference's CONTACTS_IDX order (L ankle, R ankle, L toe, R toe,
                    L wrist, R wrist, L knee, R knee)
    feet            [[hip, knee, ankle, toe] left, [...] right]: model joints for foot locking and foot skating
    mirror          null, or {"axis": a, "pairs": [[left, right], ...]}: the plane a = 0 of the world and of
                    every body frame is the skeleton's mirror plane (true of CMU; Bandai Namco's bones run
                    along local x with per-joint frames, so its map has no mirror)
    untwist         model joints whose half turns about their own bone the training clean-up may remove
The root's local +z is taken as its forward axis (heading), as for both committed maps.

`nemf_tools.maps` is the command line (check a map against a clip, store it in a blob, show a blob's map).
"""

import json
import os

REPO = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", ".."))
MAPS_DIR = os.path.join(REPO, "models", "maps")
CMU_MAP = os.path.join(MAPS_DIR, "cmu_cgspeed.json")
BANDAI_MAP = os.path.join(MAPS_DIR, "bandai_namco.json")
MAX_BYTES = 65536  # the largest SMAP section the library accepts


class MapError(ValueError):
    pass


class SkeletonMap:
    def __init__(self, d, label="map"):
        if not isinstance(d, dict):
            raise MapError("%s: must be a JSON object" % label)
        for k in ("unit_to_metres", "up", "joints", "contacts", "feet"):
            if k not in d:
                raise MapError("%s: lacks the field %r" % (label, k))
        self.raw = d
        self.name = str(d.get("name", ""))
        u = d["unit_to_metres"]
        if not isinstance(u, (int, float)) or not u > 0 or u != u or u == float("inf"):
            raise MapError("%s: unit_to_metres must be a positive number" % label)
        self.unit = float(u)
        if d["up"] not in ("x", "y", "z"):
            raise MapError("%s: up must be \"x\", \"y\" or \"z\"" % label)
        self.up_axis = "xyz".index(d["up"])
        j = d["joints"]
        if not isinstance(j, list) or not j or not all(isinstance(e, list) and len(e) == 2 and
                                                       all(isinstance(s, str) and s for s in e) for e in j):
            raise MapError("%s: joints must be a non-empty list of [model joint, source joint] name pairs" % label)
        self.model = [e[0] for e in j]
        self.source = [e[1] for e in j]
        for names, what in ((self.model, "model"), (self.source, "source")):
            dup = sorted(set(n for n in names if names.count(n) > 1))
            if dup:
                raise MapError("%s: %s joint %r named twice" % (label, what, dup[0]))
        for n in self.model:
            if len(n) > 31 or not all(32 < ord(c) < 127 for c in n):
                raise MapError("%s: model joint %r: names are 1..31 printable ASCII characters without spaces" % (label, n))

        def joints_of(key, shape):
            v = d[key]
            flat = v if shape == "list" else [n for g in v for n in g]
            for n in flat:
                if n not in self.model:
                    raise MapError("%s: %s names %r, which is not a model joint" % (label, key, n))
            return v
        c = d["contacts"]
        if not isinstance(c, list) or len(c) != 8:
            raise MapError("%s: contacts must list 8 model joints" % label)
        self.contacts = joints_of("contacts", "list")
        f = d["feet"]
        if not isinstance(f, list) or len(f) != 2 or not all(isinstance(g, list) and len(g) == 4 for g in f):
            raise MapError("%s: feet must be [[hip, knee, ankle, toe], [hip, knee, ankle, toe]]" % label)
        self.feet = joints_of("feet", "groups")
        self.floor_joints = (self.feet[0][3], self.feet[1][3])
        m = d.get("mirror")
        self.mirror_axis, self.mirror_pairs = None, []
        if m is not None:
            if not isinstance(m, dict) or m.get("axis") not in (0, 1, 2) or not isinstance(m.get("pairs"), list) or \
                    not all(isinstance(p, list) and len(p) == 2 for p in m["pairs"]):
                raise MapError("%s: mirror must be null or {\"axis\": 0|1|2, \"pairs\": [[left, right], ...]}" % label)
            self.mirror_axis = m["axis"]
            self.mirror_pairs = [tuple(p) for p in m["pairs"]]
            for pair in self.mirror_pairs:
                for n in pair:
                    if n not in self.model:
                        raise MapError("%s: mirror pair names %r, which is not a model joint" % (label, n))
        u = d.get("untwist", [])
        if not isinstance(u, list):
            raise MapError("%s: untwist must be a list of model joints" % label)
        self.untwist = joints_of("untwist", "list") if u else []

    @property
    def has_mirror(self):
        return self.mirror_axis is not None

    def source_of(self, model_joint):
        return self.source[self.model.index(model_joint)]

    def text(self):
        """The compact JSON text stored in a blob's SMAP section."""
        return json.dumps(self.raw, separators=(",", ":"), sort_keys=False)


def load(spec):
    """spec: a SkeletonMap, a dict, a path, or the short names "cmu" / "bandai"."""
    if isinstance(spec, SkeletonMap):
        return spec
    if isinstance(spec, dict):
        return SkeletonMap(spec)
    path = {"cmu": CMU_MAP, "bandai": BANDAI_MAP}.get(spec, spec)
    try:
        with open(path, "rb") as f:
            raw = f.read()
    except OSError as e:
        raise MapError("cannot read skeleton map %s: %s" % (path, e))
    if len(raw) > MAX_BYTES:
        raise MapError("%s: larger than %d bytes" % (path, MAX_BYTES))
    try:
        d = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as e:
        raise MapError("%s: not JSON: %s" % (path, e))
    return SkeletonMap(d, os.path.basename(path))
