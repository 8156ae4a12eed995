"""Write a synthetic scene as a COLMAP workspace (photos, sparse model, mesh).

Layouts (as COLMAP writes them):

* ``layout="sparse"``::

      root/images/<image name>              photos (names may contain sub-folders)
      root/sparse/0/{cameras,images,points3D}.bin
      root/<mesh_name>                      the scene mesh, PLY

* ``layout="dense"`` (the output of COLMAP's image_undistorter + Poisson mesher)::

      root/dense/0/images/<image name>      undistorted photos
      root/dense/0/sparse/{cameras,images,points3D}.bin   PINHOLE cameras
      root/dense/0/<mesh_name>

  Undistorted cameras keep the focal lengths, principal point and size of the original ones;
  for a PINHOLE scene the photos are the same.

The sparse model holds a few hundred 3D points sampled on the surface (area-weighted, seeded),
each observed, at its exact projection, in every photo that sees it unoccluded, and coloured
with the true texture, so the model looks like a real reconstruction.
Files are written to a temporary name in their folder and then renamed (no half-written files).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path, PurePosixPath
from typing import Sequence

import cv2
import numpy as np
import pycolmap

from ..cameras.view import View, make_view, project_points
from .render import render_photos
from .scenes import SyntheticScene, demo_scene  # noqa: F401  (demo_scene re-exported)


def write_scene_mesh(scene: SyntheticScene, path: str | Path) -> Path:
    """Write the scene mesh (vertices, faces; no texture) to ``path``; format from the suffix
    (.ply binary, .obj, .stl, ... as trimesh exports them). Returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    scene.mesh().export(tmp)
    os.replace(tmp, path)
    return path


def _write_image(path: Path, image: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    params = [cv2.IMWRITE_JPEG_QUALITY, 95] if path.suffix.lower() in (".jpg", ".jpeg") else []
    if not cv2.imwrite(str(tmp), cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2BGR), params):
        raise OSError(f"could not write image {path}")
    os.replace(tmp, path)


def _pinhole_view(view: View) -> View:
    """The undistorted counterpart of a view: PINHOLE, same fx, fy, cx, cy, size and pose."""
    K = view.K
    return make_view(view.name, "PINHOLE", view.width, view.height,
                     [K[0, 0], K[1, 1], K[0, 2], K[1, 2]], view.R, view.t,
                     image_id=view.image_id, camera_id=view.camera.camera_id)


def undistort_photo(photo: np.ndarray, view: View, pinhole: View) -> np.ndarray:
    """Resample a photo taken with ``view`` (distorted) into the PINHOLE camera ``pinhole``
    (same pose): each pinhole pixel centre is mapped through the full model and sampled
    bilinearly. Returns an (H', W', 3) uint8 image of the pinhole camera's size."""
    h, w = pinhole.height, pinhole.width
    u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    Kinv = np.linalg.inv(pinhole.K)
    xy1 = np.column_stack([u.ravel(), v.ravel(), np.ones(u.size)]) @ Kinv.T
    uv = np.asarray(view.camera.img_from_cam(xy1), dtype=np.float64).reshape(h, w, 2)
    mx = (uv[..., 0] - 0.5).astype(np.float32)  # OpenCV puts pixel centres at integers
    my = (uv[..., 1] - 0.5).astype(np.float32)
    return cv2.remap(photo, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def _surface_points(scene: SyntheticScene, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """n area-weighted random points on the mesh: (n, 3) points and (n,) face indices."""
    rng = np.random.default_rng(seed)
    tri = scene.vertices[scene.faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    face = rng.choice(len(area), size=n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    bary = np.column_stack([1 - s, s * (1 - r2), s * r2])
    return np.einsum("nc,ncd->nd", bary, tri[face]), face


def _visible(scene: SyntheticScene, view: View, pts: np.ndarray, face: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N,) bool points seen unoccluded inside the photo, and their (N, 2) pixel positions."""
    uv, front = project_points(view, pts)
    inside = front & np.isfinite(uv).all(axis=1) & (uv[:, 0] >= 0) & (uv[:, 1] >= 0) \
        & (uv[:, 0] <= view.width) & (uv[:, 1] <= view.height)
    d = pts - view.center
    dist = np.linalg.norm(d, axis=1)
    hits = scene.caster.cast(view.center, d)
    unoccluded = (hits.face == face) | (np.abs(hits.distance - dist) < 1e-6 * dist + 1e-6)
    return inside & unoccluded, uv


def _build_reconstruction(scene: SyntheticScene, views: Sequence[View], n_points: int,
                          seed: int) -> pycolmap.Reconstruction:
    pts, face = _surface_points(scene, n_points, seed)
    vis, uvs = zip(*(_visible(scene, v, pts, face) for v in views))
    vis = np.array(vis)  # (n_views, n_points)
    keep = vis.sum(axis=0) >= 2  # like a real SfM model: only points seen twice or more
    colours = np.rint(np.clip(scene.texture(face, pts), 0, 1) * 255).astype(np.uint8)

    rec = pycolmap.Reconstruction()
    camera_ids: dict[tuple, int] = {}
    for v in views:
        key = (v.camera.model.name, v.width, v.height, tuple(np.asarray(v.camera.params).tolist()))
        if key not in camera_ids:
            cid = len(camera_ids) + 1
            camera_ids[key] = cid
            rec.add_camera_with_trivial_rig(pycolmap.Camera(
                model=key[0], width=v.width, height=v.height, params=list(key[3]), camera_id=cid))
    point_index = np.flatnonzero(keep)
    obs_index = []  # per view: indices (into point_index) of the points it observes
    for k, v in enumerate(views):
        key = (v.camera.model.name, v.width, v.height, tuple(np.asarray(v.camera.params).tolist()))
        seen = np.flatnonzero(vis[k, point_index])
        obs_index.append(seen)
        image = pycolmap.Image(name=v.name, keypoints=uvs[k][point_index[seen]],
                               camera_id=camera_ids[key], image_id=int(v.image_id or k + 1))
        rec.add_image_with_trivial_frame(image, v.cam_from_world)
    point_ids = [rec.add_point3D(pts[i], pycolmap.Track(), colours[i]) for i in point_index]
    for k, v in enumerate(views):
        iid = int(v.image_id or k + 1)
        for p2d, j in enumerate(obs_index[k]):
            rec.add_observation(point_ids[j], pycolmap.TrackElement(iid, p2d))
    return rec


def _write_model(rec: pycolmap.Reconstruction, folder: Path) -> None:
    """Write the model into ``folder`` via a sibling temporary folder, then rename."""
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = folder.with_name(f".{folder.name}.tmp")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    rec.write(str(tmp))
    if folder.exists():
        shutil.rmtree(folder)
    os.replace(tmp, folder)


def write_colmap_workspace(scene: SyntheticScene, root: str | Path, *,
                          photos: Sequence[np.ndarray] | None = None, layout: str = "sparse",
                          image_ext: str = ".png", mesh_name: str = "meshed-poisson.ply",
                          supersample: int = 2, n_points: int = 400, seed: int = 0) -> Path:
    """Write ``scene`` as a COLMAP workspace under ``root`` and return ``root``.

    Args:
        scene: the scene (its views' names set the image names; their suffix is replaced by
            ``image_ext``; sub-folders in names are kept).
        root: workspace folder (created; existing files of the same names are replaced).
        photos: (H, W, 3) uint8 RGB photos, one per view (as taken, i.e. distorted for a
            distorted camera); default: rendered from the truth with ``supersample``.
        layout: "sparse" or "dense" (see the module docstring).
        image_ext: ".png" or ".jpg" (JPEG quality 95).
        mesh_name: file name of the mesh, written as binary PLY.
        n_points: number of surface points sampled for the sparse model (those seen by
            fewer than two photos are dropped).
        seed: seed of the point sampling.
    """
    if layout not in ("sparse", "dense"):
        raise ValueError("layout must be 'sparse' or 'dense'")
    if image_ext.lower() not in (".png", ".jpg", ".jpeg"):
        raise ValueError("image_ext must be '.png' or '.jpg'")
    root = Path(root)
    views = [View(name=str(PurePosixPath(v.name).with_suffix(image_ext)), camera=v.camera,
                  cam_from_world=v.cam_from_world, image_id=v.image_id or k + 1)
             for k, v in enumerate(scene.views)]
    if photos is not None and len(photos) != len(views):
        raise ValueError(f"{len(photos)} photos given for {len(views)} views")

    if layout == "sparse":
        base = root
        model_views = views
        if photos is None:
            photos = [img for img, _ in render_photos(scene, views, supersample)]
    else:
        base = root / "dense" / "0"
        model_views = [_pinhole_view(v) for v in views]
        if photos is None:
            photos = [img for img, _ in render_photos(scene, model_views, supersample)]
        else:
            photos = [p if v.is_pinhole else undistort_photo(p, v, pv)
                      for p, v, pv in zip(photos, views, model_views)]

    for v, img in zip(model_views, photos):
        _write_image(base / "images" / v.name, img)
    rec = _build_reconstruction(scene, model_views, n_points, seed)
    _write_model(rec, base / "sparse" if layout == "dense" else base / "sparse" / "0")
    write_scene_mesh(scene, base / mesh_name)
    return root
