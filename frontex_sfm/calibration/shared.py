"""Joint refinement of photos that share one camera (one set of intrinsics, a pose per photo).

One sparse least-squares problem over the shared intrinsics ``q`` and, per photo j, a rotation
vector ``delta_j`` (applied on the left of the photo's start rotation) and a translation ``t_j``
(the parameterisation of refine.py). The residuals are every photo's reprojection errors
(pixels), plus the principal-point prior's two rows when it applies. Each photo's rows depend
only on q and its own pose, so the Jacobian is block-sparse; it is assembled analytically from
refine.py's per-photo blocks as a scipy sparse matrix and solved with scipy's trust-region
reflective method (LSMR steps), which never forms the dense normal matrix.

The world is centred and scaled once for all photos (one world, as in refine.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.sparse import coo_matrix

from .camera_models import MODEL_PARAMS
from .refine import PrincipalPointPrior, WorldNormalisation, _param_std, _Problem, so3_exp


@dataclass
class SharedRefinement:
    """Result of a joint refinement.

    Attributes:
        model: COLMAP model name; params: the shared parameter vector.
        poses: per photo (R (3, 3), t (3,)), cam_from_world in the user's world.
        residuals: per photo (N_j, 2) projected minus observed, pixels.
        depths: per photo (N_j,) camera-frame depths (user's units).
        jacobian: (2 sum N_j [+ 2], k) sparse Jacobian at the solution, points' rows in photo order,
            then the prior's.
        param_std: one-sigma std of each shared intrinsic (model's names), or None.
        sigma_px: click noise per coordinate, sqrt(SSR / (m - k)), or None.
        nfev, status: scipy's figures.
    """

    model: str
    params: np.ndarray
    poses: list[tuple[np.ndarray, np.ndarray]]
    residuals: list[np.ndarray]
    depths: list[np.ndarray]
    jacobian: object
    param_std: dict[str, float] | None
    sigma_px: float | None
    nfev: int
    status: int
    prior: PrincipalPointPrior | None = None

    @property
    def all_residuals(self) -> np.ndarray:
        """(sum N_j, 2) residuals of every photo's points, photo order."""
        return np.vstack(self.residuals) if self.residuals else np.zeros((0, 2))


class _SharedProblem:
    def __init__(self, model: str, photos_n: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
                 prior: PrincipalPointPrior | None):
        self.parts = [_Problem(model, Xn, uv, R0) for Xn, uv, R0 in photos_n]
        self.nq = self.parts[0].nq
        self.prior = prior
        self.pp_cols = self.parts[0].pp_cols
        self.rows = np.cumsum([0] + [2 * len(p.Xn) for p in self.parts])
        self.n_params = self.nq + 6 * len(self.parts)

    def local(self, x: np.ndarray, j: int) -> np.ndarray:
        """The j-th photo's parameter vector in refine.py's layout [q, delta, t]."""
        start = self.nq + 6 * j
        return np.concatenate([x[: self.nq], x[start: start + 6]])

    def residuals(self, x: np.ndarray) -> np.ndarray:
        r = [p.residuals(self.local(x, j)) for j, p in enumerate(self.parts)]
        if self.prior is not None:
            r.append(self.prior.residuals(x[: self.nq][self.pp_cols]))
        return np.concatenate(r)

    def jacobian(self, x: np.ndarray):
        rows, cols, vals = [], [], []
        for j, p in enumerate(self.parts):
            J = p.jacobian(self.local(x, j))              # (2 N_j, nq + 6)
            r = self.rows[j] + np.arange(J.shape[0])
            c = np.concatenate([np.arange(self.nq), self.nq + 6 * j + np.arange(6)])
            rows.append(np.repeat(r, len(c)))
            cols.append(np.tile(c, len(r)))
            vals.append(J.ravel())
        m = int(self.rows[-1])
        if self.prior is not None:
            rows.append(np.array([m, m + 1]))
            cols.append(np.array(self.pp_cols))
            vals.append(np.full(2, 1.0 / self.prior.sigma_px))
            m += 2
        return coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(m, self.n_params)).tocsr()


def refine_shared(photos: list[tuple[np.ndarray, np.ndarray]], model: str, *,
                  start_params: np.ndarray, start_poses: list[tuple[np.ndarray, np.ndarray]],
                  prior: PrincipalPointPrior | None = None) -> SharedRefinement:
    """Refine one camera's intrinsics jointly with the poses of the photos it took.

    Args:
        photos: per photo ((N_j, 3) world points, (N_j, 2) observed pixels, COLMAP convention).
        model: COLMAP model name (camera_models.MODEL_PARAMS).
        start_params: (k,) starting intrinsics of the model.
        start_poses: per photo (R0 (3, 3), t0 (3,)) cam_from_world starting poses.
        prior: optional principal-point prior on the shared camera.
    """
    norm = WorldNormalisation.of(np.vstack([np.asarray(X, dtype=np.float64) for X, _ in photos]))
    parts = [(norm.apply(np.asarray(X, dtype=np.float64)), np.asarray(uv, dtype=np.float64),
              np.asarray(R0, dtype=np.float64)) for (X, uv), (R0, _) in zip(photos, start_poses)]
    problem = _SharedProblem(model, parts, prior)
    x0 = np.concatenate([np.asarray(start_params, dtype=np.float64)]
                        + [np.concatenate([np.zeros(3), norm.pose_to_normalised(R0, np.asarray(t0, dtype=np.float64))])
                           for R0, t0 in start_poses])
    # LSMR's own tolerances must be as tight as the outer ones, or its inexact steps stall the
    # trust region short of the minimum (measured: 100 x len(x0) evaluations, status 0).
    sol = least_squares(problem.residuals, x0, jac=problem.jacobian, method="trf", x_scale="jac",
                        tr_solver="lsmr", tr_options={"atol": 1e-14, "btol": 1e-14},
                        ftol=1e-14, xtol=1e-14, gtol=1e-14, max_nfev=100 * len(x0))
    x = sol.x
    q = x[: problem.nq].copy()
    poses, residuals, depths = [], [], []
    for j, p in enumerate(problem.parts):
        local = problem.local(x, j)
        _, delta, t_n = p.split(local)
        R = so3_exp(delta) @ p.R0
        poses.append((R, norm.pose_from_normalised(R, t_n)))
        rows = sol.fun[problem.rows[j]: problem.rows[j + 1]]
        residuals.append(rows.reshape(-1, 2))
        depths.append(p.cam_points(local)[:, 2] * norm.scale)
    J = problem.jacobian(x)
    dof = sol.fun.size - len(x)
    sigma = float(np.sqrt(np.sum(sol.fun**2) / dof)) if dof > 0 else None
    # The intrinsics' covariance from the whole (dense) normal matrix: the poses' uncertainty
    # widens the intrinsics'.
    std = _param_std(model, J.toarray(), sol.fun, len(x))
    return SharedRefinement(model=model, params=q, poses=poses, residuals=residuals, depths=depths,
                            jacobian=J, param_std=std, sigma_px=sigma, nfev=int(sol.nfev),
                            status=int(sol.status), prior=prior)


def num_shared_parameters(model: str, n_photos: int) -> int:
    """Unknowns of a joint refinement: the model's intrinsics plus 6 per photo."""
    return len(MODEL_PARAMS[model]) + 6 * n_photos
