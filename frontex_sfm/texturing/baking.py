"""Baking: every atlas texel painted from its photo through the exact face-to-photo map.

For a face with corners X0, X1, X2 (scene frame) at texel coordinates p0, p1, p2 the map from
texel coordinates p = (x, y) to the 3D point is affine inside the face:
``X(p) = A_f p + b_f`` with ``A_f = [X1 - X0, X2 - X0] [p1 - p0, p2 - p0]^-1`` and
``b_f = X0 - A_f p0``. For a pinhole photo the texel-to-photo map is then the exact homography
``H = K [R A_f | R b_f + t]`` (METHOD.md section 5; for a flat chart this is the paper's front
texture); for a photo with lens distortion X(p) goes through the COLMAP camera model instead.

Each texel is painted from the best photo of its face that sees the texel's own 3D point (the
depth test of visibility.py): where the best photo's view of a texel is hidden, the next best
photo paints it. The photo is sampled with a filter matched to the texel's footprint: trilinear
interpolation in a Gaussian pyramid (cv2.pyrDown) at the level where one texel covers about one
pixel, never point sampling. Photos are streamed: one photo and its pyramid in memory at a time.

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
from .sampling import barycentric, build_pyramid, sample_trilinear
from .view_selection import ViewCandidates
from .visibility import DepthMap, points_visible

RASTER_CHUNK = 8_000_000  # candidate texels per rasterisation chunk (bounds memory)
SAMPLE_CHUNK = 4_000_000  # texels per sampling chunk


@dataclass
class BakeResult:
    """Pages and figures of the baking stage.

    Attributes:
        pages: list of (H, W, 3) uint8 RGB.
        texels_painted: texels painted from a photo.
        texels_unseen: chart texels that no photo sees (filled from painted neighbours).
        texels_fallback: texels painted from a photo other than their face's best (best one hidden).
        texels_per_view: (n_views,) int64 texels painted by each photo.
        skipped_photos: names of photos that could not be read.
    """

    pages: list[np.ndarray]
    texels_painted: int = 0
    texels_unseen: int = 0
    texels_fallback: int = 0
    texels_per_view: np.ndarray | None = None
    skipped_photos: list[str] = field(default_factory=list)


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
    if painted.all():
        return page
    if not painted.any():
        return np.zeros_like(page)
    _, label = cv2.distanceTransformWithLabels((~painted).astype(np.uint8), cv2.DIST_L2, 3,
                                               labelType=cv2.DIST_LABEL_PIXEL)
    return page[painted][label - 1]


@dataclass
class _PageTexels:
    """Texels of one page, sorted by the photo that paints them."""

    lin: np.ndarray  # (N,) int64 texel index y * W + x
    face: np.ndarray  # (N,) int64
    border: np.ndarray  # (N,) bool, centre outside the face (sample point clamped onto it)
    bounds: np.ndarray  # (n_views + 1,) start of each photo's run in lin
    unseen: int
    unseen_face_lin: np.ndarray  # (M,) texels of faces that no photo sees at all
    unseen_face_id: np.ndarray  # (M,) their face


def assign_views(face_map: np.ndarray, border_map: np.ndarray, A, b, corner_texel: np.ndarray,
                 candidates: ViewCandidates, views: list[View], depth_maps: list[DepthMap],
                 depth_tolerance: float) -> tuple[_PageTexels, int]:
    """Choose the photo of every texel of a page: its face's best photo that sees the texel."""
    width = face_map.shape[1]
    lin_all = np.flatnonzero(face_map.ravel() >= 0)
    face_all = face_map.ravel()[lin_all].astype(np.int64)
    border_all = border_map.ravel()[lin_all]
    view_of = np.full(len(lin_all), -1, dtype=np.int16)
    fallback = 0
    for c0 in range(0, len(lin_all), SAMPLE_CHUNK):
        chunk = slice(c0, c0 + SAMPLE_CHUNK)
        face = face_all[chunk]
        p = texel_points(lin_all[chunk], width, face, border_all[chunk], corner_texel)
        X = np.einsum("nij,nj->ni", A[face], p) + b[face]
        chosen = np.full(len(face), -1, dtype=np.int16)
        for k in range(candidates.view.shape[1]):
            cand = candidates.view[face, k]
            todo = np.flatnonzero((chosen < 0) & (cand >= 0))
            if len(todo) == 0:
                break
            for v in np.unique(cand[todo]).tolist():
                sel = todo[cand[todo] == v]
                vis, _ = points_visible(views[v], depth_maps[v], X[sel], depth_tolerance)
                chosen[sel[vis]] = v
                if k > 0:
                    fallback += int(vis.sum())
        view_of[chunk] = chosen
    order = np.argsort(view_of, kind="stable")  # radix sort on int16
    bounds = np.searchsorted(view_of[order], np.arange(-1, len(views) + 1))
    unseen = int(bounds[1] - bounds[0])
    keep = order[bounds[1]:]
    none = order[:bounds[1]]
    unseen_face = candidates.view[face_all[none], 0] < 0
    return _PageTexels(lin=lin_all[keep], face=face_all[keep], border=border_all[keep],
                       bounds=bounds[1:] - bounds[1], unseen=unseen,
                       unseen_face_lin=lin_all[none][unseen_face],
                       unseen_face_id=face_all[none][unseen_face]), fallback


def bake(vertices: np.ndarray, faces: np.ndarray, atlas: Atlas, candidates: ViewCandidates,
         views: list[View], depth_maps: list[DepthMap], *,
         depth_tolerance: float = 0.01, strict: bool = False, correction=None, blend=None) -> BakeResult:
    """Paint all pages (see module docstring).

    Args:
        vertices: (V, 3) scene frame; faces: (F, 3) the atlas's faces (same order as candidates).
        correction: optional levelling.ColourCorrection, applied to every sampled colour of its photo.
        blend: optional seam_blending.SeamBlend (built for ``candidates.view[:, 0]``): reads its
            seam points while each photo is in memory; its offsets are added to the texels
            painted by their face's first candidate after all photos, before the gutter fill.
    """
    if len(views) > np.iinfo(np.int16).max:
        raise FrontexError(f"{len(views)} photos: at most {np.iinfo(np.int16).max} are supported in one run.")
    A, b = face_affine_maps(vertices, faces, atlas.corner_texel)
    pages_texels = []
    result = BakeResult(pages=[], texels_per_view=np.zeros(len(views), dtype=np.int64))
    for page_index, size in enumerate(atlas.page_sizes):
        on_page = np.flatnonzero(atlas.face_page == page_index)
        face_map, border_map = rasterize_page(atlas.corner_texel[on_page], on_page.astype(np.int32), size)
        texels, fallback = assign_views(face_map, border_map, A, b, atlas.corner_texel, candidates, views,
                                        depth_maps, depth_tolerance)
        del face_map, border_map
        pages_texels.append(texels)
        result.texels_unseen += texels.unseen
        result.texels_fallback += fallback
        log.info("page %d/%d: %dx%d texels, %d on charts, %d seen by no photo", page_index + 1,
                 len(atlas.page_sizes), size[0], size[1], len(texels.lin) + texels.unseen, texels.unseen)
    colours = [np.zeros((h, w, 3), dtype=np.float32) for (w, h) in atlas.page_sizes]
    painted = [np.zeros((h, w), dtype=bool) for (w, h) in atlas.page_sizes]
    for v, view in enumerate(views):
        n_texels = sum(int(t.bounds[v + 1] - t.bounds[v]) for t in pages_texels)
        if n_texels == 0:
            continue
        try:
            photo = read_photo(view)
        except FrontexError as exc:
            if strict:
                raise
            log.warning("skipping %s", exc)
            result.skipped_photos.append(view.name)
            result.texels_unseen += n_texels
            continue
        log.info("photo %d/%d %s: painting %d texels", v + 1, len(views), view.name, n_texels)
        pyramid = build_pyramid(photo)
        H = face_homographies(view, A, b, (candidates.view == v).any(axis=1)) if view.is_pinhole else None
        for page_index, texels in enumerate(pages_texels):
            width = atlas.page_sizes[page_index][0]
            for c0 in range(int(texels.bounds[v]), int(texels.bounds[v + 1]), SAMPLE_CHUNK):
                chunk = slice(c0, min(c0 + SAMPLE_CHUNK, int(texels.bounds[v + 1])))
                lin, face = texels.lin[chunk], texels.face[chunk]
                p = texel_points(lin, width, face, texels.border[chunk], atlas.corner_texel)
                uv, foot = texel_to_photo(view, A, b, face, p, H)
                sampled = sample_trilinear(pyramid, uv, foot)
                if correction is not None:
                    sampled = correction.apply(v, sampled)
                colours[page_index].reshape(-1, 3)[lin] = sampled
                painted[page_index].reshape(-1)[lin] = True
        if blend is not None:
            blend.sample(v, view, pyramid, depth_maps[v], correction.apply if correction is not None else None)
        result.texels_per_view[v] = n_texels
        result.texels_painted += n_texels
        del photo, pyramid
    if blend is not None:
        blend.solve()
        corner_offset = blend.face_corner_offsets()
        first = candidates.view[:, 0]
        for page_index, texels in enumerate(pages_texels):
            _add_seam_offsets(colours[page_index], texels, atlas.page_sizes[page_index][0], atlas.corner_texel,
                              corner_offset, first)
    for page_index in range(len(atlas.page_sizes)):
        filled = fill_empty(colours[page_index], painted[page_index])
        _flatten_unseen_charts(filled, pages_texels[page_index], atlas.chart_of_face)
        result.pages.append(np.clip(np.rint(filled), 0, 255).astype(np.uint8))
    return result


def _add_seam_offsets(colour: np.ndarray, texels: _PageTexels, width: int, corner_texel: np.ndarray,
                      corner_offset: np.ndarray, first: np.ndarray, min_offset: float = 0.25) -> None:
    """Add the seam-blending offsets (F, 3, 3), interpolated barycentrically inside each face, to
    the page's texels painted by their face's first candidate ``first`` (F,) (in place)."""

    affected = np.abs(corner_offset).max(axis=(1, 2)) > min_offset
    view_of = np.repeat(np.arange(len(texels.bounds) - 1), np.diff(texels.bounds))
    for c0 in range(0, len(texels.lin), SAMPLE_CHUNK):
        chunk = slice(c0, c0 + SAMPLE_CHUNK)
        face = texels.face[chunk]
        sel = np.flatnonzero(affected[face] & (view_of[chunk] == first[face]))
        if len(sel) == 0:
            continue
        f = face[sel]
        lin = texels.lin[chunk][sel]
        p = texel_points(lin, width, f, texels.border[chunk][sel], corner_texel)
        lam = barycentric(p, corner_texel[f]).astype(np.float32)
        colour.reshape(-1, 3)[lin] += np.einsum("nk,nkc->nc", lam, corner_offset[f])


def _flatten_unseen_charts(page: np.ndarray, texels: _PageTexels, chart_of_face: np.ndarray) -> None:
    """Give the charts of faces that no photo sees one flat colour each, the mean of what the
    nearest-texel fill put there: streaks continued from a neighbouring chart would look like a
    texture on a surface nobody photographed (a building's roof seen from the street)."""
    lin = texels.unseen_face_lin
    if len(lin) == 0:
        return
    chart = chart_of_face[texels.unseen_face_id]
    flat = page.reshape(-1, 3)
    ids, inverse = np.unique(chart, return_inverse=True)
    counts = np.bincount(inverse, minlength=len(ids)).astype(np.float64)
    mean = np.stack([np.bincount(inverse, flat[lin, c], len(ids)) for c in range(3)], axis=1) / counts[:, None]
    flat[lin] = mean[inverse]
