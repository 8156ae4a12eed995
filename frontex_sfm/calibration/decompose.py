"""Split a projection matrix into intrinsics A, rotation R and translation t (METHOD.md section 3).

``P = A [R | t]`` with ``A = [[a_u, -a_u cot(theta), u0], [0, a_v / sin(theta), v0], [0, 0, 1]]``,
theta the angle between the image axes. The paper's formulas are used as written, with its slip
fixed: the angle between ``p1 x p3`` and ``p2 x p3`` is ``pi - theta``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import FrontexError


@dataclass
class LinearCamera:
    """The linear (DLT) estimate of one camera, in the pixel convention of the input pixels.

    Attributes:
        P: (3, 4) projection matrix, scaled so |p3| = 1 with the scene in front (t_z > 0 when
           sign-fixed by the origin, see :func:`decompose_projection`).
        A: (3, 3) upper-triangular intrinsics, pixels; A[0, 1] is the skew term -a_u cot(theta).
        R: (3, 3) proper rotation (world -> camera), the nearest rotation to the raw one.
        R_raw: (3, 3) rotation from the paper's formulas before projection (not orthonormal
               under noise).
        t: (3,) translation (world -> camera), world units: X_cam = R X + t.
        theta: angle between the image axes, radians (pi/2 for a zero-skew sensor).
        a_u, a_v: the paper's scale factors, pixels.
        u0, v0: principal point, pixels.
    """

    P: np.ndarray
    A: np.ndarray
    R: np.ndarray
    R_raw: np.ndarray
    t: np.ndarray
    theta: float
    a_u: float
    a_v: float
    u0: float
    v0: float

    @property
    def fx(self) -> float:
        """Focal length along u, pixels (= a_u)."""
        return self.a_u

    @property
    def fy(self) -> float:
        """Focal length along v, pixels (= a_v / sin(theta), the A[1, 1] entry)."""
        return self.a_v / np.sin(self.theta)

    @property
    def skew(self) -> float:
        """A[0, 1] = -a_u cot(theta), pixels (0 for a rectangular-pixel camera)."""
        return float(self.A[0, 1])

    @property
    def skew_deg(self) -> float:
        """Departure of the axis angle from 90 degrees, degrees (theta - 90)."""
        return float(np.degrees(self.theta) - 90.0)

    @property
    def center(self) -> np.ndarray:
        """(3,) camera centre in world coordinates, -R^T t."""
        return -self.R.T @ self.t

    def projection_from_parts(self) -> np.ndarray:
        """(3, 4) ``A [R_raw | t]``: equals P up to rounding (a check of the decomposition)."""
        return self.A @ np.hstack([self.R_raw, self.t[:, None]])


def nearest_rotation(M: np.ndarray) -> np.ndarray:
    """The proper rotation (det +1) closest to M in the Frobenius norm (SVD projection)."""
    U, _, Vt = np.linalg.svd(M)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def fix_scale_and_sign(P: np.ndarray, points3d: np.ndarray | None = None) -> np.ndarray:
    """Scale P so that |p3| = 1 and choose its sign so that the scene is in front of the camera.

    The paper's rule (used when ``points3d`` is None) makes p34 = t_z positive, i.e. puts the
    world ORIGIN in front of the camera. That is only right when the origin is in front; with
    ``points3d`` given, the sign is chosen so that most of the points have positive depth
    ``p3 . X + p34`` instead, which is the same rule applied to the points themselves.
    """
    P = np.asarray(P, dtype=np.float64)
    P = P / np.linalg.norm(P[2, :3])
    if points3d is None:
        positive = P[2, 3] >= 0
    else:
        depth = np.asarray(points3d, dtype=np.float64) @ P[2, :3] + P[2, 3]
        positive = np.count_nonzero(depth > 0) >= np.count_nonzero(depth < 0)
    return P if positive else -P


def decompose_projection(P: np.ndarray, points3d: np.ndarray | None = None) -> LinearCamera:
    """Split a (3, 4) projection matrix into A, R, t and the axis angle theta.

    Args:
        P: (3, 4) projection matrix, any scale and sign.
        points3d: optional (N, 3) world points the camera sees; they fix the sign (see
            :func:`fix_scale_and_sign`).

    Raises:
        FrontexError: when the sign that puts the scene in front gives a mirror image (det < 0 of
            the left 3x3 block): the world frame is left-handed relative to the photo (an axis of
            the 3D coordinates flipped, or u and v swapped).
    """
    P = fix_scale_and_sign(P, points3d)
    p1, p2, p3 = P[0, :3], P[1, :3], P[2, :3]
    if np.linalg.det(P[:, :3]) <= 0:
        raise FrontexError(
            "the calibrated camera would be a mirror image: with the points in front of the "
            "camera, the 3D coordinates are left-handed relative to the photo. Check that no axis "
            "of the 3D coordinates is flipped and that u (to the right) and v (down) are not swapped.")
    c1 = np.cross(p1, p3)
    c2 = np.cross(p2, p3)
    n1 = np.linalg.norm(c1)
    n2 = np.linalg.norm(c2)
    # The angle between p1 x p3 and p2 x p3 is pi - theta (METHOD.md 3), hence the minus sign.
    cos_theta = float(np.clip(-(c1 @ c2) / (n1 * n2), -1.0, 1.0))
    theta = float(np.arccos(cos_theta))
    sin_theta = np.sin(theta)
    u0 = float(p1 @ p3)
    v0 = float(p2 @ p3)
    a_u = float(n1 * sin_theta)
    a_v = float(n2 * sin_theta)
    # The same formulas give the rotation rows from the first three columns and t from the fourth.
    q1, q2, q3 = P[0], P[1], P[2]
    row2 = (sin_theta / a_v) * (q2 - v0 * q3)
    row1 = (q1 + (q2 - v0 * q3) * (a_u / a_v) * cos_theta - u0 * q3) / a_u
    Rt = np.vstack([row1, row2, q3])
    R_raw = Rt[:, :3]
    t = Rt[:, 3].copy()
    A = np.array([
        [a_u, -a_u * cos_theta / sin_theta, u0],
        [0.0, a_v / sin_theta, v0],
        [0.0, 0.0, 1.0],
    ])
    return LinearCamera(P=P, A=A, R=nearest_rotation(R_raw), R_raw=R_raw, t=t, theta=theta,
                        a_u=a_u, a_v=a_v, u0=u0, v0=v0)
