"""Ray-cast renderers for synthetic ground truth and for evaluating textured results.

All renderers share one pipeline:

1. pixel sample positions in COLMAP convention (pixel (c, r) covers [c, c+1) x [r, r+1); with
   ``supersample = s`` the sub-samples sit at ``(c + (i + 0.5) / s, r + (j + 0.5) / s)``, so
   ``s = 1`` samples the pixel centre ``(c + 0.5, r + 0.5)``);
2. rays through them by the FULL camera model (``pycolmap.Camera.cam_from_img`` gives normalised
   camera coordinates (x, y) -> direction (x, y, 1) in the camera frame -> world with R^T), so a
   distorted camera renders real distortion;
3. first hit by Embree (the product's own caster, :class:`frontex_sfm.texturing.visibility.RayCaster`), then
   the hit point and barycentric coordinates recomputed in float64 on the hit triangle (Embree
   works in float32; the float64 point lies on the ray to ~1e-12 relative);
4. a colour per sample (texture field, atlas page, or source photo);
5. a box filter over the s x s sub-samples, then quantisation to uint8.

Images are (H, W, 3) uint8 RGB; masks are (H, W) bool, True where EVERY sub-sample of the pixel
hit geometry and got a valid colour (silhouette pixels, which mix in background, are False).
Work is done in row chunks of about ``CHUNK_SAMPLES`` samples (memory bounded), spread over a
few threads (Embree and numpy release the GIL); results do not depend on the thread count.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Mapping, Sequence

import cv2
import numpy as np
import pycolmap

from ..cameras.view import View, project_points
from ..progress import progress
from ..texturing.visibility import RayCaster

if TYPE_CHECKING:  # pragma: no cover
    from .scenes import SyntheticScene

#: Colour of pixels that see no geometry (linear RGB in [0, 1]): a pale sky blue.
DEFAULT_BACKGROUND = (0.62, 0.74, 0.86)
#: Approximate number of ray samples per work chunk (bounds memory to ~0.5 GB per thread).
CHUNK_SAMPLES = 1 << 19


# ----------------------------------------------------------------------------------------------
# Ray casting


@dataclass
class RayHits:
    """First hits of a batch of rays (shapes given for N rays; renderers may reshape).

    Attributes:
        face: (N,) int64 index of the face hit, -1 for a miss.
        distance: (N,) float64 distance from the ray origin along the unit direction (metres),
            inf for a miss.
        points: (N, 3) float64 world hit points (NaN for a miss).
        bary: (N, 3) float64 barycentric coordinates of the hit on its face (corner order of
            ``faces[face]``), NaN for a miss.
    """

    face: np.ndarray
    distance: np.ndarray
    points: np.ndarray
    bary: np.ndarray

    @property
    def hit(self) -> np.ndarray:
        """(N,) bool, True where the ray hit a face."""
        return self.face >= 0


class MeshCaster:
    """First-hit ray casting on a fixed triangle mesh (Embree BVH built once, reused).

    Args:
        vertices: (V, 3) float world coordinates.
        faces: (F, 3) int vertex indices.
        rays: optional RayCaster already built on the same triangles, face for face (the
            texturing run's, reused by its report instead of building a second BVH).
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, rays: RayCaster | None = None):
        self.vertices = np.ascontiguousarray(vertices, dtype=np.float64).reshape(-1, 3)
        self.faces = np.ascontiguousarray(faces, dtype=np.int64).reshape(-1, 3)
        # First hits by the product's own Embree caster (shifted to the centroid for float32);
        # hits are refined here in float64 (points and barycentrics).
        if rays is None and len(self.faces):
            rays = RayCaster(self.vertices, self.faces)
        self._rays = rays
        tri = self.vertices[self.faces]
        self._v0 = tri[:, 0]
        self._e1 = tri[:, 1] - tri[:, 0]
        self._e2 = tri[:, 2] - tri[:, 0]

    @property
    def num_faces(self) -> int:
        return len(self.faces)

    def cast(self, origins: np.ndarray, directions: np.ndarray) -> RayHits:
        """Cast rays; ``origins`` (3,) or (N, 3), ``directions`` (N, 3) (any length, world frame).

        Returns a RayHits with one entry per ray (misses: face -1, distance inf, NaN points).
        """
        d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
        n = len(d)
        ray, hits = self.cast_compact(origins, d)
        out = RayHits(np.full(n, -1, dtype=np.int64), np.full(n, np.inf),
                      np.full((n, 3), np.nan), np.full((n, 3), np.nan))
        out.face[ray] = hits.face
        out.distance[ray] = hits.distance
        out.points[ray] = hits.points
        out.bary[ray] = hits.bary
        return out

    def cast_compact(self, origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, RayHits]:
        """Like :meth:`cast` but returns only the hits: (k,) indices of the rays that hit, and
        a RayHits of those k rays (cheaper when most rays miss)."""
        d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
        n = len(d)
        norm = np.sqrt(_dot(d, d))
        if np.abs(norm - 1.0).max(initial=0.0) > 1e-12:
            d = d / norm[:, None]
        origins = np.asarray(origins, dtype=np.float64)
        single = origins.size == 3
        empty = (np.zeros(0, dtype=np.int64),
                 RayHits(np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3))))
        if n == 0 or self.num_faces == 0:
            return empty
        query = self._rays.first_face(origins if single else origins.reshape(-1, 3), d)
        ray = np.flatnonzero(query >= 0)
        if len(ray) == 0:
            return empty
        tri = query[ray].astype(np.int64)
        oo = np.broadcast_to(origins.reshape(1, 3), (len(ray), 3)) if single else origins.reshape(-1, 3)[ray]
        dd = d[ray]
        # Moeller-Trumbore on the hit triangle in float64: exact point on the ray + barycentrics.
        e1, e2 = self._e1[tri], self._e2[tri]
        p = _cross(dd, e2)
        det = _dot(e1, p)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / det
            tv = oo - self._v0[tri]
            b1 = _dot(tv, p) * inv
            q = _cross(tv, e1)
            b2 = _dot(dd, q) * inv
            tt = _dot(e2, q) * inv
        ok = np.isfinite(tt) & (tt > 0)  # grazing (det ~ 0) hits are dropped
        if not ok.all():
            ray, tri, tt, b1, b2, oo, dd = ray[ok], tri[ok], tt[ok], b1[ok], b2[ok], oo[ok], dd[ok]
        points = oo + dd * tt[:, None]
        bary = np.column_stack([1.0 - b1 - b2, b1, b2])
        return ray, RayHits(tri, tt, points, bary)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product of (N, 3) arrays."""
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (N, 3) arrays (faster than np.cross for long thin arrays)."""
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def _caster_for(vertices: np.ndarray, faces: np.ndarray, caster: MeshCaster | None) -> MeshCaster:
    return caster if caster is not None else MeshCaster(vertices, faces)


# ----------------------------------------------------------------------------------------------
# Pixel sampling and camera rays


def pixel_samples(width: int, row_start: int, row_stop: int, supersample: int) -> np.ndarray:
    """(R * W * s * s, 2) COLMAP pixel coordinates of the sub-samples of rows [row_start, row_stop).

    Order: row, column, sub-row j, sub-column i (so a reshape to (R, W, s * s) groups a pixel's
    samples). Sub-sample (i, j) of pixel (c, r) is at ``(c + (i + 0.5) / s, r + (j + 0.5) / s)``.
    """
    s = int(supersample)
    off = (np.arange(s) + 0.5) / s
    u = np.arange(width, dtype=np.float64)[None, :, None, None] + off[None, None, None, :]
    v = np.arange(row_start, row_stop, dtype=np.float64)[:, None, None, None] + off[None, None, :, None]
    u, v = np.broadcast_arrays(u, v)
    return np.column_stack([u.ravel(), v.ravel()])


def camera_rays(view: View, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World rays through (N, 2) COLMAP pixel coordinates by the view's full camera model.

    Returns:
        origin: (3,) camera centre, world frame.
        directions: (N, 3) unit directions, world frame (NaN where the model cannot unproject).
    """
    uv = np.ascontiguousarray(uv, dtype=np.float64).reshape(-1, 2)
    xy = np.asarray(view.camera.cam_from_img(uv), dtype=np.float64).reshape(-1, 2)
    R = view.R
    inv_norm = 1.0 / np.sqrt(xy[:, 0] ** 2 + xy[:, 1] ** 2 + 1.0)
    d = np.empty((len(xy), 3))
    for k in range(3):  # d = R^T (x, y, 1) / |(x, y, 1)|, column by column (3 columns, not rows)
        d[:, k] = (xy[:, 0] * R[0, k] + xy[:, 1] * R[1, k] + R[2, k]) * inv_norm
    return view.center, d


def cast_pixels(caster: MeshCaster, view: View, supersample: int = 1,
                threads: int | None = None) -> RayHits:
    """First hits of the rays of every pixel sub-sample of ``view``.

    Returns a RayHits whose arrays have shape (H, W, s * s) (face, distance) and
    (H, W, s * s, 3) (points, bary), sub-samples ordered as in :func:`pixel_samples`.
    """
    h, w, s = view.height, view.width, int(supersample)
    face = np.empty((h, w, s * s), dtype=np.int64)
    dist = np.empty((h, w, s * s))
    pts = np.empty((h, w, s * s, 3))
    bary = np.empty((h, w, s * s, 3))

    def work(r0: int, r1: int) -> None:
        o, d = camera_rays(view, pixel_samples(w, r0, r1, s))
        hits = caster.cast(o, d)
        face[r0:r1] = hits.face.reshape(r1 - r0, w, s * s)
        dist[r0:r1] = hits.distance.reshape(r1 - r0, w, s * s)
        pts[r0:r1] = hits.points.reshape(r1 - r0, w, s * s, 3)
        bary[r0:r1] = hits.bary.reshape(r1 - r0, w, s * s, 3)

    _run_chunks(h, w * s * s, work, threads)
    return RayHits(face, dist, pts, bary)


def _run_chunks(height: int, samples_per_row: int, work: Callable[[int, int], None],
                threads: int | None) -> None:
    """Call work(r0, r1) over row chunks of ~CHUNK_SAMPLES samples, on a few threads."""
    rows = max(1, CHUNK_SAMPLES // max(1, samples_per_row))
    spans = [(r, min(height, r + rows)) for r in range(0, height, rows)]
    n = threads if threads is not None else min(4, os.cpu_count() or 1)
    if n <= 1 or len(spans) == 1:
        for r0, r1 in spans:
            work(r0, r1)
        return
    with ThreadPoolExecutor(max_workers=n) as pool:
        for f in [pool.submit(work, r0, r1) for r0, r1 in spans]:
            f.result()  # re-raise worker errors


# A shader maps the hits of one chunk (all rays hit) to (colours (n, 3) in [0, 1], valid (n,)).
Shader = Callable[[RayHits], tuple[np.ndarray, np.ndarray]]


def _render(caster: MeshCaster, view: View, supersample: int, shader: Shader,
            background: Sequence[float], threads: int | None,
            extra: tuple[MeshCaster, np.ndarray] | None = None,
            hits_out: RayHits | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Shared render loop; returns the box-filtered float image (H, W, 3) in [0, 1] and the mask.

    With ``hits_out`` (arrays (H, W) face and (H, W, 3) points, preset to misses) the first
    sub-sample's hit of every pixel is stored there too.
    """
    h, w, s = view.height, view.width, int(supersample)
    if s < 1:
        raise ValueError("supersample must be >= 1")
    img = np.empty((h, w, 3))
    mask = np.empty((h, w), dtype=bool)
    bg = np.asarray(background, dtype=np.float64).reshape(3)

    def work(r0: int, r1: int) -> None:
        o, d = camera_rays(view, pixel_samples(w, r0, r1, s))
        ray, hits = caster.cast_compact(o, d)
        if hits_out is not None:
            first = ray % (s * s) == 0
            pix = ray[first] // (s * s)
            hits_out.face.reshape(-1)[r0 * w + pix] = hits.face[first]
            hits_out.points.reshape(-1, 3)[r0 * w + pix] = hits.points[first]
        col = np.empty((len(d), 3))
        col[:] = bg
        valid = np.zeros(len(d), dtype=bool)
        if len(ray):
            c, ok = shader(hits)
            col[ray[ok]] = c[ok]
            valid[ray] = ok
        if extra is not None:
            # Transient geometry: wins wherever it is nearer than the scene.
            ex_caster, ex_colour = extra
            eray, eh = ex_caster.cast_compact(o, d)
            scene_dist = np.full(len(d), np.inf)
            scene_dist[ray] = hits.distance
            nearer = eh.distance < scene_dist[eray]
            col[eray[nearer]] = ex_colour[eh.face[nearer]]
            valid[eray[nearer]] = True
        if s == 1:  # one sample per pixel: the box filter is the sample itself
            img[r0:r1] = col.reshape(r1 - r0, w, 3)
            mask[r0:r1] = valid.reshape(r1 - r0, w)
        else:
            img[r0:r1] = col.reshape(r1 - r0, w, s * s, 3).mean(axis=2)
            mask[r0:r1] = valid.reshape(r1 - r0, w, s * s).all(axis=2)

    _run_chunks(h, w * s * s, work, threads)
    return img, mask


def _to_uint8(img: np.ndarray) -> np.ndarray:
    return np.rint(np.clip(img, 0.0, 1.0) * 255.0).astype(np.uint8)


# ----------------------------------------------------------------------------------------------
# Photos of the synthetic truth


@dataclass(frozen=True)
class Photometric:
    """Per-photo photometric change (exposure / white balance / tone curve).

    Applied to each pixel's box-filtered linear colour c in [0, 1]:
    ``out = clip(gain * c + offset, 0, 1) ** (1 / gamma)``, per RGB channel.
    ``Photometric()`` is the identity.
    """

    gain: tuple[float, float, float] = (1.0, 1.0, 1.0)
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gamma: float = 1.0

    def apply(self, rgb: np.ndarray) -> np.ndarray:
        """(..., 3) float in [0, 1] -> (..., 3) float in [0, 1]."""
        out = np.clip(np.asarray(self.gain) * rgb + np.asarray(self.offset), 0.0, 1.0)
        return out if self.gamma == 1.0 else out ** (1.0 / float(self.gamma))


ExtraMesh = tuple[np.ndarray, np.ndarray, Sequence[float]]


def render_photo(scene: "SyntheticScene", view: View, supersample: int = 2, *,
                 photometric: Photometric | Mapping | None = None,
                 extra_meshes: Sequence[ExtraMesh] | None = None,
                 background: Sequence[float] = DEFAULT_BACKGROUND,
                 threads: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Render a photo of the scene's true texture from ``view`` by ray casting.

    Args:
        scene: the synthetic scene (mesh + texture field).
        view: camera (any COLMAP model; distortion is rendered) and pose.
        supersample: s; s x s sub-samples per pixel, box filtered (anti-aliasing).
        photometric: optional :class:`Photometric` (or a mapping with gain/offset/gamma keys)
            applied to the pixel colours, to simulate exposure/white-balance differences.
        extra_meshes: optional transient geometry present in this photo only, each
            ``(vertices (V, 3), faces (F, 3), colour (3,) RGB in [0, 1])``, e.g. a parked car.
        background: colour of rays that hit nothing, RGB in [0, 1].
        threads: worker threads (default min(4, cpu count)).

    Returns:
        image: (H, W, 3) uint8 RGB.
        mask: (H, W) bool, True where all sub-samples hit the scene or an extra mesh.
    """
    texture = scene.texture

    def shader(h: RayHits) -> tuple[np.ndarray, np.ndarray]:
        return texture(h.face, h.points), np.ones(len(h.face), dtype=bool)

    extra = None
    if extra_meshes:
        verts, faces, cols, base = [], [], [], 0
        for v, f, c in extra_meshes:
            v = np.asarray(v, dtype=np.float64).reshape(-1, 3)
            f = np.asarray(f, dtype=np.int64).reshape(-1, 3)
            verts.append(v)
            faces.append(f + base)
            cols.append(np.broadcast_to(np.asarray(c, dtype=np.float64).reshape(3), (len(f), 3)))
            base += len(v)
        extra = (MeshCaster(np.vstack(verts), np.vstack(faces)), np.vstack(cols))
    img, mask = _render(scene.caster, view, supersample, shader, background, threads, extra)
    if photometric is not None:
        if not isinstance(photometric, Photometric):
            photometric = Photometric(**dict(photometric))
        img = photometric.apply(img)
    return _to_uint8(img), mask


def render_truth(scene: "SyntheticScene", view: View, supersample: int = 1, *,
                 background: Sequence[float] = DEFAULT_BACKGROUND,
                 threads: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The reference image of the scene from ``view``: :func:`render_photo` without photometric
    changes or transient geometry. Returns (image (H, W, 3) uint8, mask (H, W) bool)."""
    return render_photo(scene, view, supersample, background=background, threads=threads)


def render_photos(scene: "SyntheticScene", views: Sequence[View] | None = None, supersample: int = 2, *,
                  scale: float = 1.0, photometric: Sequence[Photometric | None] | None = None,
                  threads: int | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
    """Render several photos (default: all ``scene.views``).

    Args:
        scale: < 1 renders each photo with the camera rescaled by ``scale`` (focal length,
            principal point and size; distortion coefficients unchanged) and resizes the result
            back to the full size (bilinear; mask nearest). This is how benchmark photos of
            4000 x 3000 are made cheaply: geometry and cameras stay exact, the image is softer
            (its detail is that of a ``scale``-sized photo).
        photometric: optional per-view list of Photometric (None entries = identity).

    Returns:
        one (image (H, W, 3) uint8, mask (H, W) bool) per view, at each view's full size.
    """
    views = list(scene.views if views is None else views)
    out = []
    for k, view in enumerate(progress(views, what="photos rendered", describe=lambda v: v.name, unit="photo")):
        pm = photometric[k] if photometric is not None else None
        if scale == 1.0:
            out.append(render_photo(scene, view, supersample, photometric=pm, threads=threads))
            continue
        small = rescaled_view(view, scale)
        img, mask = render_photo(scene, small, supersample, photometric=pm, threads=threads)
        size = (view.width, view.height)
        img = cv2.resize(img, size, interpolation=cv2.INTER_LINEAR)
        mask = cv2.resize(mask.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST).astype(bool)
        out.append((img, mask))
    return out


def rescaled_view(view: View, scale: float) -> View:
    """The view with its camera rescaled by ``scale`` (focal length, principal point and size;
    distortion coefficients unchanged), same pose: a photo of ``scale`` times the size."""
    cam = pycolmap.Camera(model=view.camera.model.name, width=view.width, height=view.height,
                          params=np.asarray(view.camera.params), camera_id=view.camera.camera_id)
    cam.rescale(max(1, round(view.width * scale)), max(1, round(view.height * scale)))
    return View(name=view.name, camera=cam, cam_from_world=view.cam_from_world,
                image_path=None, image_id=view.image_id)


# ----------------------------------------------------------------------------------------------
# Evaluation renderers


def bilinear(image: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Sample an (H, W, C) image bilinearly at array coordinates (texel/pixel centres at
    integers: x = u_colmap - 0.5), clamping to the border. Returns (N, C) float in image units."""
    img = np.asarray(image)
    h, w = img.shape[:2]
    x = np.clip(np.asarray(x, dtype=np.float64), 0.0, w - 1.0)
    y = np.clip(np.asarray(y, dtype=np.float64), 0.0, h - 1.0)
    # x, y >= 0 after the clip: truncation is the floor
    x0 = np.minimum(x.astype(np.int64), max(w - 2, 0))
    y0 = np.minimum(y.astype(np.int64), max(h - 2, 0))
    x1 = np.minimum(x0 + 1, w - 1)
    y1 = np.minimum(y0 + 1, h - 1)
    fx = (x - x0)[:, None]
    fy = (y - y0)[:, None]
    flat = img.reshape(h * w, -1)  # gathered in its own dtype: no float copy of the whole image
    r0, r1 = y0 * w, y1 * w
    # the four neighbours in one gather, made float once (exact: the same products as the
    # image dtype times float64 would give)
    g = flat.take(np.stack([r0 + x0, r0 + x1, r1 + x0, r1 + x1]), axis=0)
    g = g.astype(np.result_type(g.dtype, np.float64), copy=False)
    gx = 1 - fx
    top = g[0] * gx + g[1] * fx
    bot = g[2] * gx + g[3] * fx
    return top * (1 - fy) + bot * fy


def render_textured(vertices: np.ndarray, faces: np.ndarray, corner_uvs: np.ndarray,
                    face_page: np.ndarray, pages: Sequence[np.ndarray], view: View,
                    supersample: int = 1, *, background: Sequence[float] = DEFAULT_BACKGROUND,
                    caster: MeshCaster | None = None,
                    threads: int | None = None, hits: RayHits | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Render a textured mesh from ``view``: barycentric UVs, bilinear page sampling.

    Args:
        vertices: (V, 3) world; faces: (F, 3) int.
        corner_uvs: (F, 3, 2) texture coordinates of each face corner, glTF convention
            ((0, 0) top-left of the page, v down, [0, 1] over the page; texel centres at
            (i + 0.5) / size). For a TexturedMesh: ``mesh.uvs[mesh.faces]``. For the
            affine-pasting baseline: the photo pixel coordinates of the vertices divided by the
            photo size, with the photo as the page.
        face_page: (F,) int page of each face; pages: list of (H, W, 3) uint8 RGB.
        view: evaluation camera; supersample: s x s box-filtered sub-samples per pixel.
        caster: optional prebuilt MeshCaster of (vertices, faces), to reuse across renders.
        hits: optional RayHits from :func:`empty_pixel_hits` (view's size): filled with the face
            and world point of every pixel's first sub-sample (face -1, NaN where none).

    Returns:
        image (H, W, 3) uint8, mask (H, W) bool (all sub-samples hit the mesh).
    """
    caster = _caster_for(vertices, faces, caster)
    cuv = np.asarray(corner_uvs, dtype=np.float64).reshape(-1, 3, 2)
    fpage = np.asarray(face_page, dtype=np.int64).reshape(-1)
    pages = [np.asarray(p) for p in pages]

    def shader(h: RayHits) -> tuple[np.ndarray, np.ndarray]:
        uv = np.einsum("nk,nkj->nj", h.bary, cuv[h.face])
        if len(pages) == 1:  # every face on the one page
            ph, pw = pages[0].shape[:2]
            col = bilinear(pages[0], uv[:, 0] * pw - 0.5, uv[:, 1] * ph - 0.5)[:, :3] / 255.0
            return col, np.isfinite(uv).all(axis=1)
        page = fpage[h.face]
        col = np.empty((len(uv), 3))
        for p in np.unique(page):
            sel = np.flatnonzero(page == p)
            ph, pw = pages[p].shape[:2]
            col[sel] = bilinear(pages[p], uv[sel, 0] * pw - 0.5, uv[sel, 1] * ph - 0.5)[:, :3] / 255.0
        return col, np.isfinite(uv).all(axis=1)

    img, mask = _render(caster, view, supersample, shader, background, threads, hits_out=hits)
    return _to_uint8(img), mask


def empty_pixel_hits(view: View) -> RayHits:
    """A RayHits of the view's pixels, all misses ((H, W) face -1, (H, W) distance inf,
    (H, W, 3) points and bary NaN), to pass as ``hits=`` to :func:`render_textured`."""
    h, w = view.height, view.width
    return RayHits(np.full((h, w), -1, dtype=np.int64), np.full((h, w), np.inf),
                   np.full((h, w, 3), np.nan), np.full((h, w, 3), np.nan))


def render_projective(scene_vertices: np.ndarray, faces: np.ndarray, view: View,
                      source_views: Sequence[View], photos: Sequence[np.ndarray],
                      face_view: np.ndarray, supersample: int = 1, *,
                      background: Sequence[float] = DEFAULT_BACKGROUND,
                      caster: MeshCaster | None = None,
                      threads: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The exact projective-resampling baseline, rendered from ``view``.

    Each sample's 3D surface point (ray cast) is projected with the full camera model into the
    photo ``source_views[face_view[face]]`` and sampled bilinearly there. No occlusion test in
    the source photo is made (the choice of face_view is the caller's).

    Args:
        scene_vertices: (V, 3) world; faces: (F, 3) int.
        view: evaluation camera.
        source_views / photos: the photos' cameras and (H, W, 3) uint8 images.
        face_view: (F,) int index into source_views per face; -1 = face not textured.
        supersample: s x s box-filtered sub-samples per pixel.

    Returns:
        image (H, W, 3) uint8 and mask (H, W) bool: True where every sub-sample hit a textured
        face and projected inside its photo, in front of the camera.
    """
    caster = _caster_for(scene_vertices, faces, caster)
    fview = np.asarray(face_view, dtype=np.int64).reshape(-1)

    def shader(h: RayHits) -> tuple[np.ndarray, np.ndarray]:
        k_of = fview[h.face]
        col = np.zeros((len(k_of), 3))
        ok = np.zeros(len(k_of), dtype=bool)
        for k in np.unique(k_of[k_of >= 0]):
            sel = np.flatnonzero(k_of == k)
            src = source_views[k]
            uv, front = project_points(src, h.points[sel])
            inside = front & np.isfinite(uv).all(axis=1) & (uv[:, 0] >= 0) & (uv[:, 1] >= 0) \
                & (uv[:, 0] <= src.width) & (uv[:, 1] <= src.height)
            uv = np.where(inside[:, None], uv, 0.5)
            col[sel] = bilinear(photos[k], uv[:, 0] - 0.5, uv[:, 1] - 0.5)[:, :3] / 255.0
            ok[sel] = inside
        return col, ok

    img, mask = _render(caster, view, supersample, shader, background, threads)
    return _to_uint8(img), mask
