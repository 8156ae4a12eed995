"""Renders of the textured model for the report and the preview (Embree ray casting, no OpenGL).

Renders go through :func:`frontex_sfm.synthetic.render.render_textured` with the texturing run's
own ray caster (no second BVH), at a reduced size: the photo viewpoints at ``long_side`` pixels
on the long side (the camera rescaled, distortion kept), overviews from a pinhole camera that
frames the whole model. Images are (H, W, 3) uint8 RGB; masks (H, W) bool where the mesh is.

Where no photo saw the surface is marked from the run's own visibility data: a pixel whose face
had no candidate photo is an *unseen face* (its chart got one flat colour); a pixel on a seen
face whose 3D point none of the face's candidate photos sees (depth test of
:mod:`frontex_sfm.texturing.visibility`, the one baking uses per texel) is an *unseen texel*
(filled from painted neighbours).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from ..cameras.view import View, make_view
from ..mesh.bounds import bounds
from ..synthetic.metrics import psnr
from ..synthetic.render import MeshCaster, empty_pixel_hits, render_textured, rescaled_view
from ..texturing.visibility import points_visible

#: Long side of the report's renders, pixels: thumbnails beside their photos (three to a row on
#: the page), enough to tell a good texture from a misplaced one. 320 rather than 480: 0.44 x
#: the rays, shading and photo pixels (relief: report renders 0.71 -> 0.33 CPU s).
REPORT_LONG_SIDE = 320
#: Sub-samples per pixel side of the report's renders. One: a 2 x 2 box filter would match the
#: photos' own pixel averaging better (PSNR 2-4 dB higher on the demo) but costs 4x the rays;
#: point samples are enough to tell a good texture from a misplaced one.
REPORT_SUPERSAMPLE = 1
#: Size of preview.png and its sub-samples per pixel side.
PREVIEW_SIZE = (960, 720)
PREVIEW_SUPERSAMPLE = 1
#: Vertical field of view of the overview cameras, degrees.
OVERVIEW_FOV_DEG = 40.0
#: Vertices (faces) sampled, evenly through the list, to frame a model (choose its viewpoint).
FRAMING_POINTS = 20000
#: Share of the overview frame (half width or height from the centre) the model may fill.
FRAME_FILL = 0.9
FACE_UNSEEN_RGB = np.array([230, 0, 230], dtype=np.float64)  # magenta
TEXEL_UNSEEN_RGB = np.array([255, 150, 0], dtype=np.float64)  # orange
MARK_ALPHA = 0.7
BACKGROUND = (0.93, 0.93, 0.93)  # light grey, apart from the sky-blue of the synthetic photos


@dataclass
class Render:
    """One render: image, mask, and the unseen marks of its pixels (all (H, W))."""

    image: np.ndarray
    mask: np.ndarray
    face_unseen: np.ndarray
    texel_unseen: np.ndarray

    def marked(self) -> np.ndarray:
        """The image with unseen faces magenta and unseen texels orange (blended)."""
        out = self.image.astype(np.float64)
        for sel, rgb in ((self.face_unseen, FACE_UNSEEN_RGB), (self.texel_unseen, TEXEL_UNSEEN_RGB)):
            out[sel] = (1 - MARK_ALPHA) * out[sel] + MARK_ALPHA * rgb
        return np.rint(out).astype(np.uint8)


@dataclass
class PhotoComparison:
    """A photo's viewpoint rendered from the textured model, beside the photo itself.

    Attributes:
        index: the photo's index in the run's views; name: its name.
        photo: (h, w, 3) uint8 the photo reduced to the render's size, None if unreadable.
        render: the Render from the photo's (rescaled) camera.
        psnr: dB of render against photo over the mesh mask (None without photo or mask).
        mask_share: share of the frame the mesh covers.
    """

    index: int
    name: str
    photo: np.ndarray | None
    render: Render
    psnr: float | None
    mask_share: float


class ModelRenderer:
    """Renders a TexturedMesh with the marks of its texturing run (TexturingEvidence)."""

    def __init__(self, mesh, evidence) -> None:
        self.mesh = mesh
        self.evidence = evidence
        self.caster = MeshCaster(mesh.vertices, mesh.faces, rays=evidence.caster)
        self.corner_uvs = np.asarray(mesh.uvs)[np.asarray(mesh.faces)]
        self.candidates = np.asarray(evidence.candidates)

    def render(self, view: View, supersample: int) -> Render:
        """Render ``view`` (one thread; callers spread views over threads) and mark it."""
        hits = empty_pixel_hits(view)
        image, mask = render_textured(self.mesh.vertices, self.mesh.faces, self.corner_uvs, self.mesh.face_page,
                                      self.mesh.pages, view, supersample, caster=self.caster, threads=1,
                                      background=BACKGROUND, hits=hits)
        face_unseen, texel_unseen = self.unseen(hits.face, hits.points)
        return Render(image, mask, face_unseen, texel_unseen)

    def unseen(self, face: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(H, W) bool pixels on faces no photo sees, and on seen faces at points none of the
        face's candidate photos sees (the baking's own test, texel by texel)."""
        shape = face.shape
        face = face.reshape(-1)
        points = points.reshape(-1, 3)
        hit = np.flatnonzero(face >= 0)
        cand = self.candidates[face[hit]]
        face_unseen = np.zeros(face.shape, dtype=bool)
        face_unseen[hit] = cand[:, 0] < 0
        seen_by_any = np.zeros(len(hit), dtype=bool)
        views, maps = self.evidence.views, self.evidence.depth_maps
        for k in range(cand.shape[1]):
            todo = np.flatnonzero(~seen_by_any & (cand[:, k] >= 0))
            # the entries grouped by photo with one stable sort (each group in todo's order)
            photo = cand[todo, k]
            order = np.argsort(photo, kind="stable")
            cuts = np.flatnonzero(np.diff(photo[order])) + 1
            for group in np.split(order, cuts) if len(order) else []:
                v = int(photo[group[0]])
                sel = todo[group]
                vis, _ = points_visible(views[v], maps[v], points[hit[sel]], self.evidence.depth_tolerance, slope=True)
                seen_by_any[sel[vis]] = True
        texel_unseen = np.zeros(face.shape, dtype=bool)
        texel_unseen[hit] = ~seen_by_any & (cand[:, 0] >= 0)
        return face_unseen.reshape(shape), texel_unseen.reshape(shape)

    def compare(self, index: int, long_side: int = REPORT_LONG_SIDE,
                supersample: int = REPORT_SUPERSAMPLE) -> PhotoComparison:
        """Render photo ``index``'s viewpoint at ``long_side`` and score it against the photo."""
        view = self.evidence.views[index]
        small = reduced_view(view, long_side)
        render = self.render(small, supersample)
        photo = read_photo_at(view, small.width, small.height)
        score = None
        if photo is not None and render.mask.any():
            score = round(psnr(render.image, photo, render.mask), 2)
        return PhotoComparison(index, view.name, photo, render, score, float(render.mask.mean()))


def reduced_view(view: View, long_side: int) -> View:
    """The view rescaled so its long side is at most ``long_side`` pixels (same pose)."""
    scale = min(1.0, long_side / max(view.width, view.height))
    return view if scale == 1.0 else rescaled_view(view, scale)


def read_photo_at(view: View, width: int, height: int) -> np.ndarray | None:
    """The photo as (height, width, 3) uint8 RGB (area-averaged), None if it cannot be read.

    JPEGs are decoded at 1/2, 1/4 or 1/8 of their size directly (libjpeg's scaled decoding,
    much faster than a full decode), then resized to the exact size.
    """
    if view.image_path is None or not Path(view.image_path).is_file():
        return None
    factor = min(view.width / width, view.height / height)
    flag = cv2.IMREAD_COLOR
    for f, reduced in ((8, cv2.IMREAD_REDUCED_COLOR_8), (4, cv2.IMREAD_REDUCED_COLOR_4),
                       (2, cv2.IMREAD_REDUCED_COLOR_2)):
        if factor >= f:
            flag = reduced
            break
    image = cv2.imread(str(view.image_path), flag | cv2.IMREAD_IGNORE_ORIENTATION)
    if image is None:
        return None
    if image.shape[:2] != (height, width):
        image = cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def pick_photos(texels_per_view: Sequence[int], views: Sequence[View], count: int,
                min_angle_deg: float = 25.0) -> list[int]:
    """Up to ``count`` photos to show: most texels painted first, skipping photos that look
    within ``min_angle_deg`` of one already chosen while others remain. Returns view indices
    in the order of the views."""
    texels = np.asarray(texels_per_view, dtype=np.int64)
    order = [int(i) for i in np.argsort(-texels, kind="stable") if texels[i] > 0]
    axes = np.array([v.R[2] for v in views]) if len(views) else np.zeros((0, 3))
    chosen: list[int] = []
    for i in order:
        if len(chosen) == count:
            break
        if all(axes[i] @ axes[j] < np.cos(np.radians(min_angle_deg)) for j in chosen):
            chosen.append(i)
    for i in order:  # too few distinct directions: fill up with the next best
        if len(chosen) == count:
            break
        if i not in chosen:
            chosen.append(i)
    return sorted(chosen)


def overview_view(vertices: np.ndarray, up: np.ndarray, toward: np.ndarray, size: tuple[int, int],
                  elevation_deg: float = 25.0, azimuth_deg: float = 0.0, name: str = "overview") -> View:
    """A pinhole camera that frames the whole model, upright.

    Args:
        vertices: (V, 3) scene frame.
        up: (3,) the scene's up (unit).
        toward: (3,) a point whose direction from the model's centre sets the azimuth (the
            camera of the photo that painted most).
        size: (width, height) pixels.
        elevation_deg: height of the viewpoint above the horizon seen from the model's centre.
        azimuth_deg: turn about ``up`` from ``toward``'s direction (180: the other side).
    """
    v = np.asarray(vertices, dtype=np.float64)
    up = np.asarray(up, dtype=np.float64) / np.linalg.norm(up)
    centre = 0.5 * np.add(*bounds(v))
    v = v[::max(1, -(-len(v) // FRAMING_POINTS))]  # framing needs the extent, not every vertex
    radius = max(float(np.linalg.norm(v - centre, axis=1).max()), 1e-9)
    d = np.asarray(toward, dtype=np.float64) - centre
    d -= (d @ up) * up
    if np.linalg.norm(d) < 1e-9 * radius:
        d = np.cross(up, [1.0, 0.0, 0.0] if abs(up[0]) < 0.9 else [0.0, 1.0, 0.0])
    d /= np.linalg.norm(d)
    a = np.radians(azimuth_deg)
    d = np.cos(a) * d + np.sin(a) * np.cross(up, d)
    e = np.radians(elevation_deg)
    direction = np.cos(e) * d + np.sin(e) * up
    width, height = size
    f = 0.5 * height / np.tan(np.radians(OVERVIEW_FOV_DEG) / 2)
    half_fov = np.arctan(0.5 * min(width, height) / f)
    z = -direction
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.vstack([x, y, z])
    distance = radius / np.sin(half_fov)  # the bounding sphere fits: every vertex is in the frame
    mid = np.zeros(2)
    for _ in range(3):  # then move in until the vertices fill the frame (the sphere is loose)
        cam = (v - (centre + direction * distance)) @ R.T
        xy = cam[:, :2] / cam[:, 2:3]
        lo, hi = xy.min(axis=0), xy.max(axis=0)
        mid = 0.5 * (lo + hi)
        fill = max(0.5 * (hi[0] - lo[0]) * f / (0.5 * width), 0.5 * (hi[1] - lo[1]) * f / (0.5 * height)) / FRAME_FILL
        distance = max(distance * fill, 1.05 * radius)  # ... and stays out of the sphere
    eye = centre + direction * distance
    # principal point shifted so the model's extent is centred in the frame
    cx, cy = width / 2 - f * mid[0], height / 2 - f * mid[1]
    return make_view(name, "PINHOLE", width, height, [f, f, cx, cy], R, -R @ eye)


def best_azimuth(vertices: np.ndarray, faces: np.ndarray, seen: np.ndarray, up: np.ndarray, toward: np.ndarray,
                 elevation_deg: float = 25.0, steps: int = 12) -> float:
    """The azimuth (degrees from ``toward``'s direction, as in :func:`overview_view`) from which
    the most photographed surface faces the camera: the area of seen faces times the cosine of
    their angle to the viewing direction, summed (occlusion ignored), over ``steps`` azimuths."""
    v = np.asarray(vertices, dtype=np.float64)
    picked = np.flatnonzero(np.asarray(seen, dtype=bool))
    picked = picked[::max(1, -(-len(picked) // FRAMING_POINTS))]  # a sum over faces: a sample is as good
    tri = v[np.asarray(faces)[picked]]
    if len(tri) == 0:
        return 0.0
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # 2 x area x unit normal
    up = np.asarray(up, dtype=np.float64) / np.linalg.norm(up)
    centre = 0.5 * np.add(*bounds(v))
    d = np.asarray(toward, dtype=np.float64) - centre
    d -= (d @ up) * up
    if np.linalg.norm(d) < 1e-12:
        return 0.0
    d /= np.linalg.norm(d)
    az = np.radians(360.0 * np.arange(steps) / steps)
    e = np.radians(elevation_deg)
    dirs = (np.cos(az)[:, None] * d + np.sin(az)[:, None] * np.cross(up, d)) * np.cos(e) + np.sin(e) * up
    # faces are double-sided in the viewers, so either side counts
    score = np.abs(n @ dirs.T).sum(axis=0)
    return float(np.degrees(az[int(np.argmax(score))]))
