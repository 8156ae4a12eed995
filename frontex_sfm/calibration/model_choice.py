"""Choosing the camera model a photo's (or a shared camera's) control points support.

Candidates, from the simplest: PINHOLE (fx, fy, cx, cy), SIMPLE_RADIAL (f, cx, cy, k; 8+ points),
OPENCV (fx, fy, cx, cy, k1, k2, p1, p2; 12+ well-spread points). Each candidate is fitted, and
judged by how well it predicts a control point it was not fitted to: the leave-one-out (LOO)
reprojection error. A richer model fits the clicks it was given better by construction; whether
it predicts an unseen point better is what tells a real lens distortion from fitting the noise.

The LOO error is the linearised one (the PRESS statistic of non-linear least squares): with J the
Jacobian of all residuals at the solution, H = J (J^T J)^-1 J^T and H_ii the 2 x 2 block of point
i, the residual of point i when it is left out is ``(I - H_ii)^-1 r_i``. It costs one matrix
inversion instead of N refits, is deterministic, and rises without bound for a point whose own
clicks are what determines the model (H_ii near I), which is over-fitting's signature. Chosen over
an information criterion (AIC/BIC) because those need the click noise's distribution and count
parameters, while the LOO error measures what matters for texturing directly (where a point not
clicked lands) and sees the points' layout (bunched points leave distortion undetermined).

The LOO error alone is not parsimonious enough (asymptotically it behaves like AIC): on photos of
a true pinhole camera (8-30 points, 0.4 px noise, 120 cases) it picked SIMPLE_RADIAL or OPENCV in
16% of them. A richer candidate therefore replaces a simpler one only when its LOO RMS is lower by
``MARGIN`` (15%: 5% of such false picks, none of them OPENCV; the accuracy on the distorted
survey scene of issue 10 is the same for margins 0-20%).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError

#: The candidates of camera_model "auto", simplest first.
AUTO_LADDER = ("PINHOLE", "SIMPLE_RADIAL", "OPENCV")

#: Relative improvement of the LOO RMS a richer candidate needs to be chosen.
MARGIN = 0.15

#: "Well spread" for OPENCV: the points' convex hull covers at least this share of the image and
#: every quadrant (about the image centre) holds at least one point. Two radial and two
#: tangential coefficients need points at several distances and in several directions from the
#: centre; a bunch in one part of the photo leaves them to trade against the focal length,
#: principal point and rotation.
SPREAD_MIN_HULL_SHARE = 0.2
SPREAD_MIN_QUADRANTS = 4

#: Fewest points each candidate needs (OPENCV also needs them well spread).
LADDER_MIN_POINTS = {"PINHOLE": 6, "SIMPLE_RADIAL": 8, "OPENCV": 12}


@dataclass
class Spread:
    """How much of the image the clicks cover: convex-hull share of the image area (0-1) and the
    number of image quadrants (about the image centre) with at least one click."""

    hull_share: float
    quadrants: int

    @property
    def well_spread(self) -> bool:
        return self.hull_share >= SPREAD_MIN_HULL_SHARE and self.quadrants >= SPREAD_MIN_QUADRANTS

    def to_json(self) -> dict:
        return {"hull_share": self.hull_share, "quadrants": self.quadrants,
                "well_spread": self.well_spread}


def spread(uv: np.ndarray, width: int, height: int) -> Spread:
    """The Spread of (N, 2) pixels in a width x height photo (pooled over photos for a shared
    camera: the lens is the same, so the photos' clicks cover its field together)."""
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    right = uv[:, 0] >= 0.5 * width
    down = uv[:, 1] >= 0.5 * height
    quadrants = len(set(zip(right.tolist(), down.tolist())))
    try:
        share = float(ConvexHull(uv).volume) / float(width * height) if len(uv) >= 3 else 0.0
    except QhullError:  # collinear clicks: no area
        share = 0.0
    return Spread(hull_share=share, quadrants=quadrants)


def candidates(num_points: int, spread_: Spread) -> tuple[list[str], dict[str, str]]:
    """The auto candidates a photo's points support, and why the others are left out."""
    chosen, skipped = [], {}
    for model in AUTO_LADDER:
        need = LADDER_MIN_POINTS[model]
        if num_points < need:
            skipped[model] = f"needs {need} points, has {num_points}"
        elif model == "OPENCV" and not spread_.well_spread:
            skipped[model] = (f"points not well spread (hull {100 * spread_.hull_share:.0f}% of the "
                              f"image, {spread_.quadrants} quadrants; needs "
                              f"{100 * SPREAD_MIN_HULL_SHARE:.0f}% and {SPREAD_MIN_QUADRANTS})")
        else:
            chosen.append(model)
    return chosen, skipped


def loo_errors(J: np.ndarray, residuals: np.ndarray, n_points: int) -> np.ndarray:
    """(n_points,) linearised leave-one-out reprojection error of each point, pixels.

    Args:
        J: (m, k) Jacobian of all m residuals at the solution (the first 2 n_points rows are the
            points' (u, v) residuals, any rows after them priors); dense or scipy sparse.
        residuals: (m,) or (n_points, 2) residuals at the solution; only the points' are used.
        n_points: number of points.

    Returns inf for a point the model cannot predict without it (its leverage block is singular).
    """
    J = J.toarray() if hasattr(J, "toarray") else np.asarray(J, dtype=np.float64)
    r = np.asarray(residuals, dtype=np.float64).ravel()[: 2 * n_points].reshape(n_points, 2)
    # Column scaling keeps J^T J well conditioned (focal lengths in pixels next to distortion).
    scale = np.linalg.norm(J, axis=0)
    scale[scale == 0] = 1.0
    Js = J / scale
    cov = np.linalg.pinv(Js.T @ Js, rcond=1e-12, hermitian=True)
    Jp = Js[: 2 * n_points].reshape(n_points, 2, -1)
    H = np.einsum("nik,kl,njl->nij", Jp, cov, Jp)          # (n, 2, 2) leverage blocks
    A = np.eye(2)[None] - H
    det = A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] * A[:, 1, 0]
    ok = det > 1e-9
    out = np.full(n_points, np.inf)
    if np.any(ok):
        loo = np.linalg.solve(A[ok], r[ok][:, :, None])[:, :, 0]
        out[ok] = np.linalg.norm(loo, axis=1)
    return out


def loo_rms(J: np.ndarray, residuals: np.ndarray, n_points: int) -> float:
    """RMS over the points of :func:`loo_errors`, pixels (inf when any point is unpredictable)."""
    e = loo_errors(J, residuals, n_points)
    return float(np.sqrt(np.mean(e**2))) if np.all(np.isfinite(e)) else float("inf")


def pick(scores: dict[str, float], order=AUTO_LADDER, margin: float = MARGIN) -> str:
    """The simplest model whose LOO RMS no richer model beats by more than ``margin``; models in
    ``order`` (simplest first), ``scores`` their LOO RMS (inf: fit failed or unpredictable)."""
    ranked = [m for m in order if m in scores] + [m for m in scores if m not in order]
    best = ranked[0]
    for model in ranked[1:]:
        if scores[model] < (1.0 - margin) * scores[best]:
            best = model
    return best
