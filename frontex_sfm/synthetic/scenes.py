"""Synthetic scenes with a known true texture and known cameras.

World frame of every scene: metres, Z up. Faces are counter-clockwise seen from outside.
Cameras follow :mod:`frontex_sfm.cameras.view` (COLMAP conventions); all views of a scene share
one camera (``camera_id = 1``) and have ``image_id = k + 1`` and name ``photo_XXX.png``.

Builders:

* :func:`building_scene` - a low-poly gabled house with an annex (26 faces), street-level ring
  of cameras, some facades seen at 60-75 degrees from their normal.
* :func:`occlusion_scene` - a facade with a pillar in front of it; the facade's best photo has
  part of it hidden.
* :func:`curved_scene` - a dense vase of revolution (~30 000 faces) with a solid texture.
* :func:`benchmark_scene` - the same vase at ~1 000 000 faces, 30 cameras of 4000 x 3000.
* :func:`relief_scene` - a sculpted relief wall (a dense height field, ~400 000 faces), shaped
  like a dense-stereo mesh of a carved facade; cameras in front of it.
* :func:`demo_scene` - the building at 1280 x 960 (10 photos), used by ``frontex demo``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

from ..cameras.view import View, make_view, project_points
from .texture_fields import PLAIN, ROOF, WALL, FaceFrames, FacadeTexture, SolidTexture, TextureField


@dataclass
class SyntheticScene:
    """A mesh with a known true texture, and cameras that photograph it.

    Attributes:
        name: short scene name.
        vertices: (V, 3) float64 world coordinates (metres, Z up).
        faces: (F, 3) int64, counter-clockwise seen from outside.
        texture: the true texture field, ``texture(face_index (N,), points (N, 3)) -> (N, 3)``.
        views: the photos' cameras (image_path None until a workspace is written).
        groups: named (k,) int64 face-index arrays, e.g. 'facades', 'roof', 'occluder'.
        info: extra facts (e.g. 'best_view' of the occluded facade, 'view_angle_deg' (n_views, F)
            angle between each face's normal and the direction to the camera, at its centroid).
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    texture: TextureField
    views: list[View]
    groups: dict[str, np.ndarray] = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    _caster: object = field(default=None, repr=False, compare=False)

    @property
    def caster(self):
        """The scene's :class:`~frontex_sfm.synthetic.render.MeshCaster` (built once, cached)."""
        if self._caster is None:
            from .render import MeshCaster

            self._caster = MeshCaster(self.vertices, self.faces)
        return self._caster

    def mesh(self) -> trimesh.Trimesh:
        """The mesh as a trimesh (no processing, so face indices are unchanged)."""
        return trimesh.Trimesh(self.vertices, self.faces, process=False, validate=False)

    def face_normals(self) -> np.ndarray:
        """(F, 3) unit outward normals."""
        tri = self.vertices[self.faces]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        return n / np.linalg.norm(n, axis=1, keepdims=True)

    def view_angles(self) -> np.ndarray:
        """(n_views, F) angle in degrees between each face's outward normal and the direction
        from its centroid to each camera centre (0 = seen head-on, > 90 = seen from behind)."""
        cen = self.vertices[self.faces].mean(axis=1)
        n = self.face_normals()
        out = np.empty((len(self.views), len(self.faces)))
        for k, v in enumerate(self.views):
            d = v.center - cen
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            out[k] = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", d, n), -1, 1)))
        return out


# ----------------------------------------------------------------------------------------------
# Geometry helpers


def look_at(center, target, up=(0.0, 0.0, 1.0)) -> tuple[np.ndarray, np.ndarray]:
    """COLMAP pose (R (3, 3), t (3,)) of a camera at ``center`` looking at ``target``
    (camera +Z forward, +X right, +Y down; ``up`` is the world up)."""
    c = np.asarray(center, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - c
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=np.float64))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.vstack([x, y, z])
    return R, -R @ c


def _camera_params(model: str, width: int, height: int, focal: float, rng: np.random.Generator) -> list[float]:
    """Intrinsics: principal point slightly off-centre; OPENCV adds real, mild distortion."""
    cx = width / 2 + 0.011 * width
    cy = height / 2 - 0.008 * height
    if model == "PINHOLE":
        return [focal, focal * 1.0005, cx, cy]
    if model == "OPENCV":
        k1 = float(rng.uniform(-0.1, -0.06))  # barrel, typical of a wide lens
        k2 = float(rng.uniform(0.005, 0.02))
        p1, p2 = (float(x) for x in rng.uniform(-0.001, 0.001, 2))
        return [focal, focal * 1.0005, cx, cy, k1, k2, p1, p2]
    raise ValueError(f"camera_model must be 'PINHOLE' or 'OPENCV', not {model!r}")


def _views_on_ring(centres: np.ndarray, targets: np.ndarray, model: str, width: int, height: int,
                   focal: float, rng: np.random.Generator) -> list[View]:
    params = _camera_params(model, width, height, focal, rng)
    views = []
    for k, (c, tg) in enumerate(zip(centres, targets)):
        R, t = look_at(c, tg)
        views.append(make_view(f"photo_{k:03d}.png", model, width, height, params, R, t,
                               image_id=k + 1, camera_id=1))
    return views


class _PolygonMesh:
    """Collects planar convex polygons (CCW seen from outside) with per-polygon attributes and
    fan-triangulates them; shared corners are merged into one vertex."""

    def __init__(self) -> None:
        self.tris: list[np.ndarray] = []
        self.attrs: list[dict] = []

    def add(self, corners, outward, **attrs) -> None:
        p = np.asarray(corners, dtype=np.float64)
        n = np.cross(p[1] - p[0], p[2] - p[0])
        if n @ np.asarray(outward, dtype=np.float64) < 0:  # make it CCW seen from outside
            p = p[::-1]
        for i in range(1, len(p) - 1):
            self.tris.append(np.stack([p[0], p[i], p[i + 1]]))
            self.attrs.append(attrs)

    def build(self) -> tuple[np.ndarray, np.ndarray, list[dict]]:
        corners = np.stack(self.tris).reshape(-1, 3)
        uniq, inverse = np.unique(np.round(corners, 9), axis=0, return_inverse=True)
        return uniq, inverse.reshape(-1, 3).astype(np.int64), self.attrs


def _box_walls(pm: _PolygonMesh, x0, x1, y0, y1, z0, z1, *, region0: int, group: str,
               skip=(), material=WALL) -> int:
    """Add the vertical walls of an axis-aligned box; each wall gets its own region; the
    front-frame origin is the wall's lower-left corner seen from outside. Returns next region."""
    walls = {
        "south": ([(x0, y0, z0), (x1, y0, z0), (x1, y0, z1), (x0, y0, z1)], (0, -1, 0), (x0, y0, z0)),
        "east": ([(x1, y0, z0), (x1, y1, z0), (x1, y1, z1), (x1, y0, z1)], (1, 0, 0), (x1, y0, z0)),
        "north": ([(x1, y1, z0), (x0, y1, z0), (x0, y1, z1), (x1, y1, z1)], (0, 1, 0), (x1, y1, z0)),
        "west": ([(x0, y1, z0), (x0, y0, z0), (x0, y0, z1), (x0, y1, z1)], (-1, 0, 0), (x0, y1, z0)),
    }
    r = region0
    for name, (corners, normal, origin) in walls.items():
        if name in skip:
            continue
        pm.add(corners, normal, material=material, region=r, origin=origin, group=group, wall=name)
        r += 1
    return r


def _finish(pm: _PolygonMesh, seed: int) -> tuple[np.ndarray, np.ndarray, FacadeTexture, dict]:
    vertices, faces, attrs = pm.build()
    frames = FaceFrames.from_mesh(vertices, faces)
    origins = frames.origin.copy()
    for i, a in enumerate(attrs):
        if a.get("origin") is not None:
            origins[i] = a["origin"]
    frames = FaceFrames(origins, frames.axis_u, frames.axis_v)
    material = np.array([a["material"] for a in attrs], dtype=np.int64)
    region = np.array([a["region"] for a in attrs], dtype=np.int64)
    groups: dict[str, list[int]] = {}
    for i, a in enumerate(attrs):
        groups.setdefault(a["group"], []).append(i)
    groups_np = {k: np.asarray(v, dtype=np.int64) for k, v in groups.items()}
    return vertices, faces, FacadeTexture(frames, material, region, seed=seed), groups_np


# ----------------------------------------------------------------------------------------------
# Scenes


def building_scene(seed: int = 0, n_views: int = 10, width: int = 1600, height: int = 1200,
                   camera_model: str = "PINHOLE") -> SyntheticScene:
    """A low-poly house photographed from the street.

    Geometry (metres, Z up, ground at z = 0): main block x in [-6.25, 6.25], y in [-4, 4],
    walls 6 m high, gable roof with its ridge along x at 9 m; a flat-roofed annex
    x in [1.25, 6.25], y in [-9, -4], 3.6 m high, against the south facade (which it partly
    hides). 26 triangles: facades are 2 triangles each (gable walls 3), roof planes 2 each.
    Face groups: 'facades' (the four walls of the main block), 'facade_south', 'facade_north',
    'facade_east', 'facade_west' (each of them), 'roof', 'annex' (its walls and flat roof),
    'bottom' (never seen).

    Cameras: ``n_views`` on a ring around (0, -2) at 1.7 m height, radius 19-24 m (jittered by
    the seed), aiming at the building's middle. The first camera sits at 67 degrees from the
    south facade's normal and the others follow at equal azimuth steps, so several facades are
    seen at 60-75 degrees (the oblique case where affine pasting fails) and others head-on.
    Focal length 1.0 * width (horizontal field of view ~53 degrees).

    Args:
        seed: fixes texture colours and camera jitter.
        camera_model: "PINHOLE" or "OPENCV" (same poses; k1 in [-0.1, -0.06], k2 in
            [0.005, 0.02], |p1|, |p2| <= 0.001).
    """
    rng = np.random.default_rng(seed)
    pm = _PolygonMesh()
    x0, x1, y0, y1, hw, hr = -6.25, 6.25, -4.0, 4.0, 6.0, 9.0
    # South/north facades: rectangles. East/west: pentagons (wall + gable), one plane each.
    pm.add([(x0, y0, 0), (x1, y0, 0), (x1, y0, hw), (x0, y0, hw)], (0, -1, 0),
           material=WALL, region=0, origin=(x0, y0, 0), group="facades")
    pm.add([(x1, y1, 0), (x0, y1, 0), (x0, y1, hw), (x1, y1, hw)], (0, 1, 0),
           material=WALL, region=1, origin=(x1, y1, 0), group="facades")
    pm.add([(x1, y0, 0), (x1, y1, 0), (x1, y1, hw), (x1, 0, hr), (x1, y0, hw)], (1, 0, 0),
           material=WALL, region=2, origin=(x1, y0, 0), group="facades")
    pm.add([(x0, y1, 0), (x0, y0, 0), (x0, y0, hw), (x0, 0, hr), (x0, y1, hw)], (-1, 0, 0),
           material=WALL, region=3, origin=(x0, y1, 0), group="facades")
    pm.add([(x0, y0, hw), (x1, y0, hw), (x1, 0, hr), (x0, 0, hr)], (0, -3, 4),
           material=ROOF, region=4, origin=(x0, y0, hw), group="roof")
    pm.add([(x1, y1, hw), (x0, y1, hw), (x0, 0, hr), (x1, 0, hr)], (0, 3, 4),
           material=ROOF, region=5, origin=(x1, y1, hw), group="roof")
    pm.add([(x0, y0, 0), (x0, y1, 0), (x1, y1, 0), (x1, y0, 0)], (0, 0, -1),
           material=PLAIN, region=6, origin=None, group="bottom")
    # Annex against the south facade (no wall on its north side: it touches the house).
    ax0, ax1, ay0, ay1, ah = 1.25, 6.25, -9.0, -4.0, 3.6
    _box_walls(pm, ax0, ax1, ay0, ay1, 0.0, ah, region0=7, group="annex", skip=("north",))
    pm.add([(ax0, ay0, ah), (ax1, ay0, ah), (ax1, ay1, ah), (ax0, ay1, ah)], (0, 0, 1),
           material=PLAIN, region=10, origin=None, group="annex")
    pm.add([(ax0, ay0, 0), (ax0, ay1, 0), (ax1, ay1, 0), (ax1, ay0, 0)], (0, 0, -1),
           material=PLAIN, region=10, origin=None, group="bottom")
    vertices, faces, texture, groups = _finish(pm, seed)
    for r, side in enumerate(("south", "north", "east", "west")):
        groups[f"facade_{side}"] = np.flatnonzero(texture.region == r).astype(np.int64)

    # Cameras: the south facade's normal points to azimuth -90 degrees.
    az = np.radians(-90.0 + 67.0 + 360.0 * np.arange(n_views) / n_views)
    radius = rng.uniform(19.0, 24.0, n_views)
    ring_c = np.array([0.0, -2.0])
    centres = np.column_stack([ring_c[0] + radius * np.cos(az), ring_c[1] + radius * np.sin(az),
                               np.full(n_views, 1.7)])
    targets = np.column_stack([rng.uniform(-0.8, 0.8, n_views), -2.0 + rng.uniform(-0.8, 0.8, n_views),
                               np.full(n_views, 4.2)])
    views = _views_on_ring(centres, targets, camera_model, width, height, 1.0 * width, rng)
    scene = SyntheticScene("building", vertices, faces, texture, views, groups)
    scene.info["view_angle_deg"] = scene.view_angles()
    return scene


def occlusion_scene(seed: int = 0, n_views: int = 5, width: int = 1200, height: int = 900,
                    camera_model: str = "PINHOLE") -> SyntheticScene:
    """A facade with a pillar standing in front of it.

    Geometry: a block x in [-5, 5], y in [0, 6], 6 m high; its south facade (y = 0, normal -y)
    is a 5 x 3 grid of 2 m cells (30 triangles) so that occlusion can be judged per face.
    A 0.8 x 0.8 x 5 m concrete pillar stands 2.5 m in front of it, at x = 0.6.

    Cameras: view 0 is the facade's best photo (head-on, 10 m away); in it the pillar hides
    part of the facade. The other views are farther (15-17 m) and 35-65 degrees to the side,
    and see the hidden part.

    Face groups: 'facade' (the south facade), 'occluder' (the pillar), 'occluded_face'
    (facade faces partly or wholly hidden behind the pillar in view 0), 'walls' (the rest).
    info: 'best_view' = 0, 'occluded_fraction' (F,) hidden fraction of each face in view 0.
    """
    rng = np.random.default_rng(seed)
    pm = _PolygonMesh()
    bx0, bx1, by0, by1, bh = -5.0, 5.0, 0.0, 6.0, 6.0
    cell = 2.0
    for i in range(5):
        for j in range(3):
            xa, za = bx0 + i * cell, j * cell
            pm.add([(xa, by0, za), (xa + cell, by0, za), (xa + cell, by0, za + cell), (xa, by0, za + cell)],
                   (0, -1, 0), material=WALL, region=0, origin=(bx0, by0, 0.0), group="facade")
    _box_walls(pm, bx0, bx1, by0, by1, 0.0, bh, region0=1, group="walls", skip=("south",))
    pm.add([(bx0, by0, bh), (bx1, by0, bh), (bx1, by1, bh), (bx0, by1, bh)], (0, 0, 1),
           material=PLAIN, region=4, origin=None, group="walls")
    pm.add([(bx0, by0, 0), (bx0, by1, 0), (bx1, by1, 0), (bx1, by0, 0)], (0, 0, -1),
           material=PLAIN, region=4, origin=None, group="walls")
    px, py, ps, ph = 0.6, -2.5, 0.4, 5.0
    _box_walls(pm, px - ps, px + ps, py - ps, py + ps, 0.0, ph, region0=5, group="occluder", material=PLAIN)
    pm.add([(px - ps, py - ps, ph), (px + ps, py - ps, ph), (px + ps, py + ps, ph), (px - ps, py + ps, ph)],
           (0, 0, 1), material=PLAIN, region=9, origin=None, group="occluder")
    vertices, faces, texture, groups = _finish(pm, seed)

    side = np.radians(np.linspace(-65.0, 65.0, max(n_views - 1, 1))) if n_views > 1 else np.zeros(0)
    if n_views > 2:
        side = side[np.argsort(np.abs(side), kind="stable")]  # nearest angles first
    centres = [np.array([0.0, -10.0, 3.0])]
    for a in side[: n_views - 1]:
        r = 15.0 + 2.0 * abs(a) / np.radians(65.0)
        centres.append(np.array([r * np.sin(a), -r * np.cos(a), 2.5 + rng.uniform(-0.3, 0.3)]))
    centres = np.array(centres)
    targets = np.tile([0.0, 0.0, 3.0], (len(centres), 1))
    views = _views_on_ring(centres, targets, camera_model, width, height, 0.8 * width, rng)
    scene = SyntheticScene("occlusion", vertices, faces, texture, views, groups)
    frac = _hidden_fraction(scene, scene.views[0], groups["facade"])
    scene.info["best_view"] = 0
    scene.info["occluded_fraction"] = frac
    scene.groups["occluded_face"] = np.flatnonzero(frac > 0).astype(np.int64)
    scene.info["view_angle_deg"] = scene.view_angles()
    return scene


def _hidden_fraction(scene: SyntheticScene, view: View, face_ids: np.ndarray, n: int = 24) -> np.ndarray:
    """(F,) fraction of points on each listed face (n x n barycentric grid) that are inside
    the photo and hidden by other geometry in ``view``; 0 for faces not listed."""
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    keep = (i + j) < n
    b1 = ((i[keep] + 1 / 3) / n)
    b2 = ((j[keep] + 1 / 3) / n)
    bary = np.column_stack([1 - b1 - b2, b1, b2])  # (m, 3), all inside the triangle
    tri = scene.vertices[scene.faces[face_ids]]  # (k, 3, 3)
    pts = np.einsum("mc,kcd->kmd", bary, tri).reshape(-1, 3)
    owner = np.repeat(face_ids, len(bary))
    d = pts - view.center
    dist = np.linalg.norm(d, axis=1)
    hits = scene.caster.cast(view.center, d)
    uv, front = project_points(view, pts)
    in_img = front & (uv[:, 0] >= 0) & (uv[:, 0] <= view.width) & (uv[:, 1] >= 0) & (uv[:, 1] <= view.height)
    hidden = in_img & hits.hit & (hits.distance < dist - 1e-6 * max(1.0, float(dist.max())) - 1e-4) \
        & (hits.face != owner)
    out = np.zeros(len(scene.faces))
    out[face_ids] = hidden.reshape(len(face_ids), -1).mean(axis=1)
    return out


def _vase(n_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """Closed vase of revolution about the z axis, height 1.2 m, radius 0.2-0.5 m.
    ~n_faces triangles: n_rings x n_around quads (2 triangles each) + two cap fans."""
    n_rings = max(4, int(round(np.sqrt(n_faces / 4.0))))
    n_around = 2 * n_rings
    z = np.linspace(0.0, 1.2, n_rings + 1)
    r = 0.32 + 0.14 * np.sin(2.6 * z + 0.3) - 0.08 * np.cos(6.0 * z) + 0.02 * np.sin(19.0 * z)
    a = 2 * np.pi * np.arange(n_around) / n_around
    ring = np.stack([r[:, None] * np.cos(a)[None, :], r[:, None] * np.sin(a)[None, :],
                     np.broadcast_to(z[:, None], (n_rings + 1, n_around))], axis=-1).reshape(-1, 3)
    bottom_c = len(ring)
    vertices = np.vstack([ring, [[0, 0, 0.0]], [[0, 0, 1.2]]])
    top_c = bottom_c + 1
    i = np.arange(n_rings)[:, None]
    j = np.arange(n_around)[None, :]
    jn = (j + 1) % n_around
    v00 = i * n_around + j
    v01 = i * n_around + jn
    v10 = (i + 1) * n_around + j
    v11 = (i + 1) * n_around + jn
    # Outward CCW: going around +a is to the right seen from outside when z is up -> (v00, v01, v11).
    quads = np.concatenate([np.stack([v00, v01, v11], -1).reshape(-1, 3),
                            np.stack([v00, v11, v10], -1).reshape(-1, 3)])
    jj = np.arange(n_around)
    bottom = np.column_stack([np.full(n_around, bottom_c), (jj + 1) % n_around, jj])
    top_ring = n_rings * n_around
    top = np.column_stack([np.full(n_around, top_c), top_ring + jj, top_ring + (jj + 1) % n_around])
    faces = np.vstack([quads, bottom, top]).astype(np.int64)
    return vertices, faces


def curved_scene(seed: int = 0, n_faces: int = 30000, n_views: int = 12, width: int = 1200,
                 height: int = 900, camera_model: str = "PINHOLE") -> SyntheticScene:
    """A dense curved object: a closed vase of revolution (1.2 m tall), solid true texture.

    ``n_faces`` is approximate (the grid is n x 2n quads plus caps). Cameras: ``n_views`` on a
    ring of radius 3.2-3.8 m, heights alternating between 0.3 and 1.6 m, aimed at the vase's
    middle (z = 0.6). Face groups: 'body' (side), 'caps' (top and bottom discs).
    """
    rng = np.random.default_rng(seed)
    vertices, faces = _vase(n_faces)
    n_side = len(faces) - 2 * (2 * max(4, int(round(np.sqrt(n_faces / 4.0)))))
    groups = {"body": np.arange(n_side, dtype=np.int64),
              "caps": np.arange(n_side, len(faces), dtype=np.int64)}
    az = 2 * np.pi * np.arange(n_views) / n_views + 0.2
    radius = rng.uniform(3.2, 3.8, n_views)
    heights = np.where(np.arange(n_views) % 2 == 0, 0.3, 1.6)
    centres = np.column_stack([radius * np.cos(az), radius * np.sin(az), heights])
    targets = np.tile([0.0, 0.0, 0.6], (n_views, 1))
    views = _views_on_ring(centres, targets, camera_model, width, height, 1.6 * width, rng)
    scene = SyntheticScene("curved", vertices, faces, SolidTexture(seed=seed, scale=1.0), views, groups)
    return scene


def benchmark_scene(n_faces: int = 1_000_000, n_views: int = 30, width: int = 4000, height: int = 3000,
                    seed: int = 0, camera_model: str = "PINHOLE") -> SyntheticScene:
    """Timing scene: the vase of :func:`curved_scene` at ~``n_faces`` faces, ``n_views`` cameras.

    No photos are made here. Benchmark photos are the truth rendered with
    :func:`frontex_sfm.synthetic.render.render_photos` at ``scale=0.25`` (a 1000 x 750 render
    per photo, bilinearly resized to 4000 x 3000): exact cameras and geometry, soft images,
    about 1 s per photo instead of ~15 s for a full-size render.
    """
    scene = curved_scene(seed=seed, n_faces=n_faces, n_views=n_views, width=width, height=height,
                         camera_model=camera_model)
    scene.name = "benchmark"
    return scene


def _relief_height(x: np.ndarray, z: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Relief depth (m, toward the viewer) of the wall at (x, z): rounded bosses, a carved
    frieze of ridges and a fine ripple, 0 at the wall's border so it meets a flat frame."""
    h = np.zeros_like(x)
    for _ in range(14):
        cx, cz = rng.uniform(0.6, 7.4), rng.uniform(0.6, 4.4)
        r = rng.uniform(0.25, 0.8)
        h += rng.uniform(0.06, 0.22) * np.exp(-((x - cx) ** 2 + (z - cz) ** 2) / (2 * r * r))
    frieze = np.exp(-((z - 3.9) / 0.35) ** 2)
    h += 0.05 * frieze * np.maximum(np.sin(2 * np.pi * x / 0.4), 0.0) ** 2
    h += 0.008 * np.sin(2 * np.pi * x / 0.11) * np.sin(2 * np.pi * z / 0.13)
    edge = np.minimum(np.minimum(x, 8.0 - x), np.minimum(z, 5.0 - z))
    return h * np.clip(edge / 0.3, 0.0, 1.0)


def relief_scene(seed: int = 0, n_faces: int = 400_000, n_views: int = 10, width: int = 1536,
                 height: int = 1024, camera_model: str = "PINHOLE") -> SyntheticScene:
    """A sculpted relief wall: 8 m wide, 5 m tall, in the plane y = 0 facing -y, carved up to
    ~0.35 m toward the viewer; a regular height-field grid of ~``n_faces`` triangles (the kind of
    mesh dense stereo gives of a carved facade). Solid true texture.

    Cameras: ``n_views`` at 9.5-13 m in front of the wall, spread over +-35 degrees horizontally
    and 1-6 m in height, aimed near the wall's centre; the wall fills most of each photo.
    Face group 'wall' (all faces).
    """
    rng = np.random.default_rng(seed)
    nx = max(2, int(round(np.sqrt(n_faces / 2 * 8.0 / 5.0))))
    nz = max(2, int(round(n_faces / (2 * nx))))
    x = np.linspace(0.0, 8.0, nx + 1)
    z = np.linspace(0.0, 5.0, nz + 1)
    X, Z = np.meshgrid(x, z)  # (nz + 1, nx + 1)
    Y = -_relief_height(X, Z, rng)
    vertices = np.stack([X, Y, Z], axis=-1).reshape(-1, 3)
    i = np.arange(nz)[:, None]
    j = np.arange(nx)[None, :]
    v00 = i * (nx + 1) + j
    v01, v10, v11 = v00 + 1, v00 + nx + 1, v00 + nx + 2
    # Outward normal -y: seen from -y, +x is to the right and +z up, so (v00, v01, v11) is CCW.
    faces = np.concatenate([np.stack([v00, v01, v11], -1).reshape(-1, 3),
                            np.stack([v00, v11, v10], -1).reshape(-1, 3)]).astype(np.int64)
    az = np.radians(np.linspace(-35.0, 35.0, n_views) + rng.uniform(-3.0, 3.0, n_views))
    dist = rng.uniform(9.5, 13.0, n_views)
    centres = np.column_stack([4.0 + dist * np.sin(az), -dist * np.cos(az),
                               np.where(np.arange(n_views) % 2 == 0, 1.2, 4.5) + rng.uniform(-0.2, 0.8, n_views)])
    targets = np.column_stack([4.0 + rng.uniform(-0.5, 0.5, n_views), np.zeros(n_views),
                               2.5 + rng.uniform(-0.4, 0.4, n_views)])
    views = _views_on_ring(centres, targets, camera_model, width, height, 1.15 * width, rng)
    return SyntheticScene("relief", vertices, faces, SolidTexture(seed=seed, scale=0.4), views,
                          {"wall": np.arange(len(faces), dtype=np.int64)})


def demo_scene() -> SyntheticScene:
    """The sample scene of ``frontex demo``: :func:`building_scene` with 10 photos of 1280 x 960."""
    return building_scene(seed=0, n_views=10, width=1280, height=960)


def telephoto_scene(seed: int = 0, n_views: int = 8, width: int = 800, height: int = 600,
                    camera_model: str = "PINHOLE") -> SyntheticScene:
    """:func:`building_scene` with two telephoto photos added to its ring of ``n_views``.

    The two extra photos (views ``n_views`` and ``n_views + 1``, focal length 2.2 x width
    instead of 1.0 x width, 24-26 m away) frame the upper south facade and the east facade, so
    those faces' best photos see them at about twice the resolution (photo pixels per metre)
    that the ring offers the others: one texel density for the whole model cannot match both.
    info: 'telephoto_views' (indices), 'telephoto_faces' (faces whose centroid lies inside a
    telephoto photo, seen from the front).
    """
    scene = building_scene(seed=seed, n_views=n_views, width=width, height=height, camera_model=camera_model)
    rng = np.random.default_rng(seed + 1000)
    centres = np.array([[-1.5, -26.0, 2.5], [25.0, 1.5, 2.5]])
    targets = np.array([[-1.0, -4.0, 5.0], [6.25, 0.0, 4.0]])
    tele = _views_on_ring(centres, targets, camera_model, width, height, 2.2 * width, rng)
    for k, v in enumerate(tele):
        index = n_views + k
        tele[k] = make_view(f"photo_{index:03d}.png", v.camera.model.name, width, height,
                            list(v.camera.params), v.R, v.t, image_id=index + 1, camera_id=2)
    scene.views = scene.views + tele
    scene.info["view_angle_deg"] = scene.view_angles()
    scene.info["telephoto_views"] = [n_views, n_views + 1]
    normals = scene.face_normals()
    cen = scene.vertices[scene.faces].mean(axis=1)
    seen = np.zeros(len(scene.faces), dtype=bool)
    for v in tele:
        uv, front = project_points(v, cen)
        facing = np.einsum("ij,ij->i", v.center - cen, normals) > 0
        seen |= front & facing & (uv[:, 0] > 0) & (uv[:, 0] < width) & (uv[:, 1] > 0) & (uv[:, 1] < height)
    scene.info["telephoto_faces"] = np.flatnonzero(seen).astype(np.int64)
    return scene
