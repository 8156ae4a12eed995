"""Per-photo check: the aligned COLMAP camera against the photo's own control points.

Every marked photo gets the reprojection check: the known control coordinates are projected
through its COLMAP camera brought into the control frame and compared with the clicks. A photo
with at least ``dlt_min_points`` marks is also calibrated on its own with the normalised DLT
(refined, zero skew, pinhole) and the two cameras are compared: focal length, principal point,
rotation and centre.

The verdict is the worst of the individual tests:

* reprojection RMS of the COLMAP camera through the control points (the primary test: a camera
  that puts the control points where they were clicked paints the mesh where it belongs);
* each DLT difference (focal %, principal point px, rotation deg, centre as a fraction of the
  camera's distance to its points), when it exceeds its threshold AND is significant: larger than
  ``dlt_significance`` standard deviations of the DLT's own estimate (from the Jacobian of its
  reprojection errors and the click noise). A photo with 7 marks in one corner has a DLT that
  cannot tell its principal point within 100 px; its difference is then reported, not held against
  the photo. The DLT is trusted only when it fits the marks (RMS below
  ``reprojection_suspicious_px``); otherwise the marks disagree among themselves (suspicious).

A single click far off while the others agree is called a mis-click (suspicious), not a bad camera.

Lens distortion: the clicks are undistorted with the COLMAP camera's distortion before the DLT
(a pinhole fit to distorted clicks would bias its focal length); focal length, principal point and
pose of the DLT stay independent of COLMAP's.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pycolmap
from scipy.stats import chi2

from ..calibration.calibrate import calibrate_photo
from ..cameras.view import View, make_view, project_points
from ..config.options import CalibrateOptions, CheckOptions
from ..errors import FrontexError
from ..progress import log

VERDICTS = ("ok", "suspicious", "failed")


@dataclass
class PhotoCheck:
    """The verdict on one photo.

    Attributes:
        name: image name as in the COLMAP model.
        verdict: "ok", "suspicious" or "failed".
        reasons: why (for "ok", one line summing up the figures).
        notes: remarks that did not change the verdict (e.g. a DLT difference within its uncertainty).
        figures: the measured numbers (see ``docs/check.md``).
        point_errors_px: point id -> distance (px) between the click and the projection of the
            known point through the aligned COLMAP camera.
        excluded: point id -> why that mark was not used in the figures.
        dlt_view: the photo's own DLT camera (control frame), when computed.
    """

    name: str
    verdict: str
    reasons: list[str]
    notes: list[str]
    figures: dict[str, float | int | str | None]
    point_errors_px: dict[str, float] = field(default_factory=dict)
    excluded: dict[str, str] = field(default_factory=dict)
    dlt_view: View | None = None

    @property
    def failed(self) -> bool:
        return self.verdict == "failed"


@dataclass
class DLTComparison:
    """The photo's own DLT camera against the aligned COLMAP camera.

    Attributes:
        view: the DLT camera (pinhole, control frame).
        diffs: group -> difference vector, COLMAP minus DLT: "focal" (px, 1 or 2 values),
            "pp" (2,) px, "rotation" (3,) rotation vector of R_colmap R_dlt^T (rad), "centre" (3,).
        cov_unit: group -> covariance block of the DLT's estimate for unit click noise.
        rms_px: the DLT camera's reprojection RMS on the (undistorted) marks.
        sigma_px: click noise per coordinate estimated from the DLT residuals.
    """

    view: View
    diffs: dict[str, np.ndarray]
    cov_unit: dict[str, np.ndarray]
    rms_px: float
    sigma_px: float


@dataclass
class PhotoMeasurement:
    """Everything measured on one photo, before the verdict."""

    name: str
    figures: dict
    point_errors_px: dict[str, float]
    excluded: dict[str, str]
    misclicks: list[tuple[str, float]]
    behind: list[str]
    dlt: DLTComparison | None


def rotation_angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """Angle (degrees) of the rotation Ra Rb^T."""
    c = (np.trace(Ra @ Rb.T) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def _rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle, rad) of a rotation matrix."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_rotvec()


def _exp(w: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(w).as_matrix()


def undistort_pixels(camera: pycolmap.Camera, uv: np.ndarray) -> np.ndarray:
    """(N, 2) pixels with the camera's lens distortion removed (same focal length and principal
    point): ``K [cam_from_img(uv); 1]``. Identity for pinhole models."""
    if camera.model.name in ("SIMPLE_PINHOLE", "PINHOLE") or len(uv) == 0:
        return np.asarray(uv, dtype=np.float64).copy()
    xy = np.asarray(camera.cam_from_img(np.ascontiguousarray(uv, dtype=np.float64)), dtype=np.float64)
    K = np.asarray(camera.calibration_matrix(), dtype=np.float64)
    return xy.reshape(-1, 2) @ K[:2, :2].T + K[:2, 2]


def measure_photo(
    name: str,
    camera: pycolmap.Camera,
    cam_from_control: pycolmap.Rigid3d,
    marks: dict[str, np.ndarray],
    known: dict[str, np.ndarray],
    options: CheckOptions,
    exclude: dict[str, str] | None = None,
) -> PhotoMeasurement:
    """Measure one photo's aligned COLMAP camera against its marks (and its own DLT).

    Args:
        name: photo name.
        camera: its COLMAP camera (intrinsics, distortion; the photo size comes from here).
        cam_from_control: its COLMAP pose brought into the control frame.
        marks: point id -> (2,) clicked pixel (COLMAP convention).
        known: point id -> (3,) known coordinates, control frame.
        options: thresholds (the mis-click rule, dlt_min_points).
        exclude: point id -> reason, marks to leave out (alignment outliers).
    """
    exclude = dict(exclude or {})
    excluded = {p: exclude[p] for p in marks if p in exclude}
    for p in marks:
        if p not in known and p not in excluded:
            excluded[p] = "no known coordinates"
    ids = [p for p in marks if p not in excluded]
    figures: dict = {"n_marks": len(marks), "n_used": len(ids), "rms_px": None, "max_px": None}
    if not ids:
        return PhotoMeasurement(name, figures, {}, excluded, [], [], None)

    view = View(name=name, camera=camera, cam_from_world=cam_from_control)
    X = np.stack([np.asarray(known[p], dtype=np.float64) for p in ids])
    uv = np.stack([np.asarray(marks[p], dtype=np.float64) for p in ids])
    pred, in_front = project_points(view, X)
    err = np.linalg.norm(pred - uv, axis=1)
    err = np.where(in_front & np.isfinite(err), err, np.inf)
    point_errors = {p: float(e) for p, e in zip(ids, err)}
    finite = np.isfinite(err)
    behind = [p for p, ok in zip(ids, finite) if not ok]
    # A single click far off while the others agree: the click (or that point's coordinates) is
    # wrong, not the camera.
    misclick = np.zeros(len(ids), dtype=bool)
    if finite.sum() >= 4:
        med = float(np.median(err[finite]))
        misclick = finite & (err > max(options.reprojection_failed_px, options.outlier_threshold * med))
    misclicks = [(p, float(e)) for p, e, m in zip(ids, err, misclick) if m]
    for p, e in misclicks:
        excluded[p] = f"{e:.1f} px off while the other marks agree (mis-click?)"
    good = finite & ~misclick
    figures.update(n_used=int(good.sum()))
    if np.any(good):
        figures.update(rms_px=float(np.sqrt(np.mean(err[good] ** 2))), max_px=float(err[good].max()))
    dlt = None
    if good.sum() >= options.dlt_min_points:
        dlt = _dlt(name, camera, view, X[good], uv[good], figures)
    else:
        figures["dlt_note"] = (f"{int(good.sum())} usable marks: reprojection check only "
                               f"(the DLT needs {options.dlt_min_points})")
    return PhotoMeasurement(name, figures, point_errors, excluded, misclicks, behind, dlt)


def _project_pinhole(theta: np.ndarray, n_focal: int, X: np.ndarray, R0: np.ndarray) -> np.ndarray:
    """Pinhole projection with parameters [focal(s), cx, cy, rotation vector (3), centre (3)];
    the rotation vector perturbs R0 on the left. Returns (N, 2)."""
    f = theta[:n_focal]
    fx, fy = (f[0], f[0]) if n_focal == 1 else (f[0], f[1])
    cx, cy = theta[n_focal:n_focal + 2]
    R = _exp(theta[n_focal + 2:n_focal + 5]) @ R0
    Xc = (X - theta[n_focal + 5:n_focal + 8]) @ R.T
    return np.stack([fx * Xc[:, 0] / Xc[:, 2] + cx, fy * Xc[:, 1] / Xc[:, 2] + cy], axis=1)


def _dlt_covariance(view: View, X: np.ndarray, n_focal: int) -> dict[str, np.ndarray]:
    """Covariance blocks of the DLT camera's parameters for unit click noise: (J^T J)^-1 with J
    the Jacobian of the 2N projections (central differences; a handful of parameters)."""
    cam = view.camera
    focal = [cam.focal_length_x] if n_focal == 1 else [cam.focal_length_x, cam.focal_length_y]
    theta0 = np.concatenate([focal, [cam.principal_point_x, cam.principal_point_y], np.zeros(3), view.center])
    scale = float(np.mean(np.linalg.norm(X - view.center, axis=1)))
    steps = np.concatenate([np.full(n_focal, 1e-4 * focal[0]), [1e-2, 1e-2], np.full(3, 1e-6),
                            np.full(3, 1e-6 * scale)])
    J = np.empty((2 * len(X), len(theta0)))
    for j, h in enumerate(steps):
        d = np.zeros_like(theta0)
        d[j] = h
        J[:, j] = ((_project_pinhole(theta0 + d, n_focal, X, view.R)
                    - _project_pinhole(theta0 - d, n_focal, X, view.R)) / (2 * h)).ravel()
    cov = np.linalg.pinv(J.T @ J)
    groups = {"focal": slice(0, n_focal), "pp": slice(n_focal, n_focal + 2),
              "rotation": slice(n_focal + 2, n_focal + 5), "centre": slice(n_focal + 5, n_focal + 8)}
    return {g: cov[s, s] for g, s in groups.items()}


def _dlt(name: str, camera: pycolmap.Camera, colmap_view: View, X: np.ndarray, uv: np.ndarray,
         figures: dict) -> DLTComparison | None:
    """Calibrate the photo alone (DLT + refinement) and measure its differences from COLMAP's."""
    uv_und = undistort_pixels(camera, uv)
    # Undistorting moves marks near the border outward, possibly off the photo, which the
    # calibration refuses as a typing error. A pixel shift only moves the principal point, so
    # calibrate shifted marks in a frame that holds them all and shift the principal point back.
    offset = np.maximum(0.0, 1.0 - uv_und.min(axis=0))
    shifted = uv_und + offset
    size = np.maximum([camera.width, camera.height], np.ceil(shifted.max(axis=0) + 1)).astype(int)
    # Square pixels when COLMAP assumes them (one focal parameter): fewer unknowns, a steadier DLT.
    n_focal = len(camera.focal_length_idxs())
    model = "SIMPLE_PINHOLE" if n_focal == 1 else "PINHOLE"
    try:
        calib = calibrate_photo(X, shifted, int(size[0]), int(size[1]),
                                options=CalibrateOptions(camera_model=model), name=name)
    except FrontexError as exc:
        # e.g. the photo's control points are coplanar: the DLT cannot be used, which says nothing
        # about the COLMAP camera.
        figures["dlt_note"] = f"DLT not possible: {exc}"
        log.debug("%s: DLT not possible: %s", name, exc)
        return None
    params = np.array(calib.view.camera.params, dtype=np.float64)
    params[list(calib.view.camera.principal_point_idxs())] -= offset
    dlt = make_view(name, model, int(camera.width), int(camera.height), params, calib.view.R, calib.view.t)
    pred, in_front = project_points(dlt, X)
    if not np.all(in_front):
        # The refined DLT camera has some of the photo's points behind it: with few marks the
        # linear solution can flip; it says nothing about the COLMAP camera.
        figures["dlt_note"] = (f"DLT not usable: {int(np.sum(~in_front))} of the {len(X)} marked points "
                               "are behind its camera (too few or badly spread marks for a stable DLT)")
        return None
    res = (pred - uv_und).ravel()
    rms = float(np.sqrt(np.mean(np.sum((pred - uv_und) ** 2, axis=1))))
    dof = 2 * len(X) - (n_focal + 8)
    sigma = float(np.sqrt(np.sum(res ** 2) / dof)) if dof > 0 and np.isfinite(rms) else float("nan")

    f_colmap = np.array([camera.focal_length_x] if n_focal == 1 else [camera.focal_length_x, camera.focal_length_y])
    f_dlt = np.array([dlt.camera.focal_length_x] if n_focal == 1
                     else [dlt.camera.focal_length_x, dlt.camera.focal_length_y])
    pp_colmap = np.array([camera.principal_point_x, camera.principal_point_y])
    pp_dlt = np.array([dlt.camera.principal_point_x, dlt.camera.principal_point_y])
    diffs = {"focal": f_colmap - f_dlt, "pp": pp_colmap - pp_dlt,
             "rotation": _rotvec(colmap_view.R @ dlt.R.T), "centre": colmap_view.center - dlt.center}
    distance = float(np.mean(np.linalg.norm(X - dlt.center, axis=1)))
    figures.update(
        focal_colmap_px=float(f_colmap.mean()), focal_dlt_px=float(f_dlt.mean()),
        focal_diff_pct=float(100.0 * (f_colmap.mean() - f_dlt.mean()) / f_dlt.mean()),
        pp_diff_px=float(np.linalg.norm(diffs["pp"])),
        rotation_diff_deg=rotation_angle_deg(colmap_view.R, dlt.R),
        centre_distance=float(np.linalg.norm(diffs["centre"])),
        centre_distance_rel=float(np.linalg.norm(diffs["centre"]) / distance),
        dlt_rms_px=rms, dlt_noise_px=sigma)
    cov = _dlt_covariance(dlt, X, n_focal) if np.isfinite(rms) else {}
    return DLTComparison(view=dlt, diffs=diffs, cov_unit=cov, rms_px=rms, sigma_px=sigma)


def _significance_limit(k: float, dof: int) -> float:
    """The Mahalanobis distance with the same tail probability in `dof` dimensions as k sigma in one."""
    return float(np.sqrt(chi2.ppf(chi2.cdf(k * k, 1), dof)))


def judge_photo(m: PhotoMeasurement, options: CheckOptions, sigma_ref_px: float | None = None) -> PhotoCheck:
    """The verdict on a measured photo.

    Args:
        m: the measurement.
        options: thresholds.
        sigma_ref_px: click noise per coordinate typical of this control file (the median of the
            photos' DLT estimates); a photo's own estimate from a few points can be far too small,
            so its DLT uncertainty uses at least this.
    """
    items: list[tuple[int, str]] = []
    notes: list[str] = []
    f = dict(m.figures)

    def test(value: float, suspicious: float, failed: float, text: str, significant: bool = True,
             uncertainty: str = "", cap: int = 2) -> None:
        severity = 2 if value > failed else 1 if value > suspicious else 0
        if severity and not significant:
            notes.append(f"{text}: above the threshold but within the DLT's own uncertainty ({uncertainty}"
                         + (f"; only {f['n_used']} marks" if f["n_used"] < options.dlt_verdict_min_points else "")
                         + ")")
        elif severity > cap:
            items.append((cap, f"{text} (above {failed:g}, but the COLMAP camera fits the marks: "
                               "suspicious, not failed)"))
        elif severity:
            items.append((severity, f"{text} ({'failed' if severity == 2 else 'suspicious'} above "
                                    f"{failed if severity == 2 else suspicious:g})"))

    if m.behind:
        items.append((2, f"control point(s) {', '.join(m.behind)} behind the COLMAP camera "
                         "(pose flipped or wrong)"))
    for p, e in m.misclicks:
        items.append((1, f"mark of {p} is {e:.1f} px from the projection of its known point while the "
                         "other marks agree: mis-clicked, or mistyped coordinates"))
    if f.get("rms_px") is None and not m.behind:
        items.append((1, "no usable marks"))
    elif f.get("rms_px") is not None:
        rms = f["rms_px"]
        test(rms, options.reprojection_suspicious_px, options.reprojection_failed_px,
             f"control points reproject {rms:.1f} px RMS through the COLMAP camera")

    d = m.dlt
    if d is not None and not d.rms_px <= options.reprojection_suspicious_px:
        text = (f"the photo's own DLT fits its marks to only {d.rms_px:.1f} px RMS: the marks or "
                "their coordinates disagree among themselves; DLT comparison not used")
        if f["n_used"] < options.dlt_verdict_min_points:
            # A DLT from 6-7 marks (1-3 redundant equations) can fail to fit them on its own.
            notes.append(text + f" (only {f['n_used']} marks: not held against the photo)")
        else:
            items.append((1, text))
    elif d is not None:
        sigma = max(d.sigma_px if np.isfinite(d.sigma_px) else 0.0, sigma_ref_px or 0.0)
        z = {}
        for g, diff in d.diffs.items():
            cov = sigma ** 2 * d.cov_unit[g]
            z[g] = float(np.sqrt(max(diff @ np.linalg.pinv(cov) @ diff, 0.0))) if sigma > 0 else np.inf
        sig = {g: z[g] > _significance_limit(options.dlt_significance, len(d.diffs[g])) for g in z}
        if f["n_used"] < options.dlt_verdict_min_points:
            # Linearised uncertainties are not to be trusted with so few redundant equations.
            sig = dict.fromkeys(sig, False)
        f_dlt = f["focal_dlt_px"]
        std = {"focal": 100.0 * sigma * float(np.sqrt(np.mean(np.diag(d.cov_unit["focal"])))) / f_dlt,
               "pp": sigma * float(np.sqrt(np.max(np.linalg.eigvalsh(d.cov_unit["pp"])))),
               "rotation": float(np.degrees(sigma * np.sqrt(np.max(np.linalg.eigvalsh(d.cov_unit["rotation"]))))),
               "centre": sigma * float(np.sqrt(np.max(np.linalg.eigvalsh(d.cov_unit["centre"]))))}
        distance = f["centre_distance"] / f["centre_distance_rel"] if f["centre_distance_rel"] else np.inf
        # When the COLMAP camera reprojects the marks well, a camera that differs from it and fits
        # them too says more about the ambiguity of this photo's marks than about COLMAP: worth a
        # look (suspicious), not a reason to drop the photo.
        cap = 1 if (f.get("rms_px") is not None and f["rms_px"] <= options.reprojection_suspicious_px) else 2
        f.update(focal_dlt_std_pct=std["focal"], pp_dlt_std_px=std["pp"], rotation_dlt_std_deg=std["rotation"],
                 centre_dlt_std_rel=std["centre"] / distance,
                 focal_z=z["focal"], pp_z=z["pp"], rotation_z=z["rotation"], centre_z=z["centre"])
        test(abs(f["focal_diff_pct"]), options.focal_suspicious_pct, options.focal_failed_pct,
             f"focal length {f['focal_colmap_px']:.0f} px vs {f_dlt:.0f} px from the DLT "
             f"({f['focal_diff_pct']:+.1f}%)", sig["focal"], f"+-{std['focal']:.2g}%", cap)
        test(f["pp_diff_px"], options.principal_point_suspicious_px, options.principal_point_failed_px,
             f"principal point {f['pp_diff_px']:.0f} px from the DLT's", sig["pp"], f"+-{std['pp']:.2g} px", cap)
        test(f["rotation_diff_deg"], options.rotation_suspicious_deg, options.rotation_failed_deg,
             f"rotation {f['rotation_diff_deg']:.2f} deg from the DLT's", sig["rotation"],
             f"+-{std['rotation']:.2g} deg", cap)
        test(f["centre_distance_rel"], options.centre_suspicious_rel, options.centre_failed_rel,
             f"camera centre {f['centre_distance']:.3g} control units ({100 * f['centre_distance_rel']:.1f}% "
             "of its distance to the points) from the DLT's", sig["centre"],
             f"+-{100 * std['centre'] / distance:.2g}%", cap)

    verdict = VERDICTS[max((s for s, _ in items), default=0)]
    reasons = [text for _, text in sorted(items, key=lambda item: -item[0])]
    if not reasons:
        summary = f"reprojection {f['rms_px']:.2f} px RMS"
        if d is not None:
            summary += (f"; DLT agrees: focal {f['focal_diff_pct']:+.2f}%, rotation "
                        f"{f['rotation_diff_deg']:.2f} deg, principal point {f['pp_diff_px']:.1f} px, "
                        f"centre {100 * f['centre_distance_rel']:.1f}%")
        else:
            summary += f" ({f.get('dlt_note', 'no DLT')})"
        reasons = [summary]
    return PhotoCheck(m.name, verdict, reasons, notes, f, m.point_errors_px, m.excluded,
                      d.view if d is not None else None)


def reference_sigma(measurements: list[PhotoMeasurement], options: CheckOptions) -> float | None:
    """Median click noise over the photos whose DLT fits their marks (None without any)."""
    s = [m.dlt.sigma_px for m in measurements
         if m.dlt is not None and m.dlt.rms_px <= options.reprojection_suspicious_px and np.isfinite(m.dlt.sigma_px)]
    return float(np.median(s)) if s else None
