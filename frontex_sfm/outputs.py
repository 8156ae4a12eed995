"""Writing results: output folders checked before any work, files staged and moved into place.

Nothing is half-written: every file goes to a temporary name in the output folder first and is
renamed into place only when complete.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from .config.options import ExportOptions
from .errors import FrontexError
from .progress import StageTimer
from .textured_mesh import TexturedMesh


def check_output_dir(output_dir: str | Path) -> Path:
    """Refuse, before any work, an output folder that cannot be made or written.

    Nothing is created here: the nearest existing folder on the way must be a writable folder.
    """
    output_dir = Path(output_dir)
    probe = output_dir
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        what = "is a file" if probe == output_dir else f"cannot be made: {probe} is a file"
        raise FrontexError(f"output folder {output_dir} {what}. Choose another -o/--output.")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise FrontexError(f"output folder {output_dir} cannot be written: no write permission on {probe}. "
                           "Choose another -o/--output.")
    return output_dir


def write_outputs(mesh: TexturedMesh, output_dir: str | Path, export: ExportOptions | None = None,
                  basename: str = "model", timings: bool = False) -> list[Path]:
    """Write the model in every requested format, report.html (unless ``export.report`` is
    off), preview.png (with ``export.preview``) and report.json into output_dir.

    All files are first written into a temporary folder inside output_dir and moved into place
    only when every one of them is complete, so a failure leaves no partial model (files of an
    earlier run of the same names stay as they were until then). report.json holds the figures
    of the run but not the seconds per stage unless ``timings``: the same input and options then
    give the same bytes in every file.
    """
    export = export or ExportOptions()
    output_dir = check_output_dir(output_dir)
    created = not output_dir.exists()
    try:
        output_dir.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(dir=output_dir, prefix=".frontex-partial-"))
    except OSError as exc:
        raise FrontexError(f"output folder {output_dir} cannot be written ({exc.strerror}). "
                           "Choose another -o/--output.") from None
    done = False
    try:
        listed = _write_files(mesh, staging, export, basename, timings)
        # The temporary files are 0600 (mkstemp); give them what a plain new file would get.
        probe = staging / ".mode"
        probe.touch()
        mode = probe.stat().st_mode & 0o777
        probe.unlink()
        names = list(dict.fromkeys([p.name for p in listed] + sorted(os.listdir(staging))))
        for name in names:
            os.chmod(staging / name, mode)
        for name in names:
            os.replace(staging / name, output_dir / name)
        done = True
    except OSError as exc:
        raise FrontexError(f"output folder {output_dir}: writing the model failed ({exc}); no model "
                           "file was written. Free some space or choose another -o/--output.") from None
    finally:
        shutil.rmtree(staging, ignore_errors=True)
        if not done and created:
            try:
                output_dir.rmdir()
            except OSError:
                pass
    return [output_dir / name for name in names]


def _write_files(mesh: TexturedMesh, staging: Path, export: ExportOptions, basename: str,
                 timings: bool) -> list[Path]:
    """The model in every format, then report.html / preview.png, then report.json, into ``staging``.

    The pages are encoded once and the same bytes go into every format. The up written (see
    :mod:`frontex_sfm.cameras.up`) and the export options go into the report (and into
    ``mesh.report``, for the summary), as do the seconds of the export and report stages.
    """
    from .export import resolve_up, save_textured_mesh
    from .export.images import encode_page
    from .report.provenance import with_export_options
    from .report.write import write_report_files
    from .texturing.parallel import thread_map

    timer = StageTimer()
    with timer.stage("export"):
        threads = getattr(mesh.evidence, "threads", None)
        encoded = list(thread_map(lambda page: encode_page(page, export.image_format, export.jpeg_quality),
                                  mesh.pages, threads))
        up = resolve_up(mesh, export.up)
        glb_up = resolve_up(mesh, export.up, y_up=export.y_up)
        listed: list[Path] = []
        for fmt in export.formats:
            listed += save_textured_mesh(mesh, staging / f"{basename}.{fmt}", image_format=export.image_format,
                                         jpeg_quality=export.jpeg_quality, unlit=export.unlit,
                                         up=glb_up if fmt == "glb" else up, encoded=encoded)
    report = mesh.report
    report["up"] = {**glb_up.as_dict(), "described": _up_summary(glb_up, up, export.formats)}
    if "provenance" in report:
        report["provenance"] = with_export_options(report["provenance"], export, timings)
    seconds = report.setdefault("seconds", {})
    earlier = seconds.pop("export", 0.0) + seconds.pop("report", 0.0)  # an earlier write_outputs of this mesh
    texturing_total = seconds.pop("total", sum(seconds.values()) + earlier) - earlier
    seconds["export"] = round(timer.seconds["export"], 3)
    extra, report_seconds = write_report_files(mesh, staging, report=export.report, preview=export.preview,
                                               up_choice=glb_up, files=[p.name for p in listed], report_data=report,
                                               timings=timings, peak_bytes=timer.peak_bytes)
    listed += extra
    if extra:
        seconds["report"] = round(report_seconds, 3)
    seconds["total"] = round(texturing_total + seconds["export"] + seconds.get("report", 0.0), 3)
    written = report if timings else {k: v for k, v in report.items() if k != "seconds"}
    write_json_atomic(staging / "report.json", written)
    listed.append(staging / "report.json")
    return listed


def _up_summary(glb_up, up, formats: list[str]) -> str:
    """How the files hold the up direction, for the summary and report.html."""
    text = glb_up.describe()
    where = []
    if "glb" in formats:
        where.append("GLB: node rotation to +Y, vertices untouched" if glb_up.vector is not None
                     and not np.array_equal(glb_up.rotation, np.eye(3)) else "GLB: scene frame")
    other = [f.upper() for f in formats if f != "glb"]
    if other:
        where.append(f"{'/'.join(other)}: " + ("vertices rotated to +Y up" if up.rotates_vertices
                                               else "scene frame (rotated for an explicit --up axis only)"))
    return text + ("; " + "; ".join(where) if where else "")


def write_json_atomic(path: Path, data) -> None:
    """Write JSON through a temporary file in the same folder, then rename (no half-written file)."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(data, fh, indent=1, sort_keys=False)
            fh.write("\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
