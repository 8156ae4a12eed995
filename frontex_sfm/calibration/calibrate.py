"""Calibration of a whole correspondences file.

Every photo on its own (photo.py), then the photos that share a camera (``camera`` key, or
``share_camera``) refined together (groups.py); photos that cannot be calibrated are listed with
the reason, the others are kept (``strict``: all or nothing).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..cameras.correspondences import Correspondences, load_correspondences, photo_size
from ..cameras.view import View
from ..config.options import CalibrateOptions
from ..errors import FrontexError
from ..progress import log
from .groups import camera_groups, refine_groups
from .names import image_names
from .photo import PhotoCalibration, PhotoFailure, SharedCamera, calibrate_photo

__all__ = ["CalibrationResult", "PhotoCalibration", "PhotoFailure", "SharedCamera", "calibrate",
           "calibrate_photo", "format_table"]


@dataclass
class CalibrationResult:
    """The photos of a correspondences file, calibrated (see :func:`calibrate`).

    Attributes:
        photos: the calibrated photos, file order; failed: those that could not be calibrated.
        image_root: the images folder the COLMAP image names are relative to (absolute).
        cameras: the COLMAP cameras, one per photo or per shared camera.
    """

    photos: list[PhotoCalibration]
    correspondences: Correspondences
    options: CalibrateOptions
    failed: list[PhotoFailure] = field(default_factory=list)
    image_root: Path | None = None
    cameras: list[SharedCamera] = field(default_factory=list)

    @property
    def views(self) -> list[View]:
        return [p.view for p in self.photos]

    def to_reconstruction(self):
        """A pycolmap.Reconstruction: one camera per photo or shared camera, posed images,
        control points as points3D."""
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
        """The per-photo summary table as text (and the photos that failed)."""
        return format_table(self)


def calibrate(correspondences: str | Path | Correspondences, options: CalibrateOptions | None = None,
              output_dir: str | Path | None = None, *, images: str | Path | None = None,
              **option_overrides) -> CalibrationResult:
    """Calibrate every photo of a correspondences file (or a loaded :class:`Correspondences`).

    Args:
        correspondences: a YAML/CSV file (see docs/correspondences.md) or a loaded object.
        options: CalibrateOptions; keyword overrides (e.g. ``camera_model="OPENCV"``,
            ``robust=True``, ``share_camera=True``) are applied on top.
        output_dir: when given, the COLMAP model and calibration.json are written there
            (atomically), with the photos that could be calibrated.
        images: the images folder the COLMAP image names are relative to; default: the
            correspondence file's folder when every photo path is relative and inside it, else
            the photos' common folder (see names.py).

    Returns:
        The result; ``result.failed`` lists the photos that could not be calibrated.

    Raises:
        FrontexError: no photo could be calibrated, or (``strict``) any could not, listing every
            such photo with its points and the reason; a photo outside ``images``; photos sharing
            a camera with different sizes. Nothing is written then.
    """
    if not isinstance(correspondences, Correspondences):
        correspondences = load_correspondences(correspondences)
    base = options.model_dump() if options is not None else {}
    options = CalibrateOptions(**{**base, **option_overrides})
    if not correspondences.photos:
        raise FrontexError(f"{correspondences.source}: no photos to calibrate.")
    root, names = image_names(correspondences, images)
    photos: list[PhotoCalibration] = []
    failed: list[PhotoFailure] = []
    sizes: dict[str, tuple[int, int]] = {}
    size_errors: dict[str, FrontexError] = {}
    for photo in correspondences.photos:
        try:
            sizes[photo.name] = photo_size(photo)
        except FrontexError as exc:
            size_errors[photo.name] = exc
    # Checked before any fitting: photos of one camera must have one size.
    groups = camera_groups(correspondences, options, sizes)
    total = len(correspondences.photos)
    for index, photo in enumerate(correspondences.photos, start=1):
        try:
            if photo.name in size_errors:
                raise size_errors[photo.name]
            width, height = sizes[photo.name]
            ids, X, uv = correspondences.arrays(photo)
            calib = calibrate_photo(X, uv, width, height, point_ids=ids, options=options,
                                    name=names[photo.name], image_path=root / names[photo.name],
                                    image_id=index, camera_id=index)
        except FrontexError as exc:
            failed.append(PhotoFailure(photo.name, str(exc)))
            log.warning("photo %d/%d %s: not calibrated: %s", index, total, photo.name, exc)
            continue
        calib.source_name = photo.name
        log.info("photo %d/%d %s: %s, %d points, RMS %.2f px (linear %.2f px), max %.2f px",
                 index, total, calib.name, calib.model, calib.num_points, calib.rms_px,
                 calib.linear_rms_px, calib.max_px)
        photos.append(calib)
    photos, cameras, group_failures = refine_groups(photos, groups, correspondences, options)
    failed += group_failures
    order = {p.name: i for i, p in enumerate(correspondences.photos)}
    failed.sort(key=lambda f: order.get(f.name, len(order)))
    if failed and (options.strict or not photos):
        head = (f"{correspondences.source}: {len(failed)} of {total} photo(s) cannot be "
                "calibrated; nothing was written.")
        raise FrontexError(head + "\n  - " + "\n  - ".join(f.reason for f in failed))
    result = CalibrationResult(photos=photos, correspondences=correspondences, options=options,
                               failed=failed, image_root=root, cameras=cameras)
    if failed:
        log.warning("%d of %d photo(s) could not be calibrated (listed in calibration.json, "
                    "'failed_photos'); the other %d are written", len(failed), total, len(photos))
    if output_dir is not None:
        result.write(output_dir)
    return result


def format_table(result: CalibrationResult) -> str:
    """Fixed-width table: photo, model, points, fx, fy, cx, cy, RMS px, max px, dropped (and
    camera, when photos share cameras); then the photos that could not be calibrated."""
    header = ("photo", "model", "points", "fx", "fy", "cx", "cy", "RMS px", "max px", "dropped")
    shared = any(p.camera is not None for p in result.photos)
    if shared:
        header += ("camera",)
    rows = []
    for p in result.photos:
        K = p.view.K
        row = (p.name, p.model, str(p.num_points), f"{K[0, 0]:.1f}", f"{K[1, 1]:.1f}",
               f"{K[0, 2]:.1f}", f"{K[1, 2]:.1f}", f"{p.rms_px:.2f}", f"{p.max_px:.2f}",
               ",".join(p.dropped) or "-")
        rows.append(row + ((p.camera or "-",) if shared else ()))
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]

    def line(cells):
        return "  ".join(c.ljust(w) if i in (0, 1, 9, 10) else c.rjust(w)
                         for i, (c, w) in enumerate(zip(cells, widths))).rstrip()
    lines = [line(header), line(["-" * w for w in widths]), *map(line, rows)]
    if result.failed:
        lines.append(f"not calibrated ({len(result.failed)}):")
        lines += [f"  {f.name}: {f.reason}" for f in result.failed]
    return "\n".join(lines)
