"""camera_model auto, the principal-point prior and shared cameras, against ground truth.

The survey of issue 10 (``calibration.synthetic.survey_scene``): a 10 m building, 10 photos of
1600 x 1200 taken with three cameras in turn (one with OPENCV-like barrel distortion, k1 -0.07 to
-0.12, one with k1 -0.03 to -0.06, one pinhole), 6-18 control points per photo, 0.5 px clicks.
Figures are medians over all photos of 10 scenes (98 photos; 2 have 6 points that give a
mirrored or inverted DLT and are listed as failed).
"""

from __future__ import annotations

import json

import numpy as np
import pycolmap
import pytest

from frontex_sfm.calibration import calibrate, calibrate_photo
from frontex_sfm.calibration.model_choice import loo_errors, spread
from frontex_sfm.calibration.photo import all_errors
from frontex_sfm.calibration.refine import PrincipalPointPrior, refine_camera, so3_exp
from frontex_sfm.calibration.shared import refine_shared
from frontex_sfm.calibration.synthetic import random_camera, random_points, survey_scene
from frontex_sfm.config.options import CalibrateOptions
from frontex_sfm.errors import FrontexError

SEEDS = range(10)


def _rot_deg(A, B):
    return float(np.degrees(np.arccos(np.clip((np.trace(A @ B.T) - 1) / 2, -1, 1))))


def _errors(with_cameras: bool, **options):
    """(rotation deg, principal point px, focal %) per calibrated photo over the seeds."""
    rows = []
    for seed in SEEDS:
        scene = survey_scene(seed)
        result = calibrate(scene.correspondences(with_cameras=with_cameras), **options)
        truth = {v.name: v for v in scene.true_views}
        for p in result.photos:
            t = truth[p.name]
            K, Kt = p.view.K, t.K
            rows.append((_rot_deg(p.view.R, t.R), float(np.hypot(*(K[:2, 2] - Kt[:2, 2]))),
                         100 * abs((K[0, 0] + K[1, 1]) / (Kt[0, 0] + Kt[1, 1]) - 1)))
    return np.array(rows)


@pytest.fixture(scope="module")
def figures():
    return {"pinhole": _errors(False, camera_model="PINHOLE"), "auto": _errors(False),
            "shared": _errors(True)}


def test_auto_model_is_more_accurate_than_pinhole_on_distorted_photos(figures):
    pinhole, auto = np.median(figures["pinhole"], axis=0), np.median(figures["auto"], axis=0)
    # measured: PINHOLE 0.65 deg, 16.6 px, 0.71 %; auto 0.35 deg, 7.9 px, 0.36 % (the code before
    # auto, PINHOLE without the prior: 0.94 deg, 24 px, 0.80 %, and 2 scenes refused whole)
    assert auto[0] < 0.5 and auto[1] < 12.0 and auto[2] < 0.5
    assert pinhole[0] > 0.5 and pinhole[1] > 12.0          # the thresholds a pinhole-only fit fails
    assert len(figures["auto"]) == len(figures["pinhole"]) == 98


def test_shared_cameras_are_more_accurate_than_per_photo_fits(figures):
    auto, shared = np.median(figures["auto"], axis=0), np.median(figures["shared"], axis=0)
    # measured: 0.16 deg, 3.5 px, 0.15 %
    assert shared[0] < 0.25 and shared[1] < 6.0 and shared[2] < 0.25
    assert shared[0] < 0.6 * auto[0] and shared[1] < 0.6 * auto[1]
    assert np.percentile(figures["shared"][:, 0], 90) < 0.5


def test_shared_camera_is_one_colmap_camera(tmp_path):
    scene = survey_scene(3)
    result = calibrate(scene.correspondences(with_cameras=True), output_dir=tmp_path / "out")
    rec = pycolmap.Reconstruction(str(tmp_path / "out"))
    assert rec.num_cameras() == 3 and rec.num_images() == len(result.photos)
    data = json.loads((tmp_path / "out" / "calibration.json").read_text())
    by_name = {c["name"]: c for c in data["cameras"]}
    assert sorted(by_name) == ["cam_a", "cam_b", "cam_c"]
    for photo in data["photos"]:
        cam = by_name[scene.camera_of[photo["name"]]]
        assert photo["camera_id"] == cam["camera_id"] and photo["shared_camera"] == cam["name"]
        assert photo["name"] in cam["photos"]
        image = rec.find_image_with_name(photo["name"])
        assert image.camera_id == cam["camera_id"]
        assert list(rec.cameras[image.camera_id].params) == list(cam["params"].values())
    # the distorted camera gets a distortion model, the pinhole one stays a pinhole
    assert by_name["cam_a"]["model"] in ("SIMPLE_RADIAL", "OPENCV")
    assert by_name["cam_c"]["model"] == "PINHOLE"
    # share_camera: one camera for every photo
    one = calibrate(scene.correspondences(), share_camera=True)
    assert len(one.cameras) == 1 and {p.camera_id for p in one.photos} == {one.cameras[0].camera_id}


def test_joint_refinement_of_one_photo_equals_the_single_photo_refinement():
    rng = np.random.default_rng(40)
    cam = random_camera(rng, width=1600, height=1200)
    X = random_points(rng, cam, 15)
    uv = cam.project(X) + rng.normal(0, 0.5, (15, 2))
    start = calibrate_photo(X, uv, 1600, 1200, options=CalibrateOptions(camera_model="PINHOLE"))
    params = np.asarray(start.view.camera.params) * [1.01, 0.99, 1.0, 1.0]
    R0 = so3_exp(np.array([0.01, -0.01, 0.005])) @ start.view.R
    prior = PrincipalPointPrior(np.array([800.0, 600.0]), 30.0)
    one = refine_camera(X, uv, "PINHOLE", start_params=params, R0=R0, t0=start.view.t, prior=prior)
    joint = refine_shared([(X, uv)], "PINHOLE", start_params=params, start_poses=[(R0, start.view.t)],
                          prior=prior)
    assert np.allclose(joint.params, one.params, rtol=1e-9)
    assert np.allclose(joint.poses[0][0], one.R, atol=1e-10)
    assert np.allclose(joint.residuals[0], one.residuals, atol=1e-7)


def test_joint_jacobian_matches_finite_differences():
    from frontex_sfm.calibration.shared import _SharedProblem

    rng = np.random.default_rng(41)
    parts = [(rng.normal(size=(8, 3)), rng.uniform(0, 1600, (8, 2)), so3_exp(rng.normal(0, 0.3, 3)))
             for _ in range(3)]
    problem = _SharedProblem("OPENCV", parts, PrincipalPointPrior(np.array([800.0, 600.0]), 25.0))
    q = np.array([1400.0, 1402.0, 790.0, 610.0, -0.08, 0.02, 0.001, -0.0005])
    x = np.concatenate([q] + [np.concatenate([rng.normal(0, 0.1, 3), [0.1, -0.2, 6.0]]) for _ in parts])
    steps = np.maximum(np.abs(x), 0.1) * 1e-6
    numeric = np.column_stack([(problem.residuals(x + h * e) - problem.residuals(x - h * e)) / (2 * h)
                               for h, e in zip(steps, np.eye(len(x)))])
    analytic = problem.jacobian(x).toarray()
    assert np.abs(analytic - numeric).max() / np.abs(numeric).max() < 1e-6
    # each photo's rows touch only the intrinsics and its own pose
    assert np.all(analytic[:16, q.size + 6:] == 0) and np.all(analytic[16:32, q.size:q.size + 6] == 0)


@pytest.mark.parametrize("model", ["PINHOLE", "SIMPLE_RADIAL"])
def test_linearised_leave_one_out_error_matches_refitting(model):
    """The closed-form leave-one-out error against n refits without each point."""
    rng = np.random.default_rng(42)
    for _ in range(4):
        cam = random_camera(rng, width=1600, height=1200)
        n = int(rng.integers(12, 25))
        X = random_points(rng, cam, n)
        uv = cam.project(X) + rng.normal(0, 0.5, (n, 2))
        p = calibrate_photo(X, uv, 1600, 1200, options=CalibrateOptions(camera_model=model))
        fit = refine_camera(X, uv, model, start_params=np.asarray(p.view.camera.params), R0=p.view.R, t0=p.view.t)
        closed = loo_errors(fit.jacobian, fit.residuals, n)
        exact = []
        for i in range(n):
            k = np.arange(n) != i
            f = refine_camera(X[k], uv[k], model, start_params=fit.params, R0=fit.R, t0=fit.t)
            exact.append(np.linalg.norm(all_errors(model, f.params, f.R, f.t, X[i:i + 1], uv[i:i + 1])))
        exact = np.array(exact)
        assert abs(np.sqrt(np.mean(closed**2)) / np.sqrt(np.mean(exact**2)) - 1) < 0.03
        assert np.all(closed >= np.linalg.norm(fit.residuals, axis=1) - 1e-9)  # never below the fit


def test_auto_stays_pinhole_on_a_pinhole_camera_and_reports_its_choice():
    picks = []
    for seed in range(30):
        rng = np.random.default_rng(500 + seed)
        cam = random_camera(rng, width=1600, height=1200, distance=20.0)
        cam.K[1, 1] = cam.K[0, 0] * 1.0005
        n = int(rng.integers(8, 31))
        X = random_points(rng, cam, n, depth=(15, 25))
        p = calibrate_photo(X, cam.project(X) + rng.normal(0, 0.4, (n, 2)), 1600, 1200)
        picks.append(p.model)
        choice = p.model_choice
        assert choice["requested"] == "auto" and choice["chosen"] == p.model
        assert "PINHOLE" in choice["loo_rms_px"] and ("SIMPLE_RADIAL" in choice["loo_rms_px"]) == (n >= 8)
        if "OPENCV" not in choice["loo_rms_px"]:
            assert "OPENCV" in choice["skipped"]
    assert picks.count("PINHOLE") >= 27 and "OPENCV" not in picks


def test_spread_measures_the_share_of_the_image():
    full = np.array([[10, 10], [1590, 10], [1590, 1190], [10, 1190], [800, 600]], dtype=float)
    s = spread(full, 1600, 1200)
    assert abs(s.hull_share - 1580 * 1180 / (1600 * 1200)) < 1e-9 and s.quadrants == 4 and s.well_spread
    corner = full[:1] + np.random.default_rng(0).uniform(0, 300, (20, 2))
    s = spread(corner, 1600, 1200)
    assert s.quadrants == 1 and s.hull_share < 0.05 and not s.well_spread
    assert spread(np.array([[0, 0], [1, 1], [2, 2.0]]), 1600, 1200).hull_share == 0.0


def test_principal_point_prior_applies_below_the_point_count_and_pulls_to_the_centre():
    rng = np.random.default_rng(43)
    cam = random_camera(rng, width=1600, height=1200)
    cam.K[0, 2], cam.K[1, 2] = 800.0, 600.0
    X = random_points(rng, cam, 8)
    uv = cam.project(X) + rng.normal(0, 1.0, (8, 2))
    free = calibrate_photo(X, uv, 1600, 1200, options=CalibrateOptions(camera_model="PINHOLE",
                                                                       principal_point_prior_points=0))
    tight = calibrate_photo(X, uv, 1600, 1200, options=CalibrateOptions(camera_model="PINHOLE",
                                                                        principal_point_prior_px=2.0))
    default = calibrate_photo(X, uv, 1600, 1200, options=CalibrateOptions(camera_model="PINHOLE"))
    assert free.principal_point_prior_px is None and default.principal_point_prior_px == 32.0
    d = lambda p: float(np.hypot(p.view.K[0, 2] - 800.0, p.view.K[1, 2] - 600.0))
    assert d(tight) < 5.0 < d(free)
    assert d(tight) < d(default) < d(free)


def test_photos_of_one_camera_must_have_one_size():
    scene = survey_scene(0)
    corr = scene.correspondences(with_cameras=True)
    corr.photos[3].width, corr.photos[3].height = 1200, 1600
    with pytest.raises(FrontexError, match="differ in size") as err:
        calibrate(corr)
    assert corr.photos[3].name in str(err.value) and scene.camera_of[corr.photos[3].name] in str(err.value)
