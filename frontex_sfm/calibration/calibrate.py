"""Calibration of photos from control points: per photo, then a whole correspondences file.

Per photo: normalised DLT on all points -> decomposition (the linear estimate) -> Levenberg-
Marquardt refinement of the chosen COLMAP model (optionally robust, with outlier rejection) ->
checks (points in front) -> a :class:`View` with the refined camera and its error figures.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..cameras.correspondences import Correspondences, load_correspondences, photo_size
from ..cameras.view import View, make_view
from ..config.options import CalibrateOptions
from ..errors import FrontexError
from ..progress import log
from .camera_models import MODEL_PARAMS
from .decompose import LinearCamera, decompose_projection
from .dlt import MIN_POINTS, dlt_projection
from .refine import MIN_POINTS_FOR_MODEL, Refinement, initial_params, num_parameters, refine_camera


@dataclass
class PhotoCalibration:
    """The calibration of one photo.

    Attributes:
        name: photo name (the COLMAP image name).
        view: the refined camera (pycolmap camera of the chosen model, zero skew) and its pose.
        linear: the linear (DLT) estimate from the points that were kept, skew included.
        point_ids: ids of all the photo's points, in input order; used_ids: those kept.
        residuals_px: id -> reprojection error of the refined camera, pixels (dropped points too).
        residuals_uv: id -> (2,) projected minus observed, pixels.
        rms_px, max_px: RMS and largest reprojection error over the kept points, pixels
            (RMS = sqrt of the mean squared point error).
        linear_rms_px, linear_max_px: the same for the linear estimate (same points).
        noise_sigma_px: estimated click noise per coordinate, sqrt(SSR / (2n - k)), pixels; the
            unbiased figure a fit with k unknowns leaves (None if 2n <= k).
        dropped: ids rejected as outliers (robust mode), in the order they were dropped.
        param_std: one-sigma uncertainty of each intrinsic parameter (model's names).
    """

    name: str
    view: View
    linear: LinearCamera
    point_ids: list[str]
    used_ids: list[str]
    residuals_px: dict[str, float]
    residuals_uv: dict[str, np.ndarray]
    rms_px: float
    max_px: float
    linear_rms_px: float
    linear_max_px: float
    noise_sigma_px: float | None
    dropped: list[str] = field(default_factory=list)
    param_std: dict[str, float] | None = None

    @property
    def model(self) -> str:
        return self.view.camera.model.name

    @property
    def params(self) -> dict[str, float]:
        """The refined camera's parameters by name (pixels; distortion dimensionless)."""
        return dict(zip(MODEL_PARAMS[self.model], map(float, self.view.camera.params)))

    @property
    def num_points(self) -> int:
        """Number of points the refined camera was fitted to."""
        return len(self.used_ids)


@dataclass
class CalibrationResult:
    """All photos of a correspondences file, calibrated (see :func:`calibrate`)."""

    photos: list[PhotoCalibration]
    correspondences: Correspondences
    options: CalibrateOptions

    @property
    def views(self) -> list[View]:
        return [p.view for p in self.photos]

    def to_reconstruction(self):
        """A pycolmap.Reconstruction: one camera per photo, posed images, control points as points3D."""
        from .output import build_reconstruction

        return build_reconstruction(self)

    def to_json(self) -> dict:
        """The content of calibration.json (plain JSON types)."""
        from .output import result_json

        return result_json(self)

    def write(self, output_dir: str | Path) -> Path:
        """Write the COLMAP model (.bin) and calibration.json to output_dir, atomically."""
        from .output import write_outputs

        return write_outputs(self, output_dir)

    def table(self) -> str:
        """The per-photo summary table as text."""
        return format_table(self)


def _ids_text(ids) -> str:
    ids = list(ids)
    shown = ", ".join(ids[:20]) + (f", ... ({len(ids)} in all)" if len(ids) > 20 else "")
    return shown


def calibrate_photo(points3d: np.ndarray, points2d: np.ndarray, width: int, height: int, *,
                    point_ids: list[str] | None = None,
                    options: CalibrateOptions = CalibrateOptions(),
                    name: str = "photo", image_path: Path | None = None,
                    image_id: int = 0, camera_id: int = 1) -> PhotoCalibration:
    """Calibrate one photo from its control points.

    Args:
        points3d: (N, 3) world coordinates of the control points.
        points2d: (N, 2) their pixel positions in the photo, COLMAP convention (centre of the
            top-left pixel at (0.5, 0.5)), u right, v down.
        width, height: photo size, pixels.
        point_ids: names of the points (for messages and residuals); default "1".."N".
        options: camera model, robust mode and outlier threshold.
        name: the photo's name in messages and in the COLMAP model.

    Raises:
        FrontexError: naming the photo and points, for: fewer than 6 points (or fewer than the
            camera model needs), pixels outside the photo, (nearly) coplanar points, a mirrored
            world frame, points behind the calibrated camera, or too few points left after outlier
            rejection.
    """
    X = np.asarray(points3d, dtype=np.float64).reshape(-1, 3)
    uv = np.asarray(points2d, dtype=np.float64).reshape(-1, 2)
    if len(X) != len(uv):
        raise FrontexError(f"photo {name!r}: {len(X)} world points but {len(uv)} pixel positions.")
    ids = [str(i) for i in point_ids] if point_ids is not None else [str(i + 1) for i in range(len(X))]
    if len(ids) != len(X) or len(set(ids)) != len(ids):
        raise FrontexError(f"photo {name!r}: point ids must be unique, one per point.")
    model = options.camera_model
    n = len(X)
    if n < MIN_POINTS:
        raise FrontexError(
            f"photo {name!r} has only {n} control point(s) ({_ids_text(ids) or 'none'}); calibration "
            f"needs at least {MIN_POINTS} (better 10 or more, spread over the photo and over at "
            "least two planes). Click more points in this photo or leave it out.")
    if n < MIN_POINTS_FOR_MODEL[model]:
        raise FrontexError(
            f"photo {name!r} has {n} control points ({_ids_text(ids)}), too few to fit the lens "
            f"distortion of {model} (needs at least {MIN_POINTS_FOR_MODEL[model]}). Use "
            "--camera-model PINHOLE, or click more points.")
    outside = ~((uv[:, 0] >= 0) & (uv[:, 0] <= width) & (uv[:, 1] >= 0) & (uv[:, 1] <= height))
    if np.any(outside):
        bad = [ids[i] for i in np.flatnonzero(outside)]
        raise FrontexError(
            f"photo {name!r}: point(s) {_ids_text(bad)} lie outside the {width} x {height} photo. "
            "Check the photo's width/height and that u is the column (right) and v the row (down).")

    def linear_estimate(keep: np.ndarray) -> LinearCamera:
        try:
            P = dlt_projection(X[keep], uv[keep], planarity_tolerance=options.planarity_tolerance)
            return decompose_projection(P, X[keep])
        except FrontexError as exc:
            raise FrontexError(f"photo {name!r} (points {_ids_text(np.asarray(ids)[keep])}): {exc}") from None

    keep = np.ones(n, dtype=bool)
    linear = linear_estimate(keep)
    dropped: list[str] = []
    if options.robust:
        fit, keep, dropped = _robust_fit(X, uv, ids, model, linear, options, name)
        if dropped:
            linear = linear_estimate(keep)
    else:
        fit = _fit(X, uv, keep, model, initial_params(model, linear), linear.R, linear.t)
    behind = keep & ~(_depths(fit, X) > 0)
    if np.any(behind):
        bad = [ids[i] for i in np.flatnonzero(behind)]
        raise FrontexError(
            f"photo {name!r}: point(s) {_ids_text(bad)} are behind the calibrated camera; their "
            "pixel positions cannot be right (a point clicked in the wrong photo, or a wrong id). "
            "Fix or remove them" + (" or use --robust." if not options.robust else "."))
    return _photo_result(name, X, uv, ids, keep, dropped, fit, linear, width, height,
                         image_path, image_id, camera_id)


def _fit(X, uv, keep, model, params, R, t, loss="linear", f_scale=1.0) -> Refinement:
    return refine_camera(X[keep], uv[keep], model, start_params=params, R0=R, t0=t,
                         loss=loss, f_scale=f_scale)


def _depths(fit: Refinement, X: np.ndarray) -> np.ndarray:
    return X @ fit.R[2] + fit.t[2]


def _all_errors(fit: Refinement, X: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """(N, 2) residuals of every point (kept or not) under a refined camera."""
    from .camera_models import project_camera_points

    Xc = X @ fit.R.T + fit.t
    with np.errstate(divide="ignore", invalid="ignore"):
        return project_camera_points(fit.model, fit.params, Xc) - uv


def _robust_fit(X, uv, ids, model, linear, options, name):
    """Robust loss and iterative rejection of the worst point while it exceeds the threshold.

    One point at a time (the worst), because one gross outlier inflates its neighbours' errors;
    after the robust fit settles, a plain least-squares fit on the kept points gives the honest
    error figures, and is checked against the threshold too.
    """
    thr = options.outlier_threshold_px
    # The robust loss starts discounting at half the threshold: inliers (a pixel or two of click
    # noise) stay in the quadratic part, gross mistakes get little weight.
    f_scale = 0.5 * thr
    n_min = max(MIN_POINTS, MIN_POINTS_FOR_MODEL[model])
    keep = np.ones(len(X), dtype=bool)
    dropped: list[str] = []
    params, R, t = initial_params(model, linear), linear.R, linear.t
    robust_stage = True
    while True:
        loss = options.robust_loss if robust_stage else "linear"
        fit = _fit(X, uv, keep, model, params, R, t, loss=loss, f_scale=f_scale)
        params, R, t = fit.params, fit.R, fit.t
        errors = fit.errors
        worst = int(np.argmax(errors))
        if errors[worst] <= thr:
            if robust_stage:
                robust_stage = False
                continue
            return fit, keep, dropped
        index = int(np.flatnonzero(keep)[worst])
        keep[index] = False
        dropped.append(ids[index])
        log.warning("photo %s: dropped point %s (reprojection error %.1f px > %.1f px)",
                    name, ids[index], errors[worst], thr)
        if keep.sum() < n_min:
            raise FrontexError(
                f"photo {name!r}: after dropping outliers {_ids_text(dropped)} (error over "
                f"{thr:g} px), only {int(keep.sum())} points remain, fewer than the {n_min} needed. "
                "Check those points' ids and pixel positions, or raise --outlier-threshold.")
        robust_stage = True


def _photo_result(name, X, uv, ids, keep, dropped, fit, linear, width, height,
                  image_path, image_id, camera_id) -> PhotoCalibration:
    residuals = _all_errors(fit, X, uv)
    errors = np.linalg.norm(residuals, axis=1)
    used = errors[keep]
    lin_h = np.hstack([X[keep], np.ones((int(keep.sum()), 1))]) @ linear.P.T
    lin_err = np.linalg.norm(lin_h[:, :2] / lin_h[:, 2:3] - uv[keep], axis=1)
    k = num_parameters(fit.model)
    dof = 2 * int(keep.sum()) - k
    sigma = float(np.sqrt(np.sum(used**2) / dof)) if dof > 0 else None
    view = make_view(name, fit.model, width, height, fit.params, fit.R, fit.t,
                     image_path=image_path, image_id=image_id, camera_id=camera_id)
    return PhotoCalibration(
        name=name, view=view, linear=linear, point_ids=list(ids),
        used_ids=[i for i, kept in zip(ids, keep) if kept],
        residuals_px={i: float(e) for i, e in zip(ids, errors)},
        residuals_uv={i: r.copy() for i, r in zip(ids, residuals)},
        rms_px=float(np.sqrt(np.mean(used**2))), max_px=float(used.max()),
        linear_rms_px=float(np.sqrt(np.mean(lin_err**2))), linear_max_px=float(lin_err.max()),
        noise_sigma_px=sigma, dropped=list(dropped), param_std=fit.param_std)


def calibrate(correspondences: str | Path | Correspondences, options: CalibrateOptions | None = None,
              output_dir: str | Path | None = None, **option_overrides) -> CalibrationResult:
    """Calibrate every photo of a correspondences file (or a loaded :class:`Correspondences`).

    Args:
        correspondences: a YAML/CSV file (see docs/correspondences.md) or a loaded object.
        options: CalibrateOptions; keyword overrides (e.g. ``camera_model="OPENCV"``,
            ``robust=True``) are applied on top.
        output_dir: when given, the COLMAP model and calibration.json are written there
            (atomically; nothing is written if any photo fails).

    Raises:
        FrontexError: listing every photo that cannot be calibrated, with its points.
    """
    if not isinstance(correspondences, Correspondences):
        correspondences = load_correspondences(correspondences)
    base = options.model_dump() if options is not None else {}
    options = CalibrateOptions(**{**base, **option_overrides})
    if not correspondences.photos:
        raise FrontexError(f"{correspondences.source}: no photos to calibrate.")
    photos: list[PhotoCalibration] = []
    problems: list[str] = []
    for index, photo in enumerate(correspondences.photos, start=1):
        try:
            width, height = photo_size(photo)
            ids, X, uv = correspondences.arrays(photo)
            calib = calibrate_photo(X, uv, width, height, point_ids=ids, options=options,
                                    name=photo.name, image_path=photo.image_path,
                                    image_id=index, camera_id=index)
        except FrontexError as exc:
            problems.append(str(exc))
            continue
        log.info("photo %s: %s, %d points, RMS %.2f px (linear %.2f px), max %.2f px",
                 photo.name, calib.model, calib.num_points, calib.rms_px, calib.linear_rms_px,
                 calib.max_px)
        photos.append(calib)
    if problems:
        head = (f"{correspondences.source}: {len(problems)} of {len(correspondences.photos)} "
                "photo(s) cannot be calibrated; nothing was written.")
        raise FrontexError(head + "\n  - " + "\n  - ".join(problems))
    result = CalibrationResult(photos=photos, correspondences=correspondences, options=options)
    if output_dir is not None:
        result.write(output_dir)
    return result


def format_table(result: CalibrationResult) -> str:
    """Fixed-width table: photo, model, points, fx, fy, cx, cy, RMS px, max px, dropped."""
    header = ("photo", "model", "points", "fx", "fy", "cx", "cy", "RMS px", "max px", "dropped")
    rows = []
    for p in result.photos:
        K = p.view.K
        rows.append((p.name, p.model, str(p.num_points), f"{K[0, 0]:.1f}", f"{K[1, 1]:.1f}",
                     f"{K[0, 2]:.1f}", f"{K[1, 2]:.1f}", f"{p.rms_px:.2f}", f"{p.max_px:.2f}",
                     ",".join(p.dropped) or "-"))
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    def line(cells):
        return "  ".join(c.ljust(w) if i in (0, 1, 9) else c.rjust(w)
                         for i, (c, w) in enumerate(zip(cells, widths))).rstrip()
    return "\n".join([line(header), line(["-" * w for w in widths]), *map(line, rows)])
