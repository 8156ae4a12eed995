"""Visibility: which points of the mesh each photo really sees.

For every photo a depth map is made at a reduced resolution, through the full COLMAP camera
model: the depth of the first face along the ray through every buffer pixel centre (ray cast
maps cast half the pixels and take most others from their neighbours where these lie on one
plane, :func:`_pinhole_depth`). For pinhole cameras (SIMPLE_PINHOLE, PINHOLE) the mesh is
rasterised (zbuffer.py: the same depths, about half the cost on meshes of large faces) unless it
has more than RASTER_FACES_PER_PIXEL (0.06) faces per depth-map pixel; for those and for cameras
with lens distortion the rays are cast with Embree (embreex). A 3D point is seen by the photo
when it projects inside the image, lies in front of the camera, and nothing in the depth map's
3x3 neighbourhood of its pixel is nearer than ``(1 - depth_tolerance)`` times its depth. The 3x3
minimum keeps points just behind an occluder's silhouette from counting as seen (their photo
pixels mix in the occluder). Baking's per-texel test (and the report's marks) also allow for the
surface's own slope (``DepthMap.reach``): a surface seen obliquely changes its depth from pixel
to pixel by ``delta tan(theta)`` of its depth (``delta`` the buffer pixel's angle, ``theta`` the
angle from the ray: 1.2 % at 75 degrees in a 320-pixel photo), so its own neighbours would hide
it: roofs seen from the street came out as stripes of seen and hidden texels, filled as a smear.
The samples of view selection and levelling keep the strict test: with the allowance, the few
points it lets through just behind a crease (and the blurred samples of grazing views) biased
the levelling of a whole roof towards the sky. Depth is the camera-frame z (not the ray length).
Points are tested one by one (texels, face samples), so half a facade hidden behind a pillar is
hidden while its other half is not.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Callable

import cv2
import numpy as np

from ..cameras.view import View, cam_to_img, world_to_cam
from ..progress import Progress
from .parallel import in_background, thread_map
from .zbuffer import ZBuffer


class RayCaster:
    """First-hit ray casting against the mesh with Embree (embreex, the engine behind trimesh's
    RayMeshIntersector, called directly: trimesh's wrapper copies and rescales every batch,
    which costs more than the casting itself).

    The mesh is shifted to its centroid first: Embree works in float32, and survey
    coordinates (1e5-1e6 units) would otherwise lose the precision occlusion needs. Hit
    distances are recomputed in float64 on the hit triangle.

    Args:
        vertices: (V, 3) float64, scene frame.
        faces: (F, 3) int, all faces of the mesh (every face occludes).
        build: build the tree now; False leaves it to :meth:`build_tree`, which must run before
            any query (embreex copies the mesh holding the GIL, then builds the tree without it:
            the build can run on a thread of its own while the caller goes on).
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, build: bool = True):
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh

        vertices = np.asarray(vertices, dtype=np.float64)
        faces = np.asarray(faces, dtype=np.int64)
        self.offset = vertices.mean(axis=0)
        local = vertices - self.offset
        self._scene = rtcore_scene.EmbreeScene()
        self.local_vertices32 = np.ascontiguousarray(local, dtype=np.float32)  # what Embree holds
        TriangleMesh(scene=self._scene, vertices=self.local_vertices32, indices=faces.astype(np.int32))
        self._local, self._faces = local, faces
        self._planes: tuple[np.ndarray, np.ndarray] | None = None
        if build:
            self.build_tree()

    def build_tree(self) -> "RayCaster":
        """Build the BVH (embreex builds it on the first query: here, before any thread may
        query); returns the caster."""
        self._scene.run(np.zeros((1, 3), np.float32), np.ones((1, 3), np.float32))
        return self

    def _hit_planes(self) -> tuple[np.ndarray, np.ndarray]:
        """(F, 3) first corner and (F, 3) unnormalised normal of every face (centred frame), for
        :meth:`first_hit`'s float64 distances; made on its first call (depth maps need neither)."""
        if self._planes is None:
            tri = self._local[self._faces]
            self._planes = (tri[:, 0], np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]))
        return self._planes

    def depth_along(self, origin: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """Ray parameter (N,) float32 of the first hit (inf for none) along ``origin + s *
        direction`` (one (3,) origin, (N, 3) directions), as Embree returns it (float32, enough
        for the visibility test's tolerance; no recomputation on the hit face)."""
        # Any (N, 3) float32 layout: embreex reads through the strides (a transposed (3, N) too).
        directions = np.asarray(directions, dtype=np.float32).reshape(-1, 3)
        # One origin for all rays: a (N, 3) view of one row (stride 0), not N copies of it.
        row = (np.asarray(origin, dtype=np.float64) - self.offset).astype(np.float32).reshape(1, 3)
        origins = np.lib.stride_tricks.as_strided(row, shape=directions.shape, strides=(0, row.strides[1]))
        s = np.asarray(self._scene.run(origins, directions, query="DISTANCE"), dtype=np.float32)
        s[s >= np.float32(1e37)] = np.inf  # embreex's "no hit": the initial tfar stays
        return s

    def first_face(self, origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """(N,) int64 index of the first face hit by each ray ``origin + s * direction`` (scene
        frame, (N, 3) each, or one (3,) origin), -1 for none: :meth:`first_hit` without the
        float64 ray parameters (for callers that recompute the hit on the face themselves)."""
        directions = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
        origins = np.broadcast_to(np.asarray(origins, dtype=np.float64) - self.offset, directions.shape)
        return self._first_face(origins, directions)

    def _first_face(self, local_origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
        return np.asarray(self._scene.run(np.ascontiguousarray(local_origins, dtype=np.float32),
                                          np.ascontiguousarray(directions, dtype=np.float32)), dtype=np.int64)

    def first_hit(self, origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cast rays ``origin + s * direction`` (scene frame, (N, 3) each, or one (3,) origin).

        Returns:
            face: (N,) int64 index of the first face hit, -1 for none.
            s: (N,) float64 ray parameter of the hit in units of ``direction`` (inf for none).
        """
        directions = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
        origins = np.broadcast_to(np.asarray(origins, dtype=np.float64) - self.offset, directions.shape)
        face = self._first_face(origins, directions)
        s = np.full(len(directions), np.inf)
        hit = np.flatnonzero(face >= 0)
        if len(hit):
            v0, normal = self._hit_planes()
            n = normal[face[hit]]
            num = np.einsum("ij,ij->i", n, v0[face[hit]] - origins[hit])
            den = np.einsum("ij,ij->i", n, directions[hit])
            with np.errstate(divide="ignore", invalid="ignore"):
                s[hit] = np.where(np.abs(den) > 0, num / den, np.inf)
        return face, s


@dataclass
class DepthMap:
    """A photo's depth map at reduced resolution.

    Attributes:
        depth: (h, w) float32 camera-frame z of the first hit per buffer pixel, inf where none.
        near: (h, w) float32 3x3 minimum of depth (what the visibility test compares against).
        reach: (h, w) float32 ``near`` plus SLOPE_REACH times the surface's own depth change
            per pixel there (what baking's per-texel test compares against, module docstring).
        scale: (2,) full-resolution pixels per buffer pixel along u and v.
    """

    depth: np.ndarray
    near: np.ndarray
    scale: np.ndarray
    reach: np.ndarray


def buffer_shape(view: View, max_side: int) -> tuple[int, int]:
    """(h, w) of the depth map: the photo scaled so its long side is at most ``max_side``."""
    f = min(1.0, max_side / max(view.width, view.height))
    return max(1, int(round(view.height * f))), max(1, int(round(view.width * f)))


#: Cast only the pixels of a row span when the spans cover less than this share of their
#: bounding rectangle (else the whole rectangle: the gather would cost more than the misses).
SPAN_GATHER_BELOW = 0.9


def _footprint(caster: RayCaster, view: View, shape: tuple[int, int], scale: np.ndarray):
    """Per buffer row, the pixel columns ``[j0, j1]`` (inclusive, (h,) int64 each; empty rows
    have j0 > j1) outside which no ray of the pinhole ``view`` can hit the mesh; None when the
    bound does not hold (a vertex on or behind the camera plane, or projected absurdly far).

    A ray through a buffer pixel centre that hits a face meets it at a point whose projection is
    that centre, inside the projection of the face, so inside the convex hull of the projected
    vertices (all in front of the camera). That hull lies in the octagon bounded by the extremes
    of u, v, u + v and u - v over the vertices (buffer coordinates: pixel centres at integers),
    widened by a pixel for Embree's float32 arithmetic. The pixels outside are misses: their
    depth is inf without casting, exactly what the cast would return."""
    h, w = shape
    K, R = view.K, view.R
    # Camera frame R (X - c) in float32 (plenty here), the centre's part column by column (an
    # (N, 3) broadcast runs a numpy loop of length 3 per vertex).
    m = caster.local_vertices32 @ R.T.astype(np.float32)
    rc = (R @ (view.center - caster.offset)).astype(np.float32)
    z = m[:, 2] - rc[2]
    if not len(z) or not float(z.min()) > 0:
        return None
    u = m[:, 0] - rc[0]
    u /= z
    u *= np.float32(K[0, 0] / scale[0])
    u += np.float32(K[0, 2] / scale[0] - 0.5)
    v = m[:, 1] - rc[1]
    v /= z
    v *= np.float32(K[1, 1] / scale[1])
    v += np.float32(K[1, 2] / scale[1] - 0.5)
    s, d = u + v, u - v
    ext = np.array([u.min(), u.max(), v.min(), v.max(), s.min(), s.max(), d.min(), d.max()], dtype=np.float64)
    if not np.isfinite(ext).all() or np.abs(ext).max() > 1e7:
        return None
    umin, umax, vmin, vmax, smin, smax, dmin, dmax = ext
    margin = 1.0
    i = np.arange(h, dtype=np.float64)
    lo = np.maximum(np.maximum(umin, smin - i), dmin + i) - margin
    hi = np.minimum(np.minimum(umax, smax - i), dmax + i) + margin
    j0 = np.maximum(np.ceil(lo), 0).astype(np.int64)
    j1 = np.minimum(np.floor(hi), w - 1).astype(np.int64)
    outside = (i < vmin - margin) | (i > vmax + margin)
    j0[outside], j1[outside] = 1, 0
    return j0, j1


#: Cast only the pixels of one checkerboard colour first and take each pixel of the other from its
#: four cast neighbours (inverse depth, their mean) where the two pairs agree to this share of
#: their sum; the other pixels are cast (:func:`_pinhole_depth`).
INTERPOLATE_AGREE = 3e-5


def _pinhole_depth(caster: RayCaster, view: View, shape: tuple[int, int], scale: np.ndarray,
                   interpolate: bool = True) -> np.ndarray:
    """(h, w) float32 ray-cast depth of a pinhole photo: K^-1 [u v 1] is separable over the
    pixel grid, R^T (x, y, 1) = x R0 + y R1 + R2, with camera-frame z = 1, so the hit parameter
    is the depth z. Only the pixels of the footprint (:func:`_footprint`) are cast. The
    directions are built as three component planes (float64 sums stored as float32) and handed
    to Embree as a strided (N, 3) view: an interleaved (h, w, 3) array costs a numpy loop of
    length 3 per pixel.

    ``interpolate``: cast the pixels with even ``row + column`` only, then every odd pixel whose
    four neighbours (left, right, up, down) all hit and agree -- the inverse depth of a plane is
    affine in the pixel grid, so the means of the left-right and up-down pairs are equal on a
    plane (to rounding) and differ across a crease or a step -- gets the mean of the four inverse
    depths (exact on planes to float32 rounding, elsewhere off by the surface's bend over a
    pixel: on the bench scenes' curved meshes a median 1e-6 of the depth, 99.9 % under 1.5e-4,
    at most 3e-3, against the 1 % depth tolerance), every odd pixel whose four
    neighbours miss is a miss, and the other odd pixels (some neighbours hit, or they disagree)
    are cast. Half the rays, or a little more. What it can miss: an occluder that only odd
    pixels would hit (a diagonal wire under a pixel wide, aligned with the grid, or a speck
    under a pixel); any one pixel wide horizontal or vertical one hits even pixels, disagrees
    with the surface behind and gets its odd pixels cast. Where the pairs agree but the pixel is
    off their plane (at an occluder's inner corner, two neighbours on it and two behind in an
    L) its depth lies between theirs: the 3 x 3 minimum the visibility test reads changes at a
    pixel or so per corner, to the nearer side."""
    h, w = shape
    K, R = view.K, view.R
    x = ((np.arange(w) + 0.5) * scale[0] - K[0, 2]) / K[0, 0]
    y = ((np.arange(h) + 0.5) * scale[1] - K[1, 2]) / K[1, 1]
    depth = np.full((h, w), np.inf, dtype=np.float32)
    span = _footprint(caster, view, shape, scale)
    if span is None:
        r0, r1, c0, c1 = 0, h, 0, w
    else:
        j0, j1 = span
        rows = np.flatnonzero(j1 >= j0)
        if not len(rows):
            return depth  # the mesh is outside the photo
        r0, r1 = int(rows[0]), int(rows[-1]) + 1
        c0, c1 = int(j0[rows].min()), int(j1[rows].max()) + 1
    planes = np.empty((3, r1 - r0, c1 - c0), dtype=np.float32)
    for k in range(3):
        np.add((x[c0:c1] * R[0, k])[None, :], (y[r0:r1] * R[1, k] + R[2, k])[:, None], out=planes[k],
               casting="same_kind")
    planes = planes.reshape(3, -1)
    window = np.full((r1 - r0, c1 - c0), np.inf, dtype=np.float32)  # contiguous: filled through flat indices
    inside = None
    if span is not None:
        cols = np.arange(c0, c1)
        inside = (cols[None, :] >= j0[r0:r1, None]) & (cols[None, :] <= j1[r0:r1, None])
        if inside.all():
            inside = None
    if interpolate and min(window.shape) >= 3:
        _checkerboard_cast(caster, view, planes, window, inside, (r0 + c0) & 1)
    elif inside is not None and inside.mean() < SPAN_GATHER_BELOW:
        _cast_at(caster, view, planes, window, np.flatnonzero(inside))
    else:
        window = caster.depth_along(view.center, planes.T).reshape(window.shape)
    depth[r0:r1, c0:c1] = window
    return depth


def _cast_at(caster: RayCaster, view: View, planes: np.ndarray, window: np.ndarray, idx: np.ndarray) -> None:
    """Cast the pixels ``idx`` (flat indices into ``window``, (n,) int) of ``window`` (rows x
    columns float32, C-contiguous, written in place) along the directions ``planes`` (3,
    window.size)."""
    if not len(idx):
        return
    picked = np.empty((3, len(idx)), dtype=np.float32)
    for k in range(3):  # three 1-D gathers (a 2-D fancy index along axis 1 is slower)
        np.take(planes[k], idx, out=picked[k])
    window.reshape(-1)[idx] = caster.depth_along(view.center, picked.T)


def _checkerboard_cast(caster: RayCaster, view: View, planes: np.ndarray, window: np.ndarray,
                       inside: np.ndarray | None, parity: int) -> None:
    """:func:`_pinhole_depth`'s ``interpolate``: fill ``window`` (rows x columns float32, all
    inf, written in place) from casts at its even pixels (``(row + column + parity)`` even,
    ``parity`` that of the window's first pixel in the map), the mean inverse depth of four
    agreeing neighbours and casts at the other odd pixels. ``inside``: (rows, columns) bool
    the pixels that may hit (None: all)."""
    n_rows, n_cols = window.shape
    even = np.zeros(window.shape, dtype=bool)
    even[0::2, parity::2] = True
    even[1::2, 1 - parity::2] = True
    if inside is None:
        _cast_at(caster, view, planes, window, np.flatnonzero(even))
        odd = ~even
    else:
        _cast_at(caster, view, planes, window, np.flatnonzero(even & inside))
        odd = inside & ~even
    # Inverse depths padded by a row and a column of 0 (a miss) all round: a pixel on the
    # window's edge has a neighbour outside the footprint (a miss, known without casting) or
    # outside the map, and is cast.
    inv = np.zeros((n_rows + 2, n_cols + 2), dtype=np.float32)
    np.divide(np.float32(1.0), window, out=inv[1:-1, 1:-1])  # inf -> 0; odd pixels are inf still
    left, right = inv[1:-1, :-2], inv[1:-1, 2:]
    up, down = inv[:-2, 1:-1], inv[2:, 1:-1]
    across = left + right
    along = up + down
    total = across + along
    agree = np.abs(across - along)
    ok = np.less_equal(agree, np.float32(INTERPOLATE_AGREE) * total)
    hit = inv > 0  # all four neighbours must hit (bool passes cost less than float minima)
    ok &= hit[1:-1, :-2]
    ok &= hit[1:-1, 2:]
    ok &= hit[:-2, 1:-1]
    ok &= hit[2:, 1:-1]
    ok &= odd
    # Mean of the four inverse depths, as a depth: 4 / their sum (computed everywhere and
    # selected: numpy's masked where= loops cost several times the plain ones).
    with np.errstate(divide="ignore"):
        mean = np.divide(np.float32(4.0), total)
    np.copyto(window, mean, where=ok)
    odd &= ~ok
    odd &= total > 0  # four misses around: a miss (inf already)
    _cast_at(caster, view, planes, window, np.flatnonzero(odd))


def render_depth(caster: RayCaster, view: View, max_side: int = 1024, interpolate: bool = True) -> DepthMap:
    """Ray cast the depth map of one photo through its full camera model. ``interpolate``: the
    checkerboard of :func:`_pinhole_depth` (for cameras with lens distortion too); False casts
    every pixel (pinhole cameras: of the footprint)."""
    h, w = buffer_shape(view, max_side)
    scale = np.array([view.width / w, view.height / h])
    if view.is_pinhole:
        return _depth_map(_pinhole_depth(caster, view, (h, w), scale, interpolate), scale, view)
    cols, rows = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    pixels = np.stack([cols.ravel() * scale[0], rows.ravel() * scale[1]], axis=1)
    normalized = np.asarray(view.camera.cam_from_img(pixels), dtype=np.float64).reshape(-1, 2)
    valid = np.isfinite(normalized).all(axis=1)
    if interpolate and min(h, w) >= 3:
        # The checkerboard as for pinhole photos: the inverse depth of a plane is affine in the
        # normalised coordinates, which lens distortion bends a little from pixel to pixel (what
        # bends more than the agreement allows is cast).
        planes = np.ascontiguousarray((np.concatenate([normalized, np.ones((len(normalized), 1))], axis=1)
                                       @ view.R).T, dtype=np.float32)
        depth = np.full((h, w), np.inf, dtype=np.float32)
        _checkerboard_cast(caster, view, planes, depth, valid.reshape(h, w), 0)
        return _depth_map(depth, scale, view)
    dirs = np.concatenate([normalized, np.ones((len(normalized), 1))], axis=1)[valid] @ view.R
    depth = np.full(h * w, np.inf, dtype=np.float32)
    depth[valid] = caster.depth_along(view.center, dirs)
    return _depth_map(depth.reshape(h, w), scale, view)


#: Pixels of the surface's own slope a point may lie behind the 3x3 minimum: the window's far
#: corner is sqrt(2) pixels from the centre and the point anywhere in its pixel (0.71 more).
SLOPE_REACH = 2.5
#: Steepest surface whose slope is allowed for, as tan(angle from the ray): 85 degrees. It bounds
#: what a one-pixel-wide occluder (whose one-sided differences are both steps) can let through.
MAX_SLOPE_TAN = 11.4


def surface_slope(depth: np.ndarray, pixel_angle: float) -> np.ndarray:
    """(h, w) float32 the depth change per buffer pixel of the surface at each pixel: per axis
    the smaller of the two one-sided differences (at a depth step, the side that continues the
    surface), their norm, at most ``MAX_SLOPE_TAN * pixel_angle`` times the depth; 0 where no
    surface is hit. ``pixel_angle``: radians per buffer pixel."""
    d = depth.astype(np.float32, copy=False)
    finite = np.isfinite(d)
    rows, cols = np.flatnonzero(finite.any(axis=1)), np.flatnonzero(finite.any(axis=0))
    if not len(rows):
        return np.zeros(d.shape, dtype=np.float32)
    # Only the window of the hit pixels, with one pixel of background around it where there is
    # one (the slope is 0 outside; inside, every pixel keeps the neighbours it has in the map).
    r0, r1 = max(int(rows[0]) - 1, 0), min(int(rows[-1]) + 2, d.shape[0])
    c0, c1 = max(int(cols[0]) - 1, 0), min(int(cols[-1]) + 2, d.shape[1])
    if (r1 - r0) * (c1 - c0) < d.size:
        slope = np.zeros(d.shape, dtype=np.float32)
        slope[r0:r1, c0:c1] = _window_slope(d[r0:r1, c0:c1], finite[r0:r1, c0:c1], pixel_angle)
        return slope
    return _window_slope(d, finite, pixel_angle)


def _window_slope(d: np.ndarray, finite: np.ndarray, pixel_angle: float) -> np.ndarray:
    """:func:`surface_slope` of a window ``d`` (h, w) float32 with its ``finite`` mask."""
    h, w = d.shape
    g2 = np.zeros(d.shape, dtype=np.float32)
    g = np.empty(d.shape, dtype=np.float32)
    ok = np.empty(d.shape, dtype=bool)
    with np.errstate(invalid="ignore"):
        # Down the columns, then along the rows: both on C-ordered slices (no transposed views,
        # whose strided reads and writes cost more than the arithmetic).
        for axis, n in ((0, h), (1, w)):
            if n < 2:
                continue  # no neighbour along this axis: no slope
            # One-sided steps: inf next to background, nan between two (fmin skips a nan); the
            # border pixels have one side only.
            if axis == 0:
                step = np.abs(d[1:] - d[:-1])
                np.fmin(step[:-1], step[1:], out=g[1:-1])
                g[0], g[-1] = step[0], step[-1]
            else:
                step = np.abs(d[:, 1:] - d[:, :-1])
                np.fmin(step[:, :-1], step[:, 1:], out=g[:, 1:-1])
                g[:, 0], g[:, -1] = step[:, 0], step[:, -1]
            # Non-finite steps count as 0 (g >= 0, so g < inf is exactly "finite"). Selected
            # after squaring rather than through where= (numpy's masked loops cost several
            # times the plain ones): the same sums.
            np.less(g, np.inf, out=ok)
            np.multiply(g, g, out=g)
            g2 += np.where(ok, g, np.float32(0.0))
        slope = np.sqrt(g2, out=g2)
        # The cap is inf where there is no hit (d = inf); those pixels are then set to 0.
        np.minimum(slope, np.float32(MAX_SLOPE_TAN * pixel_angle) * d, out=slope)
    np.multiply(slope, finite, out=slope)
    return slope


def _depth_map(depth: np.ndarray, scale: np.ndarray, view: View) -> DepthMap:
    near = cv2.erode(depth, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_REPLICATE)
    pixel_angle = float(np.mean(scale)) / max(float(np.sqrt(view.K[0, 0] * view.K[1, 1])), 1e-12)
    reach = surface_slope(depth, pixel_angle)
    np.multiply(reach, np.float32(SLOPE_REACH), out=reach)
    reach += near
    return DepthMap(depth=depth, near=near, scale=scale, reach=reach)


#: Rasterise while the mesh has at most this many faces per depth-map pixel (DepthRenderer).
RASTER_FACES_PER_PIXEL = 0.06


class DepthRenderer:
    """Depth maps of the photos of one mesh (module docstring): rasterised for pinhole cameras
    while the mesh has at most RASTER_FACES_PER_PIXEL faces per depth-map pixel, else ray cast
    with Embree (built on first use).

    Measured per 1024 x 768 map (CPU ms on one thread, both paths including the 3x3 minimum and
    slope; load 1-2, bench_front.py workspaces, before the footprint and the faster spans): the
    z-buffer costs about 38 ms plus 0.5-0.7 us per face (building 26 faces 35-38, subdivided to
    6.7k 56, 27k 67, 106k 111; object 112k faces 95), the ray cast 60-85 ms nearly whatever the
    mesh (about 30 ns per ray that misses, 85-170 ns per ray that hits; 1.3 us per face once for
    the tree): building 61-77, object 75, relief (400k faces, 700k pixels) 99 against 211
    rasterised. They break even near 0.07 faces per pixel (CPU); on two threads the cast scales
    better (embreex releases the GIL in its C loop, the z-buffer is many numpy calls: object 24
    maps 1.81 -> 1.04 s wall cast, 2.27 -> 1.40 s rasterised), hence 0.06. Since the cast skips
    the pixels outside the mesh's footprint and the spans cost less (load 6-8, so +-20 %):
    building 24 rasterised against 56 cast, object 52 cast against 114, relief 85 against 233;
    the break-even (~0.05 faces per pixel) barely moved. The two give the same depths to float32
    rounding (test_zbuffer.py); which one a photo gets depends only on the mesh and the buffer
    size, never on threads or load.

    Args:
        vertices: (V, 3) float64, scene frame; faces: (F, 3) int, every face occludes.
        caster: a RayCaster of the same vertices and faces already built, if there is one.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, caster: RayCaster | None = None):
        self._vertices, self._faces = vertices, faces
        self._zbuffer: ZBuffer | None = None
        self._caster: RayCaster | None = caster  # (one of these vertices and faces, e.g. a CasterBuild's)
        self._lock = threading.Lock()

    def _ray_caster(self) -> RayCaster:
        with self._lock:  # one tree, even when several threads need it first at once
            if self._caster is None:
                self._caster = RayCaster(self._vertices, self._faces)
            return self._caster

    @property
    def built_ray_caster(self) -> RayCaster | None:
        """The Embree caster if a ray-cast depth map built it (for reuse, e.g. by the report), else None."""
        return self._caster

    def rasterises(self, view: View, max_side: int = 1024) -> bool:
        """Whether ``view``'s depth map is rasterised (else ray cast)."""
        h, w = buffer_shape(view, max_side)
        return view.is_pinhole and len(self._faces) <= RASTER_FACES_PER_PIXEL * h * w

    def render(self, view: View, max_side: int = 1024) -> DepthMap:
        """The depth map of one photo (buffer long side at most ``max_side``)."""
        if self.rasterises(view, max_side):
            with self._lock:
                if self._zbuffer is None:
                    self._zbuffer = ZBuffer(self._vertices, self._faces)
            h, w = buffer_shape(view, max_side)
            scale = np.array([view.width / w, view.height / h])
            depth = self._zbuffer.depth(view.R, view.center, view.K, (h, w), scale)
            if depth is not None:
                return _depth_map(depth, scale, view)
            # Many faces reach behind the camera (a camera inside the mesh): ray cast instead.
        return render_depth(self._ray_caster(), view, max_side)

    def prepare(self, views: list[View], max_side: int = 1024) -> None:
        """Build what the photos need up front (before rendering on threads)."""
        raster = [self.rasterises(v, max_side) for v in views]
        if any(raster) and self._zbuffer is None:
            self._zbuffer = ZBuffer(self._vertices, self._faces)
        if not all(raster):
            self._ray_caster()


@dataclass
class CasterBuild:
    """A RayCaster of ``faces`` on its way (:func:`start_caster_build`); ``get()`` waits for it."""

    faces: np.ndarray
    get: Callable[[], RayCaster]


def start_caster_build(vertices: np.ndarray, faces, views: list[View], max_side: int = 1024,
                       threads: int | None = None) -> CasterBuild | None:
    """Hand the mesh to Embree now (embreex copies it holding the GIL: on the calling thread,
    where it blocks no other) and build its tree on a thread of its own (parallel.in_background;
    with one thread it is built on ``get()``), so the build costs no wall time while the caller
    does other work (the mesh check). Only when the depth maps will need it and the input is
    safe for Embree as it is: finite vertices, an (F, 3) integer array of indices in range (else
    None: the renderer builds the tree of the checked faces itself). Use it only if the check
    keeps every face (:func:`caster_for`): the same vertices and faces give the same tree."""
    vertices = np.asarray(vertices)
    faces = np.asarray(faces)
    if (faces.ndim != 2 or faces.shape[1] != 3 or not len(faces) or faces.dtype.kind not in "iu"
            or vertices.ndim != 2 or vertices.shape[1] != 3):
        return None
    probe = DepthRenderer(vertices, faces)
    if all(probe.rasterises(v, max_side) for v in views):
        return None  # no depth map is ray cast: no tree
    if int(faces.min()) < 0 or int(faces.max()) >= len(vertices) or not np.isfinite(vertices).all():
        return None
    return CasterBuild(faces, in_background(RayCaster(vertices, faces, build=False).build_tree, threads=threads))


def caster_for(build: CasterBuild | None, faces: np.ndarray) -> RayCaster | None:
    """``build``'s caster if it was built of exactly ``faces`` (every face kept), else None
    (the build is left to finish on its thread and dropped)."""
    if build is None:
        return None
    if build.faces.shape != faces.shape or not np.array_equal(build.faces, faces):
        return None
    return build.get()


def render_depth_maps(vertices: np.ndarray, faces: np.ndarray, views: list[View], max_side: int = 1024,
                      threads: int | None = None, progress=None,
                      renderer: DepthRenderer | None = None) -> list[DepthMap]:
    """The depth maps of all photos, ``threads`` at a time (None: all cores), in photo order,
    each reported as done through :class:`frontex_sfm.progress.Progress` (a bar on a terminal,
    a line per photo otherwise). ``progress(i, view)``, if given, is also called once per photo,
    in order. ``renderer``: a DepthRenderer of the same mesh to use (and keep, with its trees),
    else one is made."""
    renderer = renderer if renderer is not None else DepthRenderer(vertices, faces)
    renderer.prepare(views, max_side)
    maps = []
    with Progress(len(views), "depth maps", "photo") as bar:
        for i, (view, depth_map) in enumerate(zip(views, thread_map(lambda v: renderer.render(v, max_side), views,
                                                                     threads))):
            maps.append(depth_map)
            bar.step("  depth map %d/%d: %s", i + 1, len(views), view.name)
            if progress is not None:
                progress(i, view)
    return maps


def points_visible(
    view: View,
    depth_map: DepthMap,
    points: np.ndarray,
    depth_tolerance: float = 0.01,
    uv: np.ndarray | None = None,
    z: np.ndarray | None = None,
    slope: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Which of (N, 3) scene-frame points the photo sees (see module docstring).

    Args:
        uv: optional (N, 2) projections already computed (COLMAP pixel convention).
        z: optional (N,) camera-frame depths already computed (``points @ R[2] + t[2]``),
            with ``uv``.
        slope: allow for the surface's own slope (``DepthMap.reach``), as baking does per texel;
            the samples of view selection and levelling keep the stricter test.

    Returns:
        visible: (N,) bool.
        uv: (N, 2) pixel coordinates in the photo (NaN behind the camera).
    """
    if uv is None:
        cam = world_to_cam(view, points)
        z = cam[:, 2]
        uv, _ = cam_to_img(view.camera, cam)
    elif z is None:
        z = np.asarray(points, dtype=np.float64).reshape(-1, 3) @ view.R[2] + view.t[2]
    h, w = depth_map.depth.shape
    with np.errstate(invalid="ignore"):
        inside = (z > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < view.width) & (uv[:, 1] >= 0) & (uv[:, 1] < view.height)
    visible = np.zeros(len(z), dtype=bool)
    idx = np.flatnonzero(inside)
    if len(idx):
        col = (uv[idx, 0] / depth_map.scale[0]).astype(np.int64)
        np.clip(col, 0, w - 1, out=col)
        row = (uv[idx, 1] / depth_map.scale[1]).astype(np.int64)
        np.clip(row, 0, h - 1, out=row)
        row *= w
        row += col
        limit = depth_map.reach if slope else depth_map.near
        visible[idx] = z[idx] * (1.0 - depth_tolerance) <= limit.ravel()[row]
    return visible, uv
