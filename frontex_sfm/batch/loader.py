"""Reading ``frontex run`` YAML files into validated, resolved jobs.

A file holds one job (a mapping of job keys) or ``jobs:`` (a list of jobs) with optional
``defaults:`` deep-merged into every job (a job's own keys win; lists are replaced, not merged).
Every problem of every file is collected and raised as one :class:`FrontexError` before any work
starts: each line names the file, the line, the key path (``jobs[2].texture.texel_size``) and
what is allowed; unknown keys get a difflib suggestion; missing input files are listed.
Relative paths are taken from the YAML file's folder.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from pathlib import Path

import yaml
from pydantic import BaseModel, ValidationError

from ..config.describe import describe_field, field_at, format_path, format_value
from ..config.yaml_lines import LineMap, LineSeq, error_line, load_with_lines
from ..errors import FrontexError
from ..limits import MAX_JOB_FILE_BYTES, read_text_file
from ..outputs import overlap_problem
from .jobs import INPUT_FIELDS, Job

TOP_KEYS = ("defaults", "jobs")
_FOLDERS = ("workspace", "colmap", "images", "cameras")


@dataclass
class LoadedJob:
    """A validated job with its paths resolved, and where it was defined (for messages)."""

    job: Job
    file: Path | None
    where: str  # "jobs[2]" for a job of a list, "" for a file that is one job

    def location(self) -> str:
        return f"{self.file}" + (f" ({self.where})" if self.where else "") if self.file else self.job.name


# ----------------------------------------------------------------------------------------------
# YAML with line numbers


def read_yaml(path: Path):
    """Parse ``path``; syntax errors become FrontexError with the line."""
    if not path.exists():
        raise FrontexError(f"{path}: no such file.")
    text = read_text_file(path, MAX_JOB_FILE_BYTES, "job file")
    try:
        return load_with_lines(text, source=path)
    except yaml.YAMLError as exc:
        line = f", line {error_line(exc)}" if error_line(exc) is not None else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise FrontexError(f"{path}{line}: not valid YAML ({problem}). Check the indentation, "
                           "the colons and the brackets there.") from None


def _plain(node):
    """The parsed YAML as plain dicts and lists (for pydantic)."""
    if isinstance(node, dict):
        return {k: _plain(v) for k, v in node.items()}
    if isinstance(node, list):
        return [_plain(v) for v in node]
    return node


def deep_merge(base: dict, over: dict) -> dict:
    """``over`` on top of ``base``: mappings merged key by key, everything else replaced."""
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def _line_of(node, path: list) -> tuple[int | None, bool]:
    """Line of the deepest key of ``path`` found in ``node``, and whether the whole path is there."""
    line = getattr(node, "line", None)
    for part in path:
        if isinstance(node, LineMap) and part in node:
            line, node = node.lines[part], node[part]
        elif isinstance(node, LineSeq) and isinstance(part, int) and 0 <= part < len(node):
            line, node = node.lines[part], node[part]
        else:
            return line, False
    return line, True


# ----------------------------------------------------------------------------------------------
# Validation messages


def _suggest(key: str, allowed) -> str:
    close = difflib.get_close_matches(str(key), list(allowed), n=1, cutoff=0.6)
    return f'; did you mean "{close[0]}"?' if close else ""


def _messages(exc: ValidationError, model: type[BaseModel], locate) -> list[str]:
    """One message per offending key; ``locate(path) -> (label, line)``."""
    out: dict[str, str] = {}
    for err in exc.errors():
        loc = tuple(err["loc"])
        path, info, holder, element = field_at(model, loc)
        kind = err["type"]
        if kind == "extra_forbidden":
            label, line = locate(path)
            allowed = list(holder.model_fields)
            text = (f"unknown key{_suggest(path[-1], allowed)} Allowed keys here: {', '.join(allowed)}.")
        elif not path:  # a model-level rule (e.g. the camera sources)
            label, line = locate([])
            text = err["msg"].removeprefix("Value error, ") + "."
        elif kind == "model_type" or kind == "model_attributes_type":
            label, line = locate(path)
            text = f"expected a mapping of {path[-1]} options, got {format_value(err['input'])}."
        else:
            label, line = locate(path)
            if kind == "value_error":
                allowed = err["msg"].removeprefix("Value error, ")
            elif element and info is not None:
                inner = describe_field(info)
                allowed = inner.removeprefix("a list of ")
                allowed = ("one of " + allowed) if "," in allowed else allowed
            else:
                allowed = describe_field(info) if info is not None else err["msg"]
            text = f"expected {allowed}, got {format_value(err['input'])}."
        key = label
        where = f", line {line}" if line else ""
        out.setdefault(key, f"{where}: {label}: {text}" if label else f"{where}: {text}")
    return list(out.values())


# ----------------------------------------------------------------------------------------------
# Files


def load_file(path: str | Path, check_files: bool = True) -> list[LoadedJob]:
    """Validate one YAML file; raise FrontexError listing every problem in it.

    ``check_files=False`` checks only the keys and values (e.g. an example with placeholder paths).
    """
    path = Path(path)
    doc = read_yaml(path)
    problems: list[str] = []
    entries: list[tuple[str, dict, object]] = []  # (label prefix, merged data, job node)
    defaults_node = LineMap()
    if isinstance(doc, LineMap) and ("jobs" in doc or "defaults" in doc):
        unknown = [k for k in doc if k not in TOP_KEYS]
        for k in unknown:
            problems.append(f", line {doc.lines[k]}: {k}: unknown key{_suggest(k, TOP_KEYS)} A file "
                            "with jobs has only 'defaults' and 'jobs' at the top.")
        defaults_node = doc.get("defaults") or LineMap()
        if not isinstance(defaults_node, LineMap):
            problems.append(f", line {doc.lines['defaults']}: defaults: expected a mapping of job keys, "
                            f"got {format_value(_plain(defaults_node))}.")
            defaults_node = LineMap()
        jobs_node = doc.get("jobs")
        if not isinstance(jobs_node, LineSeq) or not jobs_node:
            line = doc.lines.get("jobs", doc.line)
            problems.append(f", line {line}: jobs: expected a list of jobs (each a mapping: '- name: ...'), "
                            f"got {format_value(_plain(jobs_node))}.")
            jobs_node = LineSeq()
        for i, node in enumerate(jobs_node):
            if not isinstance(node, LineMap):
                problems.append(f", line {jobs_node.lines[i]}: jobs[{i}]: expected a mapping of job keys, "
                                f"got {format_value(_plain(node))}.")
                continue
            entries.append((f"jobs[{i}]", deep_merge(_plain(defaults_node), _plain(node)), node))
    elif isinstance(doc, LineSeq):
        for i, node in enumerate(doc):
            if not isinstance(node, LineMap):
                problems.append(f", line {doc.lines[i]}: [{i}]: expected a mapping of job keys, "
                                f"got {format_value(_plain(node))}.")
                continue
            entries.append((f"[{i}]", _plain(node), node))
    elif isinstance(doc, LineMap):
        entries.append(("", _plain(doc), doc))
    else:
        raise FrontexError(f"{path}: expected a job (a mapping such as 'workspace: ...') or "
                           f"'jobs:' with a list of jobs, got {format_value(_plain(doc))}. "
                           "See `frontex config --example batch`.")

    loaded: list[LoadedJob] = []
    base = path.parent
    for prefix, data, node in entries:
        def locate(keys, prefix=prefix, node=node):
            line, found = _line_of(node, keys)
            if not found and keys:
                d_line, d_found = _line_of(defaults_node, keys)
                if d_found:
                    return format_path("defaults", keys), d_line
            return format_path(prefix, keys), line

        try:
            job = Job.model_validate(data)
        except ValidationError as exc:
            problems += _messages(exc, Job, locate)
            continue
        resolved = job.resolved(base)
        if check_files:
            problems += _missing_inputs(resolved, locate)
        loaded.append(LoadedJob(resolved, path, prefix))
    problems = list(dict.fromkeys(problems))  # a bad default is reported once, not once per job
    if problems:
        raise FrontexError(f"{path}: {len(problems)} problem(s); nothing was run.\n"
                           + "\n".join(f"  {path}{p}" for p in problems))
    return loaded


def _missing_inputs(job: Job, locate) -> list[str]:
    """Input paths that do not exist (or are a file where a folder is needed), as messages."""
    problems = []
    for key in INPUT_FIELDS:
        value = getattr(job, key)
        if value is None:
            continue
        label, line = locate([key])
        where = f", line {line}" if line else ""
        if not value.exists():
            problems.append(f"{where}: {label}: {value} does not exist (relative paths are taken from "
                            "the YAML file's folder).")
        elif key in _FOLDERS and not value.is_dir():
            problems.append(f"{where}: {label}: {value} is a file; expected a folder.")
        elif key not in _FOLDERS and not value.is_file():
            problems.append(f"{where}: {label}: {value} is a folder; expected a file.")
    if job.workspace is not None and job.workspace.is_dir() and not problems:
        from ..commands.colmap import find_layout

        try:
            find_layout(job.workspace, job.layout, None, None, str(job.mesh) if job.mesh else None)
        except FrontexError as exc:
            label, line = locate(["workspace"])
            problems.append(f", line {line}: {label}: {exc}")
    return problems


def job_input_problems(job: Job, label: str) -> list[str]:
    """Missing or wrong-kind input paths of a job built in Python (messages start with ': ')."""
    return _missing_inputs(job, lambda keys: (format_path(label, keys), None))


def validate_jobs(jobs: list[LoadedJob]) -> None:
    """Checks across all jobs: unique names and output folders, outputs apart from inputs."""
    problems = []
    by_name: dict[str, LoadedJob] = {}
    by_output: dict[str, LoadedJob] = {}
    for lj in jobs:
        job = lj.job
        other = by_name.setdefault(job.name, lj)
        if other is not lj:
            problems.append(f"{lj.location()}: job name {job.name!r} is also the name of "
                            f"{other.location()}; give each job its own name.")
        out = Path(job.output)
        other = by_output.setdefault(str(out), lj)
        if other is not lj:
            problems.append(f"{lj.location()}: output {out} is also the output of {other.location()}; "
                            "every job needs its own output folder (e.g. output: out/{name}).")
        if out.is_dir() and not (out / "frontex_job.json").is_file() and any(out.iterdir()):
            problems.append(f"{lj.location()}: output {out} exists and was not written by frontex run "
                            "(no frontex_job.json in it); it is never replaced. Choose another output "
                            "folder or empty it.")
        elif out.exists() and not out.is_dir():
            problems.append(f"{lj.location()}: output {out} is a file; expected a folder.")
        for key, value in _all_inputs(job).items():
            # the rule of every command (outputs.overlap_problem); a batch output is replaced as a whole
            problem = overlap_problem(out, key, value, container=key == "workspace", flag="output")
            if problem:
                problems.append(f"{lj.location()}: {problem}")
    if problems:
        raise FrontexError(f"{len(problems)} problem(s) across the jobs; nothing was run.\n"
                           + "\n".join(f"  {p}" for p in problems))


def _all_inputs(job: Job) -> dict[str, Path]:
    """The job's input paths, with the parts found in a workspace (its photos, model and mesh)."""
    paths = dict(job.input_paths())
    if job.workspace is not None:
        from ..commands.colmap import find_layout

        try:
            found = find_layout(job.workspace, job.layout, None, None, str(job.mesh) if job.mesh else None)
        except FrontexError:
            return paths
        paths.update({"workspace photos": found.images, "workspace model": found.sparse,
                      "workspace mesh": found.mesh})
    return paths


def load_jobs(paths) -> list[LoadedJob]:
    """Validate every file of ``paths`` (all problems of all files in one error), then across them."""
    loaded: list[LoadedJob] = []
    errors: list[str] = []
    for p in paths:
        try:
            loaded += load_file(p)
        except FrontexError as exc:
            errors.append(str(exc))
    if errors:
        raise FrontexError("\n".join(errors))
    validate_jobs(loaded)
    return loaded
