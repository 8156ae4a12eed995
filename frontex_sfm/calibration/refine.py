"""Levenberg-Marquardt refinement of a camera from its linear (DLT) start.

Minimises the reprojection error (pixels) over the COLMAP model's intrinsics (zero skew by
construction: COLMAP models have none) and the pose, the "gold standard" of METHOD.md section 3.

Parameterisation: ``q`` (the model's intrinsics), ``delta`` (3, rotation vector applied on the left
of the start rotation, ``R = exp([delta]x) R0``) and ``t``. The world is first centred and scaled
(isotropically) so the problem is well conditioned and the result does not depend on the world's
origin or unit. Jacobians are analytic (see camera_models.py; the left Jacobian of SO(3) makes the
rotation block exact away from delta = 0 too).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from .camera_models import MODEL_PARAMS, model_matrix, project_normalised
from .decompose import LinearCamera

# Fewest control points with which a model's distortion is fitted at all (each point gives two
# equations; a model with k unknowns needs comfortably more than k/2 points to be determined and
# to leave residual degrees of freedom for an honest error figure).
MIN_POINTS_FOR_MODEL = {
    "SIMPLE_PINHOLE": 6,
    "PINHOLE": 6,
    "SIMPLE_RADIAL": 8,
    "RADIAL": 10,
    "OPENCV": 12,
    "FULL_OPENCV": 20,
}


def skew_matrix(v: np.ndarray) -> np.ndarray:
    """(..., 3, 3) cross-product matrices [v]x of (..., 3) vectors."""
    v = np.asarray(v, dtype=np.float64)
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1] = -v[..., 2]
    S[..., 0, 2] = v[..., 1]
    S[..., 1, 0] = v[..., 2]
    S[..., 1, 2] = -v[..., 0]
    S[..., 2, 0] = -v[..., 1]
    S[..., 2, 1] = v[..., 0]
    return S


def so3_exp(w: np.ndarray) -> np.ndarray:
    """(3, 3) rotation exp([w]x) of a rotation vector w (3,), radians (Rodrigues)."""
    angle = float(np.linalg.norm(w))
    K = skew_matrix(w)
    if angle < 1e-8:
        return np.eye(3) + K + 0.5 * K @ K
    return np.eye(3) + np.sin(angle) / angle * K + (1.0 - np.cos(angle)) / angle**2 * K @ K


def so3_left_jacobian(w: np.ndarray) -> np.ndarray:
    """(3, 3) left Jacobian J_l(w): exp([w + e]x) = exp([J_l(w) e]x) exp([w]x) to first order."""
    angle = float(np.linalg.norm(w))
    K = skew_matrix(w)
    if angle < 1e-6:
        return np.eye(3) + 0.5 * K + K @ K / 6.0
    return (np.eye(3) + (1.0 - np.cos(angle)) / angle**2 * K
            + (angle - np.sin(angle)) / angle**3 * K @ K)


@dataclass
class WorldNormalisation:
    """Isotropic similarity X_n = (X - centre) / scale used inside the refinement."""

    centre: np.ndarray
    scale: float

    @classmethod
    def of(cls, points3d: np.ndarray) -> "WorldNormalisation":
        centre = points3d.mean(axis=0)
        scale = float(np.sqrt(np.mean(np.sum((points3d - centre) ** 2, axis=1))))
        return cls(centre=centre, scale=scale if scale > 0 else 1.0)

    def apply(self, points3d: np.ndarray) -> np.ndarray:
        return (points3d - self.centre) / self.scale

    def pose_to_normalised(self, R: np.ndarray, t: np.ndarray) -> np.ndarray:
        """t_n of the same camera in the normalised world (camera frame scaled by 1/scale)."""
        return (t + R @ self.centre) / self.scale

    def pose_from_normalised(self, R: np.ndarray, t_n: np.ndarray) -> np.ndarray:
        """t in the user's world from t_n: X_cam = R X + t = scale (R X_n + t_n)."""
        return self.scale * t_n - R @ self.centre


@dataclass
class PrincipalPointPrior:
    """A Gaussian prior on the principal point: (cx, cy) ~ N(centre, sigma_px^2 I).

    It enters the least squares as two extra residuals ``(c - centre) / sigma_px``, weighed against
    reprojection residuals in pixels, i.e. as if the click noise were 1 px per coordinate (a
    principal point sigma_px away from the centre costs as much as one click 1 px off).
    """

    centre: np.ndarray
    sigma_px: float

    def residuals(self, cxcy: np.ndarray) -> np.ndarray:
        return (np.asarray(cxcy, dtype=np.float64) - self.centre) / self.sigma_px


def principal_point_columns(model: str) -> list[int]:
    """Indices of cx and cy in the model's parameter vector."""
    names = MODEL_PARAMS[model]
    return [names.index("cx"), names.index("cy")]


@dataclass
class Refinement:
    """Result of one refinement.

    Attributes:
        model: COLMAP model name; params: its parameter vector (pixels / dimensionless).
        R (3, 3), t (3,): cam_from_world in the user's world frame.
        residuals: (N, 2) reprojection residuals, projected minus observed, pixels.
        param_std: one-sigma standard deviation of each intrinsic, from the Gauss-Newton
            covariance scaled by the residual variance (None when not determined).
        nfev: function evaluations; status: scipy's termination status.
        jacobian: (2N [+ 2], k) Jacobian of the residuals (points' rows first, then the prior's)
            at the solution, in the normalised world (for the leave-one-out criterion).
        prior: the principal-point prior used, or None.
    """

    model: str
    params: np.ndarray
    R: np.ndarray
    t: np.ndarray
    residuals: np.ndarray
    depths: np.ndarray
    param_std: dict[str, float] | None = None
    nfev: int = 0
    status: int = 0
    extra: dict = field(default_factory=dict)
    jacobian: np.ndarray | None = None
    prior: PrincipalPointPrior | None = None

    @property
    def errors(self) -> np.ndarray:
        """(N,) reprojection error per point, pixels."""
        return np.linalg.norm(self.residuals, axis=1)


def initial_params(model: str, linear: LinearCamera) -> np.ndarray:
    """The model's parameters from the linear estimate (skew dropped, no distortion)."""
    values = {"fx": linear.A[0, 0], "fy": linear.A[1, 1], "cx": linear.A[0, 2], "cy": linear.A[1, 2]}
    values["f"] = 0.5 * (values["fx"] + values["fy"])
    return np.array([values.get(name, 0.0) for name in MODEL_PARAMS[model]], dtype=np.float64)


class _Problem:
    """Residuals and Jacobian of the reprojection error for one photo (normalised world)."""

    def __init__(self, model: str, Xn: np.ndarray, uv: np.ndarray, R0: np.ndarray,
                 prior: PrincipalPointPrior | None = None):
        self.M = model_matrix(model)
        self.nq = self.M.shape[1]
        self.Xn = Xn
        self.uv = uv
        self.R0 = R0
        self.R0X = Xn @ R0.T
        self.prior = prior
        self.pp_cols = principal_point_columns(model)

    def split(self, x: np.ndarray):
        return x[: self.nq], x[self.nq: self.nq + 3], x[self.nq + 3:]

    def cam_points(self, x: np.ndarray) -> np.ndarray:
        _, delta, t = self.split(x)
        return self.R0X @ so3_exp(delta).T + t

    def residuals(self, x: np.ndarray) -> np.ndarray:
        q, _, _ = self.split(x)
        Xc = self.cam_points(x)
        uv = project_normalised(self.M @ q, Xc[:, :2] / Xc[:, 2:3])
        r = (uv - self.uv).ravel()
        if self.prior is None:
            return r
        return np.concatenate([r, self.prior.residuals(q[self.pp_cols])])

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        q, delta, _ = self.split(x)
        Rd = so3_exp(delta)
        RX = self.R0X @ Rd.T                      # rotated points, (N, 3)
        Xc = RX + x[self.nq + 3:]
        z = Xc[:, 2]
        xy = Xc[:, :2] / z[:, None]
        _, d_xy, d_g = project_normalised(self.M @ q, xy, derivatives=True)
        n = len(Xc)
        # d(x, y)/d(Xc): [[1/z, 0, -x/z], [0, 1/z, -y/z]]
        d_proj = np.zeros((n, 2, 3))
        d_proj[:, 0, 0] = 1.0 / z
        d_proj[:, 1, 1] = 1.0 / z
        d_proj[:, :, 2] = -xy / z[:, None]
        d_uv_dXc = d_xy @ d_proj                  # (N, 2, 3)
        d_rot = -skew_matrix(RX) @ so3_left_jacobian(delta)   # d(Xc)/d(delta), (N, 3, 3)
        J = np.concatenate([d_g @ self.M, d_uv_dXc @ d_rot, d_uv_dXc], axis=2).reshape(2 * n, -1)
        if self.prior is None:
            return J
        Jp = np.zeros((2, J.shape[1]))
        Jp[0, self.pp_cols[0]] = Jp[1, self.pp_cols[1]] = 1.0 / self.prior.sigma_px
        return np.vstack([J, Jp])


def refine_camera(points3d: np.ndarray, points2d: np.ndarray, model: str, *,
                  start_params: np.ndarray, R0: np.ndarray, t0: np.ndarray,
                  loss: str = "linear", f_scale: float = 1.0,
                  prior: PrincipalPointPrior | None = None) -> Refinement:
    """Minimise the reprojection error of one camera over its intrinsics and pose.

    Args:
        points3d: (N, 3) world points; points2d: (N, 2) observed pixels (COLMAP convention).
        model: COLMAP camera model name (one of camera_models.MODEL_PARAMS).
        start_params: the model's starting parameters; R0 (3, 3), t0 (3,): starting pose,
            world -> camera.
        loss: "linear" (plain least squares, Levenberg-Marquardt) or a robust scipy loss
            ("cauchy", "soft_l1"; trust-region reflective, since MINPACK's LM has no loss).
        f_scale: residual size (pixels) where a robust loss starts to discount.
        prior: optional principal-point prior (two extra residuals, see PrincipalPointPrior).

    Returns:
        Refinement in the user's world frame.
    """
    points3d = np.asarray(points3d, dtype=np.float64)
    points2d = np.asarray(points2d, dtype=np.float64)
    norm = WorldNormalisation.of(points3d)
    problem = _Problem(model, norm.apply(points3d), points2d, R0, prior)
    x0 = np.concatenate([np.asarray(start_params, dtype=np.float64), np.zeros(3),
                         norm.pose_to_normalised(R0, np.asarray(t0, dtype=np.float64))])
    tol = dict(ftol=1e-14, xtol=1e-14, gtol=1e-14)
    if loss == "linear":
        sol = least_squares(problem.residuals, x0, jac=problem.jacobian, method="lm",
                            x_scale="jac", max_nfev=200 * len(x0), **tol)
    else:
        sol = least_squares(problem.residuals, x0, jac=problem.jacobian, method="trf",
                            loss=loss, f_scale=f_scale, x_scale="jac", max_nfev=200 * len(x0), **tol)
    q, delta, t_n = problem.split(sol.x)
    R = so3_exp(delta) @ R0
    n = len(points3d)
    residuals = sol.fun[: 2 * n].reshape(-1, 2)
    depths = problem.cam_points(sol.x)[:, 2] * norm.scale
    # The Jacobian at the solution (the robust loss's sol.jac is rescaled; recompute it plain).
    J = problem.jacobian(sol.x)
    return Refinement(model=model, params=q.copy(), R=R, t=norm.pose_from_normalised(R, t_n),
                      residuals=residuals, depths=depths,
                      param_std=_param_std(model, J, sol.fun, len(sol.x)),
                      nfev=int(sol.nfev), status=int(sol.status), jacobian=J, prior=prior)


def _param_std(model: str, J: np.ndarray, residuals: np.ndarray, k: int) -> dict[str, float] | None:
    """One-sigma std of the intrinsics: sqrt(diag(sigma^2 (J^T J)^-1)), sigma^2 = SSR / (m - k)
    with m the residuals (2N, plus 2 with a prior)."""
    dof = residuals.size - k
    if dof <= 0:
        return None
    sigma2 = float(np.sum(residuals**2)) / dof
    try:
        cov = np.linalg.pinv(J.T @ J) * sigma2
    except np.linalg.LinAlgError:  # pragma: no cover - pinv of a finite matrix converges
        return None
    names = MODEL_PARAMS[model]
    return {name: float(np.sqrt(max(cov[i, i], 0.0))) for i, name in enumerate(names)}


def expected_rms(sigma: float, num_points: int, num_params: int) -> float:
    """Expected RMS reprojection error (pixels, per point) after fitting k unknowns to n points.

    With i.i.d. Gaussian noise of std sigma on each pixel coordinate, E[SSR] = sigma^2 (2n - k).
    The per-coordinate RMS sqrt(SSR / 2n) is then about sigma sqrt(1 - k / (2n)); the per-point
    RMS reported by calibration (sqrt of the mean squared point error, sqrt(SSR / n)) is sqrt(2)
    times that.
    """
    return float(sigma * np.sqrt(2.0 * (1.0 - num_params / (2.0 * num_points))))


def num_parameters(model: str) -> int:
    """Unknowns of a refinement: the model's intrinsics plus 6 for the pose."""
    return len(MODEL_PARAMS[model]) + 6
