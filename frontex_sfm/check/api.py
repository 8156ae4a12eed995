"""``check()``: COLMAP cameras against surveyed control points, and the alignment to their frame.

Steps: the control frame of the photos (frame.py: triangulation of the control points with the
COLMAP cameras, robust similarity control_from_colmap, refined on the reprojection of the known
points, outlier points) -> every marked photo checked against its marks in the control frame
(reprojection, and its own DLT when it has enough marks; compare.py).

One bad photo must not spoil the verdict on the others: the frame's fit is robust (a bad photo's
marks weigh little), and the photos that fail are dropped from the frame and all photos judged
again, until the failed set stops changing (at most MAX_ROUNDS rounds), so a failed photo takes
no part in the frame that judges the others, and is itself judged against a frame made without
it. With ``leave_one_out`` every photo is judged against a frame fitted without it (measured on
the survey scene of issue 10, 40 scenes with 3 bad photos: a good photo's RMS stays within 20% of
its RMS without bad photos in 27 scenes with the default, 8 with leave-one-out, 14 before: the
out-of-sample figure moves with the frame's own noise, which grows as photos are left out).
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pycolmap
from pydantic import ValidationError

from ..cameras.colmap_source import read_reconstruction, views_from_reconstruction
from ..cameras.view import View
from ..config.options import CheckOptions
from ..errors import FrontexError
from ..progress import log
from .align import Alignment
from .compare import PhotoCheck, judge_photo, measure_photo, reference_sigma
from .frame import fit_frame


@dataclass
class ControlPointResult:
    """One control point.

    Attributes:
        id: point id.
        known: (3,) known coordinates, control frame (None when the file gives none).
        triangulated: (3,) position from the COLMAP cameras, COLMAP frame (None if not triangulated).
        aligned: (3,) the triangulated position mapped into the control frame.
        residual: |aligned - known|, control units (None if not triangulated).
        outlier: True when the alignment flags this point (mistyped coordinate or mis-clicked mark).
        n_views: rays used in the triangulation; n_marked: registered photos it is marked in.
        status: "ok" or why it was not triangulated.
        reprojection_px: median distance (px) between its marks and its known position through
            the aligned cameras of the final frame (None without known coordinates or marks).
    """

    id: str
    known: np.ndarray | None
    triangulated: np.ndarray | None
    aligned: np.ndarray | None
    residual: float | None
    outlier: bool
    n_views: int
    n_marked: int
    status: str
    reprojection_px: float | None = None


@dataclass
class CheckResult:
    """Everything the check found; see ``docs/check.md`` for the JSON layout.

    Attributes:
        sim3: control_from_colmap, ``X_control = s R X_colmap + t``.
        points: per control point.
        photos: per marked, registered photo, in COLMAP image order.
        unchecked: registered photos with no marks (kept, but not checked).
        unmatched: photos named in the control file that are not in the COLMAP model.
        reconstruction: the COLMAP model as read (COLMAP frame; never modified).
        alignment: the fit's statistics (threshold, median, extent, rms).
        rejected_rays: (point id, photo, px) rays left out of a triangulation as inconsistent.
        excluded_photos: photos left out of the final triangulation (failed in the first pass).
        sources: where the inputs came from (for the report).
    """

    sim3: pycolmap.Sim3d
    points: list[ControlPointResult]
    photos: list[PhotoCheck]
    unchecked: list[str]
    unmatched: list[str]
    options: CheckOptions
    reconstruction: pycolmap.Reconstruction
    alignment: Alignment
    rejected_rays: list[tuple[str, str, float]] = field(default_factory=list)
    excluded_photos: list[str] = field(default_factory=list)
    sources: dict[str, str] = field(default_factory=dict)

    @property
    def any_failed(self) -> bool:
        return any(p.verdict == "failed" for p in self.photos)

    @property
    def failed(self) -> list[str]:
        """Names of the failed photos."""
        return [p.name for p in self.photos if p.verdict == "failed"]

    def photo(self, name: str) -> PhotoCheck:
        for p in self.photos:
            if p.name == name:
                return p
        raise KeyError(name)

    @property
    def outliers(self) -> list[str]:
        """Ids of the control points flagged as alignment outliers."""
        return [p.id for p in self.points if p.outlier]

    def aligned_reconstruction(self) -> pycolmap.Reconstruction:
        """A copy of the COLMAP model transformed into the control frame (cameras and points)."""
        rec = pycolmap.Reconstruction(self.reconstruction)
        rec.transform(self.sim3)
        return rec

    def to_json(self) -> dict[str, Any]:
        from .report import result_to_json

        return result_to_json(self)

    def write(self, output_dir: str | Path) -> dict[str, Path]:
        """Write ``check.json`` and ``report.html`` into output_dir (created); returns their paths."""
        from .report import write_report

        return write_report(self, output_dir)

    def write_aligned(self, out_dir: str | Path) -> Path:
        """Write the aligned model (COLMAP binary) into out_dir; see :func:`write_aligned_model`."""
        return write_aligned_model(self, out_dir)


def _options(options: CheckOptions | None, overrides: dict[str, Any]) -> CheckOptions:
    base = options if options is not None else CheckOptions()
    if not overrides:
        return base
    try:
        return CheckOptions(**{**base.model_dump(), **overrides})
    except ValidationError as exc:
        problems = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())
        raise FrontexError(f"check options: {problems}. Valid options: "
                           f"{', '.join(CheckOptions.model_fields)}.") from None


def _load_control(control) -> tuple[dict[str, np.ndarray], dict[str, dict[str, np.ndarray]], str]:
    """Known points and marks (photo name -> {id -> uv}) from a file or a Correspondences."""
    if isinstance(control, (str, Path)):
        from ..cameras.correspondences import load_correspondences

        control = load_correspondences(control)
    points = {str(k): np.asarray(v, dtype=np.float64).reshape(3) for k, v in control.points.items()}
    marks: dict[str, dict[str, np.ndarray]] = {}
    for photo in control.photos:
        entry = marks.setdefault(str(photo.name), {})
        for k, uv in photo.observations.items():
            entry[str(k)] = np.asarray(uv, dtype=np.float64).reshape(2)
    source = str(getattr(control, "source", "") or "control points")
    return points, marks, source


def _match_names(marks: dict[str, dict], views: list[View], source: str,
                 colmap_source: str) -> tuple[dict[str, dict], list[str]]:
    """Map the control file's photo names onto the model's: exact names, else a unique match of
    the file name without folders (COLMAP names may carry sub-folders)."""
    names = {v.name for v in views}
    by_base: dict[str, list[str]] = {}
    for n in names:
        by_base.setdefault(Path(n).name, []).append(n)
    matched: dict[str, dict] = {}
    unmatched: list[str] = []
    for name, m in marks.items():
        if name in names:
            target = name
        elif len(by_base.get(Path(name).name, [])) == 1:
            target = by_base[Path(name).name][0]
            log.info("control photo %s matched to COLMAP image %s", name, target)
        else:
            unmatched.append(name)
            continue
        matched.setdefault(target, {}).update(m)
    if unmatched:
        log.warning("%d photo(s) of %s are not registered in the COLMAP model, not checked: %s",
                    len(unmatched), source, ", ".join(unmatched[:10]) + (" ..." if len(unmatched) > 10 else ""))
    if not matched:
        examples = ", ".join(sorted(names)[:3])
        raise FrontexError(
            f"{source}: none of its {len(marks)} photo(s) ({', '.join(list(marks)[:3])}...) is a "
            f"registered image of the COLMAP model {colmap_source} (its images are named like "
            f"{examples}). Name the photos in the control file exactly as in the COLMAP model.")
    return matched, unmatched


#: Rounds of "leave the failed photos out of the frame, judge every photo again".
MAX_ROUNDS = 5


def _judge_all(views: list[View], failed: set[str], point_ids: list[str], points: dict[str, np.ndarray],
               marks: dict[str, dict], options: CheckOptions, source: str):
    """One round: the frame of the photos not failed; every marked photo judged against it (a
    failed photo is not in it), or with ``options.leave_one_out`` against a frame fitted without
    that photo."""
    good = [v for v in views if v.name not in failed]
    base = fit_frame(good, point_ids, points, marks, options, source)
    measured = []
    for view in views:
        if view.name not in marks:
            continue
        frame = base
        if view.name not in failed and options.leave_one_out:
            others = [v for v in good if v.name != view.name]
            try:
                frame = fit_frame(others, point_ids, points, marks, options, source, start=base.sim3)
            except FrontexError as exc:
                log.info("%s: no frame without this photo (%s); judged against the frame it is in",
                         view.name, exc)
        m = measure_photo(view.name, view.camera, frame.sim3.transform_camera_world(view.cam_from_world),
                          marks[view.name], points, options, exclude=frame.outliers)
        m.figures["frame_photos"] = len(frame.photos)
        measured.append(m)
    sigma = reference_sigma(measured, options)
    return base, [judge_photo(m, options, sigma) for m in measured]


def check(
    colmap: str | Path | pycolmap.Reconstruction,
    control,
    options: CheckOptions | None = None,
    output_dir: str | Path | None = None,
    write_aligned: str | Path | None = None,
    **overrides: Any,
) -> CheckResult:
    """Check a COLMAP model's cameras against control points and align it to their frame.

    Args:
        colmap: a COLMAP sparse model folder or a ``pycolmap.Reconstruction`` (not modified).
        control: a control-point file (YAML or CSV, as for ``frontex calibrate``) or a loaded
            ``Correspondences``; photos named as in the COLMAP model.
        options: thresholds (CheckOptions); ``overrides`` replace single fields.
        output_dir: when given, ``check.json`` and ``report.html`` are written there.
        write_aligned: when given, the model transformed into the control frame is written there.

    Raises:
        FrontexError: unreadable inputs, no photo in common, fewer than 3 triangulated control
            points, or collinear ones.
    """
    options = _options(options, overrides)
    if write_aligned is not None and not isinstance(colmap, pycolmap.Reconstruction):
        _refuse_input_folder(Path(write_aligned), Path(colmap))
    if isinstance(colmap, pycolmap.Reconstruction):
        rec, colmap_source = colmap, "COLMAP model"
    else:
        rec, colmap_source = read_reconstruction(colmap), str(colmap)
    points, marks, source = _load_control(control)
    views = views_from_reconstruction(rec)
    if not views:
        raise FrontexError(f"{colmap_source}: the COLMAP model has no registered images.")
    marks, unmatched = _match_names(marks, views, source, colmap_source)
    point_ids = sorted({p for m in marks.values() for p in m if p in points} | set(points))

    # Judge, drop the failed photos from the frames, judge again, until the failed set settles: a
    # failed photo then takes no part in the frame that judges any other photo.
    exclude: set[str] = set()
    n_marked = sum(v.name in marks for v in views)
    for round_ in range(MAX_ROUNDS):
        base, photos = _judge_all(views, exclude, point_ids, points, marks, options, source)
        failed = {p.name for p in photos if p.verdict == "failed"}
        # Stop when settled, or when every photo failed (nothing left to fit a frame to).
        if failed == exclude or len(failed) >= n_marked or round_ == MAX_ROUNDS - 1:
            break
        exclude = failed
    tri, alignment, ids = base.tri, base.alignment, base.ids
    if len(ids) == 3:
        log.warning("%s: only 3 control points are triangulated (%s): the alignment fits them without "
                    "redundancy, so nothing checks it (a mistyped coordinate or a mis-clicked mark "
                    "cannot be found). Add control points for a checked alignment.", source, ", ".join(ids))

    index = {p: k for k, p in enumerate(ids)}
    aligned_all = np.asarray(alignment.sim3 * np.ascontiguousarray(np.nan_to_num(tri.X)), dtype=np.float64)
    results = []
    for i, p in enumerate(point_ids):
        k = index.get(p)
        results.append(ControlPointResult(
            id=p, known=points.get(p), triangulated=tri.X[i].copy() if tri.ok[i] else None,
            aligned=aligned_all[i] if tri.ok[i] else None,
            residual=float(alignment.residuals[k]) if k is not None else None,
            outlier=p in base.outliers,
            n_views=int(tri.n_views[i]), n_marked=int(tri.n_marked[i]), status=tri.status[i],
            reprojection_px=base.point_px.get(p)))
    unchecked = [v.name for v in views if v.name not in marks]
    result = CheckResult(
        sim3=alignment.sim3, points=results, photos=photos, unchecked=unchecked, unmatched=unmatched,
        options=options, reconstruction=rec, alignment=alignment, rejected_rays=tri.rejected,
        excluded_photos=sorted(exclude), sources={"colmap": colmap_source, "control": source})
    counts = {v: sum(p.verdict == v for p in photos) for v in ("ok", "suspicious", "failed")}
    log.info("check: scale %.6g, %d control points aligned (%d outliers), residual RMS %.3g; photos: "
             "%d ok, %d suspicious, %d failed, %d without marks", alignment.sim3.scale, len(ids),
             int(alignment.outlier.sum()), alignment.rms, counts["ok"], counts["suspicious"],
             counts["failed"], len(unchecked))
    if output_dir is not None:
        result.write(output_dir)
    if write_aligned is not None:
        result.write_aligned(write_aligned)
    return result


def _refuse_input_folder(out_dir: Path, colmap_dir: Path) -> None:
    if colmap_dir.exists() and out_dir.exists() and out_dir.resolve() == colmap_dir.resolve():
        raise FrontexError(f"--write-aligned {out_dir}: that is the input COLMAP model; choose "
                           "another folder (the input is never overwritten).")


def write_aligned_model(result: CheckResult, out_dir: str | Path) -> Path:
    """Write the model in the control frame as COLMAP binary files into out_dir.

    The files are written into a temporary folder next to out_dir, then moved into place one by
    one (no half-written model). Refuses to write into the folder the model was read from.
    """
    out_dir = Path(out_dir)
    src = result.sources.get("colmap")
    if src:
        _refuse_input_folder(out_dir, Path(src))
    out_dir.mkdir(parents=True, exist_ok=True)
    rec = result.aligned_reconstruction()
    tmp = Path(tempfile.mkdtemp(prefix=".aligned-", dir=out_dir.parent))
    try:
        rec.write(str(tmp))
        for f in sorted(tmp.iterdir()):
            os.replace(f, out_dir / f.name)
        from ..outputs import write_marker

        write_marker(out_dir)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    log.info("aligned COLMAP model (control frame) written to %s", out_dir)
    return out_dir


def apply_to_views(views: list[View], result: CheckResult, *, align: bool, on_failed: str) -> list[View]:
    """Use a check's verdicts (and frame) on the views of a texturing run.

    Args:
        views: the photos (COLMAP frame), e.g. from ``views_from_reconstruction``.
        result: the check of the same COLMAP model.
        align: when True, the returned views map control-frame points: with the similarity
            ``X_ctrl = s R_s X + t_s`` and a COLMAP pose ``(R, t)``, the new pose is
            ``R' = R R_s^T``, ``t' = s t - R' t_s`` (the camera frame is scaled by s, which leaves
            every pixel projection unchanged).
        on_failed: "skip" drops the failed photos (logged), "stop" raises FrontexError naming them.

    Returns:
        New View objects (the inputs are not modified); suspicious and unchecked photos are kept.
    """
    if on_failed not in ("skip", "stop"):
        raise FrontexError(f"on_failed must be 'skip' or 'stop', not {on_failed!r}.")
    failed = set(result.failed)
    present_failed = [v.name for v in views if v.name in failed]
    if present_failed and on_failed == "stop":
        reasons = "; ".join(f"{n}: {result.photo(n).reasons[0]}" for n in present_failed)
        raise FrontexError(f"{len(present_failed)} photo(s) failed the control-point check: {reasons}. "
                           "Fix or remove them, loosen the thresholds, or set on_failed to 'skip'.")
    if present_failed:
        log.warning("leaving out %d photo(s) that failed the control-point check: %s",
                    len(present_failed), ", ".join(present_failed))
    out = []
    for view in views:
        if view.name in failed:
            continue
        pose = result.sim3.transform_camera_world(view.cam_from_world) if align else view.cam_from_world
        out.append(dataclasses.replace(view, cam_from_world=pose, extra=dict(view.extra)))
    return out
