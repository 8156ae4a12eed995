"""The one camera type used everywhere: a photo's intrinsics and pose.

Conventions (written down once, here):

* Intrinsics are a COLMAP camera (``pycolmap.Camera``), any model (SIMPLE_PINHOLE, PINHOLE,
  SIMPLE_RADIAL, RADIAL, OPENCV, FULL_OPENCV, ...), lens distortion included.
* The pose is COLMAP's ``cam_from_world`` (``pycolmap.Rigid3d``): a world point X maps to the
  camera frame as ``X_cam = R X + t``; the camera looks down +Z, +X right, +Y down.
* Pixel coordinates follow COLMAP: the centre of the top-left pixel is (0.5, 0.5), so pixel
  (col, row) covers [col, col+1) x [row, row+1) and an image of width W spans u in [0, W].
  OpenCV's ``remap`` puts pixel centres at integers: ``u_cv = u_colmap - 0.5``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pycolmap


@dataclass
class View:
    """One photo: name (as in the COLMAP model), intrinsics, pose and where the photo is.

    Attributes:
        name: image name as stored in the COLMAP model (may contain sub-folders).
        camera: COLMAP camera (intrinsics and distortion), pixel units.
        cam_from_world: rigid transform world -> camera frame.
        image_path: the photo on disk, or None when only its size is known.
        image_id: id in the COLMAP model (1-based, stable ordering key).
    """

    name: str
    camera: pycolmap.Camera
    cam_from_world: pycolmap.Rigid3d
    image_path: Path | None = None
    image_id: int = 0
    extra: dict = field(default_factory=dict)

    @property
    def R(self) -> np.ndarray:
        """(3, 3) rotation of cam_from_world."""
        return np.asarray(self.cam_from_world.rotation.matrix(), dtype=np.float64)

    @property
    def t(self) -> np.ndarray:
        """(3,) translation of cam_from_world."""
        return np.asarray(self.cam_from_world.translation, dtype=np.float64)

    @property
    def center(self) -> np.ndarray:
        """(3,) camera centre in world coordinates, ``-R^T t``."""
        return -self.R.T @ self.t

    @property
    def K(self) -> np.ndarray:
        """(3, 3) pinhole calibration matrix (distortion ignored), COLMAP pixel convention."""
        return np.asarray(self.camera.calibration_matrix(), dtype=np.float64)

    @property
    def width(self) -> int:
        return int(self.camera.width)

    @property
    def height(self) -> int:
        return int(self.camera.height)

    @property
    def is_pinhole(self) -> bool:
        """True when the camera model has no distortion (projection is exactly K [R|t])."""
        return self.camera.model.name in ("SIMPLE_PINHOLE", "PINHOLE")

    def projection_matrix(self) -> np.ndarray:
        """(3, 4) matrix ``K [R | t]`` (exact only for undistorted models)."""
        return self.K @ np.hstack([self.R, self.t[:, None]])


def world_to_cam(view: View, points: np.ndarray) -> np.ndarray:
    """Map (N, 3) world points to (N, 3) camera-frame points, ``R X + t``."""
    cam = np.asarray(points, dtype=np.float64).reshape(-1, 3) @ view.R.T
    # t added column by column: an (N, 3) + (3,) broadcast runs a numpy loop of length 3 per
    # point, about 3x the product's cost (the same values).
    t = view.t
    for k in range(3):
        cam[:, k] += t[k]
    return cam


def cam_to_img(camera: pycolmap.Camera, cam_points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project (N, 3) camera-frame points with the full camera model.

    Returns:
        uv: (N, 2) pixel coordinates (COLMAP convention; NaN where the model cannot project).
        in_front: (N,) bool, True where the point is in front of the camera (z > 0).
    """
    cam_points = np.ascontiguousarray(cam_points, dtype=np.float64).reshape(-1, 3)
    in_front = cam_points[:, 2] > 1e-12
    if len(cam_points) == 0:
        return np.zeros((0, 2)), in_front
    if camera.model.name in ("SIMPLE_PINHOLE", "PINHOLE"):
        K = np.asarray(camera.calibration_matrix())
        z = np.where(in_front, cam_points[:, 2], np.nan)
        # Element-wise, not a BLAS product: the same values (no skew), without BLAS threads.
        uv = np.empty((len(cam_points), 2))
        np.multiply(cam_points[:, 0] / z, K[0, 0], out=uv[:, 0])
        uv[:, 0] += K[0, 2]
        np.multiply(cam_points[:, 1] / z, K[1, 1], out=uv[:, 1])
        uv[:, 1] += K[1, 2]
        return uv, in_front
    # Points behind the camera are projected too (check_cheirality=False) and flagged by in_front;
    # pycolmap returns NaN for them anyway in some models.
    safe = cam_points.copy()
    safe[~in_front, 2] = 1.0
    uv = np.asarray(camera.img_from_cam(safe, check_cheirality=False), dtype=np.float64).reshape(-1, 2)
    uv[~in_front] = np.nan
    return uv, in_front


def project_points(view: View, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project (N, 3) world points into the photo with the full COLMAP camera model.

    Returns:
        uv: (N, 2) pixel coordinates, COLMAP convention (top-left pixel centre at (0.5, 0.5));
            NaN for points behind the camera.
        in_front: (N,) bool, True where the point is in front of the camera (z_cam > 0).
    """
    return cam_to_img(view.camera, world_to_cam(view, points))


def make_view(
    name: str,
    model: str,
    width: int,
    height: int,
    params,
    R: np.ndarray,
    t: np.ndarray,
    image_path: Path | None = None,
    image_id: int = 0,
    camera_id: int = 1,
) -> View:
    """Build a View from plain arrays (COLMAP model name and parameter list, R (3,3), t (3,))."""
    camera = pycolmap.Camera(
        model=model, width=int(width), height=int(height),
        params=np.asarray(params, dtype=np.float64), camera_id=int(camera_id),
    )
    pose = pycolmap.Rigid3d(pycolmap.Rotation3d(np.asarray(R, dtype=np.float64)),
                            np.asarray(t, dtype=np.float64).reshape(3))
    return View(name=name, camera=camera, cam_from_world=pose, image_path=image_path, image_id=image_id)
