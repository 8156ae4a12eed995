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
    """

    keep: np.ndarray
    nan_faces: int
    degenerate_faces: int
    duplicate_faces: int
    non_manifold_edges: int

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
    v = vertices[faces]
    cross = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    norm = np.linalg.norm(cross, axis=1)
    normals = cross / np.where(norm > 0, norm, 1.0)[:, None]
    return 0.5 * norm, normals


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
    nan = bad_vertex[faces].any(axis=1)
    areas, _ = face_areas_normals(np.nan_to_num(vertices), faces)
    scale = np.nanmax(np.abs(vertices[~bad_vertex])) if (~bad_vertex).any() else 1.0
    repeated = (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])
    degenerate = ~nan & (repeated | (areas <= (1e-12 * max(scale, 1e-30)) ** 2))
    keep = ~nan & ~degenerate
    # Duplicates: the same three vertices in any order; the first occurrence is kept.
    sorted_faces = np.sort(faces, axis=1)
    _, first = np.unique(_row_keys(sorted_faces, len(vertices)), return_index=True)
    is_first = np.zeros(len(faces), dtype=bool)
    is_first[first] = True
    duplicate = keep & ~is_first
    keep &= is_first
    edges = np.sort(faces[keep][:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, counts = np.unique(_row_keys(edges, len(vertices)), return_counts=True)
    return MeshCheck(keep=keep, nan_faces=int(nan.sum()), degenerate_faces=int(degenerate.sum()),
                     duplicate_faces=int(duplicate.sum()), non_manifold_edges=int((counts > 2).sum()))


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
