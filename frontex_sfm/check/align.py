"""The similarity from the COLMAP frame to the control frame, fitted robustly to control points.

``X_control = s R X_colmap + t`` (a ``pycolmap.Sim3d`` *control_from_colmap*). The fit is LO-RANSAC
(``pycolmap.estimate_sim3d_robust``) with a generous threshold, to keep gross blunders (a mistyped
coordinate) out of the start, then least squares on the inliers, re-deciding who is an outlier
from the residuals themselves: a point is an outlier when its residual exceeds
``outlier_threshold`` times the median residual of the inliers (with a floor, so that a nearly
noise-free set does not flag noise). Residuals are distances in control units.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pycolmap

from ..errors import FrontexError

#: A set whose second principal extent is below this fraction of the first is called collinear:
#: the rotation about the line would be undetermined.
COLLINEAR_RATIO = 0.01


@dataclass
class Alignment:
    """Result of the similarity fit.

    Attributes:
        sim3: control_from_colmap.
        residuals: (N,) |sim3 * src - tgt|, control units.
        residual_vectors: (N, 3) sim3 * src - tgt, control frame.
        outlier: (N,) bool.
        threshold: residual above which a point is an outlier, control units.
        median: median residual of the inliers, control units.
        extent: RMS distance of the control points from their centroid, control units.
        rms: RMS residual of the inliers, control units.
    """

    sim3: pycolmap.Sim3d
    residuals: np.ndarray
    residual_vectors: np.ndarray
    outlier: np.ndarray
    threshold: float
    median: float
    extent: float
    rms: float


def collinearity_ratio(points: np.ndarray) -> float:
    """Second over first singular value of the centred (N, 3) points (0: on a line)."""
    centred = points - points.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    return float(sv[1] / sv[0]) if sv[0] > 0 else 0.0


def check_geometry(points: np.ndarray, ids: list[str], where: str) -> None:
    """Refuse fewer than 3 points or a (nearly) collinear set, naming the points."""
    if len(points) < 3:
        raise FrontexError(
            f"{where}: only {len(points)} control point(s) could be triangulated with the COLMAP "
            f"cameras ({', '.join(ids) or 'none'}); the alignment needs at least 3 that are not on "
            "one line. Mark each control point in two or more registered photos, taken from "
            "different places.")
    ratio = collinearity_ratio(points)
    if ratio < COLLINEAR_RATIO:
        raise FrontexError(
            f"{where}: the triangulated control points ({', '.join(ids)}) lie on one line (their "
            f"width across the line is {ratio:.2g} of their length), so the rotation about that line "
            "is undetermined. Add control points off that line and mark them in two or more photos.")


def _offset(points: np.ndarray) -> np.ndarray:
    """A translation that moves the centred points off the plane through the origin: their
    centroid is removed and they are shifted along their plane's normal by their extent.

    pycolmap's similarity estimator refuses point sets whose raw 3 x N coordinate matrix has rank
    below 3 (COLMAP checks the rank without centring), i.e. any set on a plane through the
    origin: 3 points, or control points all on the ground z = 0. The least-squares similarity
    (Umeyama) is translation-equivariant, so shifting both sets and shifting the result back
    gives exactly the same transform.
    """
    centred = points - points.mean(axis=0)
    _, sv, vt = np.linalg.svd(centred, full_matrices=False)
    extent = float(sv[0] / np.sqrt(max(len(points), 1))) or 1.0
    return vt[-1] * extent - points.mean(axis=0)


def _shifted(sim3: pycolmap.Sim3d, a: np.ndarray, b: np.ndarray) -> pycolmap.Sim3d:
    """The transform T with T(x) = sim3(x + a) - b, i.e. of the unshifted sets."""
    R = np.asarray(sim3.rotation.matrix(), dtype=np.float64)
    t = float(sim3.scale) * R @ a + np.asarray(sim3.translation, dtype=np.float64) - b
    return pycolmap.Sim3d(float(sim3.scale), sim3.rotation, t)


def estimate_sim3d(src: np.ndarray, tgt: np.ndarray) -> pycolmap.Sim3d | None:
    """Least-squares tgt ~ s R src + t (pycolmap's Umeyama), for any non-collinear set of 3 or
    more points (see :func:`_offset`); None when pycolmap finds none."""
    a, b = _offset(src), _offset(tgt)
    found = pycolmap.estimate_sim3d(np.ascontiguousarray(src + a), np.ascontiguousarray(tgt + b))
    return None if found is None else _shifted(found, a, b)


def estimate_sim3d_robust(src: np.ndarray, tgt: np.ndarray, options: pycolmap.RANSACOptions):
    """pycolmap's LO-RANSAC similarity on shifted sets (see :func:`_offset`); the result's
    ``tgt_from_src`` is that of the unshifted sets. None when nothing was found."""
    a, b = _offset(src), _offset(tgt)
    found = pycolmap.estimate_sim3d_robust(np.ascontiguousarray(src + a), np.ascontiguousarray(tgt + b), options)
    if found is None:
        return None
    found = dict(found)
    found["tgt_from_src"] = _shifted(found["tgt_from_src"], a, b)
    return found


def _apply(sim3: pycolmap.Sim3d, points: np.ndarray) -> np.ndarray:
    return np.asarray(sim3 * np.ascontiguousarray(points, dtype=np.float64), dtype=np.float64).reshape(-1, 3)


def fit_similarity(src: np.ndarray, tgt: np.ndarray, ids: list[str], *, outlier_threshold: float,
                   outlier_floor: float, ransac_max_error: float | None = None,
                   where: str = "control points", seed: int = 0) -> Alignment:
    """Fit tgt ~ s R src + t robustly and flag outliers.

    Args:
        src: (N, 3) triangulated points, COLMAP frame.
        tgt: (N, 3) their known coordinates, control frame.
        ids: the N point ids (for messages).
        outlier_threshold: outlier when residual > this x the inliers' median residual.
        outlier_floor: the median used above is at least this fraction of the points' extent.
        ransac_max_error: inlier distance of the RANSAC start, control units; default 5% of the
            extent (catches gross blunders; the refinement decides the finer outliers).
        where: names the input in error messages.
        seed: RANSAC seed (deterministic output).
    """
    src = np.asarray(src, dtype=np.float64).reshape(-1, 3)
    tgt = np.asarray(tgt, dtype=np.float64).reshape(-1, 3)
    check_geometry(tgt, ids, where)
    extent = float(np.sqrt(np.mean(np.sum((tgt - tgt.mean(axis=0)) ** 2, axis=1))))
    max_error = float(ransac_max_error) if ransac_max_error else 0.05 * extent
    n = len(src)
    inlier = np.ones(n, dtype=bool)
    sim3 = None
    if n >= 4:
        options = pycolmap.RANSACOptions(max_error=max_error, random_seed=seed, min_inlier_ratio=0.25,
                                         confidence=0.99999, min_num_trials=200, max_num_trials=20000)
        found = estimate_sim3d_robust(src, tgt, options)
        if found is not None and int(found["num_inliers"]) >= 3:
            mask = np.asarray(found["inlier_mask"], dtype=bool)
            if collinearity_ratio(tgt[mask]) >= COLLINEAR_RATIO:
                sim3, inlier = found["tgt_from_src"], mask
    if sim3 is None:
        sim3 = estimate_sim3d(src, tgt)
        if sim3 is None:
            raise FrontexError(f"{where}: no similarity transform fits the control points "
                               f"({', '.join(ids)}). Check the coordinates and the marks.")

    floor = outlier_floor * extent
    threshold, median = np.inf, 0.0
    for _ in range(20):  # refit on the inliers until the inlier set stops changing
        refit = estimate_sim3d(src[inlier], tgt[inlier])
        if refit is not None:
            sim3 = refit
        residuals = np.linalg.norm(_apply(sim3, src) - tgt, axis=1)
        median = float(np.median(residuals[inlier]))
        threshold = outlier_threshold * max(median, floor)
        new = residuals <= threshold
        if new.sum() < 3 or collinearity_ratio(tgt[new]) < COLLINEAR_RATIO or np.array_equal(new, inlier):
            break
        inlier = new
    vectors = _apply(sim3, src) - tgt
    residuals = np.linalg.norm(vectors, axis=1)
    outlier = residuals > threshold
    rms = float(np.sqrt(np.mean(residuals[~outlier] ** 2))) if np.any(~outlier) else float("nan")
    return Alignment(sim3=sim3, residuals=residuals, residual_vectors=vectors, outlier=outlier,
                     threshold=float(threshold), median=median, extent=extent, rms=rms)
