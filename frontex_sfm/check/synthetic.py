"""A synthetic scene for the control-point check: known cameras, control points and a COLMAP model
written in another similarity frame, with pose noise, click noise and chosen faults.

Used by the tests (which measure the check against this ground truth) and by
``configs/check_sample/make_sample.py``. Everything is drawn from one seeded generator, so a scene is
reproducible bit for bit.

Frames: the *control* frame is the survey frame of the control points (metres, +Z up). The COLMAP
model lives in ``colmap_from_control`` (a random similarity: scale, rotation, translation), the
arbitrary frame a structure-from-motion run would pick.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import pycolmap
from scipy.spatial.transform import Rotation

from ..cameras.view import View, make_view, project_points
from ..synthetic.scenes import look_at

if TYPE_CHECKING:
    from ..cameras.correspondences import Correspondences

WIDTH, HEIGHT = 1600, 1200


@dataclass
class CheckScene:
    """Ground truth and the inputs of a check.

    Attributes:
        points: control point id -> (3,) known coordinates, control frame (the survey file; may
            include a deliberately mistyped one, see ``mistyped``).
        true_points: id -> (3,) the true coordinates (control frame).
        marks: photo name -> {point id -> (2,) clicked pixel, COLMAP convention, click noise included}.
        true_views: the true cameras, control frame.
        reconstruction: the COLMAP model (colmap frame) with pose noise and the faults.
        colmap_from_control: the similarity that maps control-frame points to the COLMAP frame.
        faulty: photo name -> description of the fault put into its COLMAP camera.
        mistyped: ids of control points whose known coordinates were falsified.
    """

    points: dict[str, np.ndarray]
    true_points: dict[str, np.ndarray]
    marks: dict[str, dict[str, np.ndarray]]
    true_views: list[View]
    reconstruction: pycolmap.Reconstruction
    colmap_from_control: pycolmap.Sim3d
    faulty: dict[str, str] = field(default_factory=dict)
    mistyped: list[str] = field(default_factory=list)

    def correspondences(self):
        """The control points and marks as a ``Correspondences`` (what a control file loads to)."""
        from pathlib import Path

        from ..cameras.correspondences import Correspondences, PhotoObservations

        photos = [PhotoObservations(name=name, image_path=None, width=WIDTH, height=HEIGHT,
                                    observations={k: v.copy() for k, v in m.items()})
                  for name, m in self.marks.items() if m]
        return Correspondences(points={k: v.copy() for k, v in self.points.items()}, photos=photos,
                               source=Path("synthetic control points"))

    def without_photos(self, names) -> tuple[pycolmap.Reconstruction, Correspondences]:
        """A copy of the COLMAP model with the photos ``names`` deleted (deregistered) and the
        control points without their marks: the check's inputs as if they were never taken."""
        rec = pycolmap.Reconstruction(self.reconstruction)
        for image in list(rec.images.values()):
            if image.name in names:
                rec.deregister_frame(image.frame_id)
        control = self.correspondences()
        control.photos = [p for p in control.photos if p.name not in names]
        return rec, control

    def control_yaml(self, decimals: int = 3) -> str:
        """The control points and marks as a control file (the YAML format of ``frontex calibrate``)."""
        lines = ["# control points, control frame (metres): id -> [X, Y, Z]", "points:"]
        for pid, X in self.points.items():
            lines.append(f"  {pid}: [{', '.join(f'{c:.{decimals}f}' for c in X)}]")
        lines.append("# marks: pixel positions (COLMAP convention), photos named as in the COLMAP model")
        lines.append("photos:")
        for name, m in self.marks.items():
            if not m:
                continue
            lines += [f"  - image: {name}", f"    width: {WIDTH}", f"    height: {HEIGHT}", "    points:"]
            lines += [f"      {pid}: [{uv[0]:.2f}, {uv[1]:.2f}]" for pid, uv in m.items()]
        return "\n".join(lines) + "\n"


def building_control_points() -> dict[str, np.ndarray]:
    """Control points of a 10 m x 6 m x 4 m block with a pitched roof (ridge at 6 m): corners,
    façade marks and ridge ends, plus ground marks; a non-planar set, control frame, metres."""
    pts = []
    for z in (0.0, 4.0):
        pts += [(-5, -3, z), (5, -3, z), (5, 3, z), (-5, 3, z)]
    pts += [(-5, 0, 6.0), (5, 0, 6.0)]                          # ridge ends
    pts += [(-2, -3, 2.5), (2, -3, 1.2), (0, 3, 2.0), (3, 3, 3.1)]  # window corners on the long façades
    pts += [(-5, 1.5, 1.8), (5, -1.0, 2.7)]                     # gable façades
    pts += [(-8, -6, 0.0), (8, 6, 0.0), (8, -6, 0.0), (-8, 6, 0.0)]  # ground marks
    return {f"P{i + 1:02d}": np.asarray(p, dtype=np.float64) for i, p in enumerate(pts)}


def _small_rotation(rng: np.random.Generator, sigma_deg: float) -> np.ndarray:
    return Rotation.from_rotvec(np.deg2rad(sigma_deg) * rng.standard_normal(3)).as_matrix()


def random_similarity(rng: np.random.Generator) -> pycolmap.Sim3d:
    """A random similarity: scale in [0.05, 0.5] (SfM units are arbitrary), any rotation, a
    translation of a few units."""
    q = rng.standard_normal(4)
    q /= np.linalg.norm(q)
    scale = float(np.exp(rng.uniform(np.log(0.05), np.log(0.5))))
    return pycolmap.Sim3d(scale, pycolmap.Rotation3d(q), rng.uniform(-3, 3, 3))


def make_check_scene(
    seed: int = 0,
    n_photos: int = 10,
    model: str = "SIMPLE_RADIAL",
    click_noise_px: float = 0.5,
    rotation_noise_deg: float = 0.02,
    centre_noise_m: float = 0.01,
    wrong_focal: dict[int, float] | None = None,
    wrong_rotation: dict[int, float] | None = None,
    few_points: dict[int, int] | None = None,
    mistype: dict[str, np.ndarray] | None = None,
    control_points: dict[str, np.ndarray] | None = None,
    n_sparse_points: int = 40,
) -> CheckScene:
    """Build a synthetic scene for the check.

    Args:
        seed: seed of every random draw.
        n_photos: photos on a ring 18-26 m from the building, 1.5-9 m high, 1600x1200.
        model: "PINHOLE" or "SIMPLE_RADIAL" (k1 in [-0.06, -0.02]).
        click_noise_px: standard deviation of the clicked pixels (per axis).
        rotation_noise_deg, centre_noise_m: pose noise of the COLMAP cameras (per axis, standard
            deviation; centre noise in control-frame metres).
        wrong_focal: photo index -> factor applied to its COLMAP focal length (e.g. 1.1).
        wrong_rotation: photo index -> degrees of extra rotation of its COLMAP pose (random axis).
        few_points: photo index -> keep only this many marks in that photo.
        mistype: point id -> (3,) offset added to its known coordinates (a typing error).
        control_points: id -> (3,) coordinates; default ``building_control_points()``.
        n_sparse_points: SfM points written into the COLMAP model (with tracks).
    """
    rng = np.random.default_rng(seed)
    wrong_focal = wrong_focal or {}
    wrong_rotation = wrong_rotation or {}
    few_points = few_points or {}
    true_points = dict(control_points or building_control_points())
    ids = list(true_points)
    X = np.stack([true_points[i] for i in ids])
    target = np.array([0.0, 0.0, 2.5])

    true_views: list[View] = []
    for k in range(n_photos):
        azimuth = 2 * np.pi * k / n_photos + rng.uniform(-0.2, 0.2)
        radius = rng.uniform(18.0, 26.0)
        centre = np.array([radius * np.cos(azimuth), radius * np.sin(azimuth), rng.uniform(1.5, 9.0)])
        R = _small_rotation(rng, 2.0) @ look_at(centre, target + rng.uniform(-1, 1, 3))[0]
        t = -R @ centre
        f = rng.uniform(1300.0, 1800.0)
        cx, cy = WIDTH / 2 + rng.uniform(-15, 15), HEIGHT / 2 + rng.uniform(-15, 15)
        if model == "PINHOLE":
            params = [f, f * rng.uniform(0.998, 1.002), cx, cy]
        elif model == "SIMPLE_RADIAL":
            params = [f, cx, cy, rng.uniform(-0.06, -0.02)]
        else:
            raise ValueError(f"unsupported synthetic camera model {model!r}")
        true_views.append(make_view(f"IMG_{k + 1:03d}.jpg", model, WIDTH, HEIGHT, params, R, t,
                                    image_id=k + 1, camera_id=k + 1))

    # Clicks: every control point inside the photo (5 px margin), with click noise.
    marks: dict[str, dict[str, np.ndarray]] = {}
    for k, view in enumerate(true_views):
        uv, in_front = project_points(view, X)
        inside = in_front & np.all((uv > 5) & (uv < np.array([WIDTH, HEIGHT]) - 5), axis=1)
        sel = np.flatnonzero(inside)
        if k in few_points:
            sel = np.sort(rng.choice(sel, size=min(few_points[k], len(sel)), replace=False))
        noisy = uv[sel] + click_noise_px * rng.standard_normal((len(sel), 2))
        marks[view.name] = {ids[i]: noisy[j] for j, i in enumerate(sel)}

    return _with_colmap_model(rng, true_views, true_points, marks, rotation_noise_deg=rotation_noise_deg,
                              centre_noise_m=centre_noise_m, wrong_focal=wrong_focal,
                              wrong_rotation=wrong_rotation, wrong_principal_point={},
                              mistype=mistype, n_sparse_points=n_sparse_points)


def make_survey_check_scene(
    seed: int = 0,
    wrong_focal: dict[int, float] | None = None,
    wrong_rotation: dict[int, float] | None = None,
    wrong_principal_point: dict[int, float] | None = None,
    rotation_noise_deg: float = 0.02,
    centre_noise_m: float = 0.01,
    n_sparse_points: int = 40,
    **survey_args,
) -> CheckScene:
    """The check on the survey of issue 10 (``calibration.synthetic.survey_scene``: 10 photos of
    1600 x 1200 from 3 physical cameras, two of them with lens distortion (the COLMAP model has
    the true OPENCV cameras), 6-18 marks per photo, 0.5 px click noise), with faults as in
    :func:`make_check_scene`; ``wrong_principal_point``: photo index -> pixels the COLMAP
    principal point is moved (in a random direction)."""
    from ..calibration.synthetic import survey_scene

    survey = survey_scene(seed, **survey_args)
    rng = np.random.default_rng([seed, 1])
    return _with_colmap_model(rng, survey.true_views, survey.points, survey.marks,
                              rotation_noise_deg=rotation_noise_deg, centre_noise_m=centre_noise_m,
                              wrong_focal=wrong_focal or {}, wrong_rotation=wrong_rotation or {},
                              wrong_principal_point=wrong_principal_point or {}, mistype=None,
                              n_sparse_points=n_sparse_points, fault_rng=np.random.default_rng([seed, 2]))


def _with_colmap_model(rng, true_views, true_points, marks, *, rotation_noise_deg, centre_noise_m,
                       wrong_focal, wrong_rotation, wrong_principal_point, mistype,
                       n_sparse_points, fault_rng=None) -> CheckScene:
    """The COLMAP model of the true views in a random frame, with pose noise and the faults.

    ``fault_rng`` draws the faults' directions; with it the pose noise is the same whatever the
    faults (a faulty scene differs from the clean one by its faults only); None: ``rng``."""
    fault_rng = rng if fault_rng is None else fault_rng
    width, height = true_views[0].width, true_views[0].height

    colmap_from_control = random_similarity(rng)
    rec = pycolmap.Reconstruction()
    faulty: dict[str, str] = {}
    sparse = _sparse_points(rng, n_sparse_points)
    sparse_colmap = colmap_from_control * sparse
    tracks: dict[int, list[tuple[int, int]]] = {}
    images = []
    for k, view in enumerate(true_views):
        # The true pose in the COLMAP frame, then pose noise (and the faults) added there.
        pose = colmap_from_control.transform_camera_world(view.cam_from_world)
        R = np.asarray(pose.rotation.matrix())
        centre = -R.T @ np.asarray(pose.translation)
        R = _small_rotation(rng, rotation_noise_deg) @ R
        centre = centre + colmap_from_control.scale * centre_noise_m * rng.standard_normal(3)
        if k in wrong_rotation:
            axis = fault_rng.standard_normal(3)
            R = Rotation.from_rotvec(np.deg2rad(wrong_rotation[k]) * axis / np.linalg.norm(axis)).as_matrix() @ R
            faulty[view.name] = f"rotation off by {wrong_rotation[k]:g} deg"
        params = np.array(view.camera.params, dtype=np.float64)
        if k in wrong_focal:
            for idx in view.camera.focal_length_idxs():
                params[idx] *= wrong_focal[k]
            faulty[view.name] = f"focal length x{wrong_focal[k]:g}"
        if k in wrong_principal_point:
            angle = fault_rng.uniform(0.0, 2.0 * np.pi)
            idx = list(view.camera.principal_point_idxs())
            params[idx] += wrong_principal_point[k] * np.array([np.cos(angle), np.sin(angle)])
            faulty[view.name] = f"principal point off by {wrong_principal_point[k]:g} px"
        camera = pycolmap.Camera(model=view.camera.model.name, width=width, height=height, params=params, camera_id=k + 1)
        rec.add_camera_with_trivial_rig(camera)
        pose_noisy = pycolmap.Rigid3d(pycolmap.Rotation3d(R), -R @ centre)
        # 2D features: the sparse points this photo sees (true projections), for a realistic model.
        uv, in_front = project_points(view, sparse)
        seen = np.flatnonzero(in_front & np.all((uv > 0) & (uv < np.array([width, height])), axis=1))
        points2d = pycolmap.Point2DList([pycolmap.Point2D(uv[i]) for i in seen])
        image = pycolmap.Image(name=view.name, points2D=points2d, camera_id=k + 1, image_id=k + 1)
        images.append((image, pose_noisy))
        for j, i in enumerate(seen):
            tracks.setdefault(int(i), []).append((k + 1, j))
    for image, pose_noisy in images:
        rec.add_image_with_trivial_frame(image, pose_noisy)
    rgb = np.array([128, 128, 128], dtype=np.uint8)
    for i in sorted(tracks):
        if len(tracks[i]) < 2:
            continue
        pid = rec.add_point3D(sparse_colmap[i], pycolmap.Track(), rgb)
        for image_id, idx in tracks[i]:
            rec.add_observation(pid, pycolmap.TrackElement(image_id, idx))

    known = {i: p.copy() for i, p in true_points.items()}
    for pid, offset in (mistype or {}).items():
        known[pid] = known[pid] + np.asarray(offset, dtype=np.float64)
    return CheckScene(points=known, true_points=true_points, marks=marks, true_views=true_views,
                      reconstruction=rec, colmap_from_control=colmap_from_control, faulty=faulty,
                      mistyped=sorted(mistype or {}))


def _sparse_points(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 3) points on the block's walls and roof-ish top, control frame."""
    side = rng.integers(0, 4, n)
    s = rng.uniform(-1, 1, n)
    z = rng.uniform(0, 4, n)
    x = np.where(side < 2, 5 * s, np.where(side == 2, 5.0, -5.0))
    y = np.where(side == 0, -3.0, np.where(side == 1, 3.0, 3 * s))
    return np.stack([x, y, z], axis=1)
