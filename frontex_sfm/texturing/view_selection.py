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

from dataclasses import dataclass

import numpy as np

from ..cameras.view import View, cam_to_img, project_points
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
    columns, corner indices as three contiguous columns, normal . centroid (F,). One-dimensional
    gathers of contiguous columns are several times cheaper than gathers of (N, 3) rows, which is
    where most of the per-photo time went."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray,
                 centroids: np.ndarray | None = None, n_dot_c: np.ndarray | None = None):
        faces = np.asarray(faces)
        self.centroid = np.ascontiguousarray(vertices[faces].mean(axis=1) if centroids is None else centroids)
        self.n_dot_c = np.einsum("ij,ij->i", normals, self.centroid) if n_dot_c is None else n_dot_c
        self.corners = [np.ascontiguousarray(faces[:, k]) for k in range(3)]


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
) -> tuple[np.ndarray, np.ndarray]:
    """Score every face for one photo.

    Args:
        vertices: (V, 3) scene frame; faces: (F, 3); normals: (F, 3) unit; areas: (F,) units^2.
        centroids: optional (F, 3) face centroids and n_dot_c (F,) normal . centroid, or
            ``geometry`` (both and more), computed once for all photos by select_views.

    Returns:
        score: (F,) float32, 0 where the photo cannot paint the face.
        pixels_per_unit: (F,) float32.
    """
    g = geometry if geometry is not None else FaceGeometry(vertices, faces, normals, centroids, n_dot_c)
    n_faces = len(faces)
    out_score = np.zeros(n_faces, dtype=np.float32)
    out_ppu = np.zeros(n_faces, dtype=np.float32)
    # Facing the camera and in front of it first (matrix-vector products over all faces), the
    # rest only for the faces that pass.
    R, t = view.R, view.t
    C = -R.T @ t
    to_cam_dot_n = normals @ C - g.n_dot_c
    z_centroid = g.centroid @ R[2] + t[2]
    cand = np.flatnonzero((to_cam_dot_n > 0) & (z_centroid > 0))
    centroid = np.take(g.centroid, cand, axis=0)
    to_cam = C - centroid
    dist = np.sqrt(to_cam[:, 0] * to_cam[:, 0] + to_cam[:, 1] * to_cam[:, 1] + to_cam[:, 2] * to_cam[:, 2])
    cos_c = to_cam_dot_n[cand] / np.maximum(dist, 1e-300)
    keep = np.flatnonzero(cos_c > min_angle_cos)
    cand, cos_c, centroid = cand[keep], cos_c[keep], np.take(centroid, keep, axis=0)
    if len(cand) == 0:
        return out_score, out_ppu
    # Every vertex projected once (not once per face corner), kept as contiguous columns.
    uv_vert, front_vert = project_points(view, vertices)
    u_vert, v_vert = np.ascontiguousarray(uv_vert[:, 0]), np.ascontiguousarray(uv_vert[:, 1])
    with np.errstate(invalid="ignore"):
        in_image = front_vert & (u_vert >= 0) & (u_vert < view.width) & (v_vert >= 0) & (v_vert < view.height)
    f0, f1, f2 = (c[cand] for c in g.corners)
    all_front = front_vert[f0] & front_vert[f1] & front_vert[f2]
    uv_c, _ = cam_to_img(view.camera, centroid @ R.T + t)  # (the centroids are in front: z_centroid > 0)
    with np.errstate(invalid="ignore"):
        inside_c = (uv_c[:, 0] >= 0) & (uv_c[:, 0] < view.width) & (uv_c[:, 1] >= 0) & (uv_c[:, 1] < view.height)
    near_image = in_image[f0] | in_image[f1] | in_image[f2] | inside_c
    ok = np.flatnonzero(all_front & near_image)  # every corner in front, and near the image
    cand, uv_c, cos_c = cand[ok], np.take(uv_c, ok, axis=0), cos_c[ok]
    f0, f1, f2 = f0[ok], f1[ok], f2[ok]
    u0, v0 = u_vert[f0], v_vert[f0]
    e1u, e1v = u_vert[f1] - u0, v_vert[f1] - v0
    e2u, e2v = u_vert[f2] - u0, v_vert[f2] - v0
    area_px = 0.5 * np.abs(e1u * e2v - e1v * e2u)
    area_px = np.where(np.isfinite(area_px), area_px, 0.0)
    # Seen fraction: small faces at their centroid, larger ones at FACE_SAMPLES.
    seen_fraction = np.zeros(len(cand))
    small = area_px < SMALL_FACE_PX
    if small.any():
        vis, _ = points_visible(view, depth_map, None, depth_tolerance, uv=uv_c[small], z=z_centroid[cand[small]])
        seen_fraction[small] = vis
    large = np.flatnonzero(~small)
    if len(large):
        samples = np.einsum("sk,fkd->fsd", FACE_SAMPLES, vertices[faces[cand[large]]]).reshape(-1, 3)
        vis, _ = points_visible(view, depth_map, samples, depth_tolerance)
        seen_fraction[large] = vis.reshape(len(large), len(FACE_SAMPLES)).mean(axis=1)
    s = area_px * seen_fraction
    if score in ("area_angle", "area_angle_border"):
        s = s * cos_c
    if score == "area_angle_border":
        margin = 0.05 * min(view.width, view.height)
        d_border = np.minimum(np.minimum(uv_c[:, 0], view.width - uv_c[:, 0]),
                              np.minimum(uv_c[:, 1], view.height - uv_c[:, 1]))
        s = s * (BORDER_FLOOR + (1.0 - BORDER_FLOOR) * np.clip(np.nan_to_num(d_border) / margin, 0.0, 1.0))
    out_score[cand] = s
    out_ppu[cand] = np.sqrt(area_px / np.maximum(areas[cand], 1e-300))
    return out_score, out_ppu


CHUNK_FACES = 1 << 16  # faces scored together: a fixed split (the same whatever the thread count)


class _Chunk:
    """A run of faces [lo, hi) with its own vertices (those its faces use, renumbered), so that
    a photo's scoring of the chunk projects only them, on arrays that stay in the cache."""

    def __init__(self, lo: int, hi: int, vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray,
                 areas: np.ndarray, whole: bool):
        self.lo, self.hi = lo, hi
        if whole:  # one chunk: the mesh as given
            self.vertices, self.faces, self.normals, self.areas = vertices, faces, normals, areas
        else:
            used, local = np.unique(np.asarray(faces[lo:hi]), return_inverse=True)
            self.vertices = vertices[used]
            self.faces = local.reshape(-1, 3)
            self.normals, self.areas = normals[lo:hi], areas[lo:hi]
        self.geometry = FaceGeometry(self.vertices, self.faces, self.normals)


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
    merged in photo order). Every photo scores the faces in fixed chunks of CHUNK_FACES, each
    chunk's scores merged into its own rows of the K best, on ``threads`` threads (None: all
    cores): the scoring and the merge both run in parallel, and the result does not depend on
    the thread count (every chunk is computed the same way)."""
    n_faces = len(faces)
    bounds = list(range(0, n_faces, CHUNK_FACES)) + [n_faces]
    whole = len(bounds) <= 2
    chunks = [_Chunk(lo, hi, vertices, faces, normals, areas, whole) for lo, hi in zip(bounds[:-1], bounds[1:])]
    # The K best so far as K contiguous columns each (best first): a photo's scores are inserted
    # on the rows it enters only (_insert), chunk by chunk into views of these columns.
    top_s = [np.zeros(n_faces, dtype=np.float32) for _ in range(k)]
    top_v = [np.full(n_faces, -1, dtype=np.int32) for _ in range(k)]
    top_p = [np.zeros(n_faces, dtype=np.float32) for _ in range(k)]

    with Progress(len(views), "photos scored", "photo") as bar:
        for index, (view, depth_map) in enumerate(zip(views, depth_maps)):
            def score_chunk(c: _Chunk, view=view, depth_map=depth_map, index=index) -> None:
                s, ppu = score_faces(view, depth_map, c.vertices, c.faces, c.normals, c.areas, score=score,
                                     min_angle_cos=min_angle_cos, depth_tolerance=depth_tolerance,
                                     geometry=c.geometry)
                _insert([t[c.lo:c.hi] for t in top_s], [t[c.lo:c.hi] for t in top_v],
                        [t[c.lo:c.hi] for t in top_p], index, s, ppu)

            for _ in thread_map(score_chunk, chunks, threads):
                pass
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
    # of columns at least as good. Only the entries after it move (down one), per position.
    pos = np.zeros(len(rows), dtype=np.int8)
    for col in top_s[:-1]:
        pos += col[rows] >= x
    K = len(top_s)
    for p in range(K):
        sel = np.flatnonzero(pos == p)
        if len(sel) == 0:
            continue
        r = rows[sel]
        for j in range(K - 1, p, -1):
            for top in (top_s, top_v, top_p):
                top[j][r] = top[j - 1][r]
        top_s[p][r] = x[sel]
        top_v[p][r] = index
        top_p[p][r] = ppu[r]
