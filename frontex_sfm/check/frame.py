"""The control frame of a set of COLMAP photos: triangulation, similarity, outlier points.

``fit_frame(views, ...)`` is what judges the photos: fitted without the photos that failed (and,
with ``leave_one_out``, without the photo it judges), so a bad camera cannot pull the frame that
judges the others (api.py).

1. The control points are triangulated with the photos' cameras (triangulate.py: rays through
   the full camera model; a ray that disagrees with a point's others is dropped).
2. Start: the similarity ``control_from_colmap`` fitted robustly to the triangulated points
   (align.py: LO-RANSAC, then least squares on the inliers), or a given start (the frame of all
   good photos, when fitting a frame without one of them).
3. Refinement on what the check measures: the reprojection error (pixels) of the KNOWN control
   points, mapped into the COLMAP frame by the similarity, in every photo of the frame, with a
   Cauchy loss (scale ``triangulation_max_error_px / 2``) so that a bad photo's marks or a
   mistyped point weigh little. Unlike a fit to triangulated points, it does not depend on how
   well two nearly parallel rays fix a point's depth, and points marked in one photo count too.
4. Outliers: a control point marked in two or more of the frame's photos is an outlier when the
   median of its marks' reprojection errors exceeds ``outlier_threshold`` times the median of
   that figure over the points (at least ``reprojection_suspicious_px``), and its triangulated
   position is more than ``outlier_floor`` of the points' extent off. The median of its marks
   is high for a mistyped coordinate (every mark off), not for one mis-clicked mark among
   several (the photo's check calls that a mis-click). Outliers are left out and the
   similarity refitted, until the set stops changing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pycolmap
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from ..cameras.view import View
from ..config.options import CheckOptions
from ..errors import FrontexError
from .align import COLLINEAR_RATIO, Alignment, collinearity_ratio, fit_similarity
from .triangulate import Observations, Triangulation, reprojection_errors, triangulate_control_points


@dataclass
class Frame:
    """The control frame fitted to a set of photos.

    Attributes:
        sim3: control_from_colmap.
        tri: the triangulation (COLMAP frame) with the frame's photos.
        alignment: 3D figures of the triangulated points under sim3 (control units), outliers.
        ids: the triangulated control points with known coordinates (order of alignment arrays).
        outliers: point id -> why it is an outlier.
        point_px: point id -> median reprojection error of its marks in the frame's photos, px.
        threshold_px: the outlier threshold on point_px, pixels.
        photos: names of the photos the frame was fitted to.
    """

    sim3: pycolmap.Sim3d
    tri: Triangulation
    alignment: Alignment
    ids: list[str]
    outliers: dict[str, str]
    point_px: dict[str, float]
    threshold_px: float
    photos: list[str]


def _sim3_from(params: np.ndarray, centre: np.ndarray, base: pycolmap.Sim3d) -> pycolmap.Sim3d:
    """control_from_colmap = T o base with T(x) = e^ls Rot(w) (x - c) + c + dt (control frame)."""
    ls, w, dt = params[0], params[1:4], params[4:7]
    s = float(np.exp(ls))
    R = Rotation.from_rotvec(w).as_matrix()
    Rb = np.asarray(base.rotation.matrix(), dtype=np.float64)
    t = s * R @ (np.asarray(base.translation, dtype=np.float64) - centre) + centre + dt
    return pycolmap.Sim3d(s * float(base.scale), pycolmap.Rotation3d(R @ Rb), t)


def _known_in_colmap(sim3: pycolmap.Sim3d, X: np.ndarray) -> np.ndarray:
    return np.asarray(sim3.inverse() * np.ascontiguousarray(X), dtype=np.float64).reshape(-1, 3)


def refine_by_reprojection(start: pycolmap.Sim3d, obs: Observations, known: np.ndarray,
                           use: np.ndarray, f_scale: float) -> pycolmap.Sim3d:
    """The similarity minimising the reprojection error of the known points.

    A Cauchy-loss fit first (a bad photo's marks, a mis-click weigh little), then plain least
    squares on the marks within ``4 f_scale`` of it (as efficient as least squares can be on the
    good marks, which the robust loss would under-weigh at the noise level).

    Args:
        start: control_from_colmap to start from.
        obs: the marks of the frame's photos (point index space: ``obs.point_ids``).
        known: (P, 3) known coordinates per point index (control frame; NaN: unknown).
        use: (M,) bool, the marks that take part.
        f_scale: Cauchy loss scale, pixels.
    """
    if np.count_nonzero(use) < 4:
        return start
    sub = obs.subset(use)
    pts = np.flatnonzero(np.bincount(sub.pid, minlength=len(known)) > 0)
    centre = known[pts].mean(axis=0)

    def solve(marks: Observations, base: pycolmap.Sim3d, loss: str) -> pycolmap.Sim3d:
        def residuals(x):
            err = _signed_errors(marks, _known_in_colmap(_sim3_from(x, centre, base), known))
            # A point pushed behind a camera gets a large finite residual, not NaN.
            return np.where(np.isfinite(err), err, 1e3).ravel()

        sol = least_squares(residuals, np.zeros(7), method="trf", loss=loss, f_scale=f_scale,
                            x_scale="jac", diff_step=1e-7, max_nfev=200)
        return _sim3_from(sol.x, centre, base)

    robust = solve(sub, start, "cauchy")
    err = np.linalg.norm(_signed_errors(sub, _known_in_colmap(robust, known)), axis=1)
    good = np.isfinite(err) & (err <= 4.0 * f_scale)
    if np.count_nonzero(good) < 4:
        return robust
    return solve(sub.subset(good), robust, "linear")


def _signed_errors(obs: Observations, X: np.ndarray) -> np.ndarray:
    """(M, 2) projected minus marked pixels of points X[pid] in their photos (NaN behind)."""
    from ..cameras.view import project_points

    out = np.full((len(obs.pid), 2), np.nan)
    for v, view in enumerate(obs.views):
        sel = np.flatnonzero(obs.vid == v)
        if len(sel) == 0:
            continue
        uv, in_front = project_points(view, X[obs.pid[sel]])
        out[sel] = np.where(in_front[:, None], uv - obs.uv[sel], np.nan)
    return out


def _too_few_message(source: str, point_ids: list[str], known: dict, tri: Triangulation,
                     ids: list[str]) -> str:
    with_coords = [p for p in point_ids if p in known]
    not_tri = [f"{p} ({s})" for p, s in zip(tri.point_ids, tri.status) if s != "ok" and p in known]
    if len(with_coords) < 3:
        return (f"{source}: has {len(with_coords)} control point(s) with known coordinates "
                f"({', '.join(with_coords) or 'none'}); aligning the COLMAP model to them needs at "
                "least 3, not on one line, each marked in two or more registered photos. Add "
                f"control points (under 'points', and their marks in the photos) to {source}.")
    detail = "; ".join(not_tri[:12]) + (" ..." if len(not_tri) > 12 else "")
    return (f"{source}: only {len(ids)} control point(s) could be triangulated with the COLMAP "
            f"cameras{' (' + ', '.join(ids) + ')' if ids else ''}; the alignment needs at least 3, "
            f"not on one line. Not triangulated: {detail}. Mark each control point in two or more "
            f"registered photos taken from different places (in {source}).")


def fit_frame(views: list[View], point_ids: list[str], points: dict[str, np.ndarray],
              marks: dict[str, dict[str, np.ndarray]], options: CheckOptions, source: str,
              start: pycolmap.Sim3d | None = None) -> Frame:
    """The control frame of ``views`` (see the module docstring).

    Raises:
        FrontexError: fewer than 3 control points triangulated (naming the file, the points and
            why the others were not), or collinear ones.
    """
    obs = Observations.from_marks(point_ids, views, marks)
    tri = triangulate_control_points(obs, max_error_px=options.triangulation_max_error_px)
    usable = [i for i, p in enumerate(point_ids) if tri.ok[i] and p in points]
    ids = [point_ids[i] for i in usable]
    if len(usable) < 3:
        raise FrontexError(_too_few_message(source, point_ids, points, tri, ids))
    tgt = np.stack([points[p] for p in ids])
    src = tri.X[usable]
    first = fit_similarity(src, tgt, ids, outlier_threshold=options.outlier_threshold,
                           outlier_floor=options.outlier_floor,
                           ransac_max_error=options.alignment_ransac_max_error, where=source)
    sim3 = start if start is not None else first.sim3
    known = np.full((len(point_ids), 3), np.nan)
    for i, p in enumerate(point_ids):
        if p in points:
            known[i] = points[p]
    has_known = np.all(np.isfinite(known[obs.pid]), axis=1) if len(obs.pid) else np.zeros(0, bool)
    n_marks = np.bincount(obs.pid[has_known], minlength=len(point_ids))
    extent = first.extent
    floor = options.outlier_floor * extent
    f_scale = 0.5 * options.triangulation_max_error_px
    outlier = np.zeros(len(point_ids), dtype=bool)
    point_px = np.full(len(point_ids), np.nan)
    threshold_px = np.inf
    for _ in range(10):
        use = has_known & ~outlier[obs.pid]
        sim3 = refine_by_reprojection(sim3, obs, known, use, f_scale)
        err = reprojection_errors(obs, np.nan_to_num(_known_in_colmap(sim3, np.nan_to_num(known))))
        err = np.where(has_known, err, np.nan)
        point_px = np.full(len(point_ids), np.nan)
        for i in np.flatnonzero(n_marks):
            point_px[i] = float(np.median(err[(obs.pid == i) & has_known]))
        candidate = n_marks >= 2
        ref = float(np.median(point_px[candidate & ~outlier])) if np.any(candidate & ~outlier) else 0.0
        threshold_px = max(options.outlier_threshold * ref, options.reprojection_suspicious_px)
        aligned = np.asarray(sim3 * np.ascontiguousarray(np.nan_to_num(tri.X)), dtype=np.float64)
        off3d = np.linalg.norm(aligned - np.nan_to_num(known), axis=1)
        off3d = np.where(tri.ok, off3d, np.inf)      # not triangulated: its marks decide alone
        new = candidate & (point_px > threshold_px) & (off3d > floor)
        keep = [p for p in usable if not new[p]]
        if len(keep) < 3 or collinearity_ratio(known[keep]) < COLLINEAR_RATIO:
            break
        if np.array_equal(new, outlier):
            break
        outlier = new
    aligned = np.asarray(sim3 * np.ascontiguousarray(src), dtype=np.float64)
    vectors = aligned - tgt
    residuals = np.linalg.norm(vectors, axis=1)
    is_out = np.array([outlier[i] for i in usable], dtype=bool)
    inl = residuals[~is_out]
    alignment = Alignment(sim3=sim3, residuals=residuals, residual_vectors=vectors, outlier=is_out,
                          threshold=float(floor), median=float(np.median(inl)) if len(inl) else float("nan"),
                          extent=extent, rms=float(np.sqrt(np.mean(inl**2))) if len(inl) else float("nan"))
    outliers = {point_ids[i]: (f"alignment outlier (its marks reproject {point_px[i]:.1f} px off, median; "
                               f"{off3d[i]:.3g} control units from its triangulated position)")
                for i in np.flatnonzero(outlier)}
    return Frame(sim3=sim3, tri=tri, alignment=alignment, ids=ids, outliers=outliers,
                 point_px={point_ids[i]: float(point_px[i]) for i in np.flatnonzero(np.isfinite(point_px))},
                 threshold_px=float(threshold_px), photos=[v.name for v in views])
