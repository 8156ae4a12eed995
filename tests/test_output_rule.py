"""The one output-folder rule of every command, photos only from the photos folder, and the
permissions of what frontex writes.

Every case is checked against what the user had: the bytes of their files before and after.
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
from pathlib import Path

import numpy as np
import pycolmap
import pytest
import trimesh

MARKER_NAME = ".frontex-output"  # frontex_sfm.outputs.MARKER_NAME, written out: the tests run on older code too

REPO = Path(__file__).resolve().parents[1]
CALIBRATE_SAMPLE = REPO / "configs" / "calibrate_sample" / "house.yaml"
CHECK_SAMPLE = REPO / "configs" / "check_sample"


def user_error(code: int, err: str, command: str, *needles: str) -> str:
    """Exit status 2, one paragraph ``frontex COMMAND: error: ...`` naming every needle."""
    assert code == 2, err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.startswith(f"frontex {command}: error: ")]
    assert len(lines) == 1, err
    for needle in needles:
        assert str(needle) in lines[0], (needle, lines[0])
    return lines[0]


def digest(root: Path) -> dict[str, str]:
    root = Path(root)
    if root.is_file():
        return {root.name: hashlib.sha256(root.read_bytes()).hexdigest()}
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def texture_args(ws: Path, out: Path, *extra, mesh=None, images=None, sparse=None):
    return ("texture", "--colmap", sparse or ws / "sparse" / "0", "--images", images or ws / "images",
            "--mesh", mesh or ws / "meshed-poisson.ply", "-o", out, "-q", *extra)


# ----------------------------------------------------------------------------------------------
# 1. the input mesh is never overwritten (nor photos or a model inside -o)


@pytest.mark.parametrize("suffix", [".obj", ".glb", ".wrl", ".ply"])
def test_mesh_in_the_output_folder_is_never_overwritten(pinhole_ws, tmp_path, cli, suffix):
    scene, ws = pinhole_ws
    out = tmp_path / "D"
    out.mkdir()
    mesh = out / f"model{suffix}"
    if suffix == ".wrl":  # a VRML97 IndexedFaceSet, written by hand (trimesh writes no VRML)
        points = " ".join(f"{x} {y} {z}" for x, y, z in scene.vertices)
        index = " ".join(f"{a} {b} {c} -1" for a, b, c in scene.faces)
        mesh.write_text(f"#VRML V2.0 utf8\nShape {{ geometry IndexedFaceSet {{ coord Coordinate {{ point [ {points} ] }} "
                        f"coordIndex [ {index} ] }} }}\n")
    else:
        trimesh.Trimesh(scene.vertices, scene.faces, process=False).export(mesh)
    before = digest(out)
    for extra in ((), ("--overwrite",)):  # refused even with --overwrite: the mesh is an input
        code, err = cli(*texture_args(ws, out, *extra, mesh=mesh))
        user_error(code, err, "texture", out, mesh, "overlaps the input mesh")
        assert digest(out) == before
    # the same mesh beside the output folder is fine
    code, err = cli(*texture_args(ws, tmp_path / "beside", mesh=mesh))
    assert code == 0, err


def test_photos_or_model_inside_the_output_folder_are_refused(pinhole_ws, copy_ws, tmp_path, cli):
    ws = copy_ws(pinhole_ws[1])
    before = digest(ws)
    for out, needle in ((ws, "overlaps the input"), (ws / "images", "photos folder"),
                        (ws / "images" / "textured", "photos folder"), (ws / "sparse", "COLMAP model"),
                        (ws / "sparse" / "0", "COLMAP model")):
        code, err = cli(*texture_args(ws, out, "--overwrite"))
        user_error(code, err, "texture", out, needle)
    # frontex colmap: the workspace itself is refused; its default WORKSPACE/frontex is not
    code, err = cli("colmap", ws, "-o", ws, "-q")
    user_error(code, err, "colmap", ws, "overlaps the input")
    assert digest(ws) == before
    code, err = cli("colmap", ws, "-q")
    assert code == 0, err
    assert digest(ws / "frontex") and {k: v for k, v in digest(ws).items() if not k.startswith("frontex/")} == before


def test_symlinked_output_onto_an_input_is_refused(pinhole_ws, copy_ws, tmp_path, cli):
    ws = copy_ws(pinhole_ws[1])
    link = tmp_path / "link_to_images"
    link.symlink_to(ws / "images")
    before = digest(ws)
    code, err = cli(*texture_args(ws, link))
    user_error(code, err, "texture", link, ws / "images")
    assert digest(ws) == before


# ----------------------------------------------------------------------------------------------
# 2. a folder frontex did not write is refused unless --overwrite


def test_calibrate_onto_an_existing_colmap_model_is_refused(pinhole_ws, copy_ws, tmp_path, cli):
    ws = copy_ws(pinhole_ws[1])
    model = ws / "sparse" / "0"
    before = digest(model)
    code, err = cli("calibrate", CALIBRATE_SAMPLE, "-o", model, "-q")
    user_error(code, err, "calibrate", model, "frontex did not write", "--overwrite", "cameras.bin")
    assert digest(model) == before
    # the user says so: then it is written (same-named files replaced) and marked as frontex's
    code, err = cli("calibrate", CALIBRATE_SAMPLE, "-o", model, "-q", "--overwrite")
    assert code == 0, err
    assert digest(model) != before and (model / MARKER_NAME).is_file()
    assert pycolmap.Reconstruction(str(model)).num_reg_images() == len(
        json.loads((model / "calibration.json").read_text())["photos"])
    # a rerun into its own output needs no --overwrite
    code, err = cli("calibrate", CALIBRATE_SAMPLE, "-o", model, "-q")
    assert code == 0, err


def test_calibrate_output_may_not_hold_its_inputs(tmp_path, cli):
    import shutil

    sample = Path(shutil.copytree(CALIBRATE_SAMPLE.parent, tmp_path / "sample"))
    before = digest(sample)
    code, err = cli("calibrate", sample / "house.yaml", "-o", sample, "--overwrite")
    user_error(code, err, "calibrate", sample, "overlaps the input correspondences file")
    photos = sample / "photos"
    code, err = cli("calibrate", sample / "house.yaml", "-o", photos, "--overwrite")
    user_error(code, err, "calibrate", photos, "overlaps the input photo")
    assert digest(sample) == before


def test_texture_and_check_refuse_foreign_folders_unless_overwrite(pinhole_ws, tmp_path, cli):
    ws = pinhole_ws[1]
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    code, err = cli(*texture_args(ws, out))
    user_error(code, err, "texture", out, "notes.txt", "--overwrite")
    assert "[visibility]" not in err and sorted(os.listdir(out)) == ["notes.txt"]
    code, err = cli(*texture_args(ws, out, "--overwrite"))
    assert code == 0, err
    assert (out / "notes.txt").read_text() == "mine" and (out / "model.glb").is_file()
    code, err = cli("check", "--colmap", CHECK_SAMPLE / "sparse", "--control", CHECK_SAMPLE / "control.yaml",
                    "-o", tmp_path / "mine_check", "-q")
    assert code in (0, 1), err
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "x.txt").write_text("x")
    code, err = cli("check", "--colmap", CHECK_SAMPLE / "sparse", "--control", CHECK_SAMPLE / "control.yaml",
                    "--write-aligned", tmp_path / "other", "-q")
    user_error(code, err, "check", tmp_path / "other", "--write-aligned", "--overwrite")
    code, err = cli("check", "--colmap", CHECK_SAMPLE / "sparse", "--control", CHECK_SAMPLE / "control.yaml",
                    "-o", CHECK_SAMPLE / "sparse" / "report", "-q")
    user_error(code, err, "check", "overlaps the input COLMAP model")
    assert not (CHECK_SAMPLE / "sparse" / "report").exists()


def test_demo_does_not_replace_a_foreign_workspace_folder(tmp_path, cli):
    (tmp_path / "workspace").mkdir()
    (tmp_path / "workspace" / "thesis.tex").write_text("years of work")
    code, err = cli("demo", "-o", tmp_path, "--regenerate")
    user_error(code, err, "demo", tmp_path / "workspace", "thesis.tex", "--overwrite")
    assert (tmp_path / "workspace" / "thesis.tex").read_text() == "years of work"


# ----------------------------------------------------------------------------------------------
# 7. a non-writable output folder of calibrate: the paragraph, not a traceback


def test_calibrate_into_a_folder_without_permission(tmp_path, cli, monkeypatch):
    locked = tmp_path / "locked"
    locked.mkdir()
    (locked / MARKER_NAME).write_text("")  # frontex's own, from an earlier run
    locked.chmod(0o555)
    try:
        if os.geteuid() == 0:  # root may write anywhere: show the check what a user would meet
            real_access = os.access
            monkeypatch.setattr(os, "access", lambda p, mode, **kw: Path(p) != locked and real_access(p, mode, **kw))
        code, err = cli("calibrate", CALIBRATE_SAMPLE, "-o", locked, "-q")
        user_error(code, err, "calibrate", locked, "no write permission")
        monkeypatch.undo()
        # the permission taken away while running: the paragraph, and nothing left behind
        import frontex_sfm.calibration.output as output

        def refuse(src, dst):
            raise PermissionError(13, "Permission denied", str(dst))

        monkeypatch.setattr(output.os, "replace", refuse)
        code, err = cli("calibrate", CALIBRATE_SAMPLE, "-o", tmp_path / "new", "-q")
        user_error(code, err, "calibrate", tmp_path / "new", "Permission denied")
        assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    finally:
        locked.chmod(0o755)


# ----------------------------------------------------------------------------------------------
# 3. photos only from inside the photos folder


def _rename_image(model_in: Path, model_out: Path, old: str, new: str) -> None:
    rec = pycolmap.Reconstruction(str(model_in))
    for image in rec.images.values():
        if image.name == old:
            image.name = new
    model_out.mkdir(parents=True, exist_ok=True)
    rec.write(str(model_out))


@pytest.mark.parametrize("how", ["dotdot", "absolute", "symlink"])
def test_photos_outside_the_photos_folder_are_refused(pinhole_ws, copy_ws, tmp_path, cli, how):
    ws = copy_ws(pinhole_ws[1])
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (ws / "images" / "photo_001.png").rename(elsewhere / "photo_001.png")
    model = ws / "sparse" / "0"
    if how == "dotdot":
        name = "../../elsewhere/photo_001.png"
        _rename_image(model, model, "photo_001.png", name)
        assert (ws / "images" / name).resolve() == (elsewhere / "photo_001.png").resolve()
    elif how == "absolute":
        name = str(elsewhere / "photo_001.png")
        _rename_image(model, model, "photo_001.png", name)
    else:
        name = "photo_001.png"
        (ws / "images" / name).symlink_to(elsewhere / "photo_001.png")
    code, err = cli(*texture_args(ws, tmp_path / "out"))
    user_error(code, err, "texture", name, ws / "images", elsewhere / "photo_001.png", "--allow-photos-outside")
    assert not (tmp_path / "out").exists()
    # allowed explicitly: the photo is used (it paints texels)
    code, err = cli(*texture_args(ws, tmp_path / "out", "--allow-photos-outside"))
    assert code == 0, err
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert name in report["photos"] and report["texels_per_photo"][name] > 0


def test_batch_job_refuses_photos_outside_too(pinhole_ws, copy_ws, tmp_path):
    from frontex_sfm.batch import run_batch

    ws = copy_ws(pinhole_ws[1])
    (ws / "images" / "photo_002.png").rename(tmp_path / "photo_002.png")
    (ws / "images" / "photo_002.png").symlink_to(tmp_path / "photo_002.png")
    job = {"name": "j", "workspace": str(ws), "output": str(tmp_path / "out_j")}
    [result] = run_batch([job])
    assert result.status == "failed" and "--allow-photos-outside" in result.error and "photo_002.png" in result.error
    [result] = run_batch([{**job, "texture": {"allow_photos_outside": True}}])
    assert result.status == "done", result.error


# ----------------------------------------------------------------------------------------------
# 8. a stale partial folder of an interrupted batch run goes, also when the job is skipped


def test_stale_partial_folder_is_removed_when_the_job_is_skipped(pinhole_ws, tmp_path):
    from frontex_sfm.batch import run_batch

    job = {"name": "house", "workspace": str(pinhole_ws[1]), "output": str(tmp_path / "out" / "house")}
    assert run_batch([job])[0].status == "done"
    # what a kill -9 during a forced rerun leaves: a partial folder with some files in it
    stale = tmp_path / "out" / ".house.partial-x1y2z3"
    stale.mkdir()
    (stale / "model.glb").write_bytes(b"half")
    old = tmp_path / "out" / ".house.old-abc"
    old.mkdir()
    [result] = run_batch([job])
    assert result.status == "skipped"
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["house"]


# ----------------------------------------------------------------------------------------------
# 9. outputs get the permissions the umask gives


def _modes(root: Path) -> dict[str, int]:
    return {str(p.relative_to(root.parent)): stat.S_IMODE(p.stat().st_mode)
            for p in [root, *sorted(root.rglob("*"))] if not p.is_symlink()}


@pytest.mark.parametrize("umask", [0o022, 0o027])
def test_outputs_get_the_umask_modes(pinhole_ws, tmp_path, cli, monkeypatch, umask):
    import frontex_sfm.synthetic as synthetic
    from frontex_sfm.batch import run_batch
    from frontex_sfm.pipeline import load_scene, texture
    from frontex_sfm.synthetic import building_scene

    ws = pinhole_ws[1]
    old = os.umask(umask)
    try:
        file_mode, dir_mode = 0o666 & ~umask, 0o777 & ~umask
        outputs = []
        code, err = cli(*texture_args(ws, tmp_path / "texture"))
        assert code == 0, err
        outputs.append(tmp_path / "texture")
        code, err = cli("calibrate", CALIBRATE_SAMPLE, "-o", tmp_path / "calib", "-q")
        assert code == 0, err
        outputs.append(tmp_path / "calib")
        code, err = cli("check", "--colmap", CHECK_SAMPLE / "sparse", "--control", CHECK_SAMPLE / "control.yaml",
                        "-o", tmp_path / "check", "--write-aligned", tmp_path / "aligned", "-q")
        assert code in (0, 1), err
        outputs += [tmp_path / "check", tmp_path / "aligned"]
        [result] = run_batch([{"name": "b", "workspace": str(ws), "output": str(tmp_path / "batch" / "b")}])
        assert result.status == "done", result.error
        outputs.append(tmp_path / "batch" / "b")
        mesh = texture(load_scene(mesh=ws / "meshed-poisson.ply", colmap=ws / "sparse" / "0", images=ws / "images"))
        (tmp_path / "saved").mkdir()
        mesh.save(tmp_path / "saved" / "m.glb")
        mesh.save(tmp_path / "saved" / "m.obj")
        outputs.append(tmp_path / "saved")
        monkeypatch.setattr(synthetic, "demo_scene", lambda: building_scene(seed=0, n_views=3, width=160, height=120))
        code, err = cli("demo", "-o", tmp_path / "demo", "-q", "--formats", "glb")
        assert code == 0, err
        outputs.append(tmp_path / "demo")
    finally:
        os.umask(old)
    wanted = {"check.json", "report.html", "frontex_job.json", "m.glb", "calibration.json", "report.json",
              MARKER_NAME, "workspace", "textured", "log.txt", "cameras.bin"}
    seen = set()
    for root in outputs:
        for name, mode in _modes(root).items():
            is_dir = (root.parent / name).is_dir()
            assert mode == (dir_mode if is_dir else file_mode), (name, oct(mode))
            seen.add(Path(name).name)
    assert wanted <= seen, wanted - seen


# ----------------------------------------------------------------------------------------------
# 12, 13. flags: plain messages before any work; each flag its own name


def test_bad_flag_values_give_plain_messages_before_any_work(tmp_path, cli):
    missing = tmp_path / "no_model"
    code, err = cli("texture", "--colmap", missing, "--images", tmp_path, "--mesh", tmp_path / "m.ply",
                    "-o", tmp_path / "out", "--texel-size", "-1", "--gutter", "0")
    line = user_error(code, err, "texture", '--texel-size: expected "auto" or a positive number, got -1',
                      "--gutter: expected an integer from 1 to 64, got 0")
    assert "literal" not in line and "constrained" not in line and str(missing) not in line
    code, err = cli("calibrate", CALIBRATE_SAMPLE, "-o", tmp_path / "c", "--outlier-threshold-px", "-3")
    user_error(code, err, "calibrate", "--outlier-threshold-px: expected a positive number, got -3")
    code, err = cli("check", "--colmap", missing, "--control", tmp_path / "c.yaml", "--outlier-ratio", "abc")
    user_error(code, err, "check", "--outlier-ratio: expected a positive number, got abc")
    code, err = cli("colmap", missing, "--max-page-size", "0")
    user_error(code, err, "colmap", "--max-page-size: expected a positive integer, got 0")


@pytest.mark.parametrize("command, new, old, dest, value", [
    ("texture", "--colour-outlier-threshold", "--outlier-threshold", "TextureOptions.outlier_threshold", "31"),
    ("texture", "--check-outlier-ratio", "--check-outlier-threshold", "CheckOptions.outlier_threshold", "7"),
    ("check", "--outlier-ratio", "--outlier-threshold", "CheckOptions.outlier_threshold", "6"),
    ("calibrate", "--outlier-threshold-px", "--outlier-threshold", "outlier_threshold_px", "3.5"),
])
def test_flags_have_their_own_names_and_old_spellings_warn(command, new, old, dest, value):
    from frontex_sfm.cli import build_parser
    from frontex_sfm.config.cli_flags import deprecation_warnings

    base = {"texture": ["texture", "--colmap", "m", "--mesh", "x.ply", "-o", "o"],
            "check": ["check", "--colmap", "m", "--control", "c.yaml"],
            "calibrate": ["calibrate", "c.yaml", "-o", "o"]}[command]
    parser = build_parser()
    args = parser.parse_args(base + [new, value])
    assert getattr(args, dest) == value and deprecation_warnings(args) == []
    args = parser.parse_args(base + [old, value])
    assert getattr(args, dest) == value
    assert deprecation_warnings(args) == [f"{old} is deprecated; use {new} (the same option, with a name of its own)."]
    help_text = parser._subparsers._group_actions[0].choices[command].format_help()
    assert new in help_text and f"{old} " not in help_text


def test_deprecated_flag_warns_on_the_command_line(pinhole_ws, tmp_path, cli):
    ws = pinhole_ws[1]
    code, err = cli(*texture_args(ws, tmp_path / "out", "--outlier-threshold", "35"))
    assert code == 0, err
    assert "--outlier-threshold is deprecated; use --colour-outlier-threshold" in err
