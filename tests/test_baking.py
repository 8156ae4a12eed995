"""Unit tests of the baking stage against constructed ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from frontex_sfm.texturing.baking import (
    build_pyramid,
    clamp_to_triangles,
    face_affine_maps,
    face_homographies,
    fill_empty,
    rasterize_page,
    sample_trilinear,
    texel_to_photo,
)
from frontex_sfm.cameras.view import make_view, project_points
from frontex_sfm.synthetic import look_at


def _grid_triangles(n=6, size=60.0, offset=2.0):
    """A square of n x n cells, two triangles each, in texel coordinates (F, 3, 2)."""
    step = size / n
    tris = []
    for i in range(n):
        for j in range(n):
            a = np.array([offset + i * step, offset + j * step])
            b, c, d = a + [step, 0], a + [step, step], a + [0, step]
            tris += [[a, b, c], [a, c, d]]
    return np.array(tris)


def _inside(p, tri):
    e = [tri[1] - tri[0], tri[2] - tri[1], tri[0] - tri[2]]
    d = [p - tri[k] for k in range(3)]
    s = [e[k][0] * d[k][1] - e[k][1] * d[k][0] for k in range(3)]
    return all(v >= -1e-9 for v in s) or all(v <= 1e-9 for v in s)


def test_rasterize_assigns_every_inside_texel_and_flags_the_border():
    rng = np.random.default_rng(0)
    tris = _grid_triangles() + rng.uniform(-0.3, 0.3, (1, 1, 2))
    face_map, border = rasterize_page(tris, np.arange(len(tris), dtype=np.int32), (64, 64))
    ys, xs = np.mgrid[0:64, 0:64]
    centres = np.stack([xs.ravel() + 0.5, ys.ravel() + 0.5], axis=1)
    ok = 0
    for (x, y), f, b in zip(centres, face_map.ravel(), border.ravel()):
        if f >= 0 and not b:
            assert _inside(np.array([x, y]), tris[f])
            ok += 1
    # All texels whose centre is in the square are interior texels of some face.
    lo, hi = tris.reshape(-1, 2).min(axis=0), tris.reshape(-1, 2).max(axis=0)
    in_square = ((centres > lo) & (centres < hi)).all(axis=1)
    assert ok == in_square.sum()
    assert (face_map.ravel()[in_square] >= 0).all() and not border.ravel()[in_square].any()
    # Texels whose square overlaps the square's edge are border texels (conservative), farther
    # ones are empty.
    ring = ((centres > lo - 0.45) & (centres < hi + 0.45)).all(axis=1) & ~in_square
    assert ring.sum() > 100 and border.ravel()[ring].all()
    far = ~((centres > lo - 0.55) & (centres < hi + 0.55)).all(axis=1)
    assert (face_map.ravel()[far] < 0).all()


def test_clamp_to_triangles():
    tri = np.array([[[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]]])
    inside = np.array([[2.0, 3.0]])
    np.testing.assert_allclose(clamp_to_triangles(inside, tri), inside)
    out = clamp_to_triangles(np.array([[-1.0, 4.0], [6.0, 6.0], [12.0, -1.0]]), np.repeat(tri, 3, axis=0))
    for p in out:
        assert _inside(p, tri[0])


def _face_and_view(model="PINHOLE", params=None):
    R, t = look_at(np.array([1.0, -8.0, 2.0]), np.array([0.0, 0.0, 1.0]))
    params = params or [800.0, 800.0, 320.0, 240.0]
    view = make_view("v", model, 640, 480, params, R, t)
    X = np.array([[[-1.0, 0.0, 0.0], [2.0, 0.0, 0.5], [0.0, 0.3, 2.5]]])
    corner = np.array([[[10.0, 50.0], [70.0, 40.0], [20.0, 5.0]]])
    return view, X, corner


def test_homography_equals_projection_of_the_texel_point():
    view, X, corner = _face_and_view()
    vertices, faces = X[0], np.array([[0, 1, 2]])
    A, b = face_affine_maps(vertices, faces, corner)
    np.testing.assert_allclose(np.einsum("fij,fj->fi", A, corner[:, 1]) + b, X[:, 1], atol=1e-12)
    rng = np.random.default_rng(1)
    p = rng.uniform(5, 60, (500, 2))
    face = np.zeros(500, dtype=np.int64)
    uv_h, foot_h = texel_to_photo(view, A, b, face, p, face_homographies(view, A, b))
    uv_3d, foot_3d = texel_to_photo(view, A, b, face, p, None)
    truth, _ = project_points(view, np.einsum("ij,nj->ni", A[0], p) + b[0])
    np.testing.assert_allclose(uv_h, truth, atol=1e-9)
    np.testing.assert_allclose(uv_3d, truth, atol=1e-9)
    np.testing.assert_allclose(foot_h, foot_3d, rtol=0.02)


def test_distorted_texels_follow_the_camera_model():
    view, X, corner = _face_and_view("OPENCV", [800.0, 800.0, 320.0, 240.0, -0.2, 0.05, 0.001, -0.001])
    A, b = face_affine_maps(X[0], np.array([[0, 1, 2]]), corner)
    p = np.random.default_rng(2).uniform(5, 60, (200, 2))
    uv, _ = texel_to_photo(view, A, b, np.zeros(200, dtype=np.int64), p, None)
    Xc = (np.einsum("ij,nj->ni", A[0], p) + b[0]) @ view.R.T + view.t
    np.testing.assert_allclose(uv, view.camera.img_from_cam(Xc), atol=1e-9)
    pinhole = make_view("p", "PINHOLE", 640, 480, [800.0, 800.0, 320.0, 240.0], view.R, view.t)
    uv_pin, _ = texel_to_photo(pinhole, A, b, np.zeros(200, dtype=np.int64), p, None)
    assert np.abs(uv - uv_pin).max() > 1.0  # the distortion is real, and it is applied


def test_trilinear_sampling_is_exact_on_ramps_and_averages_fine_detail():
    h, w = 256, 256
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    ramp = np.stack([xx * 0.5, yy * 0.5, np.full_like(xx, 100)], axis=2).astype(np.uint8)
    uv = np.array([[20.5, 30.5], [100.25, 17.75], [200.0, 200.0]])
    col = sample_trilinear(build_pyramid(ramp), uv, np.ones(3))
    np.testing.assert_allclose(col[:, 0], np.floor((uv[:, 0] - 0.5) * 0.5), atol=1.0)
    checker = (((xx.astype(int) + yy.astype(int)) % 2) * 255).astype(np.uint8)
    checker = np.repeat(checker[:, :, None], 3, axis=2)
    pts = np.random.default_rng(3).uniform(40, 200, (300, 2))
    point = sample_trilinear(build_pyramid(checker), pts + 0.0, np.full(300, 1e-3))
    filtered = sample_trilinear(build_pyramid(checker), pts, np.full(300, 8.0))
    assert np.abs(filtered - 127.5).max() < 8.0  # a texel covering 8 pixels sees their mean
    assert np.abs(point - 127.5).mean() > 20.0  # point sampling would alias


def test_fill_empty_continues_each_chart_outward():
    page = np.zeros((40, 40, 3), dtype=np.float32)
    painted = np.zeros((40, 40), dtype=bool)
    page[8:16, 8:16] = [200, 50, 10]
    page[8:16, 24:32] = [10, 60, 250]
    painted[8:16, 8:16] = painted[8:16, 24:32] = True
    out = fill_empty(page, painted)
    np.testing.assert_array_equal(out[painted], page[painted])
    # Gutter rings take the colour of their own chart, up to the midline between the charts.
    np.testing.assert_allclose(out[4:20, 4:20], np.broadcast_to([200, 50, 10], (16, 16, 3)))
    np.testing.assert_allclose(out[4:20, 21:36], np.broadcast_to([10, 60, 250], (16, 15, 3)))
    assert np.isfinite(out).all() and (out.sum(axis=2) > 0).all()


def _brute_force_code(tris: np.ndarray, ids: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """The documented rule, texel by texel and face by face: the last face (in order) whose
    triangle holds the texel's centre; else ``-2 - id`` of the last face whose bounding box the
    texel's square meets and whose every edge the centre is within the square's reach of
    (``d_k >= -(|a| + |b|) / 2`` for the unit edge normal (a, b)); else -1."""
    width, height = size
    ys, xs = np.mgrid[0:height, 0:width]
    cx, cy = (xs.ravel() + 0.5)[:, None], (ys.ravel() + 0.5)[:, None]
    centroid = tris.mean(axis=1)
    inside = np.ones((len(cx), len(tris)), dtype=bool)
    touch = inside.copy()
    for k in range(3):
        a_, b_ = tris[:, k], tris[:, (k + 1) % 3]
        nx, ny = b_[:, 1] - a_[:, 1], -(b_[:, 0] - a_[:, 0])
        norm = np.hypot(nx, ny) * np.sign(nx * (centroid[:, 0] - a_[:, 0]) + ny * (centroid[:, 1] - a_[:, 1]))
        nx, ny = nx / norm, ny / norm  # the normal that points inside
        d = nx * (cx - a_[:, 0]) + ny * (cy - a_[:, 1])
        inside &= d >= 0
        touch &= d >= -0.5 * (np.abs(nx) + np.abs(ny))
    lo, hi = tris.min(axis=1), tris.max(axis=1)
    touch &= (xs.ravel()[:, None] + 1 > lo[:, 0]) & (xs.ravel()[:, None] < hi[:, 0])
    touch &= (ys.ravel()[:, None] + 1 > lo[:, 1]) & (ys.ravel()[:, None] < hi[:, 1])
    code = np.full(len(cx), -1, dtype=np.int64)
    last = len(tris) - 1 - np.argmax(touch[:, ::-1], axis=1)
    code = np.where(touch.any(axis=1), -2 - ids[last], code)
    last = len(tris) - 1 - np.argmax(inside[:, ::-1], axis=1)
    return np.where(inside.any(axis=1), ids[last], code)


def _test_triangles(seed: int) -> np.ndarray:
    """A jittered grid of triangles (shared edges, no centre exactly on an edge), some thin and
    some large separate ones, in texel coordinates (F, 3, 2) inside a 96 x 80 page."""
    rng = np.random.default_rng(seed)
    grid = _grid_triangles(n=5, size=40.0, offset=3.0)
    corners = np.unique(grid.reshape(-1, 2), axis=0)
    moved = corners + rng.uniform(-1.5, 1.5, corners.shape)
    index = {tuple(c): i for i, c in enumerate(corners)}
    grid = np.array([[moved[index[tuple(p)]] for p in tri] for tri in grid])
    loose = rng.uniform([48, 2], [94, 78], (20, 3, 2))
    thin = np.array([[[50.2, 60.3], [93.7, 61.1], [70.1, 60.9]], [[60.4, 5.2], [61.3, 40.7], [60.9, 20.1]]])
    return np.concatenate([grid, loose, thin])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rasterisation_follows_the_rule_texel_by_texel(seed):
    from frontex_sfm.texturing import baking

    tris = _test_triangles(seed)
    ids = np.random.default_rng(seed).permutation(len(tris)).astype(np.int32) + 5  # any ids, any order
    size = (96, 80)
    expected = _brute_force_code(tris, ids, size)
    code, spans = baking._rasterize(tris, ids, size)
    assert np.array_equal(code, expected)
    # Owned texels: every texel of a face, in face order then raster order, flagged border
    # where the centre is outside; sample points on the face.
    corner = np.zeros((int(ids.max()) + 1, 3, 2))
    corner[ids] = tris
    lin, face, border, px, py = baking._owned_texels(code, spans, size[0], corner)
    rank = np.empty(int(ids.max()) + 1, dtype=np.int64)
    rank[ids] = np.arange(len(ids))
    owner = np.where(expected < -1, -2 - expected, expected)
    want = np.flatnonzero(expected != -1)
    want = want[np.argsort(rank[owner[want]], kind="stable")]
    assert np.array_equal(lin, want) and np.array_equal(face, owner[want])
    assert np.array_equal(border, expected[want] < -1)
    centre = np.stack([want % size[0] + 0.5, want // size[0] + 0.5], axis=1)
    inner = ~border
    np.testing.assert_array_equal(np.stack([px, py], axis=1)[inner], centre[inner])
    clamped = clamp_to_triangles(centre[border], corner[face[border]])
    np.testing.assert_array_equal(np.stack([px, py], axis=1)[border], clamped.astype(np.float32))
    assert border.sum() > 200 and np.abs(clamped - centre[border]).max() > 0.3


def test_rasterisation_does_not_depend_on_chunks_or_threads(monkeypatch):
    from frontex_sfm.texturing import baking

    tris = _test_triangles(3)
    ids = np.arange(len(tris), dtype=np.int32)
    size = (96, 80)
    results = []
    for weight, threads in ((1 << 19, 1), (64, 1), (64, 3), (1000, 2)):
        monkeypatch.setattr(baking, "RASTER_WEIGHT", weight)
        code, spans = baking._rasterize(tris, ids, size, threads)
        results.append((code, baking._owned_texels(code, spans, size[0], tris, threads), len(spans)))
    assert results[1][2] > 20 * results[0][2]  # the small weights do cut the page into many chunks
    for code, owned, _ in results[1:]:
        assert np.array_equal(code, results[0][0])
        for a, b in zip(owned, results[0][1]):
            assert np.array_equal(a, b)


def test_chunk_and_job_sizes_do_not_change_the_pages(tmp_path, monkeypatch):
    """The page is rasterised in chunks, sampled in chunks and the rank-0 visibility test runs
    in jobs of fixed sizes: tiny ones (hundreds of them) on 3 threads give the same pages, byte
    for byte, as the defaults on one thread."""
    from frontex_sfm import synthetic as syn
    from frontex_sfm.pipeline import load_scene, texture
    from frontex_sfm.texturing import baking

    scene = syn.curved_scene(n_faces=3000, n_views=4, width=320, height=240)
    syn.write_colmap_workspace(scene, tmp_path, image_ext=".png", supersample=1)

    def pages(threads):
        loaded = load_scene(mesh=tmp_path / "meshed-poisson.ply", colmap=tmp_path / "sparse" / "0",
                            images=tmp_path / "images")
        return texture(loaded, threads=threads).pages

    default = pages(1)
    monkeypatch.setattr(baking, "RASTER_WEIGHT", 256)
    monkeypatch.setattr(baking, "SAMPLE_CHUNK", 512)  # sampling chunks of 512 texels, 4 per job
    monkeypatch.setattr(baking, "BIG_FACE", 128)
    monkeypatch.setattr(baking, "BEST_JOB", 2048)
    calls = []
    best_jobs = baking._Baker.best_jobs
    monkeypatch.setattr(baking._Baker, "best_jobs", lambda self, photos: calls.append(best_jobs(self, photos)) or calls[-1])
    small = pages(3)
    assert len(calls[0]) > 50 and len({job[0] for job in calls[0]}) < len(calls[0])  # photos split into jobs
    assert len(small) == len(default)
    for a, b in zip(small, default):
        assert a.tobytes() == b.tobytes()


def test_lazy_pyramid_makes_the_same_levels_only_when_read():
    from frontex_sfm.texturing.sampling import LazyPyramid, sample_pyramid

    rng = np.random.default_rng(4)
    image = rng.integers(0, 256, (123, 301, 3), dtype=np.uint8)  # odd sizes: pyrDown rounds up
    full = build_pyramid(image)
    lazy = LazyPyramid(image)
    assert len(lazy) == len(full) == 5 and lazy.built == 1  # 123 x 301 down to 8 x 19
    # Footprints below 2 pixels read levels 0 and 1 only, with the same values.
    u, v = rng.uniform(0, 301, 500).astype(np.float32), rng.uniform(0, 123, 500).astype(np.float32)
    foot = rng.uniform(0.5, 1.9, 500).astype(np.float32)
    assert np.array_equal(sample_pyramid(lazy, u, v, foot), sample_pyramid(full, u, v, foot))
    assert lazy.built == 2
    foot[:10] = 50.0  # beyond the last level: clipped to it
    assert np.array_equal(sample_pyramid(lazy, u, v, foot), sample_pyramid(full, u, v, foot))
    assert lazy.built == 5
    for level in range(5):
        assert np.array_equal(lazy[level], full[level]) and np.array_equal(lazy[level - 5], full[level])
    with pytest.raises(IndexError):
        lazy[5]
