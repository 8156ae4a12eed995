"""Whole-file calibration, the written COLMAP model and calibration.json, and the CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pycolmap
import pytest

from frontex_sfm.calibration import calibrate
from frontex_sfm.calibration.synthetic import random_camera, random_points
from frontex_sfm.errors import FrontexError

SAMPLE = Path(__file__).resolve().parents[1] / "configs" / "calibrate_sample"
FRONTEX = Path(sys.executable).parent / "frontex"


def _rot_deg(A, B):
    return float(np.degrees(np.arccos(np.clip((np.trace(A @ B.T) - 1) / 2, -1, 1))))


@pytest.fixture(scope="module")
def sample_result():
    return calibrate(SAMPLE / "house.yaml")


def test_sample_calibrates_to_its_ground_truth(sample_result):
    truth = json.loads((SAMPLE / "ground_truth.json").read_text())
    for photo, gt in zip(sample_result.photos, truth["photos"]):
        assert photo.name == gt["name"]
        fx, fy, cx, cy = gt["params"]
        K = photo.view.K
        # within 3 of the calibration's own one-sigma figures (they are honest) and 2%
        std = photo.param_std
        assert abs(K[0, 0] - fx) < min(3 * std["fx"], 0.02 * fx)
        assert abs(K[1, 1] - fy) < min(3 * std["fy"], 0.02 * fy)
        assert abs(K[0, 2] - cx) < 3 * std["cx"] and abs(K[1, 2] - cy) < 3 * std["cy"]
        assert abs(K[0, 2] - cx) < 0.01 * gt["width"] and abs(K[1, 2] - cy) < 0.01 * gt["width"]
        # 0.5 degrees: photo 3 has 12 points seen from 17 m, its rotation is uncertain to ~0.2 deg
        assert _rot_deg(photo.view.R, np.array(gt["R"])) < 0.5
        distance = np.linalg.norm(np.array(gt["camera_center"]) - [4, 3, 3])
        assert np.linalg.norm(photo.view.center - gt["camera_center"]) < 0.02 * distance
        # the click noise is 0.8 px per coordinate: the per-point RMS is near 0.8 sqrt(2) = 1.13
        assert 0.5 < photo.rms_px < 1.6
        assert 0.5 < photo.noise_sigma_px < 1.1


def test_yaml_and_csv_give_the_same_cameras(sample_result):
    other = calibrate(SAMPLE / "house.csv")
    for a, b in zip(sample_result.photos, other.photos):
        assert np.allclose(a.view.camera.params, b.view.camera.params, rtol=1e-12)
        assert np.allclose(a.view.R, b.view.R, atol=1e-12)


def test_written_model_reloads_to_the_same_cameras(sample_result, tmp_path):
    out = sample_result.write(tmp_path / "model")
    rec = pycolmap.Reconstruction(str(out))
    assert rec.num_images() == len(sample_result.photos)
    for photo in sample_result.photos:
        image = rec.find_image_with_name(photo.name)
        cam = rec.cameras[image.camera_id]
        assert cam.model.name == "PINHOLE" and (cam.width, cam.height) == (photo.view.width, photo.view.height)
        assert np.array_equal(np.asarray(cam.params), np.asarray(photo.view.camera.params))
        pose = image.cam_from_world()
        assert np.allclose(pose.rotation.matrix(), photo.view.R, atol=1e-12)
        assert np.allclose(pose.translation, photo.view.t, atol=1e-12)
        assert image.num_points3D == photo.num_points
    data = json.loads((out / "calibration.json").read_text())
    ids = data["points3D_ids"]
    assert rec.num_points3D() == len(ids)
    corr = sample_result.correspondences
    for pid, point3d_id in ids.items():
        assert np.array_equal(rec.points3D[point3d_id].xyz, corr.points[pid])
    # every observation in the model is the clicked pixel of that point
    for image in rec.images.values():
        obs = corr.photo(image.name).observations
        inv = {v: k for k, v in ids.items()}
        for p2d in image.points2D:
            if p2d.has_point3D():
                assert np.array_equal(p2d.xy, obs[inv[p2d.point3D_id]])
    # the JSON agrees with the objects
    for entry, photo in zip(data["photos"], sample_result.photos):
        assert entry["rms_px"] == photo.rms_px and entry["camera"]["model"] == "PINHOLE"
        assert set(entry["residuals_px"]) == set(photo.point_ids)
        assert np.allclose(entry["camera_center"], photo.view.center)
        assert "skew" in entry["linear"] and "theta_deg" in entry["linear"]


def test_output_is_deterministic_and_replaces_only_its_own_files(sample_result, tmp_path):
    a = sample_result.write(tmp_path / "a")
    calibrate(SAMPLE / "house.yaml", output_dir=tmp_path / "b")
    for name in ("cameras.bin", "images.bin", "points3D.bin", "calibration.json"):
        if name != "calibration.json":
            assert (a / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    (tmp_path / "b" / "notes.txt").write_text("mine")
    (tmp_path / "b" / "calibration.json").write_text("old")
    calibrate(SAMPLE / "house.yaml", output_dir=tmp_path / "b")
    assert (tmp_path / "b" / "notes.txt").read_text() == "mine"
    assert json.loads((tmp_path / "b" / "calibration.json").read_text())["photos"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary folder left


def _synthetic_yaml(tmp_path, *, n_second=12, planar=False, missing_size=False):
    rng = np.random.default_rng(5)
    photos = []
    all_points = {}
    for k, n in enumerate((12, n_second)):
        cam = random_camera(rng)
        X = random_points(rng, cam, n)
        if planar and k == 1:
            # slide each point along its viewing ray onto one plane: same pixels, planar points
            nrm, c, X0 = np.array([0.3, 0.2, 0.9]), cam.center, X.mean(axis=0)
            X = c + (X - c) * (((X0 - c) @ nrm) / ((X - c) @ nrm))[:, None]
        uv = cam.project(X) + rng.normal(0, 0.3, (n, 2))
        ids = [f"p{k}_{i}" for i in range(n)]
        all_points.update(zip(ids, X))
        size = "" if (missing_size and k == 1) else f"    width: {cam.width}\n    height: {cam.height}\n"
        obs = "".join(f"      {i}: [{float(u)!r}, {float(v)!r}]\n" for i, (u, v) in zip(ids, uv))
        photos.append(f"  - image: photo{k}.jpg\n{size}    points:\n{obs}")
    lines_pts = "".join(f"  {i}: {[float(c) for c in xyz]}\n" for i, xyz in all_points.items())
    p = tmp_path / "c.yaml"
    p.write_text("points:\n" + lines_pts + "photos:\n" + "".join(photos))
    return p


@pytest.mark.parametrize("kind,words", [
    ("few", ["photo1.jpg", "only 4 control point", "p1_0, p1_1, p1_2, p1_3"]),
    ("planar", ["photo1.jpg", "one plane", "two planes", "p1_0"]),
    ("missing_size", ["photo1.jpg", "not found", "width"]),
])
def test_bad_photo_is_named_and_the_others_are_written(tmp_path, kind, words):
    path = _synthetic_yaml(tmp_path, n_second=4 if kind == "few" else 12,
                           planar=kind == "planar", missing_size=kind == "missing_size")
    # strict: all or nothing
    out = tmp_path / "out"
    with pytest.raises(FrontexError) as err:
        calibrate(path, output_dir=out, strict=True)
    for w in words:
        assert w in str(err.value), str(err.value)
    assert "photo0.jpg" not in str(err.value)
    assert not out.exists() and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    # default: the good photo is written, the bad one listed with its reason
    result = calibrate(path, output_dir=out)
    assert [p.name for p in result.photos] == ["photo0.jpg"]
    assert [f.name for f in result.failed] == ["photo1.jpg"]
    for w in words:
        assert w in result.failed[0].reason
    rec = pycolmap.Reconstruction(str(out))
    assert [im.name for im in rec.images.values()] == ["photo0.jpg"]
    data = json.loads((out / "calibration.json").read_text())
    assert [f["name"] for f in data["failed_photos"]] == ["photo1.jpg"]
    assert "photo1.jpg" in result.table() and "not calibrated" in result.table()


def test_cli_writes_a_model_pycolmap_loads(tmp_path):
    out = tmp_path / "cams"
    proc = subprocess.run([str(FRONTEX), "calibrate", str(SAMPLE / "house.yaml"), "-o", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0].split()[:3] == ["photo", "model", "points"] and "RMS" in lines[0]
    assert sum("photos/IMG_01" in line for line in lines) == 4
    rec = pycolmap.Reconstruction(str(out))
    data = json.loads((out / "calibration.json").read_text())
    for entry in data["photos"]:
        cam = rec.cameras[entry["camera_id"]]
        assert np.allclose(np.asarray(cam.params), list(entry["camera"]["params"].values()), rtol=1e-15)


def test_cli_exit_1_when_a_photo_fails_and_2_with_strict(tmp_path):
    path = _synthetic_yaml(tmp_path, n_second=4)
    out = tmp_path / "cams"
    args = [str(FRONTEX), "calibrate", str(path), "-o", str(out), "--robust", "--camera-model",
            "PINHOLE"]
    proc = subprocess.run(args + ["--strict"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "photo1.jpg" in proc.stderr and "Traceback" not in proc.stderr
    assert not out.exists()
    proc = subprocess.run(args, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, proc.stderr
    assert "photo1.jpg" in proc.stdout and "photo1.jpg" in proc.stderr and "Traceback" not in proc.stderr
    assert [im.name for im in pycolmap.Reconstruction(str(out)).images.values()] == ["photo0.jpg"]
    proc = subprocess.run([str(FRONTEX), "calibrate", str(SAMPLE / "house.csv"), "-o", str(out),
                           "--outlier-threshold", "-1"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr


def _survey_files(tmp_path, absolute: bool):
    """The survey's clicks as a YAML file in tmp_path/job, photos named images/IMG_xxx.jpg
    (absolute paths when asked), no image files (sizes given)."""
    from frontex_sfm.calibration.synthetic import survey_scene

    scene = survey_scene(1)
    job = tmp_path / "job"
    job.mkdir()
    lines = ["points:"] + [f"  {k}: {[float(c) for c in v]}" for k, v in scene.points.items()] + ["photos:"]
    for name, marks in scene.marks.items():
        image = str(job / "images" / name) if absolute else f"images/{name}"
        lines += [f"  - image: {image}", "    width: 1600", "    height: 1200", "    points:"]
        lines += [f"      {k}: [{float(u)!r}, {float(v)!r}]" for k, (u, v) in marks.items()]
    path = job / "points.yaml"
    path.write_text("\n".join(lines) + "\n")
    return scene, path


@pytest.mark.parametrize("absolute", [False, True])
def test_image_names_are_relative_to_the_images_folder(tmp_path, absolute):
    scene, path = _survey_files(tmp_path, absolute)
    images = tmp_path / "job" / "images"
    # default: the file's folder when the photos are inside it (names as written), else the
    # photos' common folder
    result = calibrate(path, output_dir=tmp_path / "a")
    expected_root = images if absolute else tmp_path / "job"
    prefix = "" if absolute else "images/"
    assert result.image_root == expected_root
    rec = pycolmap.Reconstruction(str(tmp_path / "a"))
    assert sorted(im.name for im in rec.images.values()) == sorted(prefix + n for n in scene.marks)
    data = json.loads((tmp_path / "a" / "calibration.json").read_text())
    assert data["images"] == str(expected_root)
    assert all(p["name_in_file"].endswith(p["name"]) for p in data["photos"])
    # --images: names relative to it
    result = calibrate(path, images=images)
    assert sorted(p.name for p in result.photos) == sorted(scene.marks)
    assert all(p.view.image_path == images / p.name for p in result.photos)
    # a photo outside --images is refused, naming it and the folder
    with pytest.raises(FrontexError, match="not inside the images folder") as err:
        calibrate(path, images=tmp_path / "elsewhere")
    assert "IMG_001.jpg" in str(err.value) and str(tmp_path / "elsewhere") in str(err.value)


def test_texturing_finds_the_photos_in_the_recorded_images_folder(tmp_path, monkeypatch):
    from frontex_sfm.scene import _calibrate_output_views

    _, path = _survey_files(tmp_path, True)
    images = tmp_path / "job" / "images"
    images.mkdir()
    for i in range(1, 11):
        (images / f"IMG_{i:03d}.jpg").write_bytes(b"")
    calibrate(path, output_dir=tmp_path / "cams")
    monkeypatch.chdir(tmp_path / "job")          # another working folder
    views = _calibrate_output_views(tmp_path / "cams")
    assert all(v.image_path == images / v.name for v in views) and len(views) >= 9
