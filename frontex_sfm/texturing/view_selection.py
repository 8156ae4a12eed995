"""View selection: a score per face and photo, and the best photos of every face.

Score of photo v for face f (``score`` option; each builds on the previous):

* ``area``: the face's area in the photo, in pixels (its texel resolution), times the fraction
  of the face's sample points the photo sees (visibility.py). A face seen obliquely, far away or
  half hidden scores low.
* ``area_angle``: times ``cos(angle)`` between the face normal and the direction to the camera:
  foreshortening costs resolution across the tilt, which area alone undercounts.
* ``area_angle_border`` (default): times ``BORDER_FLOOR + (1 - BORDER_FLOOR) min(1, d / margin)``,
  d the distance of the face's centroid from the image border (negative outside the image),
  margin 5 % of the photo's short side: lens distortion and vignetting are worst there. The floor
  keeps the score of a face that runs past the border positive: a photo near its border loses to
  one that sees the face well, but is never dropped when it is the only one (baking paints the
  texels it sees; the next candidate or the fill the rest).

Photos seeing a face at more than ``acos(min_angle_cos)`` from its normal, or from behind, score 0.
The K best photos of each face are kept (``ViewCandidates``), best first: the baking stage falls back
to the next one per texel where the best photo does not see a texel, and a seam-aware labelling
(graph cut) can choose among them later without a rewrite.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from ..cameras.view import View, cam_to_img
from ..progress import Progress
from .parallel import thread_map
from .visibility import DepthMap, points_visible

# Barycentric weights of the sample points of a face: centroid and halfway to each vertex.
FACE_SAMPLES = np.array([[1 / 3, 1 / 3, 1 / 3], [2 / 3, 1 / 6, 1 / 6], [1 / 6, 2 / 3, 1 / 6], [1 / 6, 1 / 6, 2 / 3]])


@dataclass
class ViewCandidates:
    """The K best photos of every face, best first.

    Attributes:
        view: (F, K) int32 index into the list of views, -1 where no (further) photo sees the face.
        score: (F, K) float32 score (see module docstring).
        pixels_per_unit: (F, K) float32 photo pixels per scene unit on the face (sqrt of the
            face's pixel area over its 3D area): the resolution that photo offers.
    """

    view: np.ndarray
    score: np.ndarray
    pixels_per_unit: np.ndarray

    @property
    def best(self) -> np.ndarray:
        """(F,) best photo of every face, -1 for faces no photo sees."""
        return self.view[:, 0]


BORDER_FLOOR = 0.05  # area_angle_border: the factor of a face whose centroid is at or past the border
SMALL_FACE_PX = 64.0  # faces smaller than this in a photo are tested for visibility at their centroid only


class FaceGeometry:
    """What every photo's scoring needs of the mesh, computed once: centroids (F, 3) and their
    three contiguous columns, corner indices as three contiguous columns, normal . centroid (F,).
    One-dimensional gathers of contiguous columns are several times cheaper than gathers of
    (N, 3) rows, which is where most of the per-photo time went."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray,
                 centroids: np.ndarray | None = None, n_dot_c: np.ndarray | None = None):
        faces = np.asarray(faces)
        self.corners = [np.ascontiguousarray(faces[:, k]) for k in range(3)]
        if centroids is None:
            # vertices[faces].mean(axis=1), the same sums ((a + b) + c) / 3, on 1-D columns.
            columns = [np.ascontiguousarray(vertices[:, k]) for k in range(3)]
            self.centroid_cols = []
            for col in columns:
                c = col[self.corners[0]] + col[self.corners[1]]
                c += col[self.corners[2]]
                c /= 3
                self.centroid_cols.append(c)
            self.centroid = np.empty((len(faces), 3))
            for k, c in enumerate(self.centroid_cols):
                self.centroid[:, k] = c
        else:
            self.centroid = np.ascontiguousarray(centroids)
            self.centroid_cols = [np.ascontiguousarray(self.centroid[:, k]) for k in range(3)]
        self.n_dot_c = np.einsum("ij,ij->i", normals, self.centroid) if n_dot_c is None else n_dot_c


def project_columns(view: View, points: np.ndarray, R: np.ndarray | None = None, t: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """u (N,), v (N,) contiguous pixel coordinates (NaN behind the camera) and in_front (N,) of
    (N, 3) world points: :func:`cameras.view.project_points`, the same values, without its
    interleaved (N, 2) arrays (pinhole models inline, the same arithmetic). ``R``, ``t``: the
    view's pose (``view.R``, ``view.t``) if the caller has them. Adding t column by column: a
    broadcast over (N, 3) runs a numpy loop of length 3 per point, 3x the product's cost."""
    R = view.R if R is None else R
    t = view.t if t is None else t
    m = points @ R.T
    if not view.is_pinhole:
        m += t
        uv, front = cam_to_img(view.camera, m)
        return np.ascontiguousarray(uv[:, 0]), np.ascontiguousarray(uv[:, 1]), front
    K = view.K
    z = m[:, 2] + t[2]
    front = z > 1e-12
    z[~front] = np.nan
    u = m[:, 0] + t[0]
    u /= z
    u *= K[0, 0]
    u += K[0, 2]
    v = m[:, 1] + t[1]
    v /= z
    v *= K[1, 1]
    v += K[1, 2]
    return u, v, front


class ProjectedVertices:
    """Vertices (V, 3) projected into one photo, on first use (once, whichever thread asks
    first; the others wait): ``u``, ``v`` (V,) float64 pixel coordinates (COLMAP convention, NaN
    behind the camera; :func:`project_columns`) and ``code`` (V,) uint8: 1 in front of the
    camera, 2 inside the image. Shared by every chunk of faces scored against the photo (and by
    any other step that needs the same projection)."""

    def __init__(self, view: View, vertices: np.ndarray, R: np.ndarray | None = None, t: np.ndarray | None = None):
        self._args = (view, vertices, R, t)
        self._lock = threading.Lock()
        self._columns: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def _get(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        with self._lock:
            if self._columns is None:
                view = self._args[0]
                u, v, front = project_columns(*self._args)
                with np.errstate(invalid="ignore"):  # NaN (behind the camera) compares False
                    inside = (u >= 0) & (u < view.width) & (v >= 0) & (v < view.height)
                code = inside.view(np.uint8) << 1
                code |= front.view(np.uint8)
                self._columns = (u, v, code)
            return self._columns

    @property
    def u(self) -> np.ndarray:
        return self._get()[0]

    @property
    def v(self) -> np.ndarray:
        return self._get()[1]

    @property
    def code(self) -> np.ndarray:
        return self._get()[2]


def _seen(depth_map: DepthMap, u: np.ndarray, v: np.ndarray, z: np.ndarray, depth_tolerance: float) -> np.ndarray:
    """(N,) bool: :func:`visibility.points_visible` (strict test) of points whose pixels (u, v)
    are inside the photo and whose depths z are positive (the caller checked both)."""
    h, w = depth_map.depth.shape
    col = (u / depth_map.scale[0]).astype(np.int64)
    np.clip(col, 0, w - 1, out=col)
    row = (v / depth_map.scale[1]).astype(np.int64)
    np.clip(row, 0, h - 1, out=row)
    row *= w
    row += col
    return z * (1.0 - depth_tolerance) <= depth_map.near.ravel()[row]


def score_faces(
    view: View,
    depth_map: DepthMap,
    vertices: np.ndarray,
    faces: np.ndarray,
    normals: np.ndarray,
    areas: np.ndarray,
    score: str = "area_angle_border",
    min_angle_cos: float = 0.1,
    depth_tolerance: float = 0.01,
    centroids: np.ndarray | None = None,
    n_dot_c: np.ndarray | None = None,
    geometry: FaceGeometry | None = None,
    projected: "ProjectedVertices | None" = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Score every face for one photo.

    Args:
        vertices: (V, 3) scene frame; faces: (F, 3); normals: (F, 3) unit; areas: (F,) units^2.
        centroids: optional (F, 3) face centroids and n_dot_c (F,) normal . centroid, or
            ``geometry`` (both and more), computed once for all photos by select_views.
        projected: ``vertices`` projected into this photo (:class:`ProjectedVertices`), when the
            caller shares one projection between several calls (select_views' chunks).

    Returns:
        score: (F,) float32, 0 where the photo cannot paint the face.
        pixels_per_unit: (F,) float32.
    """
    g = geometry if geometry is not None else FaceGeometry(vertices, faces, normals, centroids, n_dot_c)
    n_faces = len(faces)
    out_score = np.zeros(n_faces, dtype=np.float32)
    out_ppu = np.zeros(n_faces, dtype=np.float32)
    W, H = view.width, view.height
    # Facing the camera and in front of it first (matrix-vector products over all faces), the
    # rest only for the faces that pass, on contiguous columns.
    R, t = view.R, view.t
    C = -R.T @ t
    to_cam_dot_n = normals @ C - g.n_dot_c
    z_centroid = g.centroid @ R[2] + t[2]
    cand = np.flatnonzero((to_cam_dot_n > 0) & (z_centroid > 0))
    c_cols = [np.take(col, cand) for col in g.centroid_cols]
    tx, ty, tz = (C[k] - c_cols[k] for k in range(3))
    tx *= tx
    ty *= ty
    tz *= tz
    tx += ty
    tx += tz
    dist = np.sqrt(tx, out=tx)
    np.maximum(dist, 1e-300, out=dist)
    cos_c = np.take(to_cam_dot_n, cand)
    cos_c /= dist
    keep = np.flatnonzero(cos_c > min_angle_cos)
    if len(keep) == 0:
        return out_score, out_ppu
    cand, cos_c = cand[keep], cos_c[keep]
    # Every vertex projected once (not once per face corner), as contiguous columns.
    p = projected if projected is not None else ProjectedVertices(view, vertices, R, t)
    u_vert, v_vert, code = p._get()
    f0, f1, f2 = (np.take(c, cand) for c in g.corners)
    k0, k1, k2 = code[f0], code[f1], code[f2]
    all_front = (k0 & k1 & k2 & 1).view(bool)
    near_image = ((k0 | k1 | k2) & 2).astype(bool)
    u_c, v_c, _ = project_columns(view, np.take(g.centroid, cand, axis=0), R, t)  # (the centroids are in front: z_centroid > 0)
    with np.errstate(invalid="ignore"):
        inside_c = (u_c >= 0) & (u_c < W) & (v_c >= 0) & (v_c < H)
    near_image |= inside_c
    near_image &= all_front
    ok = np.flatnonzero(near_image)  # every corner in front, and near the image
    cand, u_c, v_c, cos_c, inside_c = cand[ok], u_c[ok], v_c[ok], cos_c[ok], inside_c[ok]
    f0, f1, f2 = f0[ok], f1[ok], f2[ok]
    u0, v0 = u_vert[f0], v_vert[f0]
    e1u, e1v = u_vert[f1] - u0, v_vert[f1] - v0
    e2u, e2v = u_vert[f2] - u0, v_vert[f2] - v0
    e1u *= e2v
    e1v *= e2u
    e1u -= e1v
    area_px = np.abs(e1u, out=e1u)
    area_px *= 0.5
    area_px[~np.isfinite(area_px)] = 0.0
    # Seen fraction: small faces at their centroid, larger ones at FACE_SAMPLES.
    seen_fraction = np.zeros(len(cand))
    small = area_px < SMALL_FACE_PX
    at_centroid = np.flatnonzero(small & inside_c)  # outside the photo: not seen
    if len(at_centroid):
        seen_fraction[at_centroid] = _seen(depth_map, u_c[at_centroid], v_c[at_centroid],
                                           z_centroid[cand[at_centroid]], depth_tolerance)
    large = np.flatnonzero(~small)
    if len(large):
        samples = np.einsum("sk,fkd->fsd", FACE_SAMPLES, vertices[faces[cand[large]]]).reshape(-1, 3)
        vis, _ = points_visible(view, depth_map, samples, depth_tolerance)
        seen_fraction[large] = vis.reshape(len(large), len(FACE_SAMPLES)).mean(axis=1)
    s = area_px * seen_fraction
    if score in ("area_angle", "area_angle_border"):
        s *= cos_c
    if score == "area_angle_border":
        margin = 0.05 * min(W, H)
        d_border = np.minimum(np.minimum(u_c, W - u_c), np.minimum(v_c, H - v_c))
        d_border = np.nan_to_num(d_border, copy=False)
        d_border /= margin
        np.clip(d_border, 0.0, 1.0, out=d_border)
        d_border *= 1.0 - BORDER_FLOOR
        d_border += BORDER_FLOOR
        s *= d_border
    out_score[cand] = s
    area_px /= np.maximum(areas[cand], 1e-300)
    out_ppu[cand] = np.sqrt(area_px, out=area_px)
    return out_score, out_ppu


CHUNK_FACES = 1 << 16  # faces scored together: a fixed split (the same whatever the thread count)


class _Chunk:
    """A run of faces [lo, hi) (indices into the whole mesh's vertices) with its geometry."""

    def __init__(self, lo: int, hi: int, vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray,
                 areas: np.ndarray):
        self.lo, self.hi = lo, hi
        self.faces, self.normals, self.areas = faces[lo:hi], normals[lo:hi], areas[lo:hi]
        self.geometry = FaceGeometry(vertices, self.faces, self.normals)
        # Photos merged into this chunk's rows so far: each merges in photo order (merge_in_order).
        self.merged = 0
        self.failed = False
        self.turn = threading.Condition()

    def merge_in_order(self, index: int, merge) -> None:
        """Run ``merge()`` once photo ``index - 1`` has been merged into this chunk (photos are
        items in order, so the wait is for an earlier item: it always ends, or fails)."""
        with self.turn:
            self.turn.wait_for(lambda: self.merged == index or self.failed)
            if self.failed:
                raise RuntimeError("view selection: an earlier photo's scoring of this chunk failed")
            try:
                merge()
            except BaseException:
                self.failed = True
                raise
            finally:
                self.merged += 1
                self.turn.notify_all()

    def fail(self) -> None:
        """Release the photos waiting to merge after one whose scoring raised (they raise too)."""
        with self.turn:
            self.failed = True
            self.turn.notify_all()


def select_views(
    views: list[View],
    depth_maps: list[DepthMap],
    vertices: np.ndarray,
    faces: np.ndarray,
    normals: np.ndarray,
    areas: np.ndarray,
    *,
    k: int = 4,
    score: str = "area_angle_border",
    min_angle_cos: float = 0.1,
    depth_tolerance: float = 0.01,
    threads: int | None = 1,
) -> ViewCandidates:
    """The K best photos of every face over all photos (streamed: one photo's scores at a time,
    merged in photo order). Every photo projects the vertices once (ProjectedVertices) and scores
    the faces in fixed chunks of CHUNK_FACES; the (photo, chunk) items run on ``threads`` threads
    (None: all cores), photo after photo without waiting for a photo's last chunk, and each
    merges its scores into its chunk's rows of the K best, in photo order. The result does not
    depend on the thread count (every chunk is computed the same way, and merged in the same
    order)."""
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces)
    n_faces = len(faces)
    bounds = list(range(0, n_faces, CHUNK_FACES)) + [n_faces]
    chunks = [_Chunk(lo, hi, vertices, faces, normals, areas) for lo, hi in zip(bounds[:-1], bounds[1:])]
    # The K best so far as K contiguous columns each (best first): a photo's scores are inserted
    # on the rows it enters only (_insert), chunk by chunk into views of these columns.
    top_s = [np.zeros(n_faces, dtype=np.float32) for _ in range(k)]
    top_v = [np.full(n_faces, -1, dtype=np.int32) for _ in range(k)]
    top_p = [np.zeros(n_faces, dtype=np.float32) for _ in range(k)]

    def items():
        for index, (view, depth_map) in enumerate(zip(views, depth_maps)):
            projected = ProjectedVertices(view, vertices)  # projected by the first chunk that needs it
            for c in chunks:
                yield index, view, depth_map, projected, c

    def score_chunk(item):
        index, view, depth_map, projected, c = item
        try:
            s, ppu = score_faces(view, depth_map, vertices, c.faces, c.normals, c.areas, score=score,
                                 min_angle_cos=min_angle_cos, depth_tolerance=depth_tolerance,
                                 geometry=c.geometry, projected=projected)
        except BaseException:
            c.fail()
            raise
        # Merged on the worker (in photo order per chunk), not on the calling thread.
        c.merge_in_order(index, lambda: _insert([t[c.lo:c.hi] for t in top_s], [t[c.lo:c.hi] for t in top_v],
                                                [t[c.lo:c.hi] for t in top_p], index, s, ppu))
        return index, view

    with Progress(len(views), "photos scored", "photo") as bar:
        done = 0
        for index, view in thread_map(score_chunk, items(), threads):
            done += 1
            if done % len(chunks) == 0:
                bar.step("  view selection %d/%d: %s", index + 1, len(views), view.name)
    top_view, top_score, top_ppu = (np.stack(t, axis=1) for t in (top_v, top_s, top_p))
    top_view[top_score <= 0] = -1
    return ViewCandidates(view=top_view, score=top_score, pixels_per_unit=top_ppu)


def _insert(top_s: list[np.ndarray], top_v: list[np.ndarray], top_p: list[np.ndarray], index: int,
            s: np.ndarray, ppu: np.ndarray) -> None:
    """Insert photo ``index``'s scores s (F,) and ppu (F,) into the K columns (best first) of
    the best scores, photos and pixels per unit so far (in place)."""
    rows = np.flatnonzero(s > top_s[-1])
    if len(rows) == 0:
        return
    x = s[rows]
    # The new photo goes before the first column it beats strictly (ties keep the earlier
    # photo: deterministic); the columns are sorted best first, so that column is the number
    # of columns at least as good. The entries from it on move down one: column j takes column
    # j - 1 on the rows whose new entry goes before j (right to left, so each is read first).
    pos = np.zeros(len(rows), dtype=np.int8)
    for col in top_s[:-1]:
        pos += col[rows] >= x
    K = len(top_s)
    # Photos are inserted in index order: before photo ``index`` only the first ``index``
    # columns hold entries, and moving the empty ones would copy zeros onto zeros.
    for j in range(min(K - 1, index), 0, -1):
        r = rows[pos < j]
        if len(r) == 0:
            break  # (fewer rows move at every step left)
        for top in (top_s, top_v, top_p):
            top[j][r] = top[j - 1][r]
    for p in range(K):
        sel = np.flatnonzero(pos == p)
        if len(sel) == 0:
            continue
        r = rows[sel]
        top_s[p][r] = x[sel]
        top_v[p][r] = index
        top_p[p][r] = ppu[r]
