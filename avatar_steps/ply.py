"""PLY meshes: the binary files the project writes, read and written with NumPy alone.

The project's meshes (``hull_mesh.ply``, ``avatar.ply``, ``gt/mesh.ply``, ...) are binary
little-endian PLY: float32 ``x y z``, optionally ``red green blue alpha`` (uchar) and extra
per-vertex properties, then triangles as ``list uchar int vertex_indices``. They keep the bytes
trimesh gave them (its header comment included): the synthetic sets' digests are pinned.
Importing trimesh costs about 0.3 s, which every workflow job that touches a mesh paid; here
that layout is packed and unpacked by NumPy, and any other PLY (ASCII, big-endian, polygons,
doubles) goes to trimesh's reader.
"""

from __future__ import annotations

import numpy as np

HEADER_START = b"ply\nformat binary_little_endian 1.0\ncomment https://github.com/mikedh/trimesh\n"
MAX_HEADER_BYTES = 4096
# PLY's scalar types and NumPy's (little-endian).
TYPES = {"char": "i1", "uchar": "u1", "short": "i2", "ushort": "u2", "int": "i4", "uint": "u4", "float": "f4"}
TYPES.update({"double": "f8", "int8": "i1", "uint8": "u1", "int16": "i2", "uint16": "u2", "int32": "i4"})
TYPES.update({"uint32": "u4", "float32": "f4", "float64": "f8", "int64": "i8", "uint64": "u8"})
NAMES = {"i1": "char", "u1": "uchar", "i2": "short", "u2": "ushort", "i4": "int", "u4": "uint", "f4": "float"}
NAMES.update({"f8": "double", "i8": "int64", "u8": "uint64", "f2": "float16"})


def encode(vertices, faces, colors=None, vertex_attributes=None) -> bytes:
    """A triangle mesh as binary PLY bytes: vertices (N, 3) as float32, ``colors`` (N, 3) uint8
    RGB (written RGBA, alpha 255), ``vertex_attributes`` name -> (N,) array, faces (F, 3) (None:
    a point cloud, no face element)."""
    V = np.asarray(vertices)
    fields = [("vertex", "<f4", (3,))]
    header = [HEADER_START, b"element vertex %d\nproperty float x\nproperty float y\nproperty float z\n" % len(V)]
    if colors is not None:
        fields.append(("rgba", "<u1", (4,)))
        header.append(b"property uchar red\nproperty uchar green\nproperty uchar blue\nproperty uchar alpha\n")
    attrs = {k: np.asarray(v) for k, v in (vertex_attributes or {}).items()}
    for k, v in attrs.items():
        dt = v.dtype.newbyteorder("<")
        fields.append((k, dt.str))
        header.append(f"property {NAMES[dt.str[1:]]} {k}\n".encode())
    pack = np.zeros(len(V), dtype=fields)
    pack["vertex"] = V
    if colors is not None:
        pack["rgba"] = np.hstack([np.asarray(colors, np.uint8), np.full((len(V), 1), 255, np.uint8)])
    for k, v in attrs.items():
        pack[k] = v
    if faces is None:
        return b"".join(header) + b"end_header\n" + pack.tobytes()
    F = np.asarray(faces)
    faces_pack = np.zeros(len(F), dtype=[("count", "<u1"), ("index", "<i4", (3,))])
    faces_pack["count"] = 3
    faces_pack["index"] = F
    header.append(b"element face %d\nproperty list uchar int vertex_indices\nend_header\n" % len(F))
    return b"".join(header) + pack.tobytes() + faces_pack.tobytes()


def decode(data: bytes):
    """The arrays of a PLY in the layout :func:`encode` writes (any scalar vertex properties,
    triangles as ``list uchar int`` or ``uint``): (vertices (N, 3) float64, faces (F, 3) int64,
    colors (N, 3) uint8 or None, attributes name -> (N,)), or None for any other PLY."""
    end = data.find(b"end_header\n", 0, MAX_HEADER_BYTES)
    if end < 0 or not data.startswith(b"ply\nformat binary_little_endian 1.0\n"):
        return None
    lines = data[:end].decode("ascii", "replace").splitlines()[2:]
    elements, props = [], {}
    for line in lines:
        w = line.split()
        if not w or w[0] in ("comment", "obj_info"):
            continue
        if w[0] == "element" and len(w) == 3 and w[2].isdigit():
            elements.append((w[1], int(w[2])))
            props[w[1]] = []
        elif w[0] == "property" and elements and len(w) == 3 and w[1] in TYPES:
            props[elements[-1][0]].append((w[2], "<" + TYPES[w[1]]))
        elif (
            w[0] == "property" and elements and len(w) == 5 and w[1:3] == ["list", "uchar"] and w[3] in ("int", "uint")
        ):
            props[elements[-1][0]].append((None, w[3]))
        else:
            return None
    if [e for e, _ in elements] == ["vertex"]:  # a point cloud: no triangles
        elements.append(("face", 0))
        props["face"] = [(None, "int")]
    if [e for e, _ in elements] != ["vertex", "face"] or props["face"] != [(None, props["face"][0][1])]:
        return None
    vprops = props["vertex"]
    names = [n for n, _ in vprops]
    if names[:3] != ["x", "y", "z"] or None in names or len(set(names)) != len(names):
        return None
    (_, nv), (_, nf) = elements
    vdt = np.dtype(vprops)
    fdt = np.dtype([("count", "u1"), ("index", "<" + TYPES[props["face"][0][1]], (3,))])
    start = end + len(b"end_header\n")
    if len(data) != start + nv * vdt.itemsize + nf * fdt.itemsize:
        return None  # polygons other than triangles, or a truncated file: trimesh's reader judges
    verts = np.frombuffer(data, vdt, nv, start)
    tris = np.frombuffer(data, fdt, nf, start + nv * vdt.itemsize)
    if nf and not np.all(tris["count"] == 3):
        return None
    V = np.stack([verts["x"], verts["y"], verts["z"]], axis=1).astype(np.float64)
    colors = None
    if all(c in names for c in ("red", "green", "blue")) and all(
        verts[c].dtype == np.uint8 for c in ("red", "green", "blue")
    ):
        colors = np.stack([verts["red"], verts["green"], verts["blue"]], axis=1)
    attrs = {n: verts[n].copy() for n in names if n not in ("x", "y", "z", "red", "green", "blue", "alpha")}
    return V, tris["index"].astype(np.int64), colors, attrs
