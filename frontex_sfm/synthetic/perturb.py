"""Mesh and camera errors of a real reconstruction, applied to a synthetic scene.

A Poisson or Delaunay mesh is off the true surface by a smooth error of a few photo pixels, and
SfM poses are off by a fraction of a pixel. Tests render the photos from the true scene and give
the product the perturbed mesh and cameras made here, so the photos of one face disagree the way
they do on real data.

* :func:`subdivide_scene` - a dense copy of a low-poly scene (same surface and texture).
* :func:`displace_along_normals` - a low-frequency displacement of the vertices along their
  normals (a sum of random plane waves, RMS set in scene units).
* :func:`perturb_views` - every camera rotated and moved so that the scene shifts by a given
  number of pixels in its photo.
* :func:`pixel_footprint` - scene units per photo pixel on the surface, to state both in pixels.
* :func:`carried_truth` - the true texture carried onto the given mesh (the right texture for
  the wrong geometry), and :func:`seam_misregistration` - how far apart the two photos of every
  seam put the same point (ground truth of broken and doubled edges).
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING

import numpy as np
import pycolmap

from ..cameras.view import View, project_points
from ..texturing.adjacency import face_adjacency_edges

if TYPE_CHECKING:
    from .scenes import SyntheticScene


def subdivide_scene(scene: "SyntheticScene", levels: int) -> "SyntheticScene":
    """The scene with every triangle split into 4^levels (trimesh's midpoint subdivision; the
    surface is unchanged), so that a smooth displacement can bend it; the true texture and the
    face groups follow each face's parent. Cameras and info are kept."""
    import trimesh

    from .scenes import SyntheticScene

    v, f = scene.vertices, scene.faces
    parent = np.arange(len(f))
    for _ in range(levels):
        v, f, index = trimesh.remesh.subdivide(v, f, return_index=True)
        # index: old face -> its 4 new faces
        old = np.fromiter(index.keys(), dtype=np.int64, count=len(index))
        new = np.asarray(list(index.values()), dtype=np.int64).reshape(len(index), -1)
        new_parent = np.empty(len(f), dtype=np.int64)
        new_parent[new] = parent[old][:, None]
        parent = new_parent
    texture = scene.texture
    groups = {k: np.flatnonzero(np.isin(parent, g)) for k, g in scene.groups.items()}
    return SyntheticScene(scene.name, v, f, lambda face, p: texture(parent[face], p), scene.views, groups,
                          dict(scene.info))


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V, 3) unit vertex normals: the area-weighted sum of the faces' normals at each vertex
    (faces CCW seen from outside; a vertex on no face gets (0, 0, 0))."""
    tri = vertices[faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # length = 2 x area
    out = np.zeros_like(vertices, dtype=np.float64)
    for k in range(3):
        np.add.at(out, faces[:, k], cross)
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    return np.divide(out, norm, out=np.zeros_like(out), where=norm > 0)


def smooth_field(points: np.ndarray, wavelength: float, *, n_waves: int = 8, seed: int = 0) -> np.ndarray:
    """(N,) a smooth random scalar field at points (N, 3), zero mean and unit RMS over the points:
    ``n_waves`` plane waves of random direction and phase, wavelengths between 1 and 2 times
    ``wavelength`` (scene units)."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n_waves, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    k = d * (2 * np.pi / (wavelength * rng.uniform(1.0, 2.0, n_waves)))[:, None]
    phase = rng.uniform(0.0, 2 * np.pi, n_waves)
    field = np.sin(points @ k.T + phase).sum(axis=1)
    field -= field.mean()
    rms = np.sqrt(np.mean(field * field))
    return field / max(rms, 1e-300)


def displace_along_normals(vertices: np.ndarray, faces: np.ndarray, rms: float, wavelength: float, *,
                           seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The vertices moved along their normals by a low-frequency field (:func:`smooth_field`)
    of RMS ``rms`` scene units over the vertices.

    Returns:
        vertices: (V, 3) displaced; displacement: (V,) signed distance moved, scene units.
    """
    v = np.asarray(vertices, dtype=np.float64)
    d = rms * smooth_field(v, wavelength, seed=seed)
    return v + d[:, None] * vertex_normals(v, faces), d


def _skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _rotation(axis_angle: np.ndarray) -> np.ndarray:
    """Rodrigues: (3,) axis times angle (radians) -> (3, 3) rotation."""
    a = float(np.linalg.norm(axis_angle))
    if a == 0.0:
        return np.eye(3)
    k = _skew(axis_angle / a)
    return np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * (k @ k)


def perturb_views(views: list[View], target: np.ndarray, shift_px: tuple[float, float] = (0.1, 0.3), *,
                  seed: int = 0) -> list[View]:
    """The views with pose noise: each camera is turned about an axis across its optical axis
    and its centre moved across the line of sight to ``target`` (3,), each by a random amount
    that shifts ``target``'s image by a share of a total drawn uniformly in ``shift_px`` (photo
    pixels), in random directions. Intrinsics, names and ids are kept."""
    rng = np.random.default_rng(seed)
    out = []
    for view in views:
        R, c = view.R, view.center
        f = float(np.mean(np.diag(view.K)[:2]))
        total = rng.uniform(*shift_px)
        share = rng.uniform(0.0, 1.0)
        # Rotation: an axis in the image plane (camera x-y), angle = pixels / focal length.
        phi = rng.uniform(0.0, 2 * np.pi)
        axis_cam = np.array([np.cos(phi), np.sin(phi), 0.0])
        dR = _rotation(axis_cam * (np.sqrt(share) * total / f))
        # Translation across the line of sight: pixels x depth / focal length.
        depth = float(np.linalg.norm(np.asarray(target, dtype=np.float64) - c))
        psi = rng.uniform(0.0, 2 * np.pi)
        across = R.T @ np.array([np.cos(psi), np.sin(psi), 0.0])
        c_new = c + across * (np.sqrt(1.0 - share) * total * depth / f)
        R_new = dR @ R
        pose = pycolmap.Rigid3d(pycolmap.Rotation3d(R_new), -R_new @ c_new)
        out.append(View(name=view.name, camera=view.camera, cam_from_world=pose, image_path=view.image_path,
                        image_id=view.image_id, extra=dict(view.extra)))
    return out


def reprojection_shift(views_a: list[View], views_b: list[View], points: np.ndarray) -> np.ndarray:
    """(n_views, N) pixel distance between the projections of points (N, 3) in two sets of
    cameras of the same photos (NaN where a point is behind either camera)."""
    out = np.full((len(views_a), len(points)), np.nan)
    for i, (a, b) in enumerate(zip(views_a, views_b)):
        ua, fa = project_points(a, points)
        ub, fb = project_points(b, points)
        ok = fa & fb
        out[i, ok] = np.linalg.norm(ua[ok] - ub[ok], axis=1)
    return out


def pixel_footprint(views: list[View], points: np.ndarray) -> float:
    """Median over points (N, 3) of the scene units one pixel of the nearest photo covers there
    (distance over focal length; head-on, the photo's finest footprint at the point)."""
    best = np.full(len(points), np.inf)
    for view in views:
        f = float(np.mean(np.diag(view.K)[:2]))
        z = points @ view.R[2] + view.t[2]
        best = np.minimum(best, np.where(z > 0, z / f, np.inf))
    return float(np.median(best[np.isfinite(best)]))


def carried_truth(scene: "SyntheticScene", given_vertices: np.ndarray) -> "SyntheticScene":
    """The scene on the given (displaced) mesh, its texture at a point the truth at the same
    barycentric coordinates of the same face of the true mesh: the texture that is right for
    the wrong geometry (what a perfect texturing of the given mesh would show). Same faces and
    cameras."""
    from .scenes import SyntheticScene

    true_v, faces, texture = scene.vertices, scene.faces, scene.texture
    given = np.asarray(given_vertices, dtype=np.float64)

    def carried(face: np.ndarray, points: np.ndarray) -> np.ndarray:
        tri = given[faces[face]]
        e1, e2, d = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0], points - tri[:, 0]
        d11, d12, d22 = (e1 * e1).sum(1), (e1 * e2).sum(1), (e2 * e2).sum(1)
        d1, d2 = (d * e1).sum(1), (d * e2).sum(1)
        den = np.where(np.abs(d11 * d22 - d12 * d12) > 0, d11 * d22 - d12 * d12, 1.0)
        b1, b2 = (d22 * d1 - d12 * d2) / den, (d11 * d2 - d12 * d1) / den
        t = true_v[faces[face]]
        return texture(face, t[:, 0] + b1[:, None] * (t[:, 1] - t[:, 0]) + b2[:, None] * (t[:, 2] - t[:, 0]))

    return SyntheticScene(scene.name + "_carried", given, faces, carried, scene.views, dict(scene.groups))


def shown_points(scene: "SyntheticScene", given_views: list[View], index: int, points: np.ndarray) -> np.ndarray:
    """(N, 3) the true surface points that photo ``index`` shows where the product, with its
    camera ``given_views[index]``, reads the given mesh's points (N, 3): the photo's pixel there,
    cast from the true camera onto the true mesh (NaN where the ray meets nothing)."""
    from .render import camera_rays

    uv, _ = project_points(given_views[index], points)
    origin, direction = camera_rays(scene.views[index], uv)
    hits = scene.caster.cast(origin, direction)
    return np.where(hits.hit[:, None], hits.points, np.nan)


def seam_misregistration(scene: "SyntheticScene", given_vertices: np.ndarray, given_views: list[View],
                         label: np.ndarray, *, n_along: int = 3, max_px: float = 20.0,
                         min_normal_dot: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
    """How far apart the two photos of each seam put the same point: the width of the break or
    doubling of a texture edge that crosses the seam.

    Seams are the edges between faces painted from different photos (``label`` (F,), -1: none)
    inside a surface (face normals' dot product above ``min_normal_dot``, not along a crease).
    At ``n_along`` points of each seam edge the true points both photos show there
    (:func:`shown_points`) are compared; points that either photo does not see (a shown point
    more than ``max_px`` pixels from the true one: hidden, painted by another photo) are left
    out. Pixels are :func:`pixel_footprint` of the true scene.

    Returns:
        distance: (E,) photo pixels per seam edge (median over its points; NaN if none is seen
        by both photos); length: (E,) the edges' 3D lengths on the given mesh, scene units.
    """
    faces = scene.faces
    given = np.asarray(given_vertices, dtype=np.float64)
    pairs, edge = face_adjacency_edges(faces)
    la, lb = label[pairs[:, 0]], label[pairs[:, 1]]
    normals = scene.face_normals()
    inside = np.einsum("ij,ij->i", normals[pairs[:, 0]], normals[pairs[:, 1]]) > min_normal_dot
    keep = (la >= 0) & (lb >= 0) & (la != lb) & inside
    pairs, edge, la, lb = pairs[keep], edge[keep], la[keep], lb[keep]
    foot = pixel_footprint(scene.views, scene.vertices[faces].mean(axis=1))
    ts = (np.arange(n_along) + 0.5) / n_along
    along = lambda v: (v[edge[:, 0]][:, None] + ts[None, :, None] * (v[edge[:, 1]] - v[edge[:, 0]])[:, None]).reshape(-1, 3)  # noqa: E731
    points, truth = along(given), along(scene.vertices)
    shown = [np.full_like(points, np.nan), np.full_like(points, np.nan)]
    for side, lab in enumerate((np.repeat(la, n_along), np.repeat(lb, n_along))):
        for v in np.unique(lab).tolist():
            sel = lab == v
            shown[side][sel] = shown_points(scene, given_views, v, points[sel])
    seen = (np.linalg.norm(shown[0] - truth, axis=1) < max_px * foot) & \
        (np.linalg.norm(shown[1] - truth, axis=1) < max_px * foot)
    d = np.where(seen, np.linalg.norm(shown[0] - shown[1], axis=1) / foot, np.nan).reshape(-1, n_along)
    with warnings.catch_warnings():  # an edge no point of which both photos see: NaN, said above
        warnings.simplefilter("ignore", RuntimeWarning)
        distance = np.nanmedian(d, axis=1)
    return distance, np.linalg.norm(given[edge[:, 0]] - given[edge[:, 1]], axis=1)
