"""Calibration of one photo from its control points.

Normalised DLT on all points -> decomposition (the linear estimate) -> Levenberg-Marquardt
refinement of the chosen COLMAP model, or with ``camera_model: auto`` of each candidate model the
points support, the one that predicts left-out points best (model_choice.py); optionally robust,
with outlier rejection; a principal-point prior when points are few -> checks (points in front)
-> a :class:`View` with the refined camera and its error figures.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..cameras.view import View, make_view
from ..config.options import CalibrateOptions
from ..errors import FrontexError
from ..progress import log
from .camera_models import MODEL_PARAMS
from .decompose import LinearCamera, decompose_projection
from .dlt import MIN_POINTS, dlt_projection
from .model_choice import candidates, loo_rms, pick, spread
from .refine import (MIN_POINTS_FOR_MODEL, PrincipalPointPrior, Refinement, initial_params,
                     num_parameters, refine_camera)

#: The criterion named in calibration.json's model_choice.
CRITERION = "leave-one-out reprojection RMS (linearised), px"


@dataclass
class PhotoCalibration:
    """The calibration of one photo.

    Attributes:
        name: the photo's COLMAP image name (relative to the images folder).
        view: the refined camera (pycolmap camera of the chosen model, zero skew) and its pose.
        linear: the linear (DLT) estimate from the points that were kept, skew included.
        point_ids: ids of all the photo's points, in input order; used_ids: those kept.
        residuals_px: id -> reprojection error of the refined camera, pixels (dropped points too).
        residuals_uv: id -> (2,) projected minus observed, pixels.
        rms_px, max_px: RMS and largest reprojection error over the kept points, pixels
            (RMS = sqrt of the mean squared point error).
        linear_rms_px, linear_max_px: the same for the linear estimate (same points).
        noise_sigma_px: estimated click noise per coordinate, sqrt(SSR / (2n - k)), pixels; the
            unbiased figure a fit with k unknowns leaves (None if 2n <= k). For a shared camera,
            the figure of the joint fit of all its photos.
        dropped: ids rejected as outliers (robust mode), in the order they were dropped.
        param_std: one-sigma uncertainty of each intrinsic parameter (model's names).
        model_choice: how the model was chosen (candidates, their leave-one-out RMS, why others
            were left out; see model_choice.py).
        principal_point_prior_px: sigma of the principal-point prior used, or None.
        camera: name of the shared camera the photo was refined with, or None (its own camera).
        source_name: the photo as written in the correspondences file.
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
    model_choice: dict = field(default_factory=dict)
    principal_point_prior_px: float | None = None
    camera: str | None = None
    source_name: str | None = None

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

    @property
    def camera_id(self) -> int:
        return int(self.view.camera.camera_id)


@dataclass
class PhotoFailure:
    """A photo that could not be calibrated: its name (as in the file) and why."""

    name: str
    reason: str


@dataclass
class SharedCamera:
    """One COLMAP camera of the output and the photos it took.

    Attributes:
        camera_id: its id in the COLMAP model (the image id of its first photo).
        name: the ``camera`` key of its photos, or None for a photo's own camera.
        photos: COLMAP names of its photos; model, params (model's names), param_std.
        model_choice: how the model was chosen; sigma_px: the joint fit's click-noise estimate.
    """

    camera_id: int
    name: str | None
    photos: list[str]
    model: str
    params: dict[str, float]
    param_std: dict[str, float] | None
    model_choice: dict
    sigma_px: float | None
    principal_point_prior_px: float | None = None


def _ids_text(ids) -> str:
    ids = list(ids)
    shown = ", ".join(ids[:20]) + (f", ... ({len(ids)} in all)" if len(ids) > 20 else "")
    return shown


def principal_point_prior(options: CalibrateOptions, num_points: int, width: int,
                          height: int) -> PrincipalPointPrior | None:
    """The prior on the principal point (the image centre) for a photo or shared camera with
    ``num_points`` points, or None when it has enough points to fix the principal point alone."""
    if num_points >= options.principal_point_prior_points:
        return None
    sigma = options.principal_point_prior_px or 0.02 * max(width, height)
    return PrincipalPointPrior(centre=np.array([0.5 * width, 0.5 * height]), sigma_px=float(sigma))


def convert_params(model_from: str, params, model_to: str) -> np.ndarray:
    """Start values of model_to from a fit of model_from: shared names carry over (f <-> fx, fy
    by their mean; k <-> k1); the rest (further distortion) start at 0."""
    values = dict(zip(MODEL_PARAMS[model_from], map(float, params)))
    if "f" in values:
        values.setdefault("fx", values["f"])
        values.setdefault("fy", values["f"])
    if "fx" in values:
        values.setdefault("f", 0.5 * (values["fx"] + values["fy"]))
    if "k" in values:
        values.setdefault("k1", values["k"])
    if "k1" in values:
        values.setdefault("k", values["k1"])
    return np.array([values.get(n, 0.0) for n in MODEL_PARAMS[model_to]], dtype=np.float64)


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
        options: camera model (or "auto"), robust mode, outlier threshold, principal-point prior.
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
    requested = options.camera_model
    n = len(X)
    if n < MIN_POINTS:
        raise FrontexError(
            f"photo {name!r} has only {n} control point(s) ({_ids_text(ids) or 'none'}); calibration "
            f"needs at least {MIN_POINTS} (better 10 or more, spread over the photo and over at "
            "least two planes). Click more points in this photo or leave it out.")
    if requested != "auto" and n < MIN_POINTS_FOR_MODEL[requested]:
        raise FrontexError(
            f"photo {name!r} has {n} control points ({_ids_text(ids)}), too few to fit the lens "
            f"distortion of {requested} (needs at least {MIN_POINTS_FOR_MODEL[requested]}). Use "
            "--camera-model auto or PINHOLE, or click more points.")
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
    prior = principal_point_prior(options, n, width, height)
    spread_ = spread(uv, width, height)
    if requested == "auto":
        models, skipped = candidates(n, spread_)
    else:
        models, skipped = [requested], {}
    fits: dict[str, tuple[Refinement, np.ndarray, list[str]]] = {}
    errors: dict[str, FrontexError] = {}
    previous = ("PINHOLE", initial_params("PINHOLE", linear), linear.R, linear.t)
    for model in models:
        start = convert_params(previous[0], previous[1], model)
        try:
            fit, kept, dropped = _fit_model(X, uv, ids, model, start, previous[2], previous[3],
                                            options, name, prior)
        except FrontexError as exc:
            errors[model] = exc
            continue
        fits[model] = (fit, kept, dropped)
        previous = (model, fit.params, fit.R, fit.t)
    if not fits:
        raise errors[models[0]]
    scores = {m: loo_rms(f.jacobian, f.residuals, int(k.sum())) for m, (f, k, _) in fits.items()}
    if options.robust:
        # A richer model that explains points a simpler one drops as outliers (lens distortion at
        # the photo's edges) is the better model; among equal drops, the criterion decides.
        fewest = min(len(d) for _, _, d in fits.values())
        chosen = pick({m: s for m, s in scores.items() if len(fits[m][2]) == fewest})
    else:
        chosen = pick(scores)
    fit, keep, dropped = fits[chosen]
    if dropped:
        linear = linear_estimate(keep)
    choice = {"requested": requested, "chosen": chosen, "criterion": CRITERION,
              "loo_rms_px": {m: (s if np.isfinite(s) else None) for m, s in scores.items()},
              "skipped": skipped, "failed": {m: str(e) for m, e in errors.items()},
              "spread": spread_.to_json()}
    result = _photo_result(name, X, uv, ids, keep, dropped, fit, linear, width, height,
                           image_path, image_id, camera_id)
    result.model_choice = choice
    result.principal_point_prior_px = prior.sigma_px if prior is not None else None
    return result


def _fit_model(X, uv, ids, model, start, R, t, options, name, prior):
    """Fit one model (robustly if asked) and check that the kept points are in front."""
    if options.robust:
        fit, keep, dropped = _robust_fit(X, uv, ids, model, start, R, t, options, name, prior)
    else:
        keep = np.ones(len(X), dtype=bool)
        fit, dropped = _fit(X, uv, keep, model, start, R, t, prior=prior), []
    behind = keep & ~(_depths(fit, X) > 0)
    if np.any(behind):
        bad = [ids[i] for i in np.flatnonzero(behind)]
        raise FrontexError(
            f"photo {name!r}: point(s) {_ids_text(bad)} are behind the calibrated camera; their "
            "pixel positions cannot be right (a point clicked in the wrong photo, or a wrong id). "
            "Fix or remove them" + (" or use --robust." if not options.robust else "."))
    return fit, keep, dropped


def _fit(X, uv, keep, model, params, R, t, loss="linear", f_scale=1.0, prior=None) -> Refinement:
    return refine_camera(X[keep], uv[keep], model, start_params=params, R0=R, t0=t,
                         loss=loss, f_scale=f_scale, prior=prior)


def _depths(fit: Refinement, X: np.ndarray) -> np.ndarray:
    return X @ fit.R[2] + fit.t[2]


def all_errors(model: str, params, R, t, X: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """(N, 2) residuals, projected minus observed (pixels), of every point under a camera."""
    from .camera_models import project_camera_points

    Xc = X @ np.asarray(R).T + t
    with np.errstate(divide="ignore", invalid="ignore"):
        return project_camera_points(model, params, Xc) - uv


def _robust_fit(X, uv, ids, model, start, R, t, options, name, prior=None):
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
    params = start
    robust_stage = True
    while True:
        loss = options.robust_loss if robust_stage else "linear"
        fit = _fit(X, uv, keep, model, params, R, t, loss=loss, f_scale=f_scale, prior=prior)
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
        log.info("photo %s (%s): dropped point %s (reprojection error %.1f px > %.1f px)",
                 name, model, ids[index], errors[worst], thr)
        if keep.sum() < n_min:
            raise FrontexError(
                f"photo {name!r}: after dropping outliers {_ids_text(dropped)} (error over "
                f"{thr:g} px), only {int(keep.sum())} points remain, fewer than the {n_min} needed. "
                "Check those points' ids and pixel positions, or raise --outlier-threshold.")
        robust_stage = True


def _photo_result(name, X, uv, ids, keep, dropped, fit, linear, width, height,
                  image_path, image_id, camera_id, *, sigma=None, param_std=None,
                  num_unknowns=None) -> PhotoCalibration:
    residuals = all_errors(fit.model, fit.params, fit.R, fit.t, X, uv)
    errors = np.linalg.norm(residuals, axis=1)
    used = errors[keep]
    lin_h = np.hstack([X[keep], np.ones((int(keep.sum()), 1))]) @ linear.P.T
    lin_err = np.linalg.norm(lin_h[:, :2] / lin_h[:, 2:3] - uv[keep], axis=1)
    if sigma is None:
        k = num_unknowns if num_unknowns is not None else num_parameters(fit.model)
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
        noise_sigma_px=sigma, dropped=list(dropped),
        param_std=param_std if param_std is not None else fit.param_std)


