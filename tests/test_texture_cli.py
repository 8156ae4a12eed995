"""End-to-end tests of the texturing commands as a user runs them: ``frontex texture`` (COLMAP
model or ``frontex calibrate`` output), ``frontex colmap`` on both COLMAP layouts, ``frontex
demo``, progress / summary / ``--quiet``, report.json, byte-identical reruns and the option flags.

The written model is checked against the ground truth: the OBJ file is read back, rendered from
new viewpoints and compared with the synthetic scene's true texture (PSNR inside the faces the
photos see). With these 320 x 240 photos a correct model scores 18-21 dB; a model whose texture
coordinates are flipped, or a flat grey one, scores 12-14 dB.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from frontex_sfm.cameras.view import make_view, project_points
from frontex_sfm.synthetic import camera_rays, cast_pixels, look_at, psnr, render_textured, render_truth

FRONTEX = Path(sys.executable).parent / "frontex"
from frontex_sfm.outputs import MARKER_NAME  # noqa: E402  (frontex's mark in its output folders)

MODEL_FILES = {"model.glb", "model.wrl", "model.obj", "model.mtl", "model_page0.png", "report.json", "report.html"}
MIN_PSNR = 17.0  # dB; correct 18.8-20.8, flipped v 12.5-13.5, flat grey 13.4-13.7
# New viewpoints (not among the photos): the south facade head-on, and the south-west corner.
EVAL_CAMERAS = [([0.0, -20.0, 4.0], [0.0, -4.0, 4.0]), ([-20.0, -14.0, 3.0], [0.0, -2.0, 4.0])]


def run_frontex(*args, cwd=None) -> subprocess.CompletedProcess:
    """The installed ``frontex`` script in a new process, as a user runs it."""
    return subprocess.run([str(FRONTEX), *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=120)


def read_obj_model(path: Path):
    """The written OBJ model: vertices (V, 3), faces (F, 3), corner uvs (F, 3, 2) in the glTF
    convention (v down), face pages (F,), page images (RGB)."""
    v, vt, fv, ft, fp, order = [], [], [], [], [], {}
    page, mtl = 0, None
    for line in path.read_text().splitlines():
        t = line.split()
        if not t:
            continue
        if t[0] == "v":
            v.append([float(x) for x in t[1:4]])
        elif t[0] == "vt":
            vt.append([float(x) for x in t[1:3]])
        elif t[0] == "mtllib":
            mtl = path.parent / t[1]
        elif t[0] == "usemtl":
            page = order.setdefault(t[1], len(order))
        elif t[0] == "f":
            corners = [c.split("/") for c in t[1:]]
            fv.append([int(c[0]) - 1 for c in corners])
            ft.append([int(c[1]) - 1 for c in corners])
            fp.append(page)
    images, name = {}, None
    for line in mtl.read_text().splitlines():
        t = line.split()
        if t and t[0] == "newmtl":
            name = t[1]
        elif t and t[0] == "map_Kd":
            images[name] = cv2.cvtColor(cv2.imread(str(mtl.parent / t[1])), cv2.COLOR_BGR2RGB)
    names = sorted(order, key=order.get) if order else list(images)
    uv = np.asarray(vt, dtype=np.float64)
    uv[:, 1] = 1.0 - uv[:, 1]  # OBJ's origin is the bottom-left corner
    return np.asarray(v), np.asarray(fv), uv[np.asarray(ft)], np.asarray(fp), [images[n] for n in names]


def model_psnr(scene, out: Path) -> list[float]:
    """PSNR of the written model against the truth from EVAL_CAMERAS, inside the faces seen."""
    vertices, faces, corner_uvs, face_page, pages = read_obj_model(out / "model.obj")
    seen = np.flatnonzero(np.asarray(json.loads((out / "report.json").read_text())["view_per_face"]) >= 0)
    scores = []
    for center, target in EVAL_CAMERAS:
        R, t = look_at(np.asarray(center), np.asarray(target))
        view = make_view("eval", "PINHOLE", 320, 240, [300.0, 300.0, 160.0, 120.0], R, t)
        truth, truth_mask = render_truth(scene, view, supersample=2)
        image, mask = render_textured(vertices, faces, corner_uvs, face_page, pages, view)
        on_seen = np.isin(cast_pixels(scene.caster, view).face[:, :, 0], seen)
        assert (mask & truth_mask & on_seen).mean() > 0.2  # the comparison covers a good part of the view
        scores.append(psnr(image, truth, mask & truth_mask & on_seen))
    return scores


def face_sees(scene) -> np.ndarray:
    """(n_views, F) bool: some part of the face is seen by the photo: one of 21 points spread
    over it is in front of the photo, inside it and unoccluded, and the face is seen less
    obliquely than acos(0.1) (the default min_angle_cos)."""
    from frontex_sfm.cameras.view import project_points

    i, j = np.meshgrid(np.arange(6), np.arange(6))
    keep = i + j <= 5
    bary = np.stack([i[keep], j[keep], 5 - i[keep] - j[keep]], axis=1) / 5.0
    bary = 0.9 * bary + 0.1 / 3  # just inside the face, not on its edges
    tri = scene.vertices[scene.faces]
    pts = np.einsum("sk,fkd->fsd", bary, tri).reshape(-1, 3)
    face = np.repeat(np.arange(len(tri)), len(bary))
    out = np.zeros((len(scene.views), len(tri)), dtype=bool)
    for k, view in enumerate(scene.views):
        uv, front = project_points(view, pts)
        inside = front & (uv[:, 0] > 0) & (uv[:, 1] > 0) & (uv[:, 0] < view.width) & (uv[:, 1] < view.height)
        visible = inside & (scene.caster.cast(view.center, pts - view.center).face == face)
        out[k] = np.bincount(face[visible], minlength=len(tri)) > 0
        out[k] &= np.cos(np.radians(scene.info["view_angle_deg"][k])) > 0.1
    return out


# ----------------------------------------------------------------------------------------------
# frontex texture --colmap


def test_texture_command_writes_a_correct_model_and_reports_it(pinhole_ws, tmp_path):
    scene, ws = pinhole_ws
    out = tmp_path / "out"
    r = run_frontex("texture", "--colmap", ws / "sparse" / "0", "--images", ws / "images",
                    "--mesh", ws / "meshed-poisson.ply", "-o", out)
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    assert MODEL_FILES <= {p.name for p in out.iterdir()}
    assert not [p for p in out.iterdir() if p.name.startswith(".") and p.name != MARKER_NAME]  # no temporary files left
    # progress per stage, then the summary
    for stage in ("mesh check", "visibility", "view selection", "atlas", "baking"):
        assert f"[{stage}] done in" in r.stderr
    report = json.loads((out / "report.json").read_text())
    n_faces = len(scene.faces)
    summary = r.stderr[r.stderr.index("faces: "):]
    painted = n_faces - report["faces_unseen"]
    assert (f"faces: {n_faces} in the mesh: {painted} painted from photos, {report['faces_unseen']} seen by no photo"
            in summary)
    assert f"atlas: {report['charts']} charts" in summary and f"{report['pages']} page(s)" in summary
    assert f"texel size {report['texel_size']:.4g} units" in summary
    assert f"{report['texels_unseen']} seen by no photo" in summary and "time: " in summary
    # report.json: the chosen photo of every face, against what the cameras really see
    view = np.asarray(report["view_per_face"])
    assert view.shape == (n_faces,) and report["faces"] == n_faces
    sees = face_sees(scene)
    seen = view >= 0
    assert sees[view[seen], np.flatnonzero(seen)].all()  # each chosen photo sees its face
    assert not seen[scene.groups["bottom"]].any()  # the ground face is seen by no photo
    assert report["faces_unseen"] == int((~seen).sum())
    assert (seen == sees.any(axis=0)).mean() > 0.8  # faces some photo sees are textured
    assert report["photos"] == [v.name for v in scene.views] and report["photos_skipped"] == []
    assert report["texels_painted"] == sum(report["texels_per_photo"].values()) > 0
    assert "seconds" not in report  # timings only on request (--timings): they differ every run
    assert min(model_psnr(scene, out)) > MIN_PSNR


def test_quiet_leaves_only_warnings(pinhole_ws, tmp_path):
    scene, ws = pinhole_ws
    r = run_frontex("texture", "--colmap", ws / "sparse" / "0", "--images", ws / "images",
                    "--mesh", ws / "meshed-poisson.ply", "-o", tmp_path / "out", "--quiet")
    assert r.returncode == 0, r.stderr
    assert r.stdout == ""
    lines = r.stderr.splitlines()
    # This scene's ground face is seen by no photo: that warning is all that remains.
    assert lines and all("seen by no photo" in line for line in lines), r.stderr
    assert (tmp_path / "out" / "model.glb").is_file()


def test_timings_flag_adds_seconds_per_stage(pinhole_ws, tmp_path, cli):
    _, ws = pinhole_ws
    code, err = cli("texture", "--colmap", ws / "sparse" / "0", "--images", ws / "images", "--mesh",
                    ws / "meshed-poisson.ply", "-o", tmp_path, "-q", "--formats", "glb", "--timings")
    assert code == 0, err
    seconds = json.loads((tmp_path / "report.json").read_text())["seconds"]
    assert set(seconds) == {"mesh check", "visibility", "view selection", "seams", "atlas", "baking", "export",
                            "report", "total"}
    assert seconds["total"] >= sum(v for k, v in seconds.items() if k != "total") - 0.01


def test_same_input_gives_the_same_bytes(opencv_ws, tmp_path, cli):
    _, ws = opencv_ws
    runs = []
    for name in ("a", "b"):
        out = tmp_path / name
        code, err = cli("colmap", ws, "--layout", "distorted", "-o", out, "-q")
        assert code == 0, err
        # the command lines in report.json / report.html differ by their -o folder alone
        runs.append({p.name: p.read_bytes().replace(str(out).encode(), b"OUT") for p in out.iterdir()})
    assert set(runs[0]) == MODEL_FILES | {MARKER_NAME}
    assert set(runs[0]) == set(runs[1])
    for name in runs[0]:
        assert runs[0][name] == runs[1][name], name


# ----------------------------------------------------------------------------------------------
# Option flags generated from the options models


@pytest.mark.parametrize("flag, value", [("--texel-size", "-1"), ("--gutter", "0"), ("--gutter", "many"),
                                          ("--max-page-size", "0"), ("--min-angle-cos", "1.5"),
                                          ("--jpeg-quality", "101"), ("--formats", "fbx")])
def test_bad_flag_value_names_the_flag(pinhole_ws, tmp_path, cli, flag, value):
    _, ws = pinhole_ws
    code, err = cli("texture", "--colmap", ws / "sparse" / "0", "--images", ws / "images", "--mesh",
                    ws / "meshed-poisson.ply", "-o", tmp_path / "out", flag, value)
    assert code == 2
    assert flag in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_flags_reach_the_run(pinhole_ws, tmp_path, cli):
    _, ws = pinhole_ws
    out = tmp_path / "out"
    code, err = cli("texture", "--colmap", ws / "sparse" / "0", "--images", ws / "images", "--mesh",
                    ws / "meshed-poisson.ply", "-o", out, "-q", "--texel-size", "0.125", "--gutter", "2",
                    "--formats", "glb", "obj", "--image-format", "jpeg", "--name", "house")
    assert code == 0, err
    report = json.loads((out / "report.json").read_text())
    assert report["texel_size"] == 0.125
    assert {p.name for p in out.iterdir()} == {"house.glb", "house.obj", "house.mtl", "house_page0.jpg",
                                              "report.json", "report.html", MARKER_NAME}
    page = cv2.imread(str(out / "house_page0.jpg"))
    # the atlas area at 0.125 units per texel: the painted faces' area over 0.125^2, plus gutters
    assert page.shape[0] * page.shape[1] < 4 * report["texels_painted"] + 4 * report["texels_unseen"]


# ----------------------------------------------------------------------------------------------
# frontex colmap WORKSPACE


def test_colmap_finds_the_distorted_layout(opencv_ws, tmp_path):
    scene, ws = opencv_ws
    out = tmp_path / "out"
    r = run_frontex("colmap", ws, "-o", out)
    assert r.returncode == 0, r.stderr
    found = r.stderr.splitlines()[0]
    assert "distorted layout" in found and str(ws / "sparse" / "0") in found
    # the originals are used (no resampling by the undistorter); the mesh is COLMAP's, in dense/0
    assert f"photos {ws / 'images'}," in found and f"mesh {ws / 'dense' / '0' / 'meshed-poisson.ply'}" in found
    assert MODEL_FILES <= {p.name for p in out.iterdir()}
    assert min(model_psnr(scene, out)) > MIN_PSNR


def test_colmap_undistorted_layout(opencv_ws, tmp_path, cli):
    scene, ws = opencv_ws
    out = tmp_path / "out"
    code, err = cli("colmap", ws, "--layout", "undistorted", "-o", out)
    assert code == 0, err
    found = err.splitlines()[0]
    dense = ws / "dense" / "0"
    assert "undistorted layout" in found and f"model {dense / 'sparse'}" in found
    assert f"photos {dense / 'images'}" in found and str(dense / "meshed-poisson.ply") in found
    assert json.loads((out / "report.json").read_text())["photos"] == [f"photo_{k:03d}.jpg" for k in range(5)]
    assert min(model_psnr(scene, out)) > MIN_PSNR


@pytest.mark.parametrize("dense", ["dense/0", "dense", "."])  # ".": the dense folder given as WORKSPACE
def test_colmap_finds_an_undistorted_only_workspace(opencv_ws, tmp_path, cli, dense):
    import shutil

    scene, ws = opencv_ws
    root = tmp_path / "ws"
    shutil.copytree(ws / "dense" / "0", root / dense)
    (root / dense / "meshed-poisson.ply").rename(root / dense / "meshed-delaunay.ply")
    code, err = cli("colmap", root, "-q")
    assert code == 0, err
    assert MODEL_FILES <= {p.name for p in (root / "frontex").iterdir()}  # default output folder
    assert min(model_psnr(scene, root / "frontex")) > MIN_PSNR


def test_colmap_unnumbered_sparse_and_overrides(pinhole_ws, opencv_ws, tmp_path, cli):
    """A model straight in sparse/, photos outside the workspace (--images), another mesh (--mesh)."""
    import shutil

    scene, ws = pinhole_ws
    root = tmp_path / "ws"
    shutil.copytree(ws / "sparse" / "0", root / "sparse")
    shutil.copy(opencv_ws[1] / "meshed-poisson.ply", root / "meshed-poisson.ply")  # found, but overridden
    mesh = tmp_path / "elsewhere" / "building.ply"
    mesh.parent.mkdir()
    shutil.copy(ws / "meshed-poisson.ply", mesh)
    code, err = cli("colmap", root, "--images", ws / "images", "--mesh", mesh, "-o", tmp_path / "out")
    assert code == 0, err
    found = err.splitlines()[0]
    assert f"model {root / 'sparse'}," in found and f"photos {ws / 'images'}" in found and f"mesh {mesh}" in found
    assert min(model_psnr(scene, tmp_path / "out")) > MIN_PSNR


def test_colmap_picks_the_largest_of_several_models(pinhole_ws, copy_ws, cli, tmp_path):
    import pycolmap

    _, session_ws = pinhole_ws
    ws = copy_ws(session_ws)
    (ws / "sparse" / "0").rename(ws / "sparse" / "1")
    part = pycolmap.Reconstruction(str(ws / "sparse" / "1"))
    for frame_id in (1, 2, 3):  # a second, smaller model: 2 of the 5 photos
        part.deregister_frame(frame_id)
    (ws / "sparse" / "0").mkdir()
    part.write(str(ws / "sparse" / "0"))
    code, err = cli("colmap", ws, "-o", tmp_path / "out", "--formats", "glb")
    assert code == 0, err
    assert "several sparse models: 1 (5), 0 (2); using 1" in err
    assert len(json.loads((tmp_path / "out" / "report.json").read_text())["photos"]) == 5


def test_colmap_says_what_is_missing(tmp_path, pinhole_ws, cli):
    import shutil

    _, ws = pinhole_ws
    code, err = cli("colmap", tmp_path / "nothing")
    assert code == 2 and "not a folder" in err
    empty = tmp_path / "empty"
    empty.mkdir()
    code, err = cli("colmap", empty)
    assert code == 2 and "Is this a COLMAP workspace?" in err and "--sparse" in err
    root = tmp_path / "nomesh"
    shutil.copytree(ws / "sparse", root / "sparse")
    shutil.copytree(ws / "images", root / "images")
    code, err = cli("colmap", root)
    assert code == 2 and "no mesh found" in err and "meshed-poisson.ply" in err and "--mesh" in err
    code, err = cli("colmap", root, "--layout", "distorted", "--sparse", root / "sparse" / "7",
                    "--mesh", ws / "meshed-poisson.ply")
    assert code == 2 and str(root / "sparse" / "7") in err and "not a folder" in err
    assert not (root / "frontex").exists()


# ----------------------------------------------------------------------------------------------
# frontex calibrate, then frontex texture --cameras


def _correspondences(scene, path: Path, per_photo: int = 20, noise_px: float = 0.3) -> None:
    """A correspondences YAML for the scene's photos, which sit in ``photos/`` beside it: per
    photo, ``per_photo`` surface points where rays through random pixels hit the mesh (so they
    are seen), their pixels with click noise, and no sizes (calibrate reads them from the images)."""
    rng = np.random.default_rng(5)
    points, photos = {}, []
    for k, view in enumerate(scene.views):
        uv = rng.uniform([10, 10], [view.width - 10, view.height - 10], size=(400, 2))
        hits = scene.caster.cast(*camera_rays(view, uv))
        ok = np.flatnonzero(hits.face >= 0)[:per_photo]
        assert len(ok) == per_photo
        marks = {}
        for i in ok:
            pid = f"P{k}_{i}"
            points[pid] = [float(x) for x in hits.points[i]]
            marks[pid] = [float(x) for x in uv[i] + rng.normal(0, noise_px, 2)]
        photos.append({"image": f"photos/{view.name}", "points": marks})
    path.write_text(yaml.safe_dump({"points": points, "photos": photos}, sort_keys=False))


def test_texture_from_calibrate_output(pinhole_ws, tmp_path):
    import shutil

    scene, ws = pinhole_ws
    shutil.copytree(ws / "images", tmp_path / "marks" / "photos")
    _correspondences(scene, tmp_path / "marks" / "house.yaml")
    # relative paths, as a user types them: calibrate records the photo paths relative to here
    # PINHOLE: the test compares the four pinhole parameters with the truth
    r = run_frontex("calibrate", "marks/house.yaml", "-o", "cameras", "--camera-model", "PINHOLE", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    calibration = json.loads((tmp_path / "cameras" / "calibration.json").read_text())
    assert len(calibration["photos"]) == len(scene.views)
    centres = scene.vertices[scene.faces].mean(axis=1)
    sees = face_sees(scene)
    for photo, view, seen in zip(calibration["photos"], scene.views, sees):  # the cameras come out right
        assert photo["width"] == view.width and photo["height"] == view.height
        truth = dict(zip(("fx", "fy", "cx", "cy"), view.camera.params))
        for key, value in photo["camera"]["params"].items():  # within 4 of its own sigmas
            assert abs(value - truth[key]) < 4 * photo["camera"]["params_std"][key], (photo["name"], key)
        # what texturing needs: the mesh lands where the true camera puts it (20 m away, 0.3 px clicks)
        calibrated = make_view("c", "PINHOLE", view.width, view.height, list(photo["camera"]["params"].values()),
                               np.asarray(photo["R"]), np.asarray(photo["t"]))
        uv_true, _ = project_points(view, centres)
        uv_cal, _ = project_points(calibrated, centres)
        assert seen.sum() >= 6 and np.abs(uv_cal - uv_true)[seen].max() < 1.5
    # run from another folder: the recorded relative paths are still found
    out = tmp_path / "textured"
    r = run_frontex("texture", "--cameras", "../cameras", "--mesh", ws / "meshed-poisson.ply",
                    "-o", out, "-q", cwd=tmp_path / "marks")
    assert r.returncode == 0, r.stderr
    report = json.loads((out / "report.json").read_text())
    assert report["photos_skipped"] == [] and report["photos"] == [f"photos/{v.name}" for v in scene.views]
    assert min(model_psnr(scene, out)) > MIN_PSNR
    # with --images, the photo names are looked up in that folder instead
    out2 = tmp_path / "textured2"
    r = run_frontex("texture", "--cameras", tmp_path / "cameras", "--images", tmp_path / "marks", "--mesh",
                    ws / "meshed-poisson.ply", "-o", out2, "-q")
    assert r.returncode == 0, r.stderr
    assert (out2 / "model_page0.png").read_bytes() == (out / "model_page0.png").read_bytes()


# ----------------------------------------------------------------------------------------------
# frontex demo (CI runs the real one; here on a small scene, the same code path)


def test_demo_textures_its_sample_and_says_where_to_look(tmp_path, monkeypatch, cli):
    import frontex_sfm.synthetic as synthetic
    from frontex_sfm.synthetic import building_scene

    monkeypatch.setattr(synthetic, "demo_scene", lambda: building_scene(seed=0, n_views=5, width=320, height=240))
    code, err = cli("demo", "-o", tmp_path / "tmp")
    assert code == 0, err
    textured = tmp_path / "tmp" / "textured"
    assert MODEL_FILES | {"preview.png"} <= {p.name for p in textured.iterdir()}  # the demo's preview is on
    assert f"Open {textured}/model.glb in any glTF viewer" in err and "stands upright" in err
    assert f"Open {textured / 'report.html'} in a web browser" in err
    assert "[sample photos] done in" in err and "photos rendered 5/5: photo_004.png" in err
    assert "s rendering the sample photos" in err  # the demo's total counts the rendering
    scene = building_scene(seed=0, n_views=5, width=320, height=240)
    assert min(model_psnr(scene, textured)) > MIN_PSNR
    # a second run reuses the rendered sample instead of rendering it again
    code, err = cli("demo", "-o", tmp_path / "tmp", "--formats", "glb")
    assert code == 0 and "already there" in err
