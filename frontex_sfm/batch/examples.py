"""Commented example job files (``frontex config --example KIND``), generated from the models.

Every option of a stage is written with its default, its description and what it allows, taken
from the options models themselves, so an example never disagrees with the code. The input paths
are placeholders (``path/to/...``): the example validates as it is, and runs once they are real.
"""

from __future__ import annotations

import textwrap

import yaml
from pydantic import BaseModel

from ..config.options import CalibrateOptions, CheckOptions, ExportOptions, TextureOptions
from ..config.describe import describe_field
from .jobs import Job

KINDS = {
    "colmap": "texture a COLMAP workspace (photos, sparse model and mesh found in it)",
    "cad": "calibrate photos from hand-entered control points on a CAD model, then texture it",
    "survey": "check COLMAP photos against surveyed control points, align them, texture a survey mesh",
    "batch": "several scenes in one file: shared defaults and a list of jobs",
}


def _value(v) -> str:
    text = yaml.safe_dump(v, default_flow_style=True, width=1000).strip()
    return text.removesuffix("...").strip()


def _comment(text: str, indent: str) -> list[str]:
    return [indent + "# " + line for line in textwrap.wrap(text, 96 - len(indent))]


def _field_lines(model: type[BaseModel], indent: str, keys=None, override: dict | None = None) -> list[str]:
    lines = []
    override = override or {}
    for name, info in model.model_fields.items():
        if keys is not None and name not in keys:
            continue
        default = info.get_default(call_default_factory=True)
        note = (info.description + ". " if info.description else "") + f"Allowed: {describe_field(info)}."
        if name in override:
            note += f" Default: {_value(default)}."
        lines += _comment(note, indent)
        lines.append(f"{indent}{name}: {_value(override.get(name, default))}")
    return lines


def _section(name: str, model: type[BaseModel], indent: str, override: dict | None = None) -> list[str]:
    return [f"{indent}{name}:"] + _field_lines(model, indent + "  ", override=override)


def _job_keys(indent: str, values: dict[str, str]) -> list[str]:
    """Top-level job keys with their descriptions."""
    lines = []
    for key, value in values.items():
        info = Job.model_fields[key]
        lines += _comment(info.description or key, indent)
        lines.append(f"{indent}{key}: {value}")
    return lines


def example_yaml(kind: str) -> str:
    """The commented example job file of ``kind`` (one of :data:`KINDS`)."""
    if kind not in KINDS:
        raise ValueError(f"unknown example {kind!r}; one of {', '.join(KINDS)}")
    head = [f"# frontex run example: {KINDS[kind]}.",
            "# Run: frontex run THIS_FILE.yaml   (relative paths are taken from this file's folder;",
            "# see docs/batch.md). Every option below shows its default; delete what you do not change."]
    if kind == "colmap":
        body = _job_keys("", {"name": "my_building", "workspace": "path/to/colmap_workspace",
                              "layout": "auto", "output": "out/{name}", "basename": "model"})
        body += _section("texture", TextureOptions, "") + _section("export", ExportOptions, "")
    elif kind == "cad":
        body = _job_keys("", {"name": "my_cad_model", "correspondences": "path/to/points.yaml",
                              "mesh": "path/to/model.obj", "output": "out/{name}"})
        body += _section("calibrate", CalibrateOptions, "")
        body += _section("texture", TextureOptions, "") + _section("export", ExportOptions, "")
    elif kind == "survey":
        body = _job_keys("", {"name": "my_survey", "colmap": "path/to/workspace/sparse/0",
                              "images": "path/to/workspace/images", "mesh": "path/to/survey_mesh.ply",
                              "control": "path/to/control.yaml", "output": "out/{name}"})
        body += _section("check", CheckOptions, "", override={"align_to_control": True})
        body += _section("texture", TextureOptions, "") + _section("export", ExportOptions, "")
    else:
        body = ["# Keys under defaults apply to every job (deep-merged: a job's own keys win, lists",
                "# are replaced). Each job needs its own output folder: {name} is the job's name.",
                "defaults:", "  output: out/{name}"]
        body += _section("texture", TextureOptions, "  ") + _section("export", ExportOptions, "  ")
        body += ["jobs:",
                 "  # a COLMAP workspace",
                 "  - name: house_a", "    workspace: path/to/house_a",
                 "  # another one, with a coarser texture",
                 "  - name: house_b", "    workspace: path/to/house_b", "    texture:", "      texel_size: 0.05",
                 "  # a CAD model with hand-entered control points: calibrated into out/cad_model/cameras",
                 "  - name: cad_model", "    correspondences: path/to/points.yaml", "    mesh: path/to/model.obj",
                 "  # COLMAP photos onto a survey mesh, checked and aligned through control points",
                 "  - name: survey", "    colmap: path/to/workspace/sparse/0", "    images: path/to/workspace/images",
                 "    mesh: path/to/survey_mesh.ply", "    control: path/to/control.yaml",
                 "    check:", "      align_to_control: true"]
    return "\n".join(head + body) + "\n"
