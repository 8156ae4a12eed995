"""Mesh checks before texturing: faces that cannot be textured are set aside and reported.

The vertex array is never changed (exported vertices are the input vertices); only the list of
faces to texture is filtered.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import FrontexError


@dataclass
class MeshCheck:
    """Which faces are kept for texturing and why the others are not.

    Attributes:
        keep: (F,) bool, faces to texture.
        nan_faces, degenerate_faces, duplicate_faces: counts of dropped faces by reason.
        non_manifold_edges: edges shared by more than two faces (kept; reported).
        areas, normals: (F,) area and (F, 3) unit normal of every face (as face_areas_normals;
            meaningless for faces with NaN vertices), or None.
    """

    keep: np.ndarray
    nan_faces: int
    degenerate_faces: int
    duplicate_faces: int
    non_manifold_edges: int
    areas: np.ndarray | None = None
    normals: np.ndarray | None = None

    def summary(self) -> dict:
        return {
            "faces_in": int(len(self.keep)),
            "faces_kept": int(self.keep.sum()),
            "nan_faces": self.nan_faces,
            "degenerate_faces": self.degenerate_faces,
            "duplicate_faces": self.duplicate_faces,
            "non_manifold_edges": self.non_manifold_edges,
        }


def require_faces(check: "MeshCheck", source: str) -> None:
    """Stop when no face of the mesh can be textured (all of zero area, NaN or duplicates)."""
    if check.keep.any():
        return
    from ..errors import FrontexError

    s = check.summary()
    raise FrontexError(f"{source}: none of its {s['faces_in']} faces can be textured ({s['degenerate_faces']} of "
                       f"zero area, {s['nan_faces']} with NaN vertices, {s['duplicate_faces']} duplicates). "
                       "Check that the mesh was exported with its vertex positions (not collapsed to a point "
                       "or a line) and in the right units.")


def face_areas_normals(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Area (F,) in squared scene units and unit normal (F, 3) of each face (CCW -> outward)."""
    cross = _face_cross(vertices, faces)
    norm = np.sqrt(cross[:, 0] * cross[:, 0] + cross[:, 1] * cross[:, 1] + cross[:, 2] * cross[:, 2])
    normals = cross / np.where(norm > 0, norm, 1.0)[:, None]
    return 0.5 * norm, normals


def _face_cross(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F, 3) cross product (v1 - v0) x (v2 - v0) of every face, column by column (np.cross and
    norm over a 3-axis are several times slower; same values)."""
    v0, v1, v2 = (vertices[faces[:, k]] for k in range(3))
    a, b = v1 - v0, v2 - v0
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)


def _sorted_rows(faces: np.ndarray) -> np.ndarray:
    """(F, 3) each face's vertex indices in increasing order (np.sort over a 3-axis, faster)."""
    a, b, c = faces[:, 0], faces[:, 1], faces[:, 2]
    lo, hi = np.minimum(np.minimum(a, b), c), np.maximum(np.maximum(a, b), c)
    return np.stack([lo, a + b + c - lo - hi, hi], axis=1)


def check_mesh(vertices: np.ndarray, faces: np.ndarray, source: str = "mesh") -> MeshCheck:
    """Find faces with NaN vertices, zero area or repeated indices, and duplicates of other faces.

    Args:
        vertices: (V, 3) float, scene units.
        faces: (F, 3) int vertex indices.
        source: name used in error messages.
    """
    faces = np.asarray(faces, dtype=np.int64)
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        raise FrontexError(f"{source}: the mesh has no triangles. Give a triangle mesh "
                           "(PLY, OBJ, OFF, STL, GLB/glTF or VRML97 .wrl).")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise FrontexError(f"{source}: face indices point outside the {len(vertices)} vertices. "
                           "The file is corrupt; re-export it.")
    bad_vertex = ~np.isfinite(vertices).all(axis=1)
    any_bad = bool(bad_vertex.any())
    nan = bad_vertex[faces].any(axis=1) if any_bad else np.zeros(len(faces), dtype=bool)
    cross = _face_cross(np.nan_to_num(vertices) if any_bad else vertices, faces)
    norm = np.sqrt(cross[:, 0] * cross[:, 0] + cross[:, 1] * cross[:, 1] + cross[:, 2] * cross[:, 2])
    areas = 0.5 * norm
    scale = np.nanmax(np.abs(vertices[~bad_vertex] if any_bad else vertices)) if (~bad_vertex).any() else 1.0
    repeated = (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])
    degenerate = ~nan & (repeated | (areas <= (1e-12 * max(scale, 1e-30)) ** 2))
    keep = ~nan & ~degenerate
    # Duplicates: the same three vertices in any order; the first occurrence is kept.
    sorted_faces = _sorted_rows(faces)
    _, first = np.unique(_row_keys(sorted_faces, len(vertices)), return_index=True)
    is_first = np.zeros(len(faces), dtype=bool)
    is_first[first] = True
    duplicate = keep & ~is_first
    keep &= is_first
    kept = sorted_faces[keep]
    # Edges of the kept faces, each (low, high) from the sorted corners; counted by one sort.
    keys = np.sort(_edge_keys(kept, len(vertices)))
    if keys.dtype.kind == "i":
        starts = np.flatnonzero(np.concatenate([[True], keys[1:] != keys[:-1], [True]]))
        counts = np.diff(starts)
    else:
        _, counts = np.unique(keys, return_counts=True)
    normals = cross / np.where(norm > 0, norm, 1.0)[:, None]
    return MeshCheck(keep=keep, nan_faces=int(nan.sum()), degenerate_faces=int(degenerate.sum()),
                     duplicate_faces=int(duplicate.sum()), non_manifold_edges=int((counts > 2).sum()),
                     areas=areas, normals=normals)


def _edge_keys(sorted_faces: np.ndarray, n: int) -> np.ndarray:
    """One sortable key per edge (low, high) of the (F, 3) faces with increasing corners: the
    keys of :func:`_row_keys` of the (3F, 2) edge rows, made from the corner columns directly
    (no edge array)."""
    if float(n) ** 2 < 2.0 ** 62:
        a, b, c = (sorted_faces[:, k] for k in range(3))
        return np.concatenate([a * n + b, b * n + c, a * n + c])
    edges = np.concatenate([sorted_faces[:, [0, 1]], sorted_faces[:, [1, 2]], sorted_faces[:, [0, 2]]])
    return _row_keys(edges, n)


def _row_keys(rows: np.ndarray, n: int) -> np.ndarray:
    """One sortable key per row of small non-negative ints (< n): an int64 when the rows fit
    (1-D unique is several times faster than unique over rows), else a structured view."""
    rows = np.ascontiguousarray(rows, dtype=np.int64)
    if float(n) ** rows.shape[1] < 2.0 ** 62:
        key = np.zeros(len(rows), dtype=np.int64)
        for k in range(rows.shape[1]):
            key = key * n + rows[:, k]
        return key
    return rows.view([("", np.int64)] * rows.shape[1]).ravel()
