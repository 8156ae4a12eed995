"""A fast reader for the common binary PLY layout: one ``vertex`` element (x, y, z among any
scalar properties) and one ``face`` element holding only a vertex index list, every face a
triangle (what COLMAP's mesher, trimesh and most tools write). The two elements are read as
numpy records straight from the file, without importing trimesh (which costs more than reading a
400,000-face mesh).

Anything else (ASCII PLY, polygons, other elements or list properties, a file shorter or longer
than its header says) returns None, and the caller reads the file with trimesh as before.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
          "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
          "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}
_MAX_HEADER = 1 << 16  # bytes: a header longer than this is not the simple layout


def read_binary_ply(path: Path) -> tuple[np.ndarray, np.ndarray] | None:
    """(vertices (V, 3) float64, faces (F, 3) int64) of a PLY file in the simple binary layout
    (module docstring), in file order; None for any other PLY."""
    with open(path, "rb") as fh:
        head = fh.read(_MAX_HEADER)
        end = head.find(b"end_header")
        if not head.startswith(b"ply") or end < 0:
            return None
        newline = head.find(b"\n", end)
        if newline < 0:
            return None
        layout = _parse_header(head[:end].decode("ascii", errors="replace").splitlines())
        if layout is None:
            return None
        order, vertex_dtype, n_vertices, face_dtype, n_faces = layout
        vertex_dtype, face_dtype = vertex_dtype.newbyteorder(order), face_dtype.newbyteorder(order)
        size = n_vertices * vertex_dtype.itemsize + n_faces * face_dtype.itemsize
        fh.seek(newline + 1)
        data = fh.read(size + 1)
    if len(data) != size:  # shorter (truncated) or longer (more than the header says)
        return None
    records = np.frombuffer(data, dtype=vertex_dtype, count=n_vertices)
    vertices = np.stack([records["x"], records["y"], records["z"]], axis=1).astype(np.float64)
    tris = np.frombuffer(data, dtype=face_dtype, count=n_faces, offset=n_vertices * vertex_dtype.itemsize)
    if n_faces and not (tris["n"] == 3).all():
        return None  # polygons: trimesh triangulates them
    return vertices, tris["i"].astype(np.int64)


def _parse_header(lines: list[str]):
    order = None
    elements: list[tuple[str, int, list[list[str]]]] = []
    for line in lines[1:]:
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format":
            order = {"binary_little_endian": "<", "binary_big_endian": ">"}.get(words[1] if len(words) > 1 else "")
        elif words[0] == "element" and len(words) == 3 and words[2].isdigit():
            elements.append((words[1], int(words[2]), []))
        elif words[0] == "property" and elements:
            elements[-1][2].append(words[1:])
        else:
            return None
    if order is None or [e[0] for e in elements] != ["vertex", "face"]:
        return None
    (_, n_vertices, vprops), (_, n_faces, fprops) = elements
    fields = []
    for prop in vprops:
        if len(prop) != 2 or prop[0] not in _TYPES:
            return None
        fields.append((prop[1], _TYPES[prop[0]]))
    names = [f[0] for f in fields]
    if len(set(names)) != len(names) or not {"x", "y", "z"} <= set(names):
        return None
    if len(fprops) != 1 or len(fprops[0]) != 4 or fprops[0][0] != "list" \
            or fprops[0][3] not in ("vertex_indices", "vertex_index") \
            or fprops[0][1] not in _TYPES or fprops[0][2] not in _TYPES:
        return None
    count_type, index_type = _TYPES[fprops[0][1]], _TYPES[fprops[0][2]]
    if count_type[0] == "f" or index_type[0] == "f":
        return None
    face_dtype = np.dtype([("n", count_type), ("i", index_type, (3,))])
    return order, np.dtype(fields), n_vertices, face_dtype, n_faces
