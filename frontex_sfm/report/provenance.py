"""What made a result: version, the command line or API call, the inputs and the options.

Everything here is the same for the same run (no times, no host names, no file dates), so
report.json keeps its bytes from run to run. Input paths are as the user gave them; sizes are
in bytes.
"""

from __future__ import annotations

import contextlib
import contextvars
import os
import sys
from importlib import metadata
from pathlib import Path
from typing import Iterable, Iterator, Sequence

#: The command line of the running CLI command (set by ``frontex_sfm.cli.main``); None when
#: frontex is called from Python.
_COMMAND_LINE: contextvars.ContextVar[tuple[str, ...] | None] = contextvars.ContextVar(
    "frontex_command_line", default=None)

#: Libraries whose versions change results.
LIBRARIES = ("numpy", "scipy", "pycolmap", "opencv-contrib-python-headless", "embreex", "xatlas", "PyMaxflow")


@contextlib.contextmanager
def command_line(argv: Sequence[str]) -> Iterator[None]:
    """Within this block, reports record ``frontex`` + ``argv`` as their command line (the CLI
    wraps each command in it; a Python caller after it records its API call again)."""
    token = _COMMAND_LINE.set(("frontex", *[str(a) for a in argv]))
    try:
        yield
    finally:
        _COMMAND_LINE.reset(token)


#: Options that change only the speed, never a result: left out of the provenance, so that
#: ``--threads 1`` and the default write the same bytes.
SPEED_ONLY_OPTIONS = ("threads",)


def _without_speed_flags(argv: Sequence[str]) -> list[str]:
    """``argv`` without ``--threads N`` / ``--threads=N``."""
    flags = {"--" + name.replace("_", "-") for name in SPEED_ONLY_OPTIONS}
    out: list[str] = []
    skip = False
    for arg in argv:
        if skip:
            skip = False
        elif arg in flags:
            skip = True
        elif arg.split("=", 1)[0] not in flags:
            out.append(arg)
    return out


def invocation() -> dict:
    """``{"command_line": [...]}`` in the CLI (without speed-only flags such as ``--threads``),
    ``{"python_api": "frontex_sfm.texture(scene, options)"}`` from Python."""
    argv = _COMMAND_LINE.get()
    if argv is not None:
        return {"command_line": _without_speed_flags(argv)}
    return {"python_api": "frontex_sfm.texture(scene, options)"}


def versions() -> dict:
    """frontex_sfm's version and those of the libraries that shape its results."""
    out = {"frontex_sfm": _version("frontex_sfm"), "python": ".".join(map(str, sys.version_info[:3]))}
    for name in LIBRARIES:
        out[name] = _version(name)
    return out


def _version(name: str) -> str | None:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def file_entry(path: str | os.PathLike | None) -> dict | None:
    """``{"path": as given, "bytes": size}`` of a file (size None when it cannot be read)."""
    if path is None:
        return None
    p = Path(path)
    try:
        size = p.stat().st_size if p.is_file() else None
    except OSError:
        size = None
    return {"path": str(path), "bytes": size}


def folder_entry(path: str | os.PathLike | None) -> dict | None:
    """A folder and the sizes of the files directly in it (a COLMAP model: cameras, images,
    points3D), sorted by name."""
    if path is None:
        return None
    p = Path(path)
    files: dict[str, int] = {}
    try:
        for child in sorted(p.iterdir()):
            if child.is_file():
                files[child.name] = child.stat().st_size
    except OSError:
        pass
    return {"path": str(path), "files": files}


def inputs(mesh_path, views: Iterable, sources: dict | None = None) -> dict:
    """The inputs of a texturing run: the mesh, the camera source folders, the control file and
    every photo used (name, path, size), in the run's photo order."""
    sources = dict(sources or {})
    out: dict = {"mesh": file_entry(mesh_path)}
    for key in ("colmap", "cameras"):
        if sources.get(key) is not None:
            out[key] = folder_entry(sources[key])
    if sources.get("images") is not None:
        out["images"] = str(sources["images"])
    if sources.get("control") is not None:
        out["control"] = file_entry(sources["control"])
    out["photos"] = [{"name": v.name, **(file_entry(v.image_path) or {"path": None, "bytes": None})}
                     for v in views]
    return out


def provenance(mesh_path, views: Iterable, texture_options, sources: dict | None = None) -> dict:
    """The ``provenance`` entry of report.json (export options are added when the files are
    written: :func:`with_export_options`)."""
    return {"versions": versions(), **invocation(), "inputs": inputs(mesh_path, views, sources),
            "options": {"texture": texture_options.model_dump(mode="json", exclude=set(SPEED_ONLY_OPTIONS))}}


def with_export_options(entry: dict, export_options, timings: bool) -> dict:
    """``entry`` with the export options (all, after defaults) and the --timings choice."""
    options = dict(entry.get("options", {}))
    options["export"] = export_options.model_dump(mode="json")
    options["timings"] = bool(timings)
    return {**entry, "options": options}
