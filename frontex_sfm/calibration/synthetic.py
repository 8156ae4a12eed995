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
