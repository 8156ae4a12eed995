"""Normalised DLT and its decomposition against synthetic cameras with known A, R, t."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from frontex_sfm.calibration import calibrate_photo, decompose_projection, dlt_projection
from frontex_sfm.calibration.dlt import planarity
from frontex_sfm.calibration.synthetic import random_camera, random_points
from frontex_sfm.config.options import CalibrateOptions
from frontex_sfm.errors import FrontexError


def _rel(a, b):
    return np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(b)


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("theta_deg", [90.0, 80.0, 97.0])
def test_noise_free_camera_comes_back_to_machine_precision(seed, theta_deg):
    rng = np.random.default_rng(seed)
    cam = random_camera(rng, theta_deg=theta_deg)
    X = random_points(rng, cam, int(rng.integers(6, 40)))
    uv = cam.project(X)
    lin = decompose_projection(dlt_projection(X, uv), X)
    # P is fixed in scale (|p3| = 1) and sign (scene in front), so it compares directly.
    assert _rel(lin.P, cam.P) < 1e-9
    assert _rel(lin.A, cam.K) < 1e-9
    assert np.abs(lin.R - cam.R).max() < 1e-9
    assert _rel(lin.t, cam.t) < 1e-9
    # theta itself: the paper's slip (angle between p1xp3 and p2xp3 taken as theta) would give
    # 180 - theta here.
    assert abs(np.degrees(lin.theta) - theta_deg) < 1e-7
    assert abs(lin.fx - cam.K[0, 0]) < 1e-9 * cam.K[0, 0]
    assert abs(lin.fy - cam.K[1, 1]) < 1e-9 * cam.K[1, 1]
    assert abs(lin.skew - cam.K[0, 1]) < 1e-9 * cam.K[0, 0]
    assert np.allclose(lin.projection_from_parts(), lin.P, atol=1e-9 * np.abs(lin.P).max())
    assert abs(np.linalg.det(lin.R) - 1.0) < 1e-12


def test_sign_follows_the_points_even_with_the_origin_behind_the_camera():
    rng = np.random.default_rng(3)
    cam = random_camera(rng)
    cam.t = cam.t - np.array([0.0, 0.0, 30.0])  # the world origin is now 20 units BEHIND the camera
    X = random_points(rng, cam, 12)
    P = dlt_projection(X, cam.project(X))
    for sign in (1.0, -1.0):
        lin = decompose_projection(sign * 3.7 * P, X)
        assert np.abs(lin.R - cam.R).max() < 1e-9 and _rel(lin.t, cam.t) < 1e-9
    with pytest.raises(FrontexError, match="mirror"):
        decompose_projection(P)  # the paper's rule (origin in front) picks the wrong sign here


def test_rotation_from_the_formulas_is_already_orthonormal_and_the_projection_is_nearest():
    rng = np.random.default_rng(5)
    cam = random_camera(rng)
    X = random_points(rng, cam, 15)
    lin = decompose_projection(dlt_projection(X, cam.project(X) + rng.normal(0, 2.0, (15, 2))), X)
    # With theta free, A (5 unknowns) and R, t (6) split any P (11) exactly: R_raw is a rotation
    # up to rounding even under noise, and the projection changes it only at rounding level.
    assert np.abs(lin.R_raw @ lin.R_raw.T - np.eye(3)).max() < 1e-12
    assert np.abs(lin.R - lin.R_raw).max() < 1e-12
    # The projection itself, on a matrix that is not a rotation: det +1 and nothing nearer.
    from frontex_sfm.calibration.decompose import nearest_rotation
    from frontex_sfm.calibration.refine import so3_exp
    M = cam.R + rng.normal(0, 0.05, (3, 3))
    Rn = nearest_rotation(M)
    assert np.abs(Rn @ Rn.T - np.eye(3)).max() < 1e-12 and abs(np.linalg.det(Rn) - 1) < 1e-12
    base = np.linalg.norm(Rn - M)
    for w in rng.normal(0, 1e-2, (50, 3)):
        assert np.linalg.norm(so3_exp(w) @ Rn - M) > base
    assert np.linalg.det(nearest_rotation(-cam.R)) > 0


def test_mirrored_world_is_refused():
    rng = np.random.default_rng(7)
    cam = random_camera(rng)
    X = random_points(rng, cam, 12)
    uv = cam.project(X)
    flipped = X * np.array([-1.0, 1.0, 1.0])  # a left-handed copy of the same pixels' world
    with pytest.raises(FrontexError, match="left-handed"):
        decompose_projection(dlt_projection(flipped, uv), flipped)


def test_fewer_than_six_points_are_refused():
    rng = np.random.default_rng(0)
    cam = random_camera(rng)
    X = random_points(rng, cam, 5)
    with pytest.raises(FrontexError, match="at least 6"):
        dlt_projection(X, cam.project(X))


@pytest.mark.parametrize("thickness", [0.0, 1e-3])
def test_coplanar_and_nearly_coplanar_points_are_refused(thickness):
    rng = np.random.default_rng(1)
    cam = random_camera(rng)
    # points on a tilted plane through the scene, plus a little depth
    X = random_points(rng, cam, 20)
    n = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    c = X.mean(axis=0)
    X = X - np.outer((X - c) @ n, n) + thickness * np.std(X) * np.outer(rng.standard_normal(20), n)
    assert planarity(X) < 1e-2
    with pytest.raises(FrontexError, match="two planes"):
        dlt_projection(X, cam.project(X))


def test_two_planes_are_enough():
    rng = np.random.default_rng(2)
    cam = random_camera(rng)
    X = random_points(rng, cam, 16)
    c = X.mean(axis=0)
    # fold the points onto two perpendicular walls through their centre
    a, b = cam.R[0], cam.R[2]
    s = (X - c) @ a
    X2 = X - np.where(s[:, None] > 0, np.outer((X - c) @ b, b), np.outer(s, a))
    lin = decompose_projection(dlt_projection(X2, cam.project(X2)), X2)
    assert _rel(lin.A, cam.K) < 1e-8


def _figures(result, X: np.ndarray) -> dict[str, np.ndarray]:
    """What the invariance test compares, each in the unit it is judged in: parameters relative
    to themselves, R absolute, the centre relative to its distance from the points, RMS and the
    linear A in pixels (A relative below)."""
    return {"params": np.asarray(result.view.camera.params, dtype=np.float64),
            "R": np.asarray(result.view.R), "center": np.asarray(result.view.center),
            "rms": np.array([result.rms_px]), "A": np.asarray(result.linear.A)}


def _differences(a: dict, b: dict, scale: float = 1.0, shift=0.0, extent: float = 1.0) -> dict[str, float]:
    """Differences of b from a (b's world = scale * a's + shift), per figure in its unit."""
    return {"params": float(np.max(np.abs(b["params"] - a["params"]) / np.maximum(np.abs(a["params"]), 1e-300))),
            "R": float(np.abs(b["R"] - a["R"]).max()),
            "center": float(np.linalg.norm(b["center"] - (scale * a["center"] + shift)) / extent),
            "rms": float(abs(b["rms"][0] - a["rms"][0])),
            "A": float(np.max(np.abs(b["A"] - a["A"]) / np.maximum(np.abs(a["A"]), 1.0)))}


#: What the solver reaches on the same problem written twice (no shift, exact scale): its own
#: convergence, not the input's rounding.
# One fixed model: with "auto" (the default) a change of the points this small can still flip a
# near-tie between models, which is a decision, not a conditioning (its tests are in test_refine).
PINHOLE = CalibrateOptions(camera_model="PINHOLE")
SOLVER_FLOOR = {"params": 1e-7, "R": 1e-8, "center": 1e-7, "rms": 1e-7, "A": 1e-6}


def invariance_tolerances(X: np.ndarray, uv: np.ndarray, cam, s: float, T: np.ndarray) -> dict[str, float]:
    """Per figure: how far calibrating ``s X + T`` may move it from calibrating X (see the test)."""
    fa = _figures(calibrate_photo(X, uv, cam.width, cam.height, options=PINHOLE), X)
    distance = float(np.linalg.norm(fa["center"] - X.mean(axis=0)))
    spread = float(np.sqrt(((X - X.mean(axis=0)) ** 2).sum(axis=1).mean()))
    delta = np.finfo(np.float64).eps * float(np.abs(s * X + T).max()) / (s * spread)
    rho = 1e-6  # relative move of the points: far above rounding, small enough to be linear
    sensitivity = dict.fromkeys(SOLVER_FLOOR, 0.0)
    for k in range(3):
        moved = X + rho * spread * np.random.default_rng(1000 + k).standard_normal(X.shape)
        d = _differences(fa, _figures(calibrate_photo(moved, uv, cam.width, cam.height, options=PINHOLE), moved), extent=distance)
        sensitivity = {q: max(sensitivity[q], d[q] / rho) for q in d}
    return {q: max(SOLVER_FLOOR[q], 10.0 * sensitivity[q] * delta) for q in SOLVER_FLOOR}


@settings(max_examples=25, deadline=None)
@given(shift=st.tuples(*[st.floats(-1e4, 1e4)] * 3), log_scale=st.floats(-3, 3),
       seed=st.integers(0, 50))
@example(shift=(6536.0, 0.0, 0.0), log_scale=-3.0, seed=21)  # failed the fixed 1e-7 by chance (issue 9)
def test_calibration_does_not_depend_on_world_origin_and_unit(shift, log_scale, seed):
    """Moving and scaling the world changes the calibration only by what the rounding of the
    moved points can: the points b is given are s X + T rounded to doubles, a relative error
    of up to delta = eps max|s X + T| / (s spread(X)) of the point cloud (6536 units away
    with s = 1e-3: 5e-10, where s = 1, T = 0 gives 1e-16). How much each figure moves per
    relative change of the points is this case's conditioning, measured by moving the points
    of the unshifted problem by a small known amount in a few random directions. The
    tolerance is 10 x that sensitivity x delta (the factor covers directions worse than the
    ones tried), and never below the solver's own floor (:data:`SOLVER_FLOOR`)."""
    rng = np.random.default_rng(seed)
    cam = random_camera(rng)
    X = random_points(rng, cam, 15)
    uv = cam.project(X) + rng.normal(0, 0.5, (15, 2))
    s, T = 10.0**log_scale, np.asarray(shift)
    a = calibrate_photo(X, uv, cam.width, cam.height, options=PINHOLE)
    b = calibrate_photo(s * X + T, uv, cam.width, cam.height, options=PINHOLE)
    distance = float(np.linalg.norm(a.view.center - X.mean(axis=0)))
    got = _differences(_figures(a, X), _figures(b, X), s, T, s * distance)
    tolerance = invariance_tolerances(X, uv, cam, s, T)
    for q, value in got.items():
        assert value < tolerance[q], (q, value, tolerance[q])


def test_invariance_tolerance_still_catches_a_wrong_method():
    """The tolerances above stay tight where the rounding is largest: on the case that failed
    by chance (shift 6536, scale 1e-3, seed 21), a DLT without Hartley's normalisation, which
    is badly conditioned far from the origin, lands more than 100 tolerances away from the
    normalised one."""
    from frontex_sfm.calibration.dlt import dlt_projection

    rng = np.random.default_rng(21)
    cam = random_camera(rng)
    X = random_points(rng, cam, 15)
    uv = cam.project(X) + rng.normal(0, 0.5, (15, 2))
    s, T = 1e-3, np.array([6536.0, 0.0, 0.0])
    Xb = s * X + T

    def unnormalised(X3, uv2):
        rows = []
        for (x, y, z), (u, v) in zip(X3, uv2):
            rows.append([x, y, z, 1, 0, 0, 0, 0, -u * x, -u * y, -u * z, -u])
            rows.append([0, 0, 0, 0, x, y, z, 1, -v * x, -v * y, -v * z, -v])
        return np.linalg.svd(np.asarray(rows))[2][-1].reshape(3, 4)

    good = decompose_projection(dlt_projection(Xb, uv), Xb)
    bad = decompose_projection(unnormalised(Xb, uv), Xb)
    extent = np.linalg.norm(good.center - (s * X.mean(axis=0) + T))
    tolerance = invariance_tolerances(X, uv, cam, s, T)["center"]
    assert np.linalg.norm(bad.center - good.center) / extent > 100 * tolerance
