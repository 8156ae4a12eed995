"""Small sample inputs for the example configurations (``configs/``) and the batch tests.

Three kinds, all from the synthetic house of :func:`frontex_sfm.synthetic.building_scene` (26
triangles, metres, Z up), photographed by a few small cameras (default 4 photos of 320 x 240,
JPEG), deterministic for a seed:

* :func:`write_colmap_sample`: a COLMAP workspace (``sparse/0``, ``images/``, ``meshed-poisson.ply``).
* :func:`write_cad_sample`: photos, a CAD mesh (``house.obj``) and hand-entered control points
  (``points.yaml``: mesh corners and face centres clicked with 0.3 px noise), no cameras.
* :func:`write_survey_sample`: a COLMAP workspace in an arbitrary similarity frame (as SfM gives),
  the survey mesh in the survey frame (``survey.obj``) and control points marked in the photos
  (``control.yaml``), so the cameras must be checked and aligned before texturing.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
from pathlib import Path

import numpy as np
import pycolmap

from ..cameras.view import View, project_points
from ..synthetic import SyntheticScene, building_scene, render_photos, write_colmap_workspace

WIDTH, HEIGHT, N_VIEWS = 320, 240, 4
CLICK_NOISE_PX = 0.3


def _scene(seed: int, n_views: int, width: int, height: int) -> SyntheticScene:
    return building_scene(seed=seed, n_views=n_views, width=width, height=height)


def write_colmap_sample(root: str | Path, seed: int = 1, n_views: int = N_VIEWS, width: int = WIDTH,
                        height: int = HEIGHT) -> Path:
    """A COLMAP workspace of the synthetic house under ``root`` (JPEG photos)."""
    return write_colmap_workspace(_scene(seed, n_views, width, height), root, image_ext=".jpg",
                                  n_points=200, seed=seed)


def _control_points(scene: SyntheticScene) -> tuple[np.ndarray, np.ndarray]:
    """Candidate control points: the mesh's corners and the centres of its seen faces, with the
    face each lies on (-1 for corners: several faces)."""
    never = set(scene.groups.get("bottom", np.zeros(0, int)).tolist())
    faces = np.array([f for f in range(len(scene.faces)) if f not in never])
    corners = np.unique(scene.vertices[scene.faces[faces]].reshape(-1, 3), axis=0)
    centres = scene.vertices[scene.faces[faces]].mean(axis=1)
    pts = np.vstack([corners, centres])
    face = np.concatenate([np.full(len(corners), -1), faces])
    return pts, face


def _marks(scene: SyntheticScene, views: list[View], pts: np.ndarray, face: np.ndarray,
           rng: np.random.Generator) -> list[dict[int, np.ndarray]]:
    """Per view: point index -> clicked pixel (seen unoccluded, inside the photo, a margin from
    its border), with click noise."""
    out = []
    for view in views:
        uv, front = project_points(view, pts)
        margin = 2.0
        inside = front & (uv[:, 0] > margin) & (uv[:, 1] > margin) & \
            (uv[:, 0] < view.width - margin) & (uv[:, 1] < view.height - margin)
        d = pts - view.center
        dist = np.linalg.norm(d, axis=1)
        hits = scene.caster.cast(np.broadcast_to(view.center, d.shape), d / dist[:, None])
        unoccluded = np.abs(hits.distance - dist) < 1e-4 * dist
        seen = np.flatnonzero(inside & unoccluded)
        noisy = uv[seen] + rng.normal(0.0, CLICK_NOISE_PX, (len(seen), 2))
        out.append({int(i): noisy[k] for k, i in enumerate(seen)})
    return out


def _points_yaml(ids: list[str], pts: np.ndarray, photos: list[tuple[str, dict[int, np.ndarray]]],
                 width: int, height: int, header: str) -> str:
    lines = [f"# {line}" for line in header.splitlines()]
    lines.append("points:")
    lines += [f"  {pid}: [{', '.join(f'{c:.3f}' for c in X)}]" for pid, X in zip(ids, pts)]
    lines.append("photos:")
    for image, marks in photos:
        if not marks:
            continue
        lines += [f"  - image: {image}", f"    width: {width}", f"    height: {height}", "    points:"]
        lines += [f"      {ids[i]}: [{uv[0]:.2f}, {uv[1]:.2f}]" for i, uv in sorted(marks.items())]
    return "\n".join(lines) + "\n"


def _write_obj(path: Path, vertices: np.ndarray, faces: np.ndarray, comment: str) -> None:
    lines = [f"# {comment}"] + [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    _write_text(path, "\n".join(lines) + "\n")


def _write_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _write_photos(folder: Path, names: list[str], photos: list[np.ndarray]) -> None:
    import cv2

    folder.mkdir(parents=True, exist_ok=True)
    for name, img in zip(names, photos):
        tmp = folder / f".{name}.tmp.jpg"
        cv2.imwrite(str(tmp), cv2.cvtColor(img, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 95])
        os.replace(tmp, folder / name)


def write_cad_sample(root: str | Path, seed: int = 3, n_views: int = N_VIEWS, width: int = WIDTH,
                     height: int = HEIGHT) -> Path:
    """Photos, ``house.obj`` and ``points.yaml`` (hand-entered control points) under ``root``."""
    root = Path(root)
    scene = _scene(seed, n_views, width, height)
    names = [f"IMG_{k + 1:03d}.jpg" for k in range(len(scene.views))]
    photos = [img for img, _ in render_photos(scene, scene.views, 2)]
    _write_photos(root / "photos", names, photos)
    _write_obj(root / "house.obj", scene.vertices, scene.faces, "CAD model of the sample house, metres, Z up")
    pts, face = _control_points(scene)
    marks = _marks(scene, scene.views, pts, face, np.random.default_rng(seed))
    ids = [f"K{i + 1:02d}" for i in range(len(pts))]
    header = ("Control points of the sample house (corners and face centres of house.obj, metres)\n"
              f"clicked in the photos with {CLICK_NOISE_PX} px noise; made by "
              "frontex_sfm.batch.samples.write_cad_sample. Format: docs/correspondences.md.")
    _write_text(root / "points.yaml", _points_yaml(ids, pts, [(f"photos/{n}", m) for n, m in zip(names, marks)],
                                                   width, height, header))
    return root


def write_survey_sample(root: str | Path, seed: int = 5, n_views: int = 5, width: int = WIDTH,
                        height: int = HEIGHT) -> Path:
    """``workspace/`` (COLMAP, arbitrary frame), ``survey.obj`` and ``control.yaml`` under ``root``."""
    root = Path(root)
    scene = _scene(seed, n_views, width, height)
    rng = np.random.default_rng(seed)
    # The frame an SfM run would pick: scale 0.2, a rotation about a tilted axis, an offset.
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    angle = np.radians(37.0)
    quat = np.concatenate([axis * np.sin(angle / 2), [np.cos(angle / 2)]])  # x, y, z, w
    colmap_from_survey = pycolmap.Sim3d(0.2, pycolmap.Rotation3d(quat), np.array([1.5, -0.7, 2.0]))
    photos = [img for img, _ in render_photos(scene, scene.views, 2)]
    sfm_views = [dataclasses.replace(v, cam_from_world=colmap_from_survey.transform_camera_world(v.cam_from_world))
                 for v in scene.views]
    sfm_scene = dataclasses.replace(
        scene, vertices=np.asarray(colmap_from_survey * np.ascontiguousarray(scene.vertices), dtype=np.float64),
        views=sfm_views, _caster=None)
    ws = root / "workspace"
    write_colmap_workspace(sfm_scene, ws, photos=photos, image_ext=".jpg", n_points=200, seed=seed)
    (ws / "meshed-poisson.ply").unlink()  # the job textures the survey mesh instead
    _write_obj(root / "survey.obj", scene.vertices, scene.faces, "survey mesh of the sample house, survey frame, metres")
    pts, face = _control_points(scene)
    names = [str(Path(v.name).with_suffix(".jpg")) for v in scene.views]
    marks = _marks(scene, scene.views, pts, face, rng)
    ids = [f"S{i + 1:02d}" for i in range(len(pts))]
    header = ("Surveyed control points of the sample house (survey frame, metres) and their marks in\n"
              "the COLMAP photos (photos named as in the model); made by "
              "frontex_sfm.batch.samples.write_survey_sample.")
    _write_text(root / "control.yaml", _points_yaml(ids, pts, list(zip(names, marks)), width, height, header))
    return root


def write_all_samples(root: str | Path) -> Path:
    """Every sample of ``configs/samples`` under ``root``: street/house_a, street/house_b, cad, survey."""
    root = Path(root)
    for sub in ("street", "cad", "survey"):
        if (root / sub).exists():
            shutil.rmtree(root / sub)
    write_colmap_sample(root / "street" / "house_a", seed=1)
    write_colmap_sample(root / "street" / "house_b", seed=2)
    write_cad_sample(root / "cad")
    write_survey_sample(root / "survey")
    return root
