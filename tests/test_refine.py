"""Levenberg-Marquardt refinement: camera formulas vs pycolmap, Jacobian, noise statistics,
distortion, robust outlier rejection; all against synthetic ground truth."""

from __future__ import annotations

import numpy as np
import pycolmap
import pytest

from frontex_sfm.calibration import calibrate_photo
from frontex_sfm.calibration.camera_models import MODEL_PARAMS, project_camera_points
from frontex_sfm.calibration.refine import _Problem, expected_rms, num_parameters, so3_exp
from frontex_sfm.calibration.synthetic import random_camera, random_points
from frontex_sfm.config.options import CalibrateOptions
from frontex_sfm.errors import FrontexError

PINHOLE = CalibrateOptions(camera_model="PINHOLE")


def _random_params(rng, model):
    values = []
    for name in MODEL_PARAMS[model]:
        if name in ("f", "fx", "fy"):
            values.append(rng.uniform(800, 3000))
        elif name in ("cx", "cy"):
            values.append(rng.uniform(400, 1600))
        elif name in ("k4", "k5", "k6"):
            values.append(rng.uniform(-0.02, 0.02))
        else:
            values.append(rng.uniform(-0.1, 0.1))
    return np.array(values)


@pytest.mark.parametrize("model", list(MODEL_PARAMS))
def test_projection_equals_pycolmap(model):
    rng = np.random.default_rng(11)
    for _ in range(5):
        params = _random_params(rng, model)
        cam = pycolmap.Camera(model=model, width=2000, height=2000, params=params)
        Xc = np.column_stack([rng.uniform(-0.6, 0.6, (50, 2)), rng.uniform(0.5, 5.0, 50)])
        ours = project_camera_points(model, params, Xc)
        theirs = np.asarray(cam.img_from_cam(Xc))
        assert np.abs(ours - theirs).max() < 1e-9


@pytest.mark.parametrize("model", list(MODEL_PARAMS))
def test_analytic_jacobian_matches_finite_differences(model):
    rng = np.random.default_rng(12)
    X = rng.normal(size=(15, 3))
    uv = rng.uniform(0, 2000, (15, 2))
    problem = _Problem(model, X, uv, so3_exp(np.array([0.2, 0.1, -0.3])))
    x = np.concatenate([_random_params(rng, model), [0.3, -0.2, 0.1], [0.1, -0.2, 6.0]])
    steps = np.maximum(np.abs(x), 0.1) * 1e-5
    numeric = np.column_stack([(problem.residuals(x + h * e) - problem.residuals(x - h * e)) / (2 * h)
                               for h, e in zip(steps, np.eye(len(x)))])
    analytic = problem.jacobian(x)
    rel = np.abs(analytic - numeric).max(axis=0) / np.abs(numeric).max(axis=0)
    assert rel.max() < 1e-6


def _rotation_error_deg(A, B):
    return float(np.degrees(np.arccos(np.clip((np.trace(A @ B.T) - 1) / 2, -1, 1))))


def test_noise_statistics_and_refined_beats_linear_over_many_seeds():
    """0.5 px Gaussian noise per coordinate on 12-30 points, 60 random zero-skew cameras.

    What is compared: rms_px is the per-POINT RMS, sqrt(SSR / n); its expectation for a fit with
    k = 10 unknowns (PINHOLE + pose) is sigma sqrt(2) sqrt(1 - k / (2n)) (= sqrt(2) times the
    per-coordinate sigma sqrt(1 - k / (2n))). The pooled ratio sqrt(mean rms^2 / mean expected^2)
    over the seeds must be within 5% of 1 (tighter than the 15% asked: the pooled figure has about
    1.6% sampling spread; forgetting the sqrt(1 - k/2n) factor would be ~13% off), and the
    estimated noise sigma within 5% of 0.5 px.
    """
    sigma, k = 0.5, num_parameters("PINHOLE")
    rms, expected, noise = [], [], []
    focal_lin, focal_ref, rot_lin, rot_ref = [], [], [], []
    for seed in range(60):
        rng = np.random.default_rng(seed)
        cam = random_camera(rng)
        n = int(rng.integers(12, 31))
        X = random_points(rng, cam, n)
        uv = cam.project(X) + rng.normal(0, sigma, (n, 2))
        r = calibrate_photo(X, uv, cam.width, cam.height, options=PINHOLE)
        rms.append(r.rms_px)
        expected.append(expected_rms(sigma, n, k))
        noise.append(r.noise_sigma_px)
        # LM never ends above its start (the linear camera with its skew dropped); the linear
        # camera itself may have a slightly lower RMS because it fits an 11th unknown, the skew.
        A = r.linear.A
        start = project_camera_points("PINHOLE", [A[0, 0], A[1, 1], A[0, 2], A[1, 2]],
                                      X @ r.linear.R.T + r.linear.t)
        assert r.rms_px <= np.sqrt(np.mean(np.sum((start - uv) ** 2, axis=1))) + 1e-12
        fx, fy = cam.K[0, 0], cam.K[1, 1]
        K = r.view.K
        focal_lin.append(0.5 * (abs(r.linear.fx / fx - 1) + abs(r.linear.fy / fy - 1)))
        focal_ref.append(0.5 * (abs(K[0, 0] / fx - 1) + abs(K[1, 1] / fy - 1)))
        rot_lin.append(_rotation_error_deg(r.linear.R, cam.R))
        rot_ref.append(_rotation_error_deg(r.view.R, cam.R))
    pooled = np.sqrt(np.mean(np.square(rms)) / np.mean(np.square(expected)))
    assert abs(pooled - 1) < 0.05, pooled
    assert abs(np.sqrt(np.mean(np.square(noise))) / sigma - 1) < 0.05
    assert np.mean(focal_ref) < np.mean(focal_lin)
    assert np.mean(rot_ref) < np.mean(rot_lin)
    assert np.median(focal_ref) < 2e-3 and np.median(rot_ref) < 0.1


def _distorted_observations(rng, model, params, n):
    """Points seen by a random pose through a distorted pycolmap camera (its own intrinsics)."""
    cam = random_camera(rng)
    X = random_points(rng, cam, n, margin=0.1)
    pc = pycolmap.Camera(model=model, width=cam.width, height=cam.height, params=params)
    uv = np.asarray(pc.img_from_cam(X @ cam.R.T + cam.t))
    return cam, X, uv


@pytest.mark.parametrize("model,params,n", [
    ("SIMPLE_RADIAL", [3000.0, 2010.0, 1490.0, -0.08], 20),
    ("RADIAL", [3000.0, 2010.0, 1490.0, -0.08, 0.02], 20),
    ("OPENCV", [3000.0, 3010.0, 2010.0, 1490.0, -0.08, 0.02, 0.001, -0.0005], 30),
])
def test_distortion_is_recovered_from_noise_free_points(model, params, n):
    rng = np.random.default_rng(21)
    cam, X, uv = _distorted_observations(rng, model, np.array(params), n)
    r = calibrate_photo(X, uv, cam.width, cam.height, options=CalibrateOptions(camera_model=model))
    got = np.asarray(r.view.camera.params)
    assert np.allclose(got[:4 if model == "OPENCV" else 3], params[:4 if model == "OPENCV" else 3], rtol=1e-6)
    assert np.allclose(got, params, atol=1e-6 * np.abs(params).max() + 1e-7)
    assert r.rms_px < 1e-6
    assert np.abs(r.view.R - cam.R).max() < 1e-7
    # the pinhole model cannot explain the same points, and auto finds the distortion
    p = calibrate_photo(X, uv, cam.width, cam.height, options=PINHOLE)
    assert p.rms_px > 0.3 and p.rms_px > 1e5 * r.rms_px
    auto = calibrate_photo(X, uv, cam.width, cam.height)
    assert auto.model != "PINHOLE" and auto.rms_px < p.rms_px
    if model == "SIMPLE_RADIAL":
        assert auto.model == model and auto.rms_px < 1e-6


def test_distortion_models_need_enough_points():
    rng = np.random.default_rng(22)
    cam = random_camera(rng)
    X = random_points(rng, cam, 10)
    with pytest.raises(FrontexError, match="PINHOLE") as err:
        calibrate_photo(X, cam.project(X), cam.width, cam.height, name="IMG_7.jpg",
                        options=CalibrateOptions(camera_model="OPENCV"))
    assert "IMG_7.jpg" in str(err.value) and "at least 12" in str(err.value)


def test_robust_mode_drops_exactly_the_gross_outliers():
    rng = np.random.default_rng(23)
    cam = random_camera(rng)
    n = 25
    X = random_points(rng, cam, n)
    uv = cam.project(X) + rng.normal(0, 0.5, (n, 2))
    ids = [f"P{i}" for i in range(n)]
    bad = [3, 11, 17]
    uv[bad] += np.array([[30.0, -12.0], [-8.0, 25.0], [15.0, 15.0]])
    plain = calibrate_photo(X, uv, cam.width, cam.height, point_ids=ids, options=PINHOLE)
    r = calibrate_photo(X, uv, cam.width, cam.height, point_ids=ids,
                        options=CalibrateOptions(camera_model="PINHOLE", robust=True,
                                                 outlier_threshold_px=4.0))
    assert sorted(r.dropped) == sorted(ids[i] for i in bad)
    assert r.num_points == n - 3
    assert r.rms_px < 1.3 * expected_rms(0.5, n - 3, 10)
    assert plain.rms_px > 3 * r.rms_px
    # the dropped points keep their (large) residual under the final camera
    assert all(r.residuals_px[ids[i]] > 8 for i in bad)
    assert abs(r.view.K[0, 0] / cam.K[0, 0] - 1) < 5e-3


def test_robust_mode_refuses_when_too_few_points_remain():
    rng = np.random.default_rng(24)
    cam = random_camera(rng)
    X = random_points(rng, cam, 8)
    uv = cam.project(X) + rng.normal(0, 6.0, (8, 2))  # everything is noisy beyond the threshold
    with pytest.raises(FrontexError, match="remain"):
        calibrate_photo(X, uv, cam.width, cam.height, name="noisy.jpg",
                        options=CalibrateOptions(robust=True, outlier_threshold_px=1.0))


def test_point_behind_the_camera_is_named():
    rng = np.random.default_rng(25)
    cam = random_camera(rng)
    X = random_points(rng, cam, 12)
    # a point behind the camera whose pixel (through the centre) still lands in the photo
    behind = cam.center - 0.5 * (X[0] - cam.center)
    X = np.vstack([X, behind])
    uv = cam.project(X)
    ids = [f"Q{i}" for i in range(13)]
    with pytest.raises(FrontexError, match="behind") as err:
        calibrate_photo(X, uv, cam.width, cam.height, point_ids=ids, name="back.jpg")
    assert "Q12" in str(err.value) and "back.jpg" in str(err.value)
    assert "Q0," not in str(err.value)


def test_pixels_outside_the_photo_are_refused():
    rng = np.random.default_rng(26)
    cam = random_camera(rng)
    X = random_points(rng, cam, 10)
    uv = cam.project(X)
    uv[4] = [cam.width + 10.0, 5.0]
    with pytest.raises(FrontexError, match="outside"):
        calibrate_photo(X, uv, cam.width, cam.height, point_ids=list("ABCDEFGHIJ"))
