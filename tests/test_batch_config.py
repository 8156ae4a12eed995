"""frontex run job files: validation messages, relative paths, examples (no texturing here)."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest
import yaml

from frontex_sfm.batch import Job, load_file, load_jobs
from frontex_sfm.batch.examples import KINDS, example_yaml
from frontex_sfm.cli import main as cli_main
from frontex_sfm.config.options import CalibrateOptions, CheckOptions, ExportOptions, TextureOptions
from frontex_sfm.errors import FrontexError

REPO = Path(__file__).resolve().parents[1]



@pytest.fixture()
def inputs(tmp_path: Path) -> Path:
    """A fake COLMAP workspace (the loader only checks that the parts exist) and a mesh."""
    ws = tmp_path / "data" / "ws"
    (ws / "sparse" / "0").mkdir(parents=True)
    for name in ("cameras.bin", "images.bin", "points3D.bin"):
        (ws / "sparse" / "0" / name).write_bytes(b"")
    (ws / "images").mkdir()
    (ws / "meshed-poisson.ply").write_text("ply\n")
    (tmp_path / "data" / "mesh.obj").write_text("v 0 0 0\n")
    (tmp_path / "data" / "points.yaml").write_text("points: {}\n")
    return tmp_path


def write(folder: Path, text: str, name: str = "jobs.yaml") -> Path:
    path = folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(textwrap.dedent(text))
    return path


def problems(path: Path) -> str:
    with pytest.raises(FrontexError) as info:
        load_jobs([path])
    return str(info.value)


def test_one_job_file_defaults_and_relative_paths(inputs: Path, monkeypatch) -> None:
    path = write(inputs / "cfg", """\
        workspace: ../data/ws
        texture:
          texel_size: 0.02
        """)
    monkeypatch.chdir(inputs / "data")  # relative paths must not depend on the working directory
    [lj] = load_jobs([path])
    job = lj.job
    assert job.workspace == inputs / "data" / "ws"
    assert job.name == "ws"                                   # from the workspace folder
    assert Path(job.output) == inputs / "cfg" / "out" / "ws"  # default out/{name}, from the file's folder
    assert job.texture.texel_size == 0.02
    # every option not given keeps the model's default (written once, in options.py)
    assert job.texture.model_dump(exclude={"texel_size"}) == TextureOptions().model_dump(exclude={"texel_size"})
    assert job.export == ExportOptions() and job.check == CheckOptions() and job.calibrate == CalibrateOptions()


def test_defaults_deep_merged_job_keys_win(inputs: Path) -> None:
    path = write(inputs, """\
        defaults:
          output: results/{name}
          texture: {max_page_size: 1024, gutter: 2}
          export: {formats: [glb, obj]}
        jobs:
          - name: a
            workspace: data/ws
          - name: b
            colmap: data/ws/sparse/0
            images: data/ws/images
            mesh: data/mesh.obj
            texture: {gutter: 8}
            export: {formats: [wrl]}
        """)
    a, b = (lj.job for lj in load_jobs([path]))
    assert (a.texture.max_page_size, a.texture.gutter, a.export.formats) == (1024, 2, ["glb", "obj"])
    assert (b.texture.max_page_size, b.texture.gutter, b.export.formats) == (1024, 8, ["wrl"])  # list replaced
    assert Path(a.output) == inputs / "results" / "a" and Path(b.output) == inputs / "results" / "b"
    assert b.mesh == inputs / "data" / "mesh.obj" and b.images == inputs / "data" / "ws" / "images"


BAD = [
    # (file text, expected message parts)
    ("""\
     jobs:
       - workspace: data/ws
         name: a
       - workspace: data/ws
         name: b
       - workspace: data/ws
         name: c
         texture:
           texel_size: -1
     """, ['jobs.yaml, line 9: jobs[2].texture.texel_size: expected "auto" or a positive number, got -1.']),
    ("""\
     workspace: data/ws
     texture:
       texel_szie: 0.1
     """, ['line 3: texture.texel_szie: unknown key; did you mean "texel_size"?']),
    ("""\
     jobs:
       - workspace: data/ws
         exprt: {formats: [glb]}
     """, ['line 3: jobs[0].exprt: unknown key; did you mean "export"?', "Allowed keys here: name, output"]),
    ("""\
     defaults:
       texture: {gutter: 0}
     jobs:
       - {workspace: data/ws, name: a}
       - {workspace: data/ws, name: b}
     """, ["1 problem(s)", "line 2: defaults.texture.gutter: expected an integer from 1 to 64, got 0."]),
    ("""\
     workspace: data/ws
     export:
       formats: [glb, png]
       jpeg_quality: 101
       y_up: maybe
     """, ['line 3: export.formats[1]: expected one of "glb", "wrl", "obj", got "png".',
           "line 4: export.jpeg_quality: expected an integer from 1 to 100, got 101.",
           'line 5: export.y_up: expected true or false, got "maybe".']),
    ("""\
     workspace: data/ws
     check: {on_failed: ignore}
     calibrate: {camera_model: FISHEYE}
     """, ['check.on_failed: expected one of "skip", "stop", got "ignore".',
           'calibrate.camera_model: expected one of "SIMPLE_PINHOLE", "PINHOLE"']),
    ("""\
     workspace: data/ws
     colmap: data/ws/sparse/0
     """, ["line 1: give exactly one camera source: workspace, colmap (with images), cameras or "
           "correspondences; got workspace and colmap."]),
    ("""\
     colmap: data/ws/sparse/0
     mesh: data/mesh.obj
     """, ["colmap needs images"]),
    ("""\
     correspondences: data/points.yaml
     """, ["correspondences needs mesh"]),
    ("""\
     correspondences: data/points.yaml
     mesh: data/mesh.obj
     control: data/points.yaml
     """, ["control is for checking COLMAP cameras"]),
    ("""\
     jobs:
       - name: a
         colmap: data/ws/sparse/0
         images: data/photos
         mesh: data/missing.ply
     """, ["line 4: jobs[0].images: ", "data/photos does not exist",
           "line 5: jobs[0].mesh: ", "data/missing.ply does not exist"]),
    ("""\
     jobs:
       - {name: a, workspace: data/mesh.obj}
     """, ["jobs[0].workspace: ", "is a file; expected a folder."]),
    ("""\
     jobs:
       - {name: "my job", workspace: data/ws}
     """, ["jobs[0].name: expected a name of letters, digits, '.', '_' and '-' (it names a folder), got \"my job\"."]),
    ("""\
     jobs: {workspace: data/ws}
     """, ["line 1: jobs: expected a list of jobs"]),
    ("""\
     defaults: {}
     job: []
     """, ['job: unknown key; did you mean "jobs"?']),
    ("""\
     jobs:
       - workspace: data/ws
         workspace: data/ws
     """, ["line 3: not valid YAML (key 'workspace' appears twice (first on line 2))"]),
    ("""\
     jobs:
       - workspace: [data/ws
     """, ["jobs.yaml, line 3: not valid YAML"]),
    ("""\
     jobs:
       - {name: a, workspace: data/ws}
       - {name: a, workspace: data/ws, output: out/other}
     """, ["job name 'a' is also the name of"]),
    ("""\
     jobs:
       - {name: a, workspace: data/ws, output: out/same}
       - {name: b, workspace: data/ws, output: out/same}
     """, ["is also the output of", "every job needs its own output folder"]),
    ("""\
     jobs:
       - {name: a, workspace: data/ws, output: data}
     """, ["overlaps the input workspace"]),
    ("""\
     jobs:
       - {name: a, workspace: data/ws, output: data/ws/images/out}
     """, ["overlaps the input workspace photos"]),
    ("""\
     jobs:
       - {name: a, workspace: data/ws, output: data/ws/frontex}
       - {name: b, workspace: data/ws, texture: {texel_size: 0.0}}
     """, ["1 problem(s)", "jobs[1].texture.texel_size: expected"]),  # output inside a workspace is fine
]


@pytest.mark.parametrize("text, expected", BAD, ids=[f"bad{i}" for i in range(len(BAD))])
def test_bad_config_messages(inputs: Path, text: str, expected: list[str]) -> None:
    path = write(inputs, text)
    message = problems(path)
    assert str(path) in message
    for part in expected:
        assert part in message, f"{part!r} not in:\n{message}"


def test_output_folder_not_written_by_frontex_is_refused(inputs: Path) -> None:
    theirs = inputs / "theirs"
    theirs.mkdir()
    (theirs / "notes.txt").write_text("keep me")
    path = write(inputs, "workspace: data/ws\noutput: theirs\n")
    assert "exists and was not written by frontex run" in problems(path)
    assert (theirs / "notes.txt").read_text() == "keep me"


def test_all_files_reported_at_once(inputs: Path) -> None:
    one = write(inputs, "workspace: data/ws\ntexture: {gutter: 0}\n", "one.yaml")
    two = write(inputs, "workspace: data/nowhere\n", "two.yaml")
    with pytest.raises(FrontexError) as info:
        load_jobs([one, two])
    assert "one.yaml, line 2: texture.gutter" in str(info.value)
    assert "two.yaml, line 1: workspace: " in str(info.value) and "does not exist" in str(info.value)


def test_cli_config_error_exit_2(inputs: Path, capsys) -> None:
    path = write(inputs, "workspace: data/ws\ntexture: {texel_size: -1}\n")
    assert cli_main(["run", str(path)]) == 2
    err = capsys.readouterr().err
    assert 'texture.texel_size: expected "auto" or a positive number, got -1' in err
    assert "Traceback" not in err


def test_python_job_objects_resolve_against_cwd(inputs: Path, monkeypatch) -> None:
    monkeypatch.chdir(inputs)
    job = Job(workspace="data/ws", name="x")
    resolved = job.resolved(Path.cwd())
    assert resolved.workspace == inputs / "data" / "ws" and Path(resolved.output) == inputs / "out" / "x"
    with pytest.raises(Exception, match="give exactly one camera source"):
        Job(mesh="data/mesh.obj")


@pytest.mark.parametrize("kind", list(KINDS))
def test_examples_validate_and_list_every_default(kind: str, tmp_path: Path, capsys) -> None:
    assert cli_main(["config", "--example", kind]) == 0
    text = capsys.readouterr().out
    assert text == example_yaml(kind)
    path = tmp_path / f"{kind}.yaml"
    path.write_text(text)
    jobs = [lj.job for lj in load_file(path, check_files=False)]
    assert len(jobs) == (4 if kind == "batch" else 1)
    data = yaml.safe_load(text)
    section = data["defaults"] if kind == "batch" else data
    # every option of the stages shown is written with the model's default (survey: but align)
    assert section["texture"] == TextureOptions().model_dump(mode="json")
    assert section["export"] == ExportOptions().model_dump(mode="json")
    if kind == "cad":
        assert data["calibrate"] == CalibrateOptions().model_dump(mode="json")
    if kind == "survey":
        assert data["check"] == CheckOptions(align_to_control=True).model_dump(mode="json")
    for name, info in TextureOptions.model_fields.items():
        if info.description:
            assert info.description.split()[0] in text


@pytest.mark.parametrize("name", ["colmap", "cad", "survey", "batch"])
def test_repository_configs_validate_with_their_inputs(name: str) -> None:
    jobs = load_jobs([REPO / "configs" / f"{name}.yaml"])
    assert jobs and all(Path(lj.job.output).is_relative_to(REPO / "out") for lj in jobs)
