"""Synthetic cameras and control points with known ground truth (tests and benchmarks)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation


@dataclass
class SyntheticCamera:
    """A ground-truth camera: K (3, 3) (possibly skewed), cam_from_world R (3, 3), t (3,), size."""

    K: np.ndarray
    R: np.ndarray
    t: np.ndarray
    width: int
    height: int

    @property
    def P(self) -> np.ndarray:
        """(3, 4) projection matrix scaled so |p3| = 1 (K[2] = [0, 0, 1] and R orthonormal)."""
        return self.K @ np.hstack([self.R, self.t[:, None]])

    @property
    def center(self) -> np.ndarray:
        return -self.R.T @ self.t

    def project(self, X: np.ndarray) -> np.ndarray:
        """(N, 2) pixels of (N, 3) world points (pinhole, with skew if K has it)."""
        h = np.hstack([X, np.ones((len(X), 1))]) @ self.P.T
        return h[:, :2] / h[:, 2:3]


def random_camera(rng: np.random.Generator, width: int = 4000, height: int = 3000,
                  theta_deg: float = 90.0, distance: float = 10.0) -> SyntheticCamera:
    """A random camera: focal 0.6-1.6 x width, aspect within 2%, principal point within 5% of the
    centre, axis angle theta (90 = no skew), random orientation, world origin ~distance ahead."""
    fx = rng.uniform(0.6, 1.6) * width
    fy = fx * rng.uniform(0.98, 1.02)
    theta = np.radians(theta_deg)
    cx = width * (0.5 + rng.uniform(-0.05, 0.05))
    cy = height * (0.5 + rng.uniform(-0.05, 0.05))
    # A's form in METHOD.md: a_u = fx, A[0,1] = -a_u cot(theta), A[1,1] = a_v / sin(theta) = fy
    K = np.array([[fx, -fx / np.tan(theta), cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    R = Rotation.random(random_state=int(rng.integers(2**31))).as_matrix()
    t = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), distance])
    return SyntheticCamera(K=K, R=R, t=t, width=width, height=height)


def random_points(rng: np.random.Generator, camera: SyntheticCamera, n: int,
                  depth: tuple[float, float] = (7.0, 13.0), margin: float = 0.05) -> np.ndarray:
    """(n, 3) world points seen by the camera: pixels uniform over the photo (less a margin),
    depths uniform in ``depth`` (so the set is a thick frustum slab, never planar)."""
    w, h = camera.width, camera.height
    uv = np.column_stack([rng.uniform(margin * w, (1 - margin) * w, n),
                          rng.uniform(margin * h, (1 - margin) * h, n)])
    z = rng.uniform(*depth, n)
    rays = np.linalg.solve(camera.K, np.vstack([uv.T, np.ones(n)])).T
    Xc = rays * z[:, None]
    return (Xc - camera.t) @ camera.R


# ------------------------------------------------------------------------------------------------
# A survey of a building: several photos, a few physical cameras (shared intrinsics), lens
# distortion, 6-18 clicked control points per photo. The scene of issue 10, used by the tests of
# the camera-model choice, the shared-camera refinement and the control-point check.

SURVEY_WIDTH, SURVEY_HEIGHT = 1600, 1200

#: The building: a 10 m x 6 m block, walls 4 m, a pitched roof with its ridge (along X) at 6 m.
#: Planar faces as (outward normal, a point on the face); the block is convex, so a point on a
#: face is seen by a camera in front of that face (ground marks by every camera above ground).
_FACES = {
    "south": (np.array([0.0, -1.0, 0.0]), np.array([0.0, -3.0, 0.0])),
    "north": (np.array([0.0, 1.0, 0.0]), np.array([0.0, 3.0, 0.0])),
    "west": (np.array([-1.0, 0.0, 0.0]), np.array([-5.0, 0.0, 0.0])),
    "east": (np.array([1.0, 0.0, 0.0]), np.array([5.0, 0.0, 0.0])),
    "roof_south": (np.array([0.0, -2.0, 3.0]) / np.sqrt(13.0), np.array([0.0, -3.0, 4.0])),
    "roof_north": (np.array([0.0, 2.0, 3.0]) / np.sqrt(13.0), np.array([0.0, 3.0, 4.0])),
    "ground": (np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 0.0])),
}


@dataclass
class SurveyCamera:
    """A physical camera + lens: COLMAP OPENCV parameters (fx, fy, cx, cy, k1, k2, p1, p2)."""

    name: str
    params: np.ndarray

    @property
    def distorted(self) -> bool:
        return bool(np.any(self.params[4:] != 0))


@dataclass
class SurveyScene:
    """Ground truth of a survey and its clicks.

    Attributes:
        points: control point id -> (3,) world coordinates (metres, Z up).
        marks: photo name -> {point id -> (2,) clicked pixel (COLMAP convention, click noise)}.
        true_views: the true cameras (OPENCV model, world frame), one per photo, in photo order.
        camera_of: photo name -> name of the physical camera that took it.
        cameras: the physical cameras by name.
    """

    points: dict[str, np.ndarray]
    marks: dict[str, dict[str, np.ndarray]]
    true_views: list
    camera_of: dict[str, str]
    cameras: dict[str, SurveyCamera]

    def correspondences(self, *, with_cameras: bool = False, folder=None):
        """The clicks as a ``Correspondences`` (sizes given, no image files); with_cameras: each
        photo's ``camera`` is the physical camera's name (the shared-camera grouping)."""
        from pathlib import Path

        from ..cameras.correspondences import Correspondences, PhotoObservations

        folder = Path(folder) if folder is not None else Path(".")
        photos = [PhotoObservations(name=name, image_path=folder / name, width=SURVEY_WIDTH,
                                    height=SURVEY_HEIGHT, observations={k: v.copy() for k, v in m.items()},
                                    camera=self.camera_of[name] if with_cameras else None)
                  for name, m in self.marks.items()]
        return Correspondences(points={k: v.copy() for k, v in self.points.items()}, photos=photos,
                               source=folder / "synthetic survey")


def survey_control_points(rng: np.random.Generator) -> dict[str, tuple[np.ndarray, tuple[str, ...]]]:
    """Control points of the building: id -> ((3,) position, the faces it lies on). Corners and
    ridge ends, plus marks drawn on each face (windows, roof lights, ground marks)."""
    pts: list[tuple[np.ndarray, tuple[str, ...]]] = []
    for z in (0.0, 4.0):
        for x, y in ((-5, -3), (5, -3), (5, 3), (-5, 3)):
            faces = ("south" if y < 0 else "north", "west" if x < 0 else "east")
            if z == 4.0:
                faces += ("roof_south" if y < 0 else "roof_north",)
            pts.append((np.array([x, y, z], dtype=np.float64), faces))
    pts.append((np.array([-5.0, 0.0, 6.0]), ("west", "roof_south", "roof_north")))
    pts.append((np.array([5.0, 0.0, 6.0]), ("east", "roof_south", "roof_north")))
    def add(face, n, gen):
        for _ in range(n):
            pts.append((gen(), (face,)))
    add("south", 6, lambda: np.array([rng.uniform(-4.5, 4.5), -3.0, rng.uniform(0.5, 3.7)]))
    add("north", 6, lambda: np.array([rng.uniform(-4.5, 4.5), 3.0, rng.uniform(0.5, 3.7)]))
    for face, x in (("west", -5.0), ("east", 5.0)):
        def gable(x=x):
            y = rng.uniform(-2.7, 2.7)
            return np.array([x, y, rng.uniform(0.5, 4.0 + 2.0 * (1 - abs(y) / 3.0) - 0.3)])
        add(face, 4, gable)
    for face, sign in (("roof_south", -1.0), ("roof_north", 1.0)):
        def roof(sign=sign):
            s = rng.uniform(0.15, 0.85)   # 0 at the eave, 1 at the ridge
            return np.array([rng.uniform(-4.5, 4.5), sign * 3.0 * (1 - s), 4.0 + 2.0 * s])
        add(face, 3, roof)
    def ground():
        while True:
            p = np.array([rng.uniform(-9.0, 9.0), rng.uniform(-7.0, 7.0), 0.0])
            if abs(p[0]) > 6.0 or abs(p[1]) > 4.0:
                return p
    add("ground", 8, ground)
    return {f"P{i + 1:02d}": (p, faces) for i, (p, faces) in enumerate(pts)}


def survey_cameras(rng: np.random.Generator, n_cameras: int = 3) -> list[SurveyCamera]:
    """Physical cameras: the first with OPENCV-like barrel distortion (k1, k2, a little p1, p2),
    the second with mild radial distortion (k1 only), the third a pinhole; further ones cycle.
    Focal length 1100-1500 px on 1600 x 1200, principal point within 20 px of the centre."""
    cams = []
    for k in range(n_cameras):
        f = rng.uniform(1100.0, 1500.0)
        cx = SURVEY_WIDTH / 2 + rng.uniform(-20.0, 20.0)
        cy = SURVEY_HEIGHT / 2 + rng.uniform(-20.0, 20.0)
        kind = k % 3
        if kind == 0:
            dist = [rng.uniform(-0.12, -0.07), rng.uniform(0.01, 0.04), *rng.uniform(-8e-4, 8e-4, 2)]
        elif kind == 1:
            dist = [rng.uniform(-0.06, -0.03), 0.0, 0.0, 0.0]
        else:
            dist = [0.0, 0.0, 0.0, 0.0]
        cams.append(SurveyCamera(name=f"cam_{chr(ord('a') + k)}",
                                 params=np.array([f, f * rng.uniform(0.999, 1.001), cx, cy, *dist])))
    return cams


def survey_scene(seed: int = 0, n_photos: int = 10, n_cameras: int = 3,
                 points_per_photo: tuple[int, int] = (6, 18), click_noise_px: float = 0.5,
                 min_thickness: float = 0.05) -> SurveyScene:
    """Photos of the building from a ring 16-24 m away (1.5-9 m high), taken with
    ``n_cameras`` physical cameras in turn (photo k with camera k mod n_cameras); each photo's
    clicks are a random subset of the control points it sees (5 px inside the frame), of a size
    drawn uniformly from ``points_per_photo``, redrawn until they are not nearly coplanar
    (thickness ``min_thickness``, see ``dlt.planarity``), with Gaussian click noise.

    Deterministic for a seed. Photo names ``IMG_001.jpg`` ...
    """
    from ..cameras.view import make_view, project_points
    from ..synthetic.scenes import look_at
    from .dlt import planarity

    rng = np.random.default_rng(seed)
    control = survey_control_points(rng)
    ids = list(control)
    X = np.stack([control[i][0] for i in ids])
    cameras = survey_cameras(rng, n_cameras)
    target = np.array([0.0, 0.0, 2.5])
    views, marks, camera_of = [], {}, {}
    lo, hi = points_per_photo
    for k in range(n_photos):
        cam = cameras[k % n_cameras]
        azimuth = 2 * np.pi * k / n_photos + rng.uniform(-0.2, 0.2)
        radius = rng.uniform(16.0, 24.0)
        centre = np.array([radius * np.cos(azimuth), radius * np.sin(azimuth), rng.uniform(1.5, 9.0)])
        R, t = look_at(centre, target + rng.uniform(-1.0, 1.0, 3))
        tilt = Rotation.from_rotvec(np.deg2rad(2.0) * rng.standard_normal(3)).as_matrix()
        R = tilt @ R
        name = f"IMG_{k + 1:03d}.jpg"
        view = make_view(name, "OPENCV", SURVEY_WIDTH, SURVEY_HEIGHT, cam.params, R, -R @ centre,
                         image_id=k + 1, camera_id=k + 1)
        seen_face = {f: bool(n @ (centre - p0) > 0) for f, (n, p0) in _FACES.items()}
        visible = np.array([any(seen_face[f] for f in control[i][1]) for i in ids])
        uv, in_front = project_points(view, X)
        inside = visible & in_front & np.all((uv > 5) & (uv < np.array([SURVEY_WIDTH, SURVEY_HEIGHT]) - 5), axis=1)
        candidates = np.flatnonzero(inside)
        n = int(rng.integers(lo, hi + 1))
        n = min(n, len(candidates))
        for _ in range(100):
            sel = np.sort(rng.choice(candidates, size=n, replace=False))
            if planarity(X[sel]) >= min_thickness:
                break
        noisy = uv[sel] + click_noise_px * rng.standard_normal((len(sel), 2))
        marks[name] = {ids[i]: noisy[j] for j, i in enumerate(sel)}
        views.append(view)
        camera_of[name] = cam.name
    return SurveyScene(points={i: control[i][0].copy() for i in ids}, marks=marks, true_views=views,
                       camera_of=camera_of, cameras={c.name: c for c in cameras})
