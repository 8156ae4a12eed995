"""Baking: every atlas texel painted from its photo through the exact face-to-photo map.

For a face with corners X0, X1, X2 (scene frame) at texel coordinates p0, p1, p2 the map from
texel coordinates p = (x, y) to the 3D point is affine inside the face:
``X(p) = A_f p + b_f`` with ``A_f = [X1 - X0, X2 - X0] [p1 - p0, p2 - p0]^-1`` and
``b_f = X0 - A_f p0``. For a pinhole photo the texel-to-photo map is then the exact homography
``H = K [R A_f | R b_f + t]`` (METHOD.md section 5; for a flat chart this is the paper's front
texture); for a photo with lens distortion X(p) goes through the COLMAP camera model instead.

Which photo paints a texel: the first of its face's candidate photos (best first) that sees the
texel's own 3D point (inside the image, in front, not hidden: the depth test of visibility.py)
away from a depth discontinuity of that photo (silhouettes.py: within about a depth-map pixel
plus the sample's filter radius of one, the photo's pixel may mix in the background). Where every
candidate sees the texel only at such an edge, none paints it: it is filled like the texels no
photo sees (fill.py, from the chart's painted texels), so a ridge against the sky takes the roof's
colour and not the sky's. The photo is sampled with a filter matched to the texel's footprint:
trilinear interpolation in a Gaussian pyramid (cv2.pyrDown) at the level where one texel covers
about one pixel, never point sampling.

Two passes, each one work item per photo on ``threads`` threads (texturing/parallel.py; results
are combined in photo order, so the output does not depend on the thread count): the visibility
pass needs only the depth maps; the painting pass streams the photos (a few photos and their
pyramids in memory at a time) and paints, per page, only the texels that photo paints, their
homographies evaluated in float32 relative to each face's first corner.

Texel conventions: see atlas.py (texel (i, j) centre at (i + 0.5, j + 0.5), y down).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from .atlas import Atlas
from ..cameras.view import View, cam_to_img, world_to_cam
from .. import photos
from ..errors import FrontexError
from ..progress import log
from .adjacency import face_adjacency
from .fill import fill_holes, fill_outward
from .parallel import thread_map
from .sampling import barycentric, build_pyramid, sample_pyramid, sample_trilinear  # noqa: F401 (re-exported)
from .silhouettes import EDGE_MARGIN, edge_distance
from .view_selection import ViewCandidates
from .visibility import DepthMap

RASTER_CHUNK = 8_000_000  # candidate texels per rasterisation chunk (bounds memory)
SAMPLE_CHUNK = 65_536  # texels per sampling chunk (fixed: chunking never depends on the thread count)
UNSEEN_FILL = ("smooth", "flat", "mark")


@dataclass
class BakeResult:
    """Pages and figures of the baking stage.

    Attributes:
        pages: list of (H, W, 3) uint8 RGB.
        texels_painted: texels painted from a photo.
        texels_unseen: chart texels that no photo sees (filled, see fill.py).
        texels_fallback: texels painted from a photo other than their face's best (the best one
            does not see them: hidden, outside the image, or only at a silhouette).
        texels_silhouette: texels every candidate photo sees only at a depth discontinuity
            (filled like the unseen ones).
        texels_per_view: (n_views,) int64 texels painted by each photo.
        skipped_photos: names of photos that could not be read.
        unseen_area: surface no photo sees, scene units squared (per face: its area times the
            share of its texels no photo sees).
    """

    pages: list[np.ndarray]
    texels_painted: int = 0
    texels_unseen: int = 0
    texels_fallback: int = 0
    texels_silhouette: int = 0
    texels_per_view: np.ndarray | None = None
    skipped_photos: list[str] = field(default_factory=list)
    unseen_area: float = 0.0


def face_affine_maps(vertices: np.ndarray, faces: np.ndarray, corner_texel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-face affine map texel -> scene point, ``X = A p + b``.

    Returns:
        A: (F, 3, 2), b: (F, 3) (scene units per texel, scene units).
    """
    X = vertices[faces]
    E = np.stack([X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]], axis=2)  # (F, 3, 2)
    U = np.stack([corner_texel[:, 1] - corner_texel[:, 0], corner_texel[:, 2] - corner_texel[:, 0]], axis=2)
    det = U[:, 0, 0] * U[:, 1, 1] - U[:, 0, 1] * U[:, 1, 0]
    det = np.where(np.abs(det) > 1e-12, det, 1e-12)
    U_inv = np.stack([np.stack([U[:, 1, 1], -U[:, 0, 1]], 1), np.stack([-U[:, 1, 0], U[:, 0, 0]], 1)], 1) / det[:, None, None]
    A = E @ U_inv
    b = X[:, 0] - np.einsum("fij,fj->fi", A, corner_texel[:, 0])
    return A, b


def face_homographies(view: View, A: np.ndarray, b: np.ndarray, faces: np.ndarray | None = None) -> np.ndarray:
    """(F, 3, 3) exact homographies texel -> photo pixel, ``K [R A | R b + t]`` (pinhole views).

    With ``faces`` (bool (F,) or indices), only those rows are computed (the others are zero).
    """
    K, R, t = view.K, view.R, view.t
    H = np.zeros((len(A), 3, 3))
    sel = slice(None) if faces is None else faces
    M = np.concatenate([R @ A[sel], (b[sel] @ R.T + t)[:, :, None]], axis=2)
    H[sel] = K @ M
    return H


def rasterize_page(corner_texel: np.ndarray, face_ids: np.ndarray, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Face id of every texel of one page, -1 where none.

    Conservative: a texel belongs to a face when its square overlaps the face's triangle, so the
    texels around a chart's border that bilinear filtering reads are painted from the face's own
    map rather than left to the gutter fill. Texels whose centre lies inside a face take that
    face; the others (border texels) take any face whose triangle their square overlaps.

    Args:
        corner_texel: (Fp, 3, 2) texel coordinates of the page's faces.
        face_ids: (Fp,) ids written into the map.
        size: (width, height) of the page.

    Returns:
        face_map: (H, W) int32; border: (H, W) bool, True for texels whose centre is outside
        their face (their sample point must be clamped onto the face).
    """
    width, height = size
    face_map = np.full(width * height, -1, dtype=np.int32)
    border_face = np.full(width * height, -1, dtype=np.int32)
    p = corner_texel.astype(np.float64)
    # Texel squares [i, i+1) that meet the triangle's bounding box.
    lo = np.clip(np.floor(p.min(axis=1)).astype(np.int64), 0, [width, height])
    hi = np.clip(np.ceil(p.max(axis=1)).astype(np.int64), 0, [width, height])
    nx, ny = np.maximum(hi[:, 0] - lo[:, 0], 0), np.maximum(hi[:, 1] - lo[:, 1], 0)
    count = nx * ny
    # Edge k as a signed distance d_k(x, y) = a x + b y + c, positive inside, and the margin m_k
    # by which a texel's square reaches past the edge: per face (F, 3, 4) = [a, b, c, m].
    e = np.stack([p[:, 1] - p[:, 0], p[:, 2] - p[:, 1], p[:, 0] - p[:, 2]], axis=1)  # (F, 3, 2)
    orient = np.sign(e[:, 0, 0] * e[:, 2, 1] - e[:, 0, 1] * e[:, 2, 0])  # -cross(e0, -e2)
    n = np.stack([-e[:, :, 1], e[:, :, 0]], axis=2) * -orient[:, None, None]
    n /= np.maximum(np.linalg.norm(n, axis=2, keepdims=True), 1e-12)
    c = -np.einsum("fkd,fkd->fk", n, p)
    coef = np.concatenate([n, c[:, :, None], 0.5 * np.abs(n).sum(axis=2, keepdims=True)], axis=2).astype(np.float32)
    # Faces grouped by the size of their texel bounding box: each group is one broadcast over
    # (faces, rows, columns), with no per-texel gathers.
    size_key = nx * (int(ny.max(initial=0)) + 1) + ny
    order = np.argsort(size_key, kind="stable")
    bounds = np.flatnonzero(np.diff(size_key[order])) + 1
    for group in np.split(order, bounds):
        gx, gy = int(nx[group[0]]), int(ny[group[0]])
        if gx == 0 or gy == 0:
            continue
        per_chunk = max(1, RASTER_CHUNK // (gx * gy))
        for g0 in range(0, len(group), per_chunk):
            idx = group[g0:g0 + per_chunk]
            ix = lo[idx, 0][:, None, None] + np.arange(gx, dtype=np.int64)[None, None, :]  # (n, 1, gx)
            iy = lo[idx, 1][:, None, None] + np.arange(gy, dtype=np.int64)[None, :, None]  # (n, gy, 1)
            cx, cy = (ix + 0.5).astype(np.float32), (iy + 0.5).astype(np.float32)
            k = coef[idx][:, :, None, None, :]  # (n, 3, 1, 1, 4)
            inside = np.ones((len(idx), gy, gx), dtype=bool)
            touch = np.ones((len(idx), gy, gx), dtype=bool)
            for e_k in range(3):
                d = k[:, e_k, ..., 0] * cx + k[:, e_k, ..., 1] * cy + k[:, e_k, ..., 2]
                inside &= d >= 0
                touch &= d >= -k[:, e_k, ..., 3]
            lin = iy * width + ix  # (n, gy, gx)
            fid = np.broadcast_to(face_ids[idx][:, None, None], lin.shape)
            face_map[lin[inside]] = fid[inside]
            edge = touch & ~inside
            border_face[lin[edge]] = fid[edge]
    border = (face_map < 0) & (border_face >= 0)
    face_map[border] = border_face[border]
    return face_map.reshape(height, width), border.reshape(height, width)


def clamp_to_triangles(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Move points p (N, 2) that lie outside their triangles tri (N, 3, 2) onto them.

    Border texels of a chart (conservative rasterisation) then read the photo at the face's own
    edge, not past it where the photo may show the background or another surface.
    """
    return np.einsum("nk,nkd->nd", barycentric(p, tri), tri)


def texel_points(lin: np.ndarray, width: int, face: np.ndarray, border: np.ndarray,
                 corner_texel: np.ndarray) -> np.ndarray:
    """(N, 2) sample points of texels ``lin`` (y * width + x): their centres, clamped onto their
    face ``face`` (N,) where ``border`` (N,) says the centre lies outside it."""
    p = np.stack([lin % width + 0.5, lin // width + 0.5], axis=1).astype(np.float64)
    if border.any():
        p[border] = clamp_to_triangles(p[border], corner_texel[face[border]])
    return p


def texel_to_photo(view: View, A: np.ndarray, b: np.ndarray, face: np.ndarray, p: np.ndarray,
                   H: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Photo coordinates and footprint of texel sample points p (N, 2) of faces ``face`` (N,).

    Pinhole photos use the exact homography H (F, 3, 3); distorted photos map the texel's 3D
    point through the camera model. The footprint is the longer of the two columns of the
    map's Jacobian (photo pixels per texel), by finite differences for distorted photos.

    Returns:
        uv: (N, 2) COLMAP pixel coordinates; footprint: (N,) pixels.
    """
    if H is not None:
        Hf = H[face]
        m = np.einsum("nij,nj->ni", Hf[:, :, :2], p) + Hf[:, :, 2]
        uv = m[:, :2] / m[:, 2:3]
        # d(uv)/dp = (H[:2, :2] - uv H[2, :2]) / m_z
        J = (Hf[:, :2, :2] - uv[:, :, None] * Hf[:, 2:3, :2]) / m[:, 2:3, None]
        foot = np.maximum(np.linalg.norm(J[:, :, 0], axis=1), np.linalg.norm(J[:, :, 1], axis=1))
        return uv, foot
    Af, bf = A[face], b[face]
    X = np.einsum("nij,nj->ni", Af, p) + bf
    cam = world_to_cam(view, X)
    uv, _ = cam_to_img(view.camera, cam)
    dx = cam_to_img(view.camera, cam + Af[:, :, 0] @ view.R.T)[0] - uv
    dy = cam_to_img(view.camera, cam + Af[:, :, 1] @ view.R.T)[0] - uv
    foot = np.maximum(np.linalg.norm(dx, axis=1), np.linalg.norm(dy, axis=1))
    return uv, np.nan_to_num(foot, nan=1.0)


def read_photo(view: View) -> np.ndarray:
    """The photo as (H, W, 3) uint8 RGB, raw pixel order (EXIF orientation ignored, as COLMAP does);
    a truncated or damaged file raises (:mod:`frontex_sfm.photos`)."""
    return photos.read_photo(view)


def fill_empty(page: np.ndarray, painted: np.ndarray) -> np.ndarray:
    """Give every texel not painted the colour of the nearest painted texel.

    The gutters around the charts (and everything beyond them) thus continue the charts' border
    colours outward, so bilinear filtering and mipmaps never read an empty texel. One call of
    OpenCV's distance transform with labels (DIST_LABEL_PIXEL numbers the painted texels in
    raster order) does it for a whole page.

    Args:
        page: (H, W, 3) float32 colours (garbage where not painted).
        painted: (H, W) bool.
    """
    if page.dtype == np.uint8:
        return fill_outward(page, painted)
    if painted.all():
        return page
    if not painted.any():
        return np.zeros_like(page)
    _, label = cv2.distanceTransformWithLabels((~painted).astype(np.uint8), cv2.DIST_L2, 3,
                                               labelType=cv2.DIST_LABEL_PIXEL)
    return page[painted][label - 1]


@dataclass
class _Page:
    """The chart texels of one page, in raster order."""

    size: tuple[int, int]
    lin: np.ndarray  # (N,) int64 texel index y * W + x
    face: np.ndarray  # (N,) int64
    px: np.ndarray  # (N,) float32 sample point (texel centre, or clamped onto its face)
    py: np.ndarray


def _page_texels(atlas: Atlas, page_index: int) -> _Page:
    size = atlas.page_sizes[page_index]
    on_page = np.flatnonzero(atlas.face_page == page_index)
    face_map, border_map = rasterize_page(atlas.corner_texel[on_page], on_page.astype(np.int32), size)
    rows, cols = np.nonzero(face_map >= 0)
    lin = rows * size[0] + cols
    face = face_map.ravel()[lin].astype(np.int64)
    border = np.flatnonzero(border_map.ravel()[lin])
    del face_map, border_map
    px = cols.astype(np.float32) + np.float32(0.5)
    py = rows.astype(np.float32) + np.float32(0.5)
    if len(border):
        p = clamp_to_triangles(np.stack([px[border], py[border]], axis=1).astype(np.float64),
                               atlas.corner_texel[face[border]])
        px[border], py[border] = p[:, 0], p[:, 1]
    return _Page(size=size, lin=lin, face=face, px=px, py=py)


class _PhotoMaps:
    """Texel -> photo maps of all faces in one photo.

    Pinhole photos: each face's homography ``K [R | t] G_f`` with ``G_f = [[A_f, A_f o_f + b_f],
    [0, 0, 1]]``, the face's texel -> scene map shifted to its first corner o_f (so that the
    texel offsets p - o are small and float32 keeps about 1e-4 pixels): one (3, 4) x (4, 3F)
    product for all faces, kept as (9, F) float32 coefficients; the homogeneous third coordinate
    is the camera-frame depth. Other photos: the 3D point through the camera model (float64).
    """

    def __init__(self, view: View, A: np.ndarray, b: np.ndarray, origin: tuple[np.ndarray, np.ndarray],
                 G: np.ndarray):
        self.view = view
        self.ox, self.oy = origin
        self.pinhole = view.is_pinhole
        if self.pinhole:
            P = view.K @ np.concatenate([view.R, view.t[:, None]], axis=1)
            n = G.shape[1] // 3
            self.coef = np.ascontiguousarray((P @ G).reshape(3, n, 3).transpose(0, 2, 1).reshape(9, n),
                                             dtype=np.float32)
        else:
            self.A, self.b = A, b

    def project(self, face: np.ndarray, px: np.ndarray, py: np.ndarray, footprint: bool = False):
        """Photo coordinates (COLMAP convention) u, v and camera-frame depth z (float32 (m,) each;
        NaN where the model cannot project) of texel sample points (px, py) of faces ``face``, and
        with ``footprint`` their footprint (photo pixels per texel, the longer column of the map's
        Jacobian), else None."""
        dx = px - self.ox[face]
        dy = py - self.oy[face]
        if self.pinhole:
            c = self.coef[:, face]
            mz = c[6] * dx + c[7] * dy + c[8]
            with np.errstate(divide="ignore", invalid="ignore"):
                inv = np.float32(1.0) / mz
                u = (c[0] * dx + c[1] * dy + c[2]) * inv
                v = (c[3] * dx + c[4] * dy + c[5]) * inv
                foot = None
                if footprint:
                    j0 = np.hypot(c[0] - u * c[6], c[3] - v * c[6])
                    j1 = np.hypot(c[1] - u * c[7], c[4] - v * c[7])
                    foot = np.maximum(j0, j1) * np.abs(inv)
            return u, v, mz, foot
        p = np.stack([px, py], axis=1).astype(np.float64)
        uv, foot = texel_to_photo(self.view, self.A, self.b, face, p)
        X = np.einsum("nij,nj->ni", self.A[face], p) + self.b[face]
        z = X @ self.view.R[2] + self.view.t[2]
        return (uv[:, 0].astype(np.float32), uv[:, 1].astype(np.float32), z.astype(np.float32),
                foot.astype(np.float32) if footprint else None)


def _bounds(view: np.ndarray, n_views: int) -> np.ndarray:
    """(n_views + 2,) start of the runs of -1, 0, 1, ... in ``view`` (N,) sorted stably by value."""
    return np.concatenate([[0], np.cumsum(np.bincount(view.astype(np.int64) + 1, minlength=n_views + 1))])


class _Baker:
    """The state shared by the two passes (see module docstring)."""

    def __init__(self, vertices, faces, atlas, candidates, views, depth_maps, depth_tolerance, min_angle_cos,
                 correction, blend, strict):
        self.vertices, self.faces, self.atlas = vertices, faces, atlas
        self.candidates, self.views, self.depth_maps = candidates, views, depth_maps
        self.depth_tolerance, self.min_angle_cos = depth_tolerance, min_angle_cos
        self.correction, self.blend, self.strict = correction, blend, strict
        self.A, self.b = face_affine_maps(vertices, faces, atlas.corner_texel)
        o = atlas.corner_texel[:, 0].astype(np.float32)
        self.origin = (np.ascontiguousarray(o[:, 0]), np.ascontiguousarray(o[:, 1]))
        # (4, 3F): per face [[A, A o + b], [0, 0, 1]] (texel offsets from o -> homogeneous scene point).
        G = np.zeros((len(faces), 4, 3))
        G[:, :3, :2] = self.A
        G[:, :3, 2] = self.b + np.einsum("fij,fj->fi", self.A, o.astype(np.float64))
        G[:, 3, 2] = 1.0
        self.G = np.ascontiguousarray(G.transpose(1, 0, 2).reshape(4, -1))
        self.pages: list[_Page] = []
        self.view_of: list[np.ndarray] = []  # per page (N,) int16 photo painting each texel, -1 none
        self.order: list[np.ndarray] = []  # per page: texels sorted by view_of
        self.bounds: list[np.ndarray] = []  # per page: start of each photo's texels in order
        self._edges: dict[int, np.ndarray] = {}

    # ------------------------------------------------------------------ visibility pass
    def test(self, job: tuple[int, int, list[np.ndarray]]) -> list[tuple[np.ndarray, np.ndarray]]:
        """For photo v, a rank and per page the texels (indices) whose candidate v is at that rank:
        (seen, seen away from a silhouette), (n,) bool each."""
        v, rank, per_page = job
        view, dm = self.views[v], self.depth_maps[v]
        if v not in self._edges:  # each photo is tested by one thread at a time
            self._edges[v] = edge_distance(view, dm, self.min_angle_cos).ravel()
        dist = self._edges[v]
        h, w = dm.depth.shape
        near = (dm.reach if dm.reach is not None else dm.near).ravel()
        inv_sx, inv_sy = np.float32(1.0 / dm.scale[0]), np.float32(1.0 / dm.scale[1])
        keep_z = np.float32(1.0 - self.depth_tolerance)
        face_ids = np.flatnonzero(self.candidates.view[:, rank] == v)
        maps = _PhotoMaps(view, self.A, self.b, self.origin, self.G)
        # Margin around silhouettes: EDGE_MARGIN depth-map pixels plus the radius of the sample's
        # filter (half its footprint: the photo's pixels per unit on the face over the texels').
        margin = np.zeros(len(self.faces), dtype=np.float32)
        foot = self.candidates.pixels_per_unit[face_ids, rank] / self.atlas.texels_per_unit[face_ids]
        margin[face_ids] = EDGE_MARGIN + 0.5 * foot / float(np.mean(dm.scale))
        out = []
        for page, idx_all in zip(self.pages, per_page):
            seen = np.zeros(len(idx_all), dtype=bool)
            clean = np.zeros(len(idx_all), dtype=bool)
            for c0 in range(0, len(idx_all), SAMPLE_CHUNK):
                idx = idx_all[c0:c0 + SAMPLE_CHUNK]
                face = page.face[idx]
                u, vv, z, _ = maps.project(face, page.px[idx], page.py[idx])
                with np.errstate(invalid="ignore"):
                    inside = (z > 0) & (u >= 0) & (u < view.width) & (vv >= 0) & (vv < view.height)
                sel = np.flatnonzero(inside)
                cell = (np.minimum((vv[sel] * inv_sy).astype(np.int64), h - 1) * w
                        + np.minimum((u[sel] * inv_sx).astype(np.int64), w - 1))
                vis = z[sel] * keep_z <= near[cell]
                seen[c0 + sel] = vis
                clean[c0 + sel] = vis & (dist[cell] > margin[face[sel]])
            out.append((seen, clean))
        return out

    def choose(self, threads: int | None) -> tuple[int, int]:
        """The photo of every texel: its face's first candidate that sees it away from a
        silhouette; ranks are tested in turn, each only on the texels still without a photo.
        Returns (texels painted from a later candidate, texels seen only at silhouettes)."""
        cand = self.candidates.view
        pending = [np.arange(len(p.lin)) for p in self.pages]
        view_of = [np.full(len(p.lin), -1, dtype=np.int16) for p in self.pages]
        seen_any = [np.zeros(len(p.lin), dtype=bool) for p in self.pages]
        fallback = 0
        for k in range(cand.shape[1]):
            groups = []  # per page: (texels sorted by their rank-k photo, bounds per photo)
            for p, page in enumerate(self.pages):
                vk = cand[page.face[pending[p]], k].astype(np.int16)
                order = np.argsort(vk, kind="stable")  # radix sort on int16
                groups.append((pending[p][order], _bounds(vk, len(self.views))))
            photos = [v for v in range(len(self.views)) if any(g[1][v + 2] > g[1][v + 1] for g in groups)]
            if not photos:
                break
            jobs = ((v, k, [g[0][g[1][v + 1]:g[1][v + 2]] for g in groups]) for v in photos)
            for v, result in zip(photos, thread_map(self.test, jobs, threads)):
                for p, (seen, clean) in enumerate(result):
                    idx = groups[p][0][groups[p][1][v + 1]:groups[p][1][v + 2]]
                    seen_any[p][idx[seen]] = True
                    view_of[p][idx[clean]] = v
                    if k > 0:
                        fallback += int(clean.sum())
                log.debug("visibility: candidates of rank %d tested in %s", k + 1, self.views[v].name)
            pending = [pending[p][view_of[p][pending[p]] < 0] for p in range(len(self.pages))]
        silhouette = 0
        for p in range(len(self.pages)):
            silhouette += int((seen_any[p] & (view_of[p] < 0)).sum())
            order = np.argsort(view_of[p], kind="stable")  # radix sort on int16
            self.view_of.append(view_of[p])
            self.order.append(order)
            self.bounds.append(_bounds(view_of[p], len(self.views)))
        self._edges.clear()
        return fallback, silhouette

    def texels_of(self, v: int) -> int:
        return sum(int(b[v + 2] - b[v + 1]) for b in self.bounds)

    # ------------------------------------------------------------------ painting pass
    def paint(self, v: int):
        """Colours of the texels photo v paints: per page (indices into the page's texels,
        (n, 3) float32 colours); None when the photo paints nothing; the FrontexError when it
        cannot be read (and not strict)."""
        if self.texels_of(v) == 0:
            return None
        view = self.views[v]
        try:
            photo = read_photo(view)
        except FrontexError as exc:
            if self.strict:
                raise
            return exc
        pyramid = build_pyramid(photo)
        del photo
        per_page = [self.order[p][self.bounds[p][v + 1]:self.bounds[p][v + 2]] for p in range(len(self.pages))]
        maps = _PhotoMaps(view, self.A, self.b, self.origin, self.G)
        out = []
        for page, idx_all in zip(self.pages, per_page):
            colours = np.zeros((len(idx_all), 3), dtype=np.float32)
            for c0 in range(0, len(idx_all), SAMPLE_CHUNK):
                idx = idx_all[c0:c0 + SAMPLE_CHUNK]
                u, vv, _, foot = maps.project(page.face[idx], page.px[idx], page.py[idx], footprint=True)
                sampled = sample_pyramid(pyramid, u, vv, foot)
                if self.correction is not None:
                    sampled = self.correction.apply(v, sampled)
                colours[c0:c0 + len(idx)] = sampled
            out.append((idx_all, colours))
        if self.blend is not None:
            self.blend.sample(v, view, pyramid, self.depth_maps[v],
                              self.correction.apply if self.correction is not None else None)
        return out


def bake(vertices: np.ndarray, faces: np.ndarray, atlas: Atlas, candidates: ViewCandidates,
         views: list[View], depth_maps: list[DepthMap], *,
         depth_tolerance: float = 0.01, strict: bool = False, correction=None, blend=None,
         min_angle_cos: float = 0.1, threads: int | None = None, unseen_fill: str = "smooth",
         unseen_colour: tuple[int, int, int] = (255, 0, 255)) -> BakeResult:
    """Paint all pages (see module docstring).

    Args:
        vertices: (V, 3) scene frame; faces: (F, 3) the atlas's faces (same order as candidates).
        correction: optional levelling.ColourCorrection, applied to every sampled colour of its photo.
        blend: optional seam_blending.SeamBlend (built for ``candidates.view[:, 0]``): reads its
            seam points while each photo is in memory; its offsets are added to the texels
            painted by their face's first candidate after all photos, before the fill.
        min_angle_cos: the view selection's limit, which sets the silhouette test's depth step.
        threads: worker threads (None: all cores); the output is the same for every count.
        unseen_fill: "smooth", "flat" or "mark" (fill.py); unseen_colour: RGB of "mark".
    """
    if len(views) > np.iinfo(np.int16).max:
        raise FrontexError(f"{len(views)} photos: at most {np.iinfo(np.int16).max} are supported in one run.")
    if unseen_fill not in UNSEEN_FILL:
        raise ValueError(f"unseen_fill must be one of {UNSEEN_FILL}")
    baker = _Baker(vertices, faces, atlas, candidates, views, depth_maps, depth_tolerance, min_angle_cos,
                   correction, blend, strict)
    for page_index, size in enumerate(atlas.page_sizes):
        log.info("page %d/%d: rasterising %dx%d texels", page_index + 1, len(atlas.page_sizes), size[0], size[1])
        baker.pages.append(_page_texels(atlas, page_index))
    n_texels = sum(len(p.lin) for p in baker.pages)
    log.info("baking: %d chart texels; testing them against %d photo(s) (depth maps, silhouettes)",
             n_texels, len(views))
    fallback, silhouette = baker.choose(threads)
    result = BakeResult(pages=[], texels_per_view=np.zeros(len(views), dtype=np.int64),
                        texels_fallback=fallback, texels_silhouette=silhouette)
    colours = [np.zeros((len(p.lin), 3), dtype=np.float32) for p in baker.pages]
    painted = [np.zeros(len(p.lin), dtype=bool) for p in baker.pages]
    for v, out in enumerate(thread_map(baker.paint, range(len(views)), threads)):
        name = f"photo {v + 1}/{len(views)} {views[v].name}"
        if isinstance(out, FrontexError):
            log.warning("skipping %s", out)
            result.skipped_photos.append(views[v].name)
            continue
        n = 0
        for p, (idx, col) in enumerate(out or []):
            colours[p][idx] = col
            painted[p][idx] = True
            n += len(idx)
        log.info("%s: %d texels", name, n)
        result.texels_per_view[v] = n
        result.texels_painted += n
    if blend is not None:
        blend.solve()
        corner_offset = blend.face_corner_offsets()
        for p, page in enumerate(baker.pages):
            _add_seam_offsets(colours[p], page, baker.view_of[p], atlas.corner_texel, corner_offset,
                              candidates.view[:, 0])
    area = 0.5 * np.linalg.norm(np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]],
                                         vertices[faces[:, 2]] - vertices[faces[:, 0]]), axis=1)
    lone: list[np.ndarray] = []

    def lone_colour() -> np.ndarray:  # only when some chart has no painted texel (face adjacency costs)
        if not lone:
            lone.append(_lone_chart_colours(faces, area, baker.pages, colours, painted, atlas.chart_of_face))
        return lone[0]

    texels_of_face = np.zeros(len(faces))
    unseen_of_face = np.zeros(len(faces))
    for p, page in enumerate(baker.pages):
        result.texels_unseen += int((~painted[p]).sum())
        # Texels seen only at silhouettes are filled, but not missing from the photos.
        no_photo = ~painted[p] & (baker.view_of[p] < 0)
        texels_of_face += np.bincount(page.face, minlength=len(faces))
        unseen_of_face += np.bincount(page.face[no_photo], minlength=len(faces))
        result.pages.append(_finish_page(page, colours[p], painted[p], no_photo, atlas.chart_of_face, lone_colour,
                                         unseen_fill, unseen_colour))
    result.texels_unseen -= silhouette
    result.unseen_area = float(np.sum(area * unseen_of_face / np.maximum(texels_of_face, 1)))
    return result


def _lone_chart_colours(faces: np.ndarray, area: np.ndarray, pages: list[_Page], colours: list[np.ndarray],
                        painted: list[np.ndarray], chart_of_face: np.ndarray, rings: int = 16) -> np.ndarray:
    """(n_charts, 3) one flat colour for every chart: the area-weighted mean, over its faces, of
    the mean painted colour of the nearest faces (across mesh edges, up to ``rings`` rings) that
    have painted texels; the mean of all painted texels where none is that near. Used for the
    charts with no painted texel at all: a colour continued from a neighbour as streaks would
    look like a texture nobody photographed."""
    n_faces = len(faces)
    total = np.zeros((n_faces, 3))
    count = np.zeros(n_faces)
    for page, col, ok in zip(pages, colours, painted):
        sel = np.flatnonzero(ok)[::7]  # a face's mean colour needs only some of its texels
        f = page.face[sel]
        count += np.bincount(f, minlength=n_faces)
        for c in range(3):
            total[:, c] += np.bincount(f, col[sel, c], minlength=n_faces)
    has = count > 0
    colour = np.where(has[:, None], total / np.maximum(count, 1)[:, None], 0.0)
    overall = total.sum(axis=0) / max(count.sum(), 1.0)
    pairs = face_adjacency(faces)
    pairs = np.concatenate([pairs, pairs[:, ::-1]])
    for _ in range(rings):
        need = ~has
        if not need.any():
            break
        step = pairs[need[pairs[:, 0]] & has[pairs[:, 1]]]
        if len(step) == 0:
            break
        n = np.bincount(step[:, 0], minlength=n_faces)
        reached = n > 0
        for c in range(3):
            colour[reached, c] = np.bincount(step[:, 0], colour[step[:, 1], c], minlength=n_faces)[reached] / n[reached]
        has |= reached
    colour[~has] = overall
    n_charts = int(chart_of_face.max()) + 1 if len(chart_of_face) else 0
    w = np.bincount(chart_of_face, area, n_charts)
    out = np.stack([np.bincount(chart_of_face, area * colour[:, c], n_charts) for c in range(3)], axis=1)
    return out / np.maximum(w, 1e-300)[:, None]


def _finish_page(page: _Page, colours: np.ndarray, painted: np.ndarray, no_photo: np.ndarray,
                 chart_of_face: np.ndarray, lone_colour, unseen_fill: str, unseen_colour) -> np.ndarray:
    """The page as (H, W, 3) uint8: painted texels, holes filled within their charts (fill.py),
    charts without any painted texel one flat colour each (``lone_colour()``), unseen texels marked
    with ``unseen_colour`` for "mark", the rest of the page filled outward from the charts."""
    width, height = page.size
    image = np.zeros((height, width, 3), dtype=np.uint8)
    flat = image.reshape(-1, 3)
    np.clip(colours, 0.0, 255.0, out=colours)
    colours += np.float32(0.5)
    flat[page.lin] = colours.astype(np.uint8)  # holes are overwritten below
    chart_map = np.full(width * height, -1, dtype=np.int32)
    chart = chart_of_face[page.face]
    chart_map[page.lin] = chart
    holes = np.flatnonzero(~painted)
    unanchored = fill_holes(image, chart_map, page.lin[holes], "flat" if unseen_fill == "flat" else "smooth")
    if unanchored.any():
        lone = holes[unanchored]
        flat[page.lin[lone]] = np.clip(np.rint(lone_colour()[chart[lone]]), 0, 255).astype(np.uint8)
    if unseen_fill == "mark":
        flat[page.lin[no_photo]] = np.asarray(unseen_colour, dtype=np.uint8)
    del chart_map
    on_chart = np.zeros((height, width), dtype=bool)
    on_chart.reshape(-1)[page.lin] = True
    return fill_outward(image, on_chart)


def _add_seam_offsets(colour: np.ndarray, page: _Page, view_of: np.ndarray, corner_texel: np.ndarray,
                      corner_offset: np.ndarray, first: np.ndarray, min_offset: float = 0.25) -> None:
    """Add the seam-blending offsets (F, 3, 3), interpolated barycentrically inside each face, to
    the page's texel colours ``colour`` (N, 3) painted by their face's first candidate ``first``
    (F,) (in place)."""

    affected = np.abs(corner_offset).max(axis=(1, 2)) > min_offset
    for c0 in range(0, len(page.lin), SAMPLE_CHUNK):
        chunk = slice(c0, c0 + SAMPLE_CHUNK)
        face = page.face[chunk]
        sel = np.flatnonzero(affected[face] & (view_of[chunk] == first[face]))
        if len(sel) == 0:
            continue
        f = face[sel]
        p = np.stack([page.px[chunk][sel], page.py[chunk][sel]], axis=1).astype(np.float64)
        lam = barycentric(p, corner_texel[f]).astype(np.float32)
        colour[c0 + sel] += np.einsum("nk,nkc->nc", lam, corner_offset[f])
