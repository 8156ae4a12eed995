"""Normalised direct linear transform: a 3x4 projection matrix from N >= 6 2D-3D pairs.

METHOD.md section 2. Image points are normalised by ``e = B m`` and world points by ``E = C M``
(subtract the centroid, divide each axis by its standard deviation); the normalised problem
``L p' = 0`` is solved by SVD and the result is brought back with ``P = B^-1 P' C`` (the paper's
appendix has the inverse on the wrong side).
"""

from __future__ import annotations

import numpy as np

from ..errors import FrontexError

MIN_POINTS = 6

# Relative thickness below which a 3D point set counts as (nearly) planar: the RMS distance of the
# points from their best-fit plane, divided by their RMS spread inside that plane. Below about 1%
# the DLT's answer is governed by click noise, not by the geometry, so it is refused.
PLANARITY_TOLERANCE = 1e-2

# Relative size of the 11th singular value of the normalised design matrix below which the linear
# system has more than one solution (a degenerate configuration other than a plane, e.g. points on
# a line or on a twisted cubic through the camera centre).
RANK_TOLERANCE = 1e-10


def normalisation_matrix(points: np.ndarray) -> np.ndarray:
    """Homogeneous (D+1, D+1) matrix mapping (N, D) points to zero mean and unit std per axis.

    An axis with zero spread (all points share that coordinate) keeps scale 1 so the matrix stays
    invertible; the degeneracy is reported by the callers, not hidden here.
    """
    points = np.asarray(points, dtype=np.float64)
    dim = points.shape[1]
    mean = points.mean(axis=0)
    std = points.std(axis=0)
    scale = np.where(std > 0, 1.0 / np.where(std > 0, std, 1.0), 1.0)
    T = np.eye(dim + 1)
    T[:dim, :dim] = np.diag(scale)
    T[:dim, dim] = -scale * mean
    return T


def planarity(points3d: np.ndarray) -> float:
    """Relative thickness of a 3D point set: RMS out-of-plane / RMS in-plane spread (0 = planar).

    Measured on the centred points with one isotropic scale (an anisotropic scaling would stretch
    a thin slab until it no longer looks thin).
    """
    centred = np.asarray(points3d, dtype=np.float64) - np.mean(points3d, axis=0)
    s = np.linalg.svd(centred, compute_uv=False)
    if s[0] == 0:
        return 0.0
    return float(s[2] / np.hypot(s[0], s[1]) * np.sqrt(2.0))


def check_dlt_input(points3d: np.ndarray, points2d: np.ndarray,
                    planarity_tolerance: float = PLANARITY_TOLERANCE) -> None:
    """Raise FrontexError when the pairs cannot determine a camera (too few, planar, bad shape)."""
    if points3d.ndim != 2 or points3d.shape[1] != 3 or points2d.ndim != 2 or points2d.shape[1] != 2:
        raise FrontexError(f"DLT needs (N, 3) world points and (N, 2) pixels, got {points3d.shape} "
                           f"and {points2d.shape}.")
    if len(points3d) != len(points2d):
        raise FrontexError(f"DLT needs as many pixels as world points ({len(points2d)} vs {len(points3d)}).")
    n = len(points3d)
    if n < MIN_POINTS:
        raise FrontexError(f"only {n} control points; a camera has 11 unknowns and needs at least "
                           f"{MIN_POINTS} points (better 10 or more, spread over the photo).")
    if not (np.all(np.isfinite(points3d)) and np.all(np.isfinite(points2d))):
        raise FrontexError("a control point or pixel coordinate is not a finite number.")
    thickness = planarity(points3d)
    if thickness < planarity_tolerance:
        raise FrontexError(
            f"the {n} control points lie on one plane or nearly so (thickness {thickness:.2g} of "
            f"their extent, below {planarity_tolerance:g}); the linear calibration (DLT) is then "
            "degenerate. Add points on at least two planes (e.g. two walls, or a wall and the "
            "roof or ground) seen in this photo.")


def design_matrix(points3d: np.ndarray, points2d: np.ndarray) -> np.ndarray:
    """The (2N, 12) matrix L of ``L p = 0`` for p = P.ravel() (row-major), homogeneous points."""
    n = len(points3d)
    X = np.hstack([points3d, np.ones((n, 1))])
    zeros = np.zeros((n, 4))
    u = points2d[:, :1]
    v = points2d[:, 1:2]
    # u (p3 . X) - p1 . X = 0 and v (p3 . X) - p2 . X = 0, stacked pairwise.
    rows_u = np.hstack([X, zeros, -u * X])
    rows_v = np.hstack([zeros, X, -v * X])
    return np.stack([rows_u, rows_v], axis=1).reshape(2 * n, 12)


def dlt_projection(points3d: np.ndarray, points2d: np.ndarray, *,
                   planarity_tolerance: float = PLANARITY_TOLERANCE) -> np.ndarray:
    """Normalised DLT: the (3, 4) projection matrix P with ``s [u v 1]^T = P [X Y Z 1]^T``.

    Args:
        points3d: (N, 3) world coordinates of the control points (any unit), N >= 6, not coplanar.
        points2d: (N, 2) pixel coordinates (the caller's pixel convention is kept in P).
        planarity_tolerance: relative thickness below which the points are refused as planar.

    Returns:
        P (3, 4), scaled so that its 3x3 left block's last row has unit norm; the sign is
        arbitrary (fixed in :func:`decompose.decompose_projection`).

    Raises:
        FrontexError: fewer than 6 points, (nearly) coplanar points, or a degenerate system.
    """
    points3d = np.asarray(points3d, dtype=np.float64)
    points2d = np.asarray(points2d, dtype=np.float64)
    check_dlt_input(points3d, points2d, planarity_tolerance)
    B = normalisation_matrix(points2d)
    C = normalisation_matrix(points3d)
    e = points2d @ B[:2, :2].T + B[:2, 2]
    E = points3d @ C[:3, :3].T + C[:3, 3]
    L = design_matrix(E, e)
    _, s, vt = np.linalg.svd(L, full_matrices=False)
    if s[10] <= RANK_TOLERANCE * s[0]:
        raise FrontexError("the control points do not determine a camera (the linear system is "
                           "degenerate: points on a line or a curve through the camera centre). "
                           "Add points spread over at least two planes.")
    P_norm = vt[-1].reshape(3, 4)
    # e ~ B P C^-1 E, so the normalised solution is P' = B P C^-1 and P = B^-1 P' C (METHOD.md 2).
    P = np.linalg.solve(B, P_norm) @ C
    return P / np.linalg.norm(P[2, :3])
