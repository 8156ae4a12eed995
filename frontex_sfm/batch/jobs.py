"""The job model of ``frontex run``: what one texturing job reads, how, and where it writes.

A job has one camera source (exactly one of ``workspace``, ``colmap`` + ``images``, ``cameras``,
``correspondences``), a mesh (found in the workspace when not given), optional control points, the
options of every stage (the same models as the CLI flags and the Python API) and an output folder.
Paths may be relative: :func:`Job.resolved` makes them absolute against a base folder (the YAML
file's folder for ``frontex run``, the working directory for the Python API).
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Literal, Optional

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from ..config.options import CalibrateOptions, CheckOptions, ExportOptions, TextureOptions

#: Fields holding an input path (resolved against the base folder, checked to exist).
INPUT_FIELDS = ("workspace", "colmap", "images", "cameras", "correspondences", "mesh", "control")
#: The camera sources; a job has exactly one.
SOURCES = ("workspace", "colmap", "cameras", "correspondences")
DEFAULT_OUTPUT = "out/{name}"
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


class Job(BaseModel):
    """One texturing job (see docs/batch.md for the YAML form of each field)."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True)

    name: Optional[str] = Field(
        None, description="job name (letters, digits, . _ -), shown in the summary and used in "
                          "{name} of output; default: the workspace folder's or input file's name")
    output: str = Field(DEFAULT_OUTPUT, description="output folder; {name} is replaced by the job "
                                                    "name; each job needs its own")
    workspace: Optional[Path] = Field(None, description="COLMAP workspace (sparse/ + images/, or "
                                                        "dense/0), as for frontex colmap")
    layout: Literal["auto", "distorted", "undistorted"] = Field(
        "auto", description="with workspace: original photos (distorted) or undistorted ones")
    colmap: Optional[Path] = Field(None, description="COLMAP sparse model folder (needs images)")
    images: Optional[Path] = Field(None, description="photos folder (COLMAP image names are "
                                                     "relative to it)")
    cameras: Optional[Path] = Field(None, description="output folder of frontex calibrate")
    correspondences: Optional[Path] = Field(
        None, description="hand-entered control points (.yaml/.csv): calibrated first into "
                          "OUTPUT/cameras, then textured")
    mesh: Optional[Path] = Field(None, description="triangle mesh in the cameras' frame (or, with "
                                                   "control and check.align_to_control, in the "
                                                   "control points' frame)")
    control: Optional[Path] = Field(None, description="control points marked in the COLMAP photos: "
                                                      "the cameras are checked (and aligned) first")
    basename: str = Field("model", description="base name of the written files")
    calibrate: CalibrateOptions = Field(default_factory=CalibrateOptions)
    check: CheckOptions = Field(default_factory=CheckOptions)
    texture: TextureOptions = Field(default_factory=TextureOptions)
    export: ExportOptions = Field(default_factory=ExportOptions)

    @field_validator("name")
    @classmethod
    def _safe_name(cls, value: str | None) -> str | None:
        if value is not None and not _NAME.match(value):
            raise ValueError("a name of letters, digits, '.', '_' and '-' (it names a folder)")
        return value

    @field_validator("basename")
    @classmethod
    def _safe_basename(cls, value: str) -> str:
        if not _NAME.match(value):
            raise ValueError("a file name of letters, digits, '.', '_' and '-'")
        return value

    @model_validator(mode="after")
    def _one_source(self) -> "Job":
        given = [s for s in SOURCES if getattr(self, s) is not None]
        if len(given) != 1:
            what = "none" if not given else " and ".join(given)
            raise ValueError(f"give exactly one camera source: workspace, colmap (with images), cameras "
                             f"or correspondences; got {what}")
        source = given[0]
        if source == "colmap" and self.images is None:
            raise ValueError("colmap needs images: the folder of the photos the model was made from")
        if source == "workspace" and self.images is not None:
            raise ValueError("images is found in the workspace; to name the parts yourself use "
                             "colmap + images + mesh instead of workspace")
        if source != "workspace" and self.mesh is None:
            raise ValueError(f"{source} needs mesh: the triangle mesh to texture")
        if source == "correspondences" and self.control is not None:
            raise ValueError("control is for checking COLMAP cameras; with correspondences the "
                             "cameras are calibrated from those control points already")
        return self

    @property
    def source(self) -> str:
        """Which camera source the job has: workspace, colmap, cameras or correspondences."""
        return next(s for s in SOURCES if getattr(self, s) is not None)

    def default_name(self) -> str:
        """The name used when none is given: the source folder's or file's name."""
        path = getattr(self, self.source)
        stem = path.name if self.source == "workspace" else path.stem
        return re.sub(r"[^A-Za-z0-9._-]", "_", stem) or "job"

    def resolved(self, base: str | Path) -> "Job":
        """A copy with every path absolute (relative ones taken from ``base``), name and output set."""
        base = Path(base).expanduser().absolute()
        update: dict = {}
        for key in INPUT_FIELDS:
            value = getattr(self, key)
            if value is not None:
                update[key] = _absolute(value, base)
        job = self.model_copy(update=update)
        name = self.name or job.default_name()
        output = _absolute(Path(self.output.replace("{name}", name)), base)
        return job.model_copy(update={"name": name, "output": str(output)})

    def input_paths(self) -> dict[str, Path]:
        """The input paths the job names (key -> path), as given."""
        return {k: getattr(self, k) for k in INPUT_FIELDS if getattr(self, k) is not None}


def _absolute(path: Path, base: Path) -> Path:
    path = Path(path).expanduser()
    # normpath (not resolve): keep the user's symlinks, drop the '..' of relative paths.
    return Path(os.path.normpath(path if path.is_absolute() else base / path))
