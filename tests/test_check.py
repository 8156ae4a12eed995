"""The control-point check against a synthetic scene with known faults.

The scene: 10 photos (1600x1200) around a 10 m block, 20 non-planar control points, a COLMAP model
written in a random similarity frame with small pose noise (0.02 deg, 1 cm), clicks with 0.5 px
noise. Faults: photo 3 with a 10% wrong focal length, photo 6 with a 3 degree wrong rotation.
"""

from __future__ import annotations

import json

import numpy as np
import pycolmap
import pytest

from frontex_sfm import cli
from frontex_sfm.cameras.colmap_source import views_from_reconstruction
from frontex_sfm.check import apply_to_views, check
from frontex_sfm.check.compare import rotation_angle_deg
from frontex_sfm.check.synthetic import make_check_scene
from frontex_sfm.errors import FrontexError

FOCAL, ROTATION = 2, 5  # photo indices of the faults (IMG_003.jpg, IMG_006.jpg)


@pytest.fixture(scope="module", params=["SIMPLE_RADIAL", "PINHOLE"])
def faulty(request):
    scene = make_check_scene(seed=11, model=request.param, wrong_focal={FOCAL: 1.1},
                             wrong_rotation={ROTATION: 3.0}, few_points={8: 4})
    return scene, check(scene.reconstruction, scene.correspondences())


def _name(k: int) -> str:
    return f"IMG_{k + 1:03d}.jpg"


def test_exactly_the_two_wrong_photos_fail(faulty):
    scene, result = faulty
    verdicts = {p.name: p.verdict for p in result.photos}
    assert sorted(n for n, v in verdicts.items() if v != "ok") == sorted([_name(FOCAL), _name(ROTATION)])
    assert verdicts[_name(FOCAL)] == verdicts[_name(ROTATION)] == "failed"
    assert result.any_failed and sorted(result.failed) == sorted(scene.faulty)
    # The reasons name what is wrong, with figures close to the faults.
    focal = result.photo(_name(FOCAL))
    assert any("focal length" in r for r in focal.reasons)
    assert abs(focal.figures["focal_diff_pct"] - 10.0) < 1.5
    rot = result.photo(_name(ROTATION))
    assert any("rotation" in r for r in rot.reasons)
    assert abs(rot.figures["rotation_diff_deg"] - 3.0) < 0.5
    # The photo with 4 marks got the reprojection check only.
    few = result.photo(_name(8))
    assert few.verdict == "ok" and "focal_diff_pct" not in few.figures and few.figures["n_used"] == 4


def test_good_photos_agree_with_their_dlt_within_noise(faulty):
    _, result = faulty
    good = [p for p in result.photos if p.verdict == "ok" and "focal_diff_pct" in p.figures]
    assert len(good) == 7
    for p in good:
        f = p.figures
        assert f["rms_px"] < 3.0
        assert abs(f["focal_diff_pct"]) < 1.5 and f["rotation_diff_deg"] < 0.75
        assert f["dlt_rms_px"] < 1.0                       # 0.5 px click noise per axis


def test_aligned_model_matches_the_true_cameras(faulty):
    scene, result = faulty
    true_sim = scene.colmap_from_control.inverse()
    assert abs(float(result.sim3.scale) / float(true_sim.scale) - 1) < 2e-3
    rec = result.aligned_reconstruction()
    truth = {v.name: v for v in scene.true_views}
    for image in rec.images.values():
        v = truth[image.name]
        if image.name in scene.faulty:
            continue
        pose = image.cam_from_world()
        R = np.asarray(pose.rotation.matrix())
        centre = -R.T @ np.asarray(pose.translation)
        # Pose noise: 0.02 deg per axis and 1 cm per axis (control frame).
        assert np.linalg.norm(centre - v.center) < 0.06
        assert rotation_angle_deg(R, v.R) < 0.12
    # The aligned control points land on the true ones within the noise (metres).
    for p in result.points:
        assert p.status == "ok"
        assert np.linalg.norm(p.aligned - scene.true_points[p.id]) < 0.03


def test_second_pass_leaves_the_failed_photos_out(faulty):
    scene, result = faulty
    assert result.excluded_photos == sorted(scene.faulty)


def test_mistyped_coordinate_is_an_outlier():
    scene = make_check_scene(seed=12, model="PINHOLE", mistype={"P07": np.array([0.0, 0.0, 0.25])})
    result = check(scene.reconstruction, scene.correspondences())
    assert result.outliers == ["P07"]
    p07 = next(p for p in result.points if p.id == "P07")
    assert abs(p07.residual - 0.25) < 0.05
    others = [p.residual for p in result.points if p.id != "P07"]
    assert max(others) < 0.03
    # The bad point is left out of every photo's figures, and the photos pass.
    assert all(p.verdict == "ok" for p in result.photos)
    assert all("P07" in p.excluded for p in result.photos if "P07" in scene.marks[p.name])


def test_misclicked_mark_is_suspicious_not_failed():
    scene = make_check_scene(seed=13, model="PINHOLE", n_photos=8)
    name = "IMG_004.jpg"
    pid = sorted(scene.marks[name])[3]
    scene.marks[name][pid] = scene.marks[name][pid] + np.array([0.0, 30.0])
    result = check(scene.reconstruction, scene.correspondences())
    photo = result.photo(name)
    assert photo.verdict == "suspicious"
    assert pid in photo.excluded and any("mis-click" in r for r in photo.reasons)
    assert photo.point_errors_px[pid] > 25
    assert all(p.verdict == "ok" for p in result.photos if p.name != name)


def test_upside_down_photo_fails():
    scene = make_check_scene(seed=14, model="PINHOLE", n_photos=8, wrong_rotation={1: 180.0})
    result = check(scene.reconstruction, scene.correspondences())
    assert result.failed == ["IMG_002.jpg"]


def test_noise_only_scene_passes_and_is_deterministic(tmp_path):
    scene = make_check_scene(seed=15, model="SIMPLE_RADIAL")
    a = check(scene.reconstruction, scene.correspondences(), output_dir=tmp_path / "a")
    b = check(scene.reconstruction, scene.correspondences(), output_dir=tmp_path / "b")
    assert all(p.verdict == "ok" for p in a.photos) and not a.any_failed and not a.outliers
    assert (tmp_path / "a/check.json").read_bytes() == (tmp_path / "b/check.json").read_bytes()
    assert (tmp_path / "a/report.html").read_bytes() == (tmp_path / "b/report.html").read_bytes()


def test_thresholds_can_be_set():
    scene = make_check_scene(seed=11, model="PINHOLE", wrong_focal={FOCAL: 1.1})
    strict = check(scene.reconstruction, scene.correspondences())
    assert strict.photo(_name(FOCAL)).verdict == "failed"
    loose = check(scene.reconstruction, scene.correspondences(), reprojection_failed_px=500.0,
                  reprojection_suspicious_px=400.0, focal_failed_pct=20.0, focal_suspicious_pct=15.0)
    assert loose.photo(_name(FOCAL)).verdict == "ok"
    with pytest.raises(FrontexError, match="focal_failed_pct"):
        check(scene.reconstruction, scene.correspondences(), focal_failed_pct=-1.0)


def test_apply_to_views_skips_or_stops(faulty):
    scene, result = faulty
    views = views_from_reconstruction(scene.reconstruction)
    kept = apply_to_views(views, result, align=False, on_failed="skip")
    assert sorted(v.name for v in views if v not in kept) == sorted(scene.faulty)
    assert len(kept) == len(views) - 2
    with pytest.raises(FrontexError, match=_name(FOCAL).replace(".", r"\.")):
        apply_to_views(views, result, align=True, on_failed="stop")


def _few_marks_scene(keep_ids: list[str]):
    scene = make_check_scene(seed=16, model="PINHOLE", n_photos=6)
    for name in scene.marks:
        scene.marks[name] = {k: v for k, v in scene.marks[name].items() if k in keep_ids}
    return scene


def test_too_few_control_points_is_a_clear_error():
    scene = _few_marks_scene(["P01", "P02"])
    with pytest.raises(FrontexError, match="only 2 control point") as err:
        check(scene.reconstruction, scene.correspondences())
    assert "at least 3" in str(err.value)


def test_collinear_control_points_are_a_clear_error():
    line = {f"L{i}": np.array([-5.0 + 2.5 * i, -3.0, 0.0]) for i in range(5)}
    scene = make_check_scene(seed=16, model="PINHOLE", n_photos=6, control_points=line)
    with pytest.raises(FrontexError, match="one line"):
        check(scene.reconstruction, scene.correspondences())


def test_photo_names_must_match_the_model():
    scene = make_check_scene(seed=17, model="PINHOLE", n_photos=5)
    scene.marks = {f"other_{k}": v for k, v in scene.marks.items()}
    with pytest.raises(FrontexError, match="named as in the COLMAP model|exactly as in the COLMAP model"):
        check(scene.reconstruction, scene.correspondences())


def test_cli_report_exit_status_and_aligned_model(tmp_path, capsys):
    scene = make_check_scene(seed=11, model="SIMPLE_RADIAL", n_photos=8, wrong_focal={FOCAL: 1.1})
    sparse = tmp_path / "sparse"
    sparse.mkdir()
    scene.reconstruction.write(str(sparse))
    control = tmp_path / "control.yaml"
    control.write_text(scene.control_yaml(), encoding="utf-8")
    out, aligned = tmp_path / "report", tmp_path / "aligned"
    before = {p.name: p.read_bytes() for p in sparse.iterdir()}
    code = cli.main(["check", "--colmap", str(sparse), "--control", str(control), "-o", str(out),
                     "--write-aligned", str(aligned), "-q"])
    assert code == 1
    table = capsys.readouterr().out
    assert _name(FOCAL) in table and "failed" in table
    data = json.loads((out / "check.json").read_text())
    assert data["summary"]["failed_photos"] == [_name(FOCAL)]
    assert {p["name"]: p["verdict"] for p in data["photos"]}[_name(FOCAL)] == "failed"
    html = (out / "report.html").read_text()
    assert html.count("<svg") == 2 and _name(FOCAL) in html
    # The aligned model is a valid COLMAP model in the control frame: its cameras sit where the
    # true cameras are (metres).
    rec = pycolmap.Reconstruction(str(aligned))
    truth = {v.name: v for v in scene.true_views}
    for image in rec.images.values():
        pose = image.cam_from_world()
        R = np.asarray(pose.rotation.matrix())
        assert np.linalg.norm(-R.T @ np.asarray(pose.translation) - truth[image.name].center) < 0.06
    assert {p.name: p.read_bytes() for p in sparse.iterdir()} == before   # input untouched
    # Loosened thresholds: nothing fails, exit 0.
    code = cli.main(["check", "--colmap", str(sparse), "--control", str(control), "-q",
                     "--reprojection-failed-px", "1000", "--reprojection-suspicious-px", "900",
                     "--focal-failed-pct", "30", "--focal-suspicious-pct", "25"])
    assert code == 0
    # Bad input: exit 2 with a message, no traceback.
    code = cli.main(["check", "--colmap", str(sparse), "--control", str(tmp_path / "missing.yaml"), "-q"])
    assert code == 2
    assert "missing.yaml" in capsys.readouterr().err
    # Refuses to overwrite the input model.
    code = cli.main(["check", "--colmap", str(sparse), "--control", str(control), "-q",
                     "--write-aligned", str(sparse)])
    assert code == 2
    assert {p.name: p.read_bytes() for p in sparse.iterdir()} == before


def test_top_level_api_is_callable():
    import frontex_sfm

    scene = make_check_scene(seed=18, model="PINHOLE", n_photos=5)
    result = frontex_sfm.check(scene.reconstruction, scene.correspondences())
    assert [p.verdict for p in result.photos] == ["ok"] * 5


def _control_only(scene, keep):
    scene.points = {k: v for k, v in scene.points.items() if k in keep}
    for name in scene.marks:
        scene.marks[name] = {k: v for k, v in scene.marks[name].items() if k in keep}
    return scene


def test_three_non_collinear_points_align_with_a_warning(caplog):
    # P17, P19, P20: ground marks at z = 0, a plane through the origin, which pycolmap's own
    # similarity estimator refuses ("no similarity transform fits" before).
    scene = _control_only(make_check_scene(seed=3, model="SIMPLE_RADIAL"), ["P17", "P19", "P20"])
    with caplog.at_level("WARNING", logger="frontex_sfm"):
        result = check(scene.reconstruction, scene.correspondences())
    assert abs(float(result.sim3.scale) / float(scene.colmap_from_control.inverse().scale) - 1) < 5e-3
    assert all(p.verdict == "ok" for p in result.photos)
    assert any("only 3 control points" in r.message and "nothing checks it" in r.message
               for r in caplog.records)


def test_one_control_point_names_the_file_and_the_fix(tmp_path, capsys):
    scene = _control_only(make_check_scene(seed=16, model="PINHOLE", n_photos=6), ["P01"])
    sparse = tmp_path / "sparse"
    sparse.mkdir()
    scene.reconstruction.write(str(sparse))
    control = tmp_path / "control.yaml"
    control.write_text(scene.control_yaml(), encoding="utf-8")
    code = cli.main(["check", "--colmap", str(sparse), "--control", str(control), "-q"])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert str(control) in err and "1 control point(s) with known coordinates (P01)" in err
    assert "at least 3" in err and "Add control points" in err and "Not triangulated: ." not in err
