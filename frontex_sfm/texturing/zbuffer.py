"""Depth maps of pinhole cameras by z-buffer rasterization (vectorised numpy), the same values
a ray cast through every buffer pixel centre gives, cheaper than the cast on meshes of few faces
per buffer pixel (the measured break-even: visibility.DepthRenderer).

Buffer pixel (i, j) looks along the ray through the photo pixel centre ((j + 0.5) s_u, (i + 0.5)
s_v) (COLMAP convention, ``s`` full-resolution pixels per buffer pixel); its depth is the
camera-frame z of the nearest face that ray meets (inf: none). In buffer coordinates
``b = (f X / Z + c) / s - 0.5`` the pixel centres are the integer points, a face in front of the
camera is a 2-D triangle, and 1/z is affine over it. Faces are filled row by row: on every pixel
row the triangle covers the span between its edges' crossings (edges computed from their lower
end, so the two faces of an edge get the same crossing and no pixel centre on it falls between
them; both ends of a span are included). Faces that reach behind or very near the camera plane
(their projection is unbounded or ill-conditioned) are tested pixel by pixel instead: inside the
cone from the camera over the face, and in front of the camera. A camera with more than
MAX_CONE_FACES such faces (inside a mesh, say) gets no rasterised map (None): the caller ray casts.
"""

from __future__ import annotations

import numpy as np

_FAR = 1.0e7  # buffer coordinates beyond this (pixels): the face is rasterised by the cone test
MAX_CONE_FACES = 32  # more faces than this for the cone test (each tests every pixel): None, ray cast instead
_CHUNK = 1 << 21  # about this many rows or pixels are handled at once (bounded memory)


class ZBuffer:
    """A mesh ready to be rasterised into pinhole depth maps (module docstring).

    The mesh is shifted to its centroid (as for the ray caster) and every face's plane
    ``n . X = d`` is computed once, for all photos.

    Args:
        vertices: (V, 3) float64, scene frame; faces: (F, 3) int (every face occludes).
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray):
        vertices = np.asarray(vertices, dtype=np.float64)
        self.faces = np.asarray(faces, dtype=np.int64)
        self.offset = vertices.mean(axis=0)
        self.local = vertices - self.offset
        tri = [self.local[self.faces[:, k]] for k in range(3)]
        self.normal = _cross(tri[1] - tri[0], tri[2] - tri[0])  # (F, 3), not normalised
        self.plane = np.einsum("ij,ij->i", self.normal, tri[0])

    def depth(self, R: np.ndarray, center: np.ndarray, K: np.ndarray, shape: tuple[int, int],
              scale: np.ndarray) -> np.ndarray | None:
        """(h, w) float32 depth map of the pinhole camera with rotation R (cam_from_world),
        centre ``center`` (scene frame) and calibration K (zero skew, COLMAP pixel convention);
        buffer ``shape`` (h, w) with ``scale`` (2,) full-resolution pixels per buffer pixel.
        None when more than MAX_CONE_FACES faces reach behind or very near the camera plane."""
        c = np.asarray(center, dtype=np.float64) - self.offset
        cam = (self.local - c) @ R.T

        def planes(sel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return self.normal[sel] @ R.T, self.plane[sel] - self.normal[sel] @ c

        return _rasterize(cam, self.faces, planes, K, shape, scale)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)


def _min3(a: np.ndarray) -> np.ndarray:
    return np.minimum(np.minimum(a[:, 0], a[:, 1]), a[:, 2])


def _max3(a: np.ndarray) -> np.ndarray:
    return np.maximum(np.maximum(a[:, 0], a[:, 1]), a[:, 2])


def _rasterize(cam_vertices: np.ndarray, faces: np.ndarray, planes, K: np.ndarray, shape: tuple[int, int],
               scale: np.ndarray) -> np.ndarray | None:
    """Depth map from camera-frame vertices (V, 3); ``planes(sel)`` gives the camera-frame
    planes ``normal . X = plane`` ((N, 3), (N,)) of the faces ``sel`` (N,)."""
    h, w = shape
    ax, ay = K[0, 0] / scale[0], K[1, 1] / scale[1]
    bx, by = K[0, 2] / scale[0] - 0.5, K[1, 2] / scale[1] - 0.5
    intr = (ax, ay, bx, by)
    # float32 from the start: rounding is monotonic, so the minimum of the rounded depths is the
    # rounded minimum, the map it always returned (float64 minima, then float32).
    depth = np.full(h * w, np.inf, dtype=np.float32)
    z = cam_vertices[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = ax * cam_vertices[:, 0] / z + bx
        v = ay * cam_vertices[:, 1] / z + by
    zf = z[faces]
    uf, vf = u[faces], v[faces]
    u_lo, u_hi, v_lo, v_hi = _min3(uf), _max3(uf), _min3(vf), _max3(vf)
    with np.errstate(invalid="ignore"):
        tame = (_min3(zf) > 0) & (u_lo > -_FAR) & (u_hi < _FAR) & (v_lo > -_FAR) & (v_hi < _FAR)
        # Faces beside the buffer, or between two pixel rows or columns, draw nothing.
        spans = np.flatnonzero(tame & (np.floor(np.minimum(u_hi, w - 1)) >= np.ceil(np.maximum(u_lo, 0)))
                               & (np.floor(np.minimum(v_hi, h - 1)) >= np.ceil(np.maximum(v_lo, 0))))
    # 1/z = A j + B i + C at buffer pixel (i, j): the plane along the ray (x, y, 1).
    normal, plane = planes(spans)
    with np.errstate(divide="ignore", invalid="ignore"):
        A = normal[:, 0] / (ax * plane)
        B = normal[:, 1] / (ay * plane)
        C = (normal[:, 2] - normal[:, 0] * bx / ax - normal[:, 1] * by / ay) / plane
    rows = np.floor(v_hi[spans]) - np.ceil(v_lo[spans]) + 1
    for part in _chunks(np.arange(len(spans)), rows):
        f = spans[part]
        _fill_spans(depth, uf[f], vf[f], v_lo[f], v_hi[f], A[part], B[part], C[part], (h, w))
    cone = np.flatnonzero((_max3(zf) > 0) & ~tame)
    if len(cone) > MAX_CONE_FACES:
        return None
    if len(cone):
        _fill_cone(depth, cam_vertices, faces[cone], (h, w), intr)
    return depth.reshape(h, w)


def rasterize_depth(cam_vertices: np.ndarray, faces: np.ndarray, K: np.ndarray, shape: tuple[int, int],
                    scale: np.ndarray) -> np.ndarray | None:
    """(h, w) float32 depth map of a pinhole camera (module docstring) from the vertices in the
    camera frame (V, 3) (``R X + t``); K (3, 3) zero skew; scale (2,) full-resolution pixels per
    buffer pixel."""
    faces = np.asarray(faces, dtype=np.int64)

    def planes(sel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        tri = [cam_vertices[faces[sel, k]] for k in range(3)]
        normal = _cross(tri[1] - tri[0], tri[2] - tri[0])
        return normal, np.einsum("ij,ij->i", normal, tri[0])

    return _rasterize(cam_vertices, faces, planes, K, shape, scale)


def _chunks(items: np.ndarray, work: np.ndarray):
    """Consecutive slices of ``items`` whose summed ``work`` stays near _CHUNK."""
    if len(items) == 0:
        return
    cum = np.cumsum(np.maximum(work, 0))
    cuts = np.searchsorted(cum, np.arange(_CHUNK, cum[-1] + _CHUNK, _CHUNK), side="right")
    start = 0
    for stop in np.unique(np.concatenate([cuts, [len(items)]])).tolist():
        if stop > start:
            yield items[start:stop]
            start = stop


def _fill_spans(depth, pu, pv, v_lo, v_hi, A, B, C, shape) -> None:
    """Fill the faces with buffer-coordinate corners (pu, pv) ((N, 3) each) row by row."""
    h, w = shape
    i0 = np.maximum(np.ceil(v_lo), 0).astype(np.int64)
    i1 = np.minimum(np.floor(v_hi), h - 1).astype(np.int64)
    n_rows = np.maximum(i1 - i0 + 1, 0)
    face = np.repeat(np.arange(len(pu)), n_rows)
    row = np.arange(len(face)) - np.repeat(np.cumsum(n_rows) - n_rows - i0, n_rows)
    y = row.astype(np.float64)
    left = np.full(len(face), np.inf)
    right = np.full(len(face), -np.inf)
    for a, b in ((0, 1), (1, 2), (2, 0)):
        # The edge from its lower (v, then u) end, the same arithmetic for both faces of an edge.
        ua, va, ub, vb = pu[:, a], pv[:, a], pu[:, b], pv[:, b]
        swap = (vb < va) | ((vb == va) & (ub < ua))
        u0, v0 = np.where(swap, ub, ua), np.where(swap, vb, va)
        v1 = np.where(swap, va, vb)
        with np.errstate(divide="ignore", invalid="ignore"):
            slope = (np.where(swap, ua, ub) - u0) / (v1 - v0)
        v0r, v1r = v0[face], v1[face]
        cross = (v0r <= y) & (y <= v1r) & (v1r > v0r)
        with np.errstate(invalid="ignore"):  # horizontal edges (inf slope) never cross a row
            x = u0[face] + (y - v0r) * slope[face]
        np.minimum(left, x, out=left, where=cross)
        np.maximum(right, x, out=right, where=cross)
    j0 = np.maximum(np.ceil(left), 0)
    j1 = np.minimum(np.floor(right), w - 1)
    n_cols = np.where(j1 >= j0, j1 - j0 + 1, 0).astype(np.int64)
    inv_row = B[face] * y + C[face]
    A_row = A[face]
    j0 = np.where(n_cols > 0, j0, 0).astype(np.int64)
    itype = np.int32 if h * w < 2**31 else np.int64  # pixel indices: half the memory traffic of int64
    for part in _chunks(np.arange(len(face)), n_cols):
        # Per pixel of the spans: the span's values repeated (sequential, cheaper than gathers
        # through a repeated span index), the column, the flat index, 1/z.
        counts = n_cols[part]
        col = np.arange(int(counts.sum()), dtype=itype)
        col -= np.repeat((np.cumsum(counts) - counts - j0[part]).astype(itype), counts)
        index = np.repeat((row[part] * w).astype(itype), counts)
        index += col
        inv = np.repeat(A_row[part], counts) * col
        inv += np.repeat(inv_row[part], counts)
        with np.errstate(divide="ignore"):
            zz = np.divide(1.0, inv, out=inv)
        ok = zz > 0
        zz = zz.astype(np.float32)
        if ok.all():
            np.minimum.at(depth, index, zz)
        else:
            np.minimum.at(depth, index[ok], zz[ok])


def _fill_cone(depth, cam_vertices, faces, shape, intr) -> None:
    """Faces reaching behind or very near the camera plane: every pixel of the buffer is tested
    against the cone over the face (signs of (v_a x v_b) . d for the ray direction d) and the
    face's plane in front of the camera."""
    h, w = shape
    ax, ay, bx, by = intr
    tri = cam_vertices[faces]
    edges = np.stack([np.cross(tri[:, a], tri[:, b]) for a, b in ((0, 1), (1, 2), (2, 0))], axis=1)  # (N, 3, 3)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    nv0 = np.einsum("ij,ij->i", n, tri[:, 0])
    x = (np.arange(w) - bx) / ax
    y = (np.arange(h) - by) / ay
    X, Y = np.meshgrid(x, y)
    d = np.stack([X.ravel(), Y.ravel(), np.ones(h * w)], axis=1)  # (P, 3) ray directions, z = 1
    for k in range(len(faces)):
        s = d @ edges[k].T  # (P, 3)
        inside = (s >= 0).all(axis=1) | (s <= 0).all(axis=1)
        nd = d @ n[k]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = nv0[k] / nd
        ok = inside & (nd != 0) & (t > 0)
        np.minimum.at(depth, np.flatnonzero(ok), t[ok].astype(np.float32))
