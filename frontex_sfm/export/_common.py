"""Checks and helpers shared by the GLB, VRML97 and OBJ writers."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import FrontexError
from ..textured_mesh import TexturedMesh


@dataclass(frozen=True)
class CheckedMesh:
    """A TexturedMesh's arrays with checked shapes, dtypes and ranges."""

    vertices: np.ndarray  # (V, 3) float64
    faces: np.ndarray  # (F, 3) int64
    uvs: np.ndarray  # (V, 2) float64, glTF convention
    face_page: np.ndarray  # (F,) int64
    pages: list[np.ndarray]

    def page_faces(self) -> list[np.ndarray]:
        """Face indices of every page, in increasing order (pages without faces get empty arrays)."""
        order = np.argsort(self.face_page, kind="stable")
        counts = np.bincount(self.face_page, minlength=len(self.pages))
        return np.split(order, np.cumsum(counts)[:-1])


def check_mesh(mesh: TexturedMesh) -> CheckedMesh:
    """Validate ``mesh`` for export; a programming or input slip raises FrontexError saying what is wrong."""
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces)
    uv = np.asarray(mesh.uvs, dtype=np.float64)
    fp = np.asarray(mesh.face_page)
    pages = list(mesh.pages)
    if v.ndim != 2 or v.shape[1] != 3:
        raise FrontexError(f"cannot export: vertices must be (V, 3), got {v.shape}.")
    if f.ndim != 2 or f.shape[1] != 3 or not (f.size == 0 or np.issubdtype(f.dtype, np.integer)):
        raise FrontexError(f"cannot export: faces must be (F, 3) integers, got {f.shape} {f.dtype}.")
    if len(f) == 0:
        raise FrontexError("cannot export: the mesh has no faces.")
    if uv.shape != (len(v), 2):
        raise FrontexError(f"cannot export: uvs must be (V, 2) = ({len(v)}, 2), got {uv.shape}.")
    if fp.shape != (len(f),) or not np.issubdtype(fp.dtype, np.integer):
        raise FrontexError(f"cannot export: face_page must be ({len(f)},) integers, got {fp.shape} {fp.dtype}.")
    if not pages:
        raise FrontexError("cannot export: the mesh has no atlas pages.")
    f = f.astype(np.int64, copy=False)
    fp = fp.astype(np.int64, copy=False)
    if f.min() < 0 or f.max() >= len(v):
        raise FrontexError(f"cannot export: face indices must lie in [0, {len(v) - 1}].")
    if fp.min() < 0 or fp.max() >= len(pages):
        raise FrontexError(f"cannot export: face_page must lie in [0, {len(pages) - 1}].")
    if not np.isfinite(v).all():
        raise FrontexError("cannot export: some vertex coordinates are NaN or infinite.")
    if not np.isfinite(uv).all():
        raise FrontexError("cannot export: some texture coordinates are NaN or infinite.")
    for k, page in enumerate(pages):
        p = np.asarray(page)
        if p.dtype != np.uint8 or p.ndim != 3 or p.shape[2] != 3 or 0 in p.shape:
            raise FrontexError(f"cannot export: atlas page {k} must be (H, W, 3) uint8 RGB, got {p.shape} {p.dtype}.")
    return CheckedMesh(v, f, uv, fp, pages)


def written_vertices(vertices: np.ndarray, up) -> np.ndarray:
    """The (V, 3) vertices as OBJ and VRML97 store them: rotated so ``up`` is +Y when ``up`` (an
    :class:`~frontex_sfm.cameras.up.UpChoice`) is an explicit axis, else the scene's as they are.

    Those formats have no node transform, so a rotation must change the coordinates; for an axis
    it is a signed permutation, exact in floating point.
    """
    if up is None or not up.rotates_vertices:
        return vertices
    return vertices @ np.asarray(up.rotation, dtype=np.float64).T + 0.0  # + 0.0: no -0.0 in the file
