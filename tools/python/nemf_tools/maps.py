"""Skeleton maps on the command line (the maps themselves: nemf_tools.skeleton_map).

    /usr/bin/python3 -m nemf_tools.maps check MAP.json [CLIP.bvh]    (validate a map; and that a clip has its joints)
    /usr/bin/python3 -m nemf_tools.maps set BLOB.nemf MAP.json -o OUT.nemf   (store the map as SMAP, tensors unchanged)
    /usr/bin/python3 -m nemf_tools.maps show BLOB.nemf                      (print a blob's map)

MAP is a path or one of the short names cmu / bandai. Errors: a message and exit code 1, nothing written.
"""
import argparse
import sys

from . import blob as nb
from . import motion as nm
from .skeleton_map import MapError, load


def main(argv=None):
    ap = argparse.ArgumentParser(prog="nemf_tools.maps", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("check", help="validate a map, and that a BVH clip has its joints")
    c.add_argument("map")
    c.add_argument("bvh", nargs="?")
    st = sub.add_parser("set", help="write a copy of a blob with this map as its SMAP section (tensors unchanged)")
    st.add_argument("blob")
    st.add_argument("map")
    st.add_argument("-o", "--output", required=True)
    sh = sub.add_parser("show", help="print a blob's SMAP text")
    sh.add_argument("blob")
    a = ap.parse_args(argv)
    if a.cmd in ("set", "show"):
        try:
            with open(a.blob, "rb") as f:
                data = f.read()
            info = nb.read_blob(data)
            if a.cmd == "show":
                if info["skeleton_map"] is None:
                    print("error: %s has no SMAP section" % a.blob, file=sys.stderr)
                    return 1
                print(info["skeleton_map"])
                return 0
            m = load(a.map)
            if info["skeleton"] is not None and list(info["skeleton"]["names"]) != m.model:
                raise MapError("%s: its model joints are not the blob's SKEL joints" % a.map)
            info["skeleton_map"] = m.text()
            out = nb.rewrite_blob(info, [(e["name"], info["stored"][e["name"]]) for e in info["tensor_entries"]],
                                  extra_sections=[(k.encode("latin-1"), bytes(memoryview(data)[o:o + n]))
                                                  for k, (o, n, _) in sorted(info["unknown_sections"].items())])
            with open(a.output, "wb") as f:
                f.write(out)
            print("%s: wrote %s with the map %s (%d bytes)" % (a.blob, a.output, m.name, len(out)))
            return 0
        except (OSError, MapError, nb.BlobError) as e:
            print("error: %s" % e, file=sys.stderr)
            return 1
    try:
        m = load(a.map)
        if a.bvh:
            p, _ = nm.prepare(nm.read_bvh(a.bvh), m)
            print("%s: %d model joints found in %s (%d frames)" % (a.map, len(m.model), a.bvh, p.frames))
        else:
            print("%s: valid (%d model joints)" % (a.map, len(m.model)))
    except (MapError, nm.BVHError, ValueError, OSError) as e:
        print("error: %s" % e, file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
