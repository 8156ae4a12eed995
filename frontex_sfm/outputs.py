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

from .config.options import ExportOptions
from .errors import FrontexError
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
    """Write the model in every requested format plus report.json into output_dir.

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
        listed: list[Path] = []
        for fmt in export.formats:
            listed += mesh.save(staging / f"{basename}.{fmt}", image_format=export.image_format,
                                jpeg_quality=export.jpeg_quality, y_up=export.y_up, unlit=export.unlit)
        report = mesh.report if timings else {k: v for k, v in mesh.report.items() if k != "seconds"}
        write_json_atomic(staging / "report.json", report)
        listed.append(staging / "report.json")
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
