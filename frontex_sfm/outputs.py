"""Writing results: output folders checked before any work, files staged and moved into place.

Nothing is half-written: every file goes to a temporary name in the output folder first and is
renamed into place only when complete. :func:`prepare_output` is the one rule for output folders
that every command applies before any work (inputs are never written over, folders frontex did
not write are left alone unless ``--overwrite``); :func:`write_marker` marks what frontex wrote.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np

from .config.options import ExportOptions
from .errors import FrontexError
from .files import fix_modes, make_temp_dir, write_atomic, write_json_atomic
from .progress import StageTimer
from .textured_mesh import TexturedMesh


#: Written into every output folder frontex fills; a folder with files but without it was not
#: made by frontex, and is refused unless the user says ``--overwrite``.
MARKER_NAME = ".frontex-output"
MARKER_TEXT = "This folder holds output of frontex_sfm; frontex may replace the files it wrote here.\n"
#: Hidden names of frontex's own temporary files and folders (left by an interrupted run).
_OWN_TEMPORARY = (".frontex-partial-", f"{MARKER_NAME}.")


def check_output_dir(output_dir: str | Path, flag: str = "-o/--output") -> Path:
    """Refuse, before any work, an output folder that cannot be made or written.

    Nothing is created here: the nearest existing folder on the way must be a writable folder.
    """
    output_dir = Path(output_dir)
    probe = output_dir
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        what = "is a file" if probe == output_dir else f"cannot be made: {probe} is a file"
        raise FrontexError(f"output folder {output_dir} {what}. Choose another {flag}.")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise FrontexError(f"output folder {output_dir} cannot be written: no write permission on {probe}. "
                           f"Choose another {flag}.")
    return output_dir


def _real(path: str | Path) -> Path:
    """Absolute, '..' removed, symlinks followed (also of a path that does not exist yet)."""
    return Path(os.path.realpath(Path(path).expanduser()))


def _within(path: Path, folder: Path) -> bool:
    return path == folder or folder in path.parents


def overlap_problem(output: str | Path, label: str, input_path: str | Path, *, container: bool = False,
                    flag: str = "-o/--output") -> str | None:
    """Why ``output`` may not be written with ``input_path`` as an input, or None.

    Refused always: the output is the input, holds it (its files could be replaced), or sits
    inside it. A ``container`` input (a COLMAP workspace) may hold the output (the default
    ``WORKSPACE/frontex``), as long as the output overlaps none of the parts read from it
    (those are given as inputs of their own). Paths are compared with symlinks followed.
    """
    out, inp = _real(output), _real(input_path)
    if out == inp:
        how = "is"
    elif _within(inp, out):
        how = "holds"
    elif _within(out, inp) and not container and Path(input_path).is_dir():
        how = "sits inside"
    else:
        return None
    return (f"{flag} {output} overlaps the input {label} {input_path} (the output {how} it): frontex "
            "never writes over, into or around what it reads. Choose an output folder apart from the inputs.")


def foreign_files(output: str | Path, marker_names: tuple[str, ...] = (MARKER_NAME,)) -> list[str]:
    """Names in an existing output folder when it holds files but none of ``marker_names``
    (so frontex did not write it); [] for a new, empty or frontex-written folder."""
    output = Path(output)
    if not output.is_dir():
        return []
    names = sorted(n for n in os.listdir(output) if not n.startswith(_OWN_TEMPORARY))
    if not names or any(m in names for m in marker_names):
        return []
    return names


def prepare_output(output: str | Path, inputs: dict[str, str | Path | None] | None = None, *,
                   overwrite: bool = False, containers: tuple[str, ...] = ("workspace",),
                   flag: str = "-o/--output", marker_names: tuple[str, ...] = (MARKER_NAME,)) -> Path:
    """The one output-folder rule of every command, checked before any work.

    Refused, with the paths named: a folder that cannot be made or written; an output that is,
    holds or sits inside an input (``inputs``: label -> path; a label in ``containers`` may hold
    the output, see :func:`overlap_problem`), whatever ``overwrite`` says; an existing folder
    with files but without frontex's marker (:data:`MARKER_NAME`), unless ``overwrite``. Nothing
    is created here; :func:`write_marker` marks the folder when its files are written.
    """
    output = check_output_dir(output, flag)
    for label, path in (inputs or {}).items():
        if path is None:
            continue
        problem = overlap_problem(output, label, path, container=label in containers, flag=flag)
        if problem:
            raise FrontexError(problem)
    foreign = foreign_files(output, marker_names)
    if foreign and not overwrite:
        shown = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
        raise FrontexError(f"{flag} {output} already holds files that frontex did not write ({shown}; no "
                           f"{MARKER_NAME} marker in it), which could be replaced. Choose a new or empty "
                           "folder, or give --overwrite to write there anyway (files of the same names are "
                           "replaced, the others are kept).")
    return output


def write_marker(folder: str | Path) -> Path:
    """Mark ``folder`` as written by frontex (same bytes every time, so outputs stay reproducible)."""
    return write_atomic(Path(folder) / MARKER_NAME, MARKER_TEXT)


def write_outputs(mesh: TexturedMesh, output_dir: str | Path, export: ExportOptions | None = None,
                  basename: str = "model", timings: bool = False, overwrite: bool = False) -> list[Path]:
    """Write the model in every requested format, report.html (unless ``export.report`` is
    off), preview.png (with ``export.preview``) and report.json into output_dir.

    All files are first written into a temporary folder inside output_dir and moved into place
    only when every one of them is complete, so a failure leaves no partial model (files of an
    earlier run of the same names stay as they were until then). report.json holds the figures
    of the run but not the seconds per stage unless ``timings``: the same input and options then
    give the same bytes in every file. A folder holding files frontex did not write is refused
    unless ``overwrite`` (:func:`prepare_output`; the commands check it, and the inputs, first).
    """
    export = export or ExportOptions()
    output_dir = prepare_output(output_dir, overwrite=overwrite)
    created = not output_dir.exists()
    try:
        output_dir.mkdir(parents=True, exist_ok=True)
        staging = make_temp_dir(output_dir, ".frontex-partial-")
    except OSError as exc:
        raise FrontexError(f"output folder {output_dir} cannot be written ({exc.strerror}). "
                           "Choose another -o/--output.") from None
    done = False
    try:
        listed = _write_files(mesh, staging, export, basename, timings)
        write_marker(staging)
        fix_modes(staging)  # what a plain new file gets, whatever the writers used
        names = list(dict.fromkeys([p.name for p in listed] + sorted(os.listdir(staging))))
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
    from .export import resolve_up
    from .report.provenance import with_export_options
    from .report.write import ReportRenders

    timer = StageTimer()
    up = resolve_up(mesh, export.up)
    glb_up = resolve_up(mesh, export.up, y_up=export.y_up)
    # report.html's renders run on their own threads while the model files are written
    renders = ReportRenders(mesh, report=export.report, preview=export.preview, up_choice=glb_up)
    try:
        with timer.stage("export"):
            listed = _export(mesh, staging, export, basename, up, glb_up)
    except BaseException:
        renders.close()
        raise
    report = mesh.report

    report["up"] = {**glb_up.as_dict(), "described": _up_summary(glb_up, up, export.formats)}
    if "provenance" in report:
        report["provenance"] = with_export_options(report["provenance"], export, timings)
    seconds = report.setdefault("seconds", {})
    earlier = seconds.pop("export", 0.0) + seconds.pop("report", 0.0)  # an earlier write_outputs of this mesh
    texturing_total = seconds.pop("total", sum(seconds.values()) + earlier) - earlier
    seconds["export"] = round(timer.seconds["export"], 3)
    extra, report_seconds = renders.write(staging, files=[p.name for p in listed], report_data=report,
                                          timings=timings, peak_bytes=timer.peak_bytes)
    listed += extra
    if extra:
        seconds["report"] = round(report_seconds, 3)
    seconds["total"] = round(texturing_total + seconds["export"] + seconds.get("report", 0.0), 3)
    written = report if timings else {k: v for k, v in report.items() if k != "seconds"}
    write_json_atomic(staging / "report.json", written)
    listed.append(staging / "report.json")
    return listed


def _export(mesh: TexturedMesh, staging: Path, export: ExportOptions, basename: str, up, glb_up) -> list[Path]:
    """The model in every format of ``export``; the files written, in the order of its formats.

    The pages are encoded once, on worker threads, meanwhile; the text formats go first (their
    numbers are made while the pages encode), the GLB, which embeds the pages, last.
    """
    from .export import save_textured_mesh
    from .export.images import EncodedPages
    from .texturing.parallel import resolve_threads

    threads = resolve_threads(getattr(mesh.evidence, "threads", None))
    files: dict[str, list[Path]] = {}
    with EncodedPages(mesh.pages, export.image_format, export.jpeg_quality, threads) as encoded:
        for fmt in sorted(dict.fromkeys(export.formats), key=lambda f: f == "glb"):
            files[fmt] = save_textured_mesh(mesh, staging / f"{basename}.{fmt}", image_format=export.image_format,
                                            jpeg_quality=export.jpeg_quality, unlit=export.unlit,
                                            up=glb_up if fmt == "glb" else up, encoded=encoded)
    return [p for fmt in export.formats for p in files[fmt]]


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

