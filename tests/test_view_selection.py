"""View selection: scores follow resolution, foreshortening and occlusion; top-K merge."""

from __future__ import annotations

import types

import numpy as np
import pytest

from frontex_sfm.texturing import view_selection as vs
from frontex_sfm.cameras.view import make_view
from frontex_sfm.mesh.clean import face_areas_normals
from frontex_sfm.synthetic import look_at
from frontex_sfm.texturing.visibility import RayCaster, render_depth


def test_top_k_merge_equals_a_full_sort(monkeypatch):
    rng = np.random.default_rng(0)
    n_faces, n_views, k = 1000, 9, 4
    scores = rng.choice([0, 0, 1, 2, 3, 5, 8], size=(n_views, n_faces)).astype(np.float32)
    calls = iter(range(n_views))

    def fake(view, depth_map, *args, **kwargs):
        i = next(calls)
        return scores[i], 2 * scores[i]

    monkeypatch.setattr(vs, "score_faces", fake)
    views = [types.SimpleNamespace(name=str(i)) for i in range(n_views)]
    got = vs.select_views(views, [None] * n_views, np.zeros((1, 3)), np.zeros((n_faces, 3), int),
                          np.zeros((n_faces, 3)), np.ones(n_faces), k=k)
    order = np.argsort(-scores.T, axis=1, kind="stable")[:, :k]
    best = np.take_along_axis(scores.T, order, 1)
    np.testing.assert_array_equal(got.score, best)
    np.testing.assert_array_equal(got.view, np.where(best > 0, order, -1))
    np.testing.assert_array_equal(got.pixels_per_unit, 2 * best)


def _square(z=0.0, size=2.0, n=4):
    """A flat square in the plane y = z facing -y, n x n cells of two triangles."""
    xs = np.linspace(-size / 2, size / 2, n + 1)
    zs = np.linspace(0, size, n + 1)
    X, Z = np.meshgrid(xs, zs)
    vertices = np.stack([X.ravel(), np.full(X.size, z), Z.ravel()], axis=1)
    faces = []
    for i in range(n):
        for j in range(n):
            a = i * (n + 1) + j
            faces += [[a, a + 1, a + n + 2], [a, a + n + 2, a + n + 1]]
    return vertices, np.array(faces)


def _view(center, target=(0.0, 0.0, 1.0)):
    R, t = look_at(np.asarray(center, float), np.asarray(target, float))
    return make_view("v", "PINHOLE", 400, 300, [400, 400, 200, 150], R, t)


def test_scores_prefer_near_frontal_views_and_drop_hidden_faces():
    vertices, faces = _square()
    # An occluder plate in front of the left half of the square, seen by the frontal camera.
    occ_v = np.array([[-1.2, -1.0, -0.1], [0.0, -1.0, -0.1], [0.0, -1.0, 2.2], [-1.2, -1.0, 2.2]])
    all_v = np.vstack([vertices, occ_v])
    all_f = np.vstack([faces, len(vertices) + np.array([[0, 2, 1], [0, 3, 2]])])
    areas, normals = face_areas_normals(all_v, all_f)
    caster = RayCaster(all_v, all_f)
    views = [_view([0, -6, 1]), _view([0, -4, 1]), _view([5, -3, 1])]  # frontal, nearer, oblique
    depth = [render_depth(caster, v, 400) for v in views]
    s = [vs.score_faces(v, d, all_v, all_f, normals, areas)[0][: len(faces)] for v, d in zip(views, depth)]
    right = np.flatnonzero(all_v[faces].mean(axis=1)[:, 0] > 0.1)
    left = np.flatnonzero(all_v[faces].mean(axis=1)[:, 0] < -0.1)
    assert (s[1][right] > s[0][right]).all()  # nearer: more pixels per face
    assert (s[0][right] > s[2][right]).all()  # frontal beats oblique
    assert (s[1][left] < 0.3 * s[2][left]).all()  # hidden behind the plate in the near view


def test_chunked_scoring_gives_the_candidates_of_the_whole_mesh(monkeypatch):
    """Faces scored in chunks (each with its own renumbered vertices, on threads) get the same
    candidates, byte for byte, as the whole mesh scored at once, for every thread count."""
    vertices, faces = _square(n=12)
    occ_v = np.array([[-1.2, -1.0, -0.1], [0.0, -1.0, -0.1], [0.0, -1.0, 2.2], [-1.2, -1.0, 2.2]])
    all_v = np.vstack([vertices, occ_v])
    all_f = np.vstack([faces, len(vertices) + np.array([[0, 2, 1], [0, 3, 2]])])
    areas, normals = face_areas_normals(all_v, all_f)
    caster = RayCaster(all_v, all_f)
    views = [_view([0, -6, 1]), _view([0, -4, 1]), _view([5, -3, 1]), _view([-3, -5, 0.5])]
    depth = [render_depth(caster, v, 400) for v in views]
    whole = vs.select_views(views, depth, all_v, all_f, normals, areas, k=3)
    assert (whole.view[:, 0] >= 0).sum() > 200 and (whole.view[:, 2] >= 0).any()
    monkeypatch.setattr(vs, "CHUNK_FACES", 37)  # 290 faces: 8 chunks, the last one short
    for threads in (1, 2, 3):
        got = vs.select_views(views, depth, all_v, all_f, normals, areas, k=3, threads=threads)
        for a, b in ((got.view, whole.view), (got.score, whole.score), (got.pixels_per_unit, whole.pixels_per_unit)):
            assert a.dtype == b.dtype and a.tobytes() == b.tobytes()


def test_a_failing_photo_stops_the_scoring_with_its_error_on_any_thread_count(monkeypatch):
    """A photo whose scoring raises ends select_views with that error, not a hang: the later
    photos of each chunk wait for it to merge (merges run in photo order on the workers)."""
    n_faces, n_views = 300, 6
    real = np.ones(n_faces, dtype=np.float32)

    def fake(view, depth_map, vertices, faces, *args, **kwargs):
        if view.name == "2":
            raise ValueError("unreadable photo 2")
        return real[: len(faces)], real[: len(faces)]

    monkeypatch.setattr(vs, "score_faces", fake)
    monkeypatch.setattr(vs, "CHUNK_FACES", 64)
    views = [types.SimpleNamespace(name=str(i)) for i in range(n_views)]
    for threads in (1, 2, 3):
        with pytest.raises(ValueError, match="unreadable photo 2"):
            vs.select_views(views, [None] * n_views, np.zeros((1, 3)), np.zeros((n_faces, 3), int),
                            np.zeros((n_faces, 3)), np.ones(n_faces), threads=threads)
