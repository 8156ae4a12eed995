"""Bad input to the texturing commands, as a user makes it: every mistake gives exit status 2 and
one paragraph on stderr naming the thing (no traceback), or, where the run can go on, a warning
naming it; nothing half-written is left in the output folder and the inputs are never changed.

Skipping a photo is checked against its ground truth: the run gives the same model bytes as a
run whose camera model never had that photo.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from frontex_sfm.pipeline import Scene, load_scene, texture, write_outputs

FRONTEX = Path(sys.executable).parent / "frontex"
MODEL = ("model.glb", "model.wrl", "model.obj", "model.mtl", "model_page0.png")


def user_error(code: int, err: str, command: str, *needles: str) -> None:
    """Exit status 2, one paragraph ``frontex COMMAND: error: ...`` naming every needle."""
    assert code == 2, err
    assert "Traceback" not in err
    errors = [line for line in err.splitlines() if line.startswith(f"frontex {command}: error: ")]
    assert len(errors) == 1, err
    message = err[err.index(errors[0]):]
    assert "\n\n" not in message.strip()
    for needle in needles:
        assert needle in message, (needle, message)


def texture_args(ws: Path, out: Path, *extra, mesh: Path | None = None, images: Path | None = None):
    return ("texture", "--colmap", ws / "sparse" / "0", "--images", images or ws / "images",
            "--mesh", mesh or ws / "meshed-poisson.ply", "-o", out, *extra)


def folder_digest(root: Path, skip: str | None = None) -> dict[str, str]:
    """sha256 of every file under root (relative path -> digest), optionally skipping a sub-folder."""
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file() and not (skip and p.relative_to(root).parts[0] == skip)}


def warnings_of(err: str) -> list[str]:
    return [line for line in err.splitlines() if not line.startswith(("[", "  ", "COLMAP model", "atlas:", "page ",
                                                                      "photo ", "faces:", "texels:", "time:",
                                                                      "wrote "))]


# ----------------------------------------------------------------------------------------------
# Photos


def _texture_without(ws: Path, out: Path, drop: str) -> None:
    """Reference: the same workspace textured with photo ``drop`` taken out of the camera list."""
    scene = load_scene(mesh=ws / "meshed-poisson.ply", colmap=ws / "sparse" / "0", images=ws / "images")
    scene.views = [v for v in scene.views if v.name != drop]
    write_outputs(texture(scene), out)


@pytest.mark.parametrize("damage, problem", [("delete", "not found"), ("junk", "could not be read as an image"),
                                             ("small", "is 160x120 pixels but its camera says 320x240")])
def test_bad_photo_is_skipped_like_an_absent_one(pinhole_ws, copy_ws, tmp_path, cli, damage, problem):
    _, session_ws = pinhole_ws
    ws = copy_ws(session_ws)
    photo = ws / "images" / "photo_001.png"
    if damage == "delete":
        photo.unlink()
    elif damage == "junk":
        photo.write_bytes(b"this is not an image\n" * 10)
    else:
        import cv2

        cv2.imwrite(str(photo), np.zeros((120, 160, 3), np.uint8))
    code, err = cli(*texture_args(ws, tmp_path / "out"))
    assert code == 0, err
    assert "photos: 4 used, 1 skipped (photo_001.png)" in err  # in the summary
    warning = [w for w in warnings_of(err) if "skipping" in w]
    assert len(warning) == 1 and "photo_001.png" in warning[0] and problem in warning[0], err
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["photos_skipped"] == ["photo_001.png"]
    assert "photo_001.png" not in report["photos"] and len(report["photos"]) == 4
    # the skipped photo is treated as absent from the start: view selection never chose it
    _texture_without(session_ws, tmp_path / "ref", "photo_001.png")
    for name in MODEL:
        assert (tmp_path / "out" / name).read_bytes() == (tmp_path / "ref" / name).read_bytes(), name

    code, err = cli(*texture_args(ws, tmp_path / "strict", "--strict"))
    user_error(code, err, "texture", "photo_001.png", problem, "--strict")
    assert not (tmp_path / "strict").exists()


def damage_png_pixels(photo: Path) -> None:
    """Flip bytes inside the first IDAT chunk's compressed data and fix its CRC: the header and
    every chunk check out, only inflating the pixels fails."""
    import struct
    import zlib

    data = bytearray(photo.read_bytes())
    pos = 8
    while pos < len(data):
        (n,) = struct.unpack(">I", data[pos:pos + 4])
        if data[pos + 4:pos + 8] == b"IDAT":
            for k in range(pos + 8 + n // 2, pos + 8 + n // 2 + min(64, n // 4)):
                data[k] ^= 0xFF
            data[pos + 8 + n:pos + 12 + n] = struct.pack(">I", zlib.crc32(bytes(data[pos + 4:pos + 8 + n])))
            break
        pos += 12 + n
    photo.write_bytes(bytes(data))


def test_photo_that_fails_while_baking_is_skipped(pinhole_ws, copy_ws, tmp_path, cli):
    """A PNG whose header and chunks are intact but whose pixels do not inflate: only the decode
    while baking finds it."""
    _, session_ws = pinhole_ws
    ws = copy_ws(session_ws)
    photo = ws / "images" / "photo_004.png"
    damage_png_pixels(photo)
    code, err = cli(*texture_args(ws, tmp_path / "out", "-q"))
    assert code == 0, err
    assert any("photo_004.png" in w and "could not be read" in w for w in warnings_of(err)), err
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["photos_skipped"] == ["photo_004.png"]
    assert report["texels_per_photo"]["photo_004.png"] == 0
    code, err = cli(*texture_args(ws, tmp_path / "strict", "--strict"))
    user_error(code, err, "texture", "photo_004.png", "could not be read")
    assert not (tmp_path / "strict").exists()


@pytest.mark.parametrize("layout", ["png", "jpeg"])
def test_truncated_photo_is_skipped_before_the_run(pinhole_ws, opencv_ws, copy_ws, tmp_path, cli, layout):
    """A truncated photo (the end of the file missing) is found before the run and skipped like
    an absent one: the model is byte for byte the model made without that photo. OpenCV alone
    decodes a truncated JPEG with its missing part grey, saying so only on stderr."""
    if layout == "png":
        root = copy_ws(pinhole_ws[1])
        sparse, images, mesh, name = root / "sparse" / "0", root / "images", root / "meshed-poisson.ply", "photo_001.png"
    else:  # the undistorted layout holds JPEG photos
        root = copy_ws(opencv_ws[1]) / "dense" / "0"
        sparse, images, mesh, name = root / "sparse", root / "images", root / "meshed-poisson.ply", "photo_001.jpg"
    args = ("texture", "--colmap", sparse, "--images", images, "--mesh", mesh)
    code, err = cli(*args, "-o", tmp_path / "ref_all", "-q")
    assert code == 0, err
    reference = load_scene(mesh=mesh, colmap=sparse, images=images)
    reference.views = [v for v in reference.views if v.name != name]
    write_outputs(texture(reference), tmp_path / "ref")
    photo = images / name
    data = photo.read_bytes()
    photo.write_bytes(data[: len(data) * 2 // 3])
    code, err = cli(*args, "-o", tmp_path / "out")
    assert code == 0, err
    warning = [w for w in warnings_of(err) if "skipping" in w]
    assert len(warning) == 1 and name in warning[0] and "truncated or damaged" in warning[0], err
    assert json.loads((tmp_path / "out" / "report.json").read_text())["photos_skipped"] == [name]
    for model in MODEL:
        assert (tmp_path / "out" / model).read_bytes() == (tmp_path / "ref" / model).read_bytes(), model
    code, err = cli(*args, "-o", tmp_path / "strict", "--strict")
    user_error(code, err, "texture", name, "truncated or damaged", "--strict")
    assert not (tmp_path / "strict").exists()


def test_no_usable_photo(pinhole_ws, copy_ws, tmp_path, cli):
    import cv2

    ws = copy_ws(pinhole_ws[1])
    for photo in (ws / "images").iterdir():
        cv2.imwrite(str(photo), np.zeros((240, 321, 3), np.uint8))
    code, err = cli(*texture_args(ws, tmp_path / "out"))
    user_error(code, err, "texture", "none of the 5 photos can be used", "321x240")
    assert not (tmp_path / "out").exists()


def test_image_names_match_no_file(pinhole_ws, opencv_ws, tmp_path, cli):
    ws = pinhole_ws[1]
    wrong = opencv_ws[1] / "dense" / "0" / "images"  # photo_000.jpg ... where the model says .png
    code, err = cli(*texture_args(ws, tmp_path / "out", images=wrong))
    user_error(code, err, "texture", "photo_000.png", str(wrong), "--images")
    code, err = cli(*texture_args(ws, tmp_path / "out", images=tmp_path / "no_such_folder"))
    user_error(code, err, "texture", str(tmp_path / "no_such_folder"), "not a folder")
    assert not (tmp_path / "out").exists()


def test_camera_sources_that_are_not_models(pinhole_ws, tmp_path, cli):
    ws = pinhole_ws[1]
    code, err = cli("texture", "--colmap", ws / "images", "--images", ws / "images", "--mesh",
                    ws / "meshed-poisson.ply", "-o", tmp_path / "out")
    user_error(code, err, "texture", str(ws / "images"), "no COLMAP model", "sparse/0")
    broken = tmp_path / "broken"
    broken.mkdir()
    for name in ("cameras.bin", "images.bin", "points3D.bin"):
        (broken / name).write_bytes(b"\x07" * 5)
    code, err = cli("texture", "--colmap", broken, "--images", ws / "images", "--mesh",
                    ws / "meshed-poisson.ply", "-o", tmp_path / "out")
    user_error(code, err, "texture", str(broken), "is not a valid COLMAP")
    # a COLMAP model given as --cameras: no calibrate record of where its photos are
    code, err = cli("texture", "--cameras", ws / "sparse" / "0", "--mesh", ws / "meshed-poisson.ply",
                    "-o", tmp_path / "out")
    user_error(code, err, "texture", str(ws / "sparse" / "0"), "--images")
    assert not (tmp_path / "out").exists()


# ----------------------------------------------------------------------------------------------
# Meshes


def test_mesh_files_that_cannot_be_used(pinhole_ws, tmp_path, cli):
    ws = pinhole_ws[1]
    cases = {"missing.ply": None, "points.xyz": b"0 0 0\n1 0 0\n", "broken.ply": b"ply\nformat nonsense\n",
             "no_faces.obj": b"v 0 0 0\nv 1 0 0\nv 0 1 0\n"}
    needles = {"missing.ply": "does not exist", "points.xyz": "'.xyz' is not supported",
               "broken.ply": "could not be read as a mesh", "no_faces.obj": "no faces"}
    for name, data in cases.items():
        if data is not None:
            (tmp_path / name).write_bytes(data)
        code, err = cli(*texture_args(ws, tmp_path / "out", mesh=tmp_path / name))
        user_error(code, err, "texture", str(tmp_path / name), needles[name])
    assert not (tmp_path / "out").exists()


def _defective_mesh(scene) -> tuple[np.ndarray, np.ndarray, dict]:
    """The scene's mesh plus 2 zero-area faces, 3 duplicates and a fin of 2 faces on one edge
    (that edge then has 4 faces: 1 non-manifold edge)."""
    V, F = scene.vertices, scene.faces
    a, b = F[3][0], F[3][1]
    mid = 0.5 * (V[F[2][0]] + V[F[2][1]])
    fin = 0.5 * (V[a] + V[b]) + [[0.2, 0.3, 0.4], [-0.3, 0.2, 0.3]]
    vertices = np.vstack([V, mid, fin])
    m, f, g = len(V), len(V) + 1, len(V) + 2
    faces = np.vstack([F,
                       [F[0][0], F[0][0], F[0][1]], [F[2][0], F[2][1], m],  # zero area
                       F[0], F[1][::-1], np.roll(F[2], 1),  # duplicates (any corner order)
                       [a, b, f], [b, a, g]])  # the fin
    return vertices, faces, {"degenerate_faces": 2, "duplicate_faces": 3, "non_manifold_edges": 1}


def test_degenerate_duplicate_and_non_manifold_faces(pinhole_ws, tmp_path, cli):
    from frontex_sfm.mesh.load import load_mesh

    scene, ws = pinhole_ws
    vertices, faces, truth = _defective_mesh(scene)
    mesh = tmp_path / "defects.ply"
    trimesh.Trimesh(vertices, faces, process=False, validate=False).export(mesh)
    assert len(load_mesh(mesh)[1]) == len(faces)  # the file holds the defects
    code, err = cli(*texture_args(ws, tmp_path / "out", "-q", mesh=mesh))
    assert code == 0, err
    warns = warnings_of(err)
    assert any("5 faces not textured" in w and "2 of zero area" in w and "3 duplicates" in w for w in warns), err
    assert any("1 non-manifold edges" in w for w in warns), err
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    for key, value in truth.items():
        assert report["mesh"][key] == value, key
    assert report["faces"] == len(faces) and report["faces_textured"] == len(faces) - 5
    view = np.asarray(report["view_per_face"])
    assert len(view) == len(faces) and (view[len(scene.faces):len(scene.faces) + 5] == -1).all()
    # the written model holds the kept faces only, none of zero area
    obj = trimesh.load(tmp_path / "out" / "model.obj", process=False, force="mesh")
    assert len(obj.faces) == len(faces) - 5 and obj.area_faces.min() > 1e-6


def test_nan_vertices(pinhole_ws, tmp_path, cli, caplog):
    scene, ws = pinhole_ws
    vertices = scene.vertices.copy()
    vertices[7] = np.nan
    # Python API with such vertices in memory: their faces are set aside, the rest textured
    loaded = load_scene(mesh=ws / "meshed-poisson.ply", colmap=ws / "sparse" / "0", images=ws / "images")
    with caplog.at_level("WARNING", logger="frontex_sfm"):
        result = texture(Scene(views=loaded.views, vertices=vertices, faces=scene.faces))
    touching = int(np.isin(scene.faces, [7]).any(axis=1).sum())
    assert touching >= 3 and result.report["mesh"]["nan_faces"] == touching
    assert result.report["faces_textured"] == len(scene.faces) - touching
    assert np.isfinite(result.vertices).all() and np.isfinite(result.uvs).all()
    assert f"{touching} with NaN vertices" in caplog.text and "different frames" not in caplog.text
    # the same faces are textured as without the NaN vertex's faces at all
    kept = ~np.isin(scene.faces, [7]).any(axis=1)
    reference = texture(Scene(views=loaded.views, vertices=scene.vertices, faces=scene.faces[kept]))
    assert result.report["view_per_face"] == [v if k else -1 for v, k in
                                              zip(_spread(reference.report["view_per_face"], kept), kept)]
    # a mesh file with NaN coordinates is refused by the mesh reader, naming the problem
    mesh = tmp_path / "nan.ply"
    trimesh.Trimesh(vertices, scene.faces, process=False, validate=False).export(mesh)
    code, err = cli(*texture_args(ws, tmp_path / "out", mesh=mesh))
    user_error(code, err, "texture", str(mesh), "NaN")
    assert not (tmp_path / "out").exists()


def _spread(values: list, kept: np.ndarray) -> list:
    """Values of the kept entries put back at their places (-1 elsewhere)."""
    out = np.full(len(kept), -1)
    out[kept] = values
    return out.tolist()


@pytest.mark.parametrize("name, change", [("shifted", lambda v: v + [500.0, 0.0, 0.0]),
                                          ("millimetres", lambda v: v * 0.001)])
def test_mesh_in_another_frame_is_detected(pinhole_ws, tmp_path, cli, name, change):
    scene, ws = pinhole_ws
    mesh = tmp_path / f"{name}.ply"
    trimesh.Trimesh(change(scene.vertices), scene.faces, process=False).export(mesh)
    code, err = cli(*texture_args(ws, tmp_path / "out", "-q", mesh=mesh))
    assert code == 0, err
    frame = [w for w in warnings_of(err) if "different frames" in w]
    assert len(frame) == 1 and str(mesh) in frame[0] and "control points" in frame[0], err


def test_mesh_no_photo_sees(pinhole_ws, tmp_path, cli):
    scene, ws = pinhole_ws
    mesh = tmp_path / "above.ply"  # 10 km above the street-level cameras
    trimesh.Trimesh(scene.vertices + [0.0, 0.0, 1e4], scene.faces, process=False).export(mesh)
    code, err = cli(*texture_args(ws, tmp_path / "out", mesh=mesh))
    user_error(code, err, "texture", str(mesh), "no photo sees any of its 26 faces", "different frames",
               "control points", "--align-to-control")
    assert not (tmp_path / "out").exists()


# ----------------------------------------------------------------------------------------------
# Output folder


def test_output_folder_that_cannot_be_written(pinhole_ws, tmp_path, cli):
    ws = pinhole_ws[1]
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    for out in (blocker, blocker / "out"):
        code, err = cli(*texture_args(ws, out))
        user_error(code, err, "texture", str(out), "-o/--output")
        assert "[visibility]" not in err  # refused before the run, not after it
    code, err = cli("demo", "-o", blocker)
    user_error(code, err, "demo", str(blocker), "-o/--output")
    assert blocker.read_text() == "not a folder"


def test_output_folder_without_permission(pinhole_ws, tmp_path, cli, monkeypatch):
    ws = pinhole_ws[1]
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    if os.geteuid() == 0:  # root may write anywhere: let the permission check see what a user would
        real_access = os.access
        monkeypatch.setattr(os, "access", lambda p, mode, **kw: Path(p) != locked and real_access(p, mode, **kw))
    try:
        code, err = cli(*texture_args(ws, locked / "out"))
        user_error(code, err, "texture", str(locked / "out"), "no write permission", str(locked))
        assert "[visibility]" not in err and not (locked / "out").exists()
    finally:
        locked.chmod(0o755)


def test_failed_write_leaves_no_partial_model(pinhole_ws, tmp_path, cli, monkeypatch):
    import frontex_sfm.export as export

    ws = pinhole_ws[1]
    out = tmp_path / "out"

    def disk_full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(export, "write_wrl", disk_full)  # the GLB is written before it, the OBJ after
    code, err = cli(*texture_args(ws, out))
    user_error(code, err, "texture", str(out), os.strerror(errno.ENOSPC), "no model file was written")
    assert not out.exists()
    # over an earlier run's output: those files stay exactly as they were, nothing is added
    monkeypatch.undo()
    code, err = cli(*texture_args(ws, out, "-q", "--texel-size", "0.1"))
    assert code == 0, err
    before = folder_digest(out)
    monkeypatch.setattr(export, "write_wrl", disk_full)
    code, err = cli(*texture_args(ws, out))
    assert code == 2
    assert folder_digest(out) == before and sorted(p.name for p in out.iterdir()) == sorted(before)


# ----------------------------------------------------------------------------------------------
# Inputs are never changed; no traceback from the real command


def test_inputs_are_never_modified(pinhole_ws, copy_ws, tmp_path, cli):
    scene, session_ws = pinhole_ws
    ws = copy_ws(session_ws)
    (ws / "images" / "photo_002.png").write_bytes(b"broken")  # a skipped photo on the way
    vertices, faces, _ = _defective_mesh(scene)
    trimesh.Trimesh(vertices, faces, process=False, validate=False).export(ws / "meshed-poisson.ply")
    before = folder_digest(ws)
    times = {p: p.stat().st_mtime_ns for p in ws.rglob("*")}
    code, err = cli(*texture_args(ws, tmp_path / "out", "-q"))
    assert code == 0, err
    code, err = cli("colmap", ws, "-q")  # output inside the workspace: WORKSPACE/frontex
    assert code == 0, err
    assert folder_digest(ws, skip="frontex") == before
    assert {p: p.stat().st_mtime_ns for p in ws.rglob("*") if p.relative_to(ws).parts[0] != "frontex"
            and p != ws} == {p: t for p, t in times.items()}
    assert {p.name for p in ws.iterdir()} == {"images", "sparse", "meshed-poisson.ply", "frontex"}


def test_real_command_prints_no_traceback(pinhole_ws, tmp_path):
    ws = pinhole_ws[1]
    r = subprocess.run([str(FRONTEX), *map(str, texture_args(ws, tmp_path / "out", mesh=tmp_path / "gone.obj"))],
                       capture_output=True, text=True, timeout=120)
    user_error(r.returncode, r.stderr, "texture", str(tmp_path / "gone.obj"), "does not exist")
    assert r.stdout == ""
