"""Procedural "true" textures for synthetic scenes.

A *texture field* is any callable ``colour(face_index, points) -> rgb`` with

* ``face_index``: (N,) int64, the mesh face each point lies on,
* ``points``: (N, 3) float64 world coordinates (metres) of points on (the plane of) that face,
* ``rgb``: (N, 3) float64 colour in [0, 1] (treated as linear intensity by the renderers).

Two fields are provided:

* :class:`FacadeTexture` for low-poly buildings. It is defined in each face's own 2D *front
  frame* (:class:`FaceFrames`: an origin and two orthonormal in-plane axes, u horizontal to the
  right seen from outside, v up the face), so it is an undistorted surface texture in metres:
  what a front texture of the face should show. Coplanar faces of one facade share one frame,
  so the pattern runs on across the triangles' common edge. It shows a window grid, brick
  courses, cornice stripes and per-facade / per-brick colour changes.
* :class:`SolidTexture` for dense curved objects: a function of the 3D point only (a sum of
  band-limited plane waves and soft stripes), continuous across faces by construction.

Band limit: every edge in these patterns is a smooth ramp at least ~1 cm wide and the finest
period is ~9 cm (brick courses), i.e. the spectrum is essentially empty above ~1 cycle / 2 cm.
A 10 m building in a 1600 px photo has ~1 cm pixels, so photos rendered with a few sub-samples
per pixel (see :func:`frontex_sfm.synthetic.render.render_photo`) are close to alias-free,
while the bricks are still fine enough to reveal blur and the affine-pasting error.

Everything is deterministic given the seed (integer hashing, no global random state).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

# Material codes used by FacadeTexture (per face).
WALL = 0
ROOF = 1
PLAIN = 2  # concrete: pillars, plinths, the unseen bottom


class TextureField(Protocol):
    """Colour of the true surface: (N,) face indices and (N, 3) world points -> (N, 3) RGB in [0, 1]."""

    def __call__(self, face_index: np.ndarray, points: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class FaceFrames:
    """One 2D front frame per face: ``X = origin + s * axis_u + t * axis_v`` (metres).

    Attributes:
        origin: (F, 3) a point of the face's plane, world frame.
        axis_u: (F, 3) unit in-plane axis (horizontal, to the right seen from outside).
        axis_v: (F, 3) unit in-plane axis orthogonal to axis_u (up the face); ``u x v = n``,
            the outward normal.
    """

    origin: np.ndarray
    axis_u: np.ndarray
    axis_v: np.ndarray

    def coords(self, face_index: np.ndarray, points: np.ndarray) -> np.ndarray:
        """(N, 2) front-frame coordinates (s, t) in metres of (N, 3) world points on the given faces."""
        face_index = np.asarray(face_index, dtype=np.int64)
        d = np.asarray(points, dtype=np.float64) - self.origin[face_index]
        s = np.einsum("ij,ij->i", d, self.axis_u[face_index])
        t = np.einsum("ij,ij->i", d, self.axis_v[face_index])
        return np.column_stack([s, t])

    @classmethod
    def from_mesh(cls, vertices: np.ndarray, faces: np.ndarray, up=(0.0, 0.0, 1.0),
                  origins: np.ndarray | None = None) -> "FaceFrames":
        """Frames from face geometry: u = up x n (horizontal), v = n x u; for faces whose normal
        is (anti)parallel to ``up``, u is the world x axis projected into the face.

        Args:
            vertices: (V, 3) world coordinates; faces: (F, 3) indices, CCW seen from outside.
            up: (3,) world up direction.
            origins: optional (F, 3) per-face origins (e.g. a facade's lower-left corner, shared
                by its triangles); default the foot of the perpendicular from the world origin
                onto each face's plane, which makes coplanar faces share coordinates.
        """
        v = np.asarray(vertices, dtype=np.float64)
        f = np.asarray(faces, dtype=np.int64)
        p0, p1, p2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
        n = np.cross(p1 - p0, p2 - p0)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        up = np.asarray(up, dtype=np.float64) / np.linalg.norm(up)
        u = np.cross(up, n)
        flat = np.linalg.norm(u, axis=1) < 1e-9
        # Horizontal faces: take world x projected into the plane.
        x = np.array([1.0, 0.0, 0.0])
        u[flat] = x - n[flat] * (n[flat] @ x)[:, None]
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        vv = np.cross(n, u)
        if origins is None:
            origins = n * np.einsum("ij,ij->i", n, p0)[:, None]
        return cls(np.asarray(origins, dtype=np.float64), u, vv)


# ----------------------------------------------------------------------------------------------
# Small vectorised helpers


def _smoothstep(e0: float, e1: float, x: np.ndarray) -> np.ndarray:
    """C1 ramp from 0 at e0 to 1 at e1."""
    y = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return y * y * (3.0 - 2.0 * y)


def _hash01(*keys: np.ndarray, seed: int = 0) -> np.ndarray:
    """Deterministic pseudo-random value in [0, 1) per integer key tuple (vectorised)."""
    h = np.full(np.broadcast(*keys).shape, (seed * 0x9E3779B1 + 0x85EBCA6B) & 0xFFFFFFFF,
                dtype=np.uint64)
    for k in keys:
        h ^= (np.asarray(k).astype(np.int64).astype(np.uint64) & np.uint64(0xFFFFFFFF))
        h = (h * np.uint64(0x2C1B3C6D)) & np.uint64(0xFFFFFFFF)
        h ^= h >> np.uint64(15)
        h = (h * np.uint64(0x297A2D39)) & np.uint64(0xFFFFFFFF)
        h ^= h >> np.uint64(13)
    return h.astype(np.float64) / 4294967296.0


def _box_edge(x: np.ndarray, lo: float, hi: float, soft: float) -> np.ndarray:
    """1 inside [lo, hi], 0 outside, with smooth ramps of width ``soft`` centred on the edges."""
    h = 0.5 * soft
    return _smoothstep(lo - h, lo + h, x) * (1.0 - _smoothstep(hi - h, hi + h, x))


def _mix(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Blend (N, 3) colours a -> b with weight w (N,)."""
    return a + (b - a) * w[:, None]


# ----------------------------------------------------------------------------------------------


class FacadeTexture:
    """Building texture in per-face front frames: bricks, windows, cornices, roof tiles, concrete.

    Args:
        frames: per-face front frames (t = height above the facade's bottom edge for walls).
        material: (F,) int, WALL / ROOF / PLAIN per face.
        region: (F,) int, e.g. the facade number; each region gets its own brick colour and
            its own per-brick variation.
        seed: makes colours and variations reproducible.

    Spatial scales (metres): brick 0.27 x 0.09 (mortar ramps 1.2 cm), window bays 2.5 wide,
    floors 3.0 high, windows 1.3 x 1.5 with 7 cm frames and a mullion cross, cornice band
    0.28 at each floor line, roof tiles 0.32 x 0.20, concrete formwork lines every 0.5.
    """

    brick_length = 0.27
    brick_height = 0.09
    bay_width = 2.5
    floor_height = 3.0

    def __init__(self, frames: FaceFrames, material: np.ndarray, region: np.ndarray, seed: int = 0):
        self.frames = frames
        self.material = np.asarray(material, dtype=np.int64)
        self.region = np.asarray(region, dtype=np.int64)
        self.seed = int(seed)
        n_regions = int(self.region.max()) + 1 if len(self.region) else 1
        rng = np.random.default_rng(self.seed)
        # Per-region base colours: brick reds / ochres / greys, and roof tones.
        brick_palette = np.array([[0.62, 0.30, 0.22], [0.72, 0.52, 0.33], [0.55, 0.38, 0.30],
                                  [0.66, 0.60, 0.52], [0.50, 0.25, 0.20]])
        pick = rng.integers(0, len(brick_palette), n_regions)
        self.region_brick = np.clip(brick_palette[pick] * rng.uniform(0.9, 1.1, (n_regions, 1))
                                    + rng.uniform(-0.03, 0.03, (n_regions, 3)), 0, 1)
        self.region_trim = np.clip(np.array([0.86, 0.84, 0.78]) + rng.uniform(-0.05, 0.05, (n_regions, 3)), 0, 1)
        self.region_roof = np.clip(np.array([0.42, 0.20, 0.16]) * rng.uniform(0.8, 1.2, (n_regions, 1)), 0, 1)
        # Phases of the low-frequency "weathering" per region.
        self.region_phase = rng.uniform(0, 2 * np.pi, (n_regions, 4))

    def __call__(self, face_index: np.ndarray, points: np.ndarray) -> np.ndarray:
        face_index = np.asarray(face_index, dtype=np.int64)
        st = self.frames.coords(face_index, points)
        out = np.empty((len(face_index), 3))
        mat = self.material[face_index]
        reg = self.region[face_index]
        for code, fn in ((WALL, self._wall), (ROOF, self._roof), (PLAIN, self._plain)):
            sel = np.flatnonzero(mat == code)
            if len(sel):
                out[sel] = fn(st[sel, 0], st[sel, 1], reg[sel])
        return np.clip(out, 0.0, 1.0)

    # -- wall: bricks + cornice + windows --------------------------------------------------
    # Computed in float32 (coordinates of a 10 m facade keep ~1 micrometre resolution) and with
    # the window / cornice terms evaluated only where they can be non-zero: photos need
    # millions of texture look-ups each.
    def _wall(self, s: np.ndarray, t: np.ndarray, reg: np.ndarray) -> np.ndarray:
        f32 = np.float32
        s = s.astype(f32)
        t = t.astype(f32)
        lb, hb = f32(self.brick_length), f32(self.brick_height)
        row = np.floor(t / hb)
        x = (s + f32(0.5) * lb * np.mod(row, f32(2.0))) / lb  # running bond
        col = np.floor(x)
        fu = x - col
        fv = t / hb - row
        d = np.minimum(np.minimum(fu, 1 - fu) * lb, np.minimum(fv, 1 - fv) * hb)  # metres to joint
        mortar = 1 - _smoothstep(0.004, 0.016, d)
        # Per-brick brightness change, hidden under the mortar at brick boundaries (weight 1
        # there), so the colour is continuous.
        var = (0.82 + 0.3 * _hash01(reg, row, col, seed=self.seed)).astype(f32)
        ph = self.region_phase[reg].astype(f32)
        weather = 1 + f32(0.06) * np.sin(f32(0.9) * s + ph[:, 0]) * np.sin(f32(0.7) * t + ph[:, 1]) \
            + f32(0.04) * np.sin(f32(2.3) * s - f32(1.7) * t + ph[:, 2])
        k = var * weather * (1 - mortar)
        out = self.region_brick[reg].astype(f32) * k[:, None]
        out += (f32(0.78) * mortar)[:, None]

        fh = f32(self.floor_height)
        tf = np.mod(t, fh)
        floor = np.floor(t / fh)
        # Cornice band just above every floor line (light stone with two grooves).
        sel = np.flatnonzero((tf < 0.30) & (floor >= 1))
        if len(sel):
            tb = tf[sel]
            band = _box_edge(tb, 0.0, 0.28, 0.02)
            groove = 0.25 * (_box_edge(tb, 0.07, 0.10, 0.012) + _box_edge(tb, 0.18, 0.21, 0.012))
            trim = self.region_trim[reg[sel]] * (1 - groove)[:, None]
            out[sel] = _mix(out[sel], trim, band)

        # Windows (one per bay and floor) with sills below them.
        win_lo, win_hi, sill_lo, top = 0.6, 1.9, 0.9, 2.4
        su = np.mod(s, f32(self.bay_width))
        sel = np.flatnonzero((su > win_lo - 0.1) & (su < win_hi + 0.1) & (tf > sill_lo - 0.12) & (tf < top + 0.02))
        if len(sel):
            u, v, r = su[sel], tf[sel], reg[sel]
            sill = _box_edge(u, win_lo - 0.08, win_hi + 0.08, 0.012) * _box_edge(v, sill_lo - 0.10, sill_lo, 0.012)
            cur = _mix(out[sel], self.region_trim[r] * 0.92, sill)
            inside = _box_edge(u, win_lo, win_hi, 0.012) * _box_edge(v, sill_lo, top, 0.012)
            glass = _box_edge(u, win_lo + 0.07, win_hi - 0.07, 0.012) * \
                _box_edge(v, sill_lo + 0.07, top - 0.07, 0.012)
            mid_u = 0.5 * (win_lo + win_hi)
            mullion = np.maximum(_box_edge(u, mid_u - 0.025, mid_u + 0.025, 0.012),
                                 _box_edge(v, 1.85 - 0.025, 1.85 + 0.025, 0.012))
            glass = glass * (1 - mullion)
            # Glass: dark blue-grey, a vertical gradient and a soft diagonal reflection, per window.
            wv = _hash01(r, np.floor(s[sel] / f32(self.bay_width)), floor[sel], seed=self.seed + 7)
            refl = 0.5 + 0.5 * np.sin(4.0 * (u - v) + 6.0 * wv)
            glass_rgb = np.column_stack([0.16 + 0.10 * refl, 0.22 + 0.12 * refl, 0.30 + 0.14 * refl]) \
                * (0.8 + 0.3 * (v - sill_lo) / (top - sill_lo))[:, None]
            frame_rgb = np.column_stack([0.92 - 0.1 * wv, 0.92 - 0.05 * wv, np.full_like(wv, 0.90)])
            win_rgb = _mix(frame_rgb, glass_rgb, glass)
            out[sel] = _mix(cur, win_rgb, inside)
        return out

    # -- roof: staggered tiles --------------------------------------------------------------
    def _roof(self, s: np.ndarray, t: np.ndarray, reg: np.ndarray) -> np.ndarray:
        lt, ht = 0.32, 0.20
        row = np.floor(t / ht)
        x = (s + 0.5 * lt * np.mod(row, 2.0)) / lt
        col = np.floor(x)
        fu = x - col
        fv = t / ht - row
        # Each tile darker towards its lower edge (overlap shadow) and with a soft vertical joint.
        shade = 0.65 + 0.35 * _smoothstep(0.0, 0.35, fv) * (1.0 - 0.3 * _smoothstep(0.7, 1.0, fv))
        joint = 1.0 - 0.5 * (1.0 - _smoothstep(0.0, 0.05, np.minimum(fu, 1 - fu)))
        var = 0.85 + 0.3 * _hash01(reg, row, col, seed=self.seed + 3)
        # The per-tile factor fades out towards every tile edge, so the colour stays continuous.
        edge = _smoothstep(0.0, 0.2, fv) * (1.0 - _smoothstep(0.8, 1.0, fv)) \
            * _smoothstep(0.0, 0.08, np.minimum(fu, 1 - fu))
        k = shade * joint * (1.0 + (var - 1.0) * edge)
        return self.region_roof[reg] * k[:, None]

    # -- plain concrete ----------------------------------------------------------------------
    def _plain(self, s: np.ndarray, t: np.ndarray, reg: np.ndarray) -> np.ndarray:
        ph = self.region_phase[reg]
        base = 0.62 + 0.05 * np.sin(3.1 * s + ph[:, 0]) * np.cos(2.3 * t + ph[:, 1]) \
            + 0.03 * np.sin(11.0 * s + 7.0 * t + ph[:, 2])
        tf = np.mod(t, 0.5)
        line = _box_edge(tf, 0.0, 0.02, 0.01) + _box_edge(tf, 0.48, 0.52, 0.01)
        sf = np.mod(s, 1.2)
        line = np.maximum(line, _box_edge(sf, 0.0, 0.02, 0.01) + _box_edge(sf, 1.18, 1.22, 0.01))
        g = base * (1.0 - 0.35 * np.clip(line, 0, 1))
        return np.column_stack([g * 1.0, g * 0.98, g * 0.94])


class SolidTexture:
    """A band-limited solid texture: colour depends on the 3D point only (face_index is unused).

    Colour = palette blend driven by a sum of random plane waves (wavelengths between
    ``scale * 0.04`` and ``scale * 0.6`` metres), plus soft horizontal stripes of period
    ``scale * 0.15`` and a soft azimuthal checker around the z axis. Continuous across faces,
    so it suits dense curved meshes whose triangles have no shared plane.

    Args:
        seed: fixes wave directions, phases and palette.
        scale: multiplies all wavelengths (object size in metres is a good choice, ~1).
    """

    def __init__(self, seed: int = 0, scale: float = 1.0, n_waves: int = 12):
        rng = np.random.default_rng(seed)
        self.scale = float(scale)
        dirs = rng.normal(size=(n_waves, 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        wavelength = self.scale * np.exp(rng.uniform(np.log(0.04), np.log(0.6), n_waves))
        self.k = dirs * (2 * np.pi / wavelength)[:, None]  # (W, 3) rad / m
        self.phase = rng.uniform(0, 2 * np.pi, n_waves)
        self.amp = rng.uniform(0.5, 1.0, n_waves) / np.sqrt(n_waves)
        self.mix_weights = rng.normal(size=(n_waves, 2))  # waves -> two palette drivers
        self.palette = np.array([[0.80, 0.68, 0.45], [0.25, 0.40, 0.62], [0.70, 0.25, 0.20]])
        self.palette = np.clip(self.palette + rng.uniform(-0.08, 0.08, self.palette.shape), 0, 1)

    def __call__(self, face_index: np.ndarray, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        waves = np.cos(p @ self.k.T + self.phase) * self.amp  # (N, W)
        drive = waves @ self.mix_weights  # (N, 2)
        w1 = 0.5 + 0.5 * np.tanh(1.5 * drive[:, 0])
        w2 = 0.5 + 0.5 * np.tanh(1.5 * drive[:, 1])
        col = _mix(self.palette[0][None, :].repeat(len(p), 0), self.palette[1][None, :].repeat(len(p), 0), w1)
        col = _mix(col, self.palette[2][None, :].repeat(len(p), 0), 0.6 * w2)
        stripe = 0.5 + 0.5 * np.tanh(3.0 * np.sin(2 * np.pi * p[:, 2] / (0.15 * self.scale)))
        az = np.arctan2(p[:, 1], p[:, 0])
        checker = 0.5 + 0.5 * np.tanh(2.0 * np.sin(12 * az) * np.sin(2 * np.pi * p[:, 2] / (0.3 * self.scale)))
        # Fade the azimuthal checker out near the z axis, where its period in metres would vanish.
        checker = 0.5 + (checker - 0.5) * _smoothstep(0.08 * self.scale, 0.2 * self.scale, np.hypot(p[:, 0], p[:, 1]))
        light = 0.75 + 0.2 * stripe + 0.15 * (checker - 0.5)
        return np.clip(col * light[:, None], 0.0, 1.0)


# ----------------------------------------------------------------------------------------------
# Baking a field into an atlas (a reference "ideal product")


def bake_atlas(vertices: np.ndarray, faces: np.ndarray, texture: TextureField, texel_size: float, *,
               supersample: int = 2, padding: int = 2,
               page_width: int = 2048) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """Bake a texture field into a simple atlas: every face gets its own rectangle, laid flat
    in the face's plane at ``texel_size`` metres per texel (so the face-to-atlas map is a
    similarity), packed in shelves onto pages of width ``page_width``.

    Every texel of a rectangle (including ``padding`` texels of gutter around the triangle)
    is the box-filtered mean of s x s samples of the field on the face's plane, so bilinear
    look-ups near triangle edges never read empty texture. This is the texture an ideal
    front-texture method would produce; rendering it with
    :func:`frontex_sfm.synthetic.render.render_textured` must reproduce the truth.

    Args:
        vertices: (V, 3) world; faces: (F, 3) int; texture: the field to bake.
        texel_size: metres per texel.

    Returns:
        corner_uvs: (F, 3, 2) glTF-convention UVs of each face corner (texel centres at
            (i + 0.5) / size); face_page: (F,) int64; pages: list of (H, W, 3) uint8 RGB.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    p0, p1, p2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    e1, e2 = p1 - p0, p2 - p0
    a = e1 / np.linalg.norm(e1, axis=1, keepdims=True)
    n = np.cross(e1, e2)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    c = np.cross(n, a)
    # Face corners in texel units of the face's own frame (origin p0, axes a, c).
    loc = np.zeros((len(f), 3, 2))
    loc[:, 1, 0] = np.linalg.norm(e1, axis=1)
    loc[:, 2, 0] = np.einsum("ij,ij->i", e2, a)
    loc[:, 2, 1] = np.einsum("ij,ij->i", e2, c)
    loc /= texel_size
    lo = loc.min(axis=1)
    size = np.ceil(loc.max(axis=1) - lo).astype(np.int64) + 2 * padding  # (F, 2) w, h

    # Shelf packing (a loop over faces; bookkeeping only, texels are filled vectorised below).
    order = np.argsort(-size[:, 1], kind="stable")
    rect = np.zeros((len(f), 3), dtype=np.int64)  # page, x0, y0
    page_heights: list[int] = []
    page, x, y, shelf = 0, 0, 0, 0
    max_h = max(page_width, int(size[:, 1].max(initial=0)))
    for i in order:
        w, h = int(size[i, 0]), int(size[i, 1])
        if x + w > page_width and x > 0:
            x, y, shelf = 0, y + shelf, 0
        if y + h > max_h and y > 0:
            page_heights.append(y + shelf if shelf else y)
            page, x, y, shelf = page + 1, 0, 0, 0
        rect[i] = (page, x, y)
        x += w
        shelf = max(shelf, h)
    page_heights.append(y + shelf)
    widths = [max(page_width, int(size[:, 0].max(initial=1)))] * len(page_heights)

    # Fill all texels of all rectangles.
    counts = size[:, 0] * size[:, 1]
    owner = np.repeat(np.arange(len(f)), counts)
    k = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    ti = k % size[owner, 0]
    tj = k // size[owner, 0]
    s = int(supersample)
    acc = np.zeros((len(owner), 3))
    for jj in range(s):
        for ii in range(s):
            ls = (ti + (ii + 0.5) / s - padding + lo[owner, 0]) * texel_size
            lt = (tj + (jj + 0.5) / s - padding + lo[owner, 1]) * texel_size
            pts = p0[owner] + ls[:, None] * a[owner] + lt[:, None] * c[owner]
            acc += texture(owner, pts)
    acc /= s * s
    pages = [np.zeros((ph, pw, 3), dtype=np.uint8) for ph, pw in zip(page_heights, widths)]
    pg = rect[owner, 0]
    px = rect[owner, 1] + ti
    py = rect[owner, 2] + tj
    col = np.rint(np.clip(acc, 0, 1) * 255).astype(np.uint8)
    for p in range(len(pages)):
        sel = pg == p
        pages[p][py[sel], px[sel]] = col[sel]
    # Corner UVs: texel coordinate of a corner = rect origin + padding + (loc - lo).
    texel = rect[:, None, 1:3] + padding + (loc - lo[:, None, :])
    dims = np.array([[widths[p], page_heights[p]] for p in rect[:, 0]], dtype=np.float64)
    corner_uvs = texel / dims[:, None, :]
    return corner_uvs, rect[:, 0].astype(np.int64), pages
