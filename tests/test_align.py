"""Similarity fit, triangulation of control points, and moving cameras into the control frame."""

from __future__ import annotations

import numpy as np
import pycolmap
import pytest

from frontex_sfm.cameras.colmap_source import views_from_reconstruction
from frontex_sfm.cameras.view import project_points
from frontex_sfm.check import apply_to_views, check
from frontex_sfm.check.align import fit_similarity
from frontex_sfm.check.synthetic import make_check_scene, random_similarity
from frontex_sfm.check.triangulate import Observations, triangulate_control_points
from frontex_sfm.errors import FrontexError


def _sim_points(sim: pycolmap.Sim3d, X: np.ndarray) -> np.ndarray:
    return np.asarray(sim * np.ascontiguousarray(X), dtype=np.float64)


def test_fit_recovers_similarity_and_flags_blunder():
    rng = np.random.default_rng(1)
    true = random_similarity(rng)                        # tgt_from_src
    src = rng.uniform(-5, 5, (15, 3))
    tgt = _sim_points(true, src) + 0.002 * rng.standard_normal((15, 3))
    tgt[4] += [0.0, 0.0, 0.5]                           # a mistyped Z
    ids = [f"P{i}" for i in range(15)]
    a = fit_similarity(src, tgt, ids, outlier_threshold=5.0, outlier_floor=1e-3)
    assert np.flatnonzero(a.outlier).tolist() == [4]
    assert abs(float(a.sim3.scale) / float(true.scale) - 1) < 1e-3
    assert np.allclose(np.asarray(a.sim3.matrix()), np.asarray(true.matrix()), atol=5e-3)
    # Residuals are distances in the target (control) units: the blunder's is about 0.5.
    assert abs(a.residuals[4] - 0.5) < 0.02
    assert a.rms < 0.006


def test_fit_without_noise_flags_nothing():
    rng = np.random.default_rng(2)
    true = random_similarity(rng)
    src = rng.uniform(-5, 5, (8, 3))
    a = fit_similarity(src, _sim_points(true, src), list("ABCDEFGH"), outlier_threshold=5.0, outlier_floor=1e-3)
    assert not a.outlier.any()
    assert a.rms < 1e-9


def test_too_few_and_collinear_points_are_refused():
    with pytest.raises(FrontexError, match="at least 3"):
        fit_similarity(np.zeros((2, 3)), np.ones((2, 3)), ["A", "B"], outlier_threshold=5, outlier_floor=1e-3)
    line = np.outer(np.arange(5.0), [1.0, 2.0, 0.5]) + 1e-5 * np.random.default_rng(0).standard_normal((5, 3))
    with pytest.raises(FrontexError, match="one line"):
        fit_similarity(line, line * 2.0, list("ABCDE"), outlier_threshold=5, outlier_floor=1e-3)


def test_triangulation_exact_without_noise_and_rejects_bad_ray():
    scene = make_check_scene(seed=4, model="SIMPLE_RADIAL", click_noise_px=0.0, rotation_noise_deg=0.0,
                             centre_noise_m=0.0)
    views = views_from_reconstruction(scene.reconstruction)
    ids = sorted(scene.points)
    marks = {k: dict(v) for k, v in scene.marks.items()}
    obs = Observations.from_marks(ids, views, marks)
    tri = triangulate_control_points(obs, max_error_px=4.0)
    truth = _sim_points(scene.colmap_from_control, np.stack([scene.true_points[i] for i in ids]))
    assert tri.ok.all()
    scale = float(scene.colmap_from_control.scale)
    assert np.max(np.linalg.norm(tri.X - truth, axis=1)) / scale < 1e-6   # metres, control scale
    # One mark 40 px off in one photo: that ray is dropped, the point stays where it belongs.
    name = views[0].name
    pid = next(iter(marks[name]))
    marks[name][pid] = marks[name][pid] + np.array([40.0, 0.0])
    tri = triangulate_control_points(Observations.from_marks(ids, views, marks), max_error_px=4.0)
    assert [(p, ph) for p, ph, _ in tri.rejected] == [(pid, name)]
    k = ids.index(pid)
    assert np.linalg.norm(tri.X[k] - truth[k]) / scale < 1e-6


def test_apply_to_views_keeps_projections_and_uses_the_formula():
    scene = make_check_scene(seed=5, model="PINHOLE")
    result = check(scene.reconstruction, scene.correspondences())
    views = views_from_reconstruction(scene.reconstruction)
    aligned = apply_to_views(views, result, align=True, on_failed="skip")
    sim = result.sim3
    s, Rs, ts = float(sim.scale), np.asarray(sim.rotation.matrix()), np.asarray(sim.translation)
    # Points of the scene in the COLMAP frame: the control points as triangulated.
    X_colmap = np.stack([p.triangulated for p in result.points if p.triangulated is not None])
    X_ctrl = _sim_points(sim, X_colmap)
    for v, w in zip(views, aligned):
        assert w.name == v.name and w is not v
        uv0, f0 = project_points(v, X_colmap)
        uv1, f1 = project_points(w, X_ctrl)
        assert np.array_equal(f0, f1)
        assert np.max(np.abs(uv0 - uv1)) < 1e-6
        # R' = R R_s^T, t' = s t - R' t_s
        R2 = v.R @ Rs.T
        assert np.allclose(w.R, R2, atol=1e-12)
        assert np.allclose(w.t, s * v.t - R2 @ ts, atol=1e-9 * max(1.0, s))
    # The inputs are untouched.
    assert np.allclose(views[0].R, np.asarray(scene.reconstruction.images[views[0].image_id].cam_from_world()
                                              .rotation.matrix()))
    # Without align, the poses are the COLMAP ones.
    same = apply_to_views(views, result, align=False, on_failed="skip")
    assert all(np.array_equal(a.t, b.t) for a, b in zip(views, same))


def test_aligned_reconstruction_is_the_same_transform():
    scene = make_check_scene(seed=6, model="PINHOLE")
    result = check(scene.reconstruction, scene.correspondences())
    rec = result.aligned_reconstruction()
    views = apply_to_views(views_from_reconstruction(scene.reconstruction), result, align=True, on_failed="skip")
    for v in views:
        pose = rec.images[v.image_id].cam_from_world()
        assert np.allclose(np.asarray(pose.matrix()), np.asarray(v.cam_from_world.matrix()), atol=1e-9)
    # ... and the original model was not changed by it.
    orig = scene.reconstruction.images[1].cam_from_world()
    assert not np.allclose(np.asarray(orig.matrix()), np.asarray(rec.images[1].cam_from_world().matrix()))
