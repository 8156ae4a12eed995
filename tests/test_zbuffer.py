"""Rasterised depth maps (pinhole cameras) against Embree's ray cast through the same pixel
centres: the same depths, also for faces that reach behind the camera, and no gaps along shared
edges (pixel centres exactly on them included); the renderer's choice between the two."""

from __future__ import annotations

import numpy as np
import pytest

from frontex_sfm import synthetic as syn
from frontex_sfm.cameras.view import make_view
from frontex_sfm.texturing.visibility import DepthRenderer, RayCaster, buffer_shape, render_depth, render_depth_maps
from frontex_sfm.texturing.zbuffer import ZBuffer


def _raster(vertices, faces, view, max_side):
    h, w = buffer_shape(view, max_side)
    return ZBuffer(vertices, faces).depth(view.R, view.center, view.K, (h, w), np.array([view.width / w, view.height / h]))


def _compare(vertices, faces, view, max_side=400, tol=1e-5):
    ref = render_depth(RayCaster(vertices, faces), view, max_side, interpolate=False).depth
    got = _raster(vertices, faces, view, max_side)
    both = np.isfinite(ref) & np.isfinite(got)
    mismatch = np.isfinite(ref) != np.isfinite(got)
    rel = np.abs(got[both] - ref[both]) / ref[both]
    return ref, got, int(mismatch.sum()), int((rel > tol).sum())


@pytest.mark.parametrize("scene", ["building", "curved"])
def test_rasterised_depth_equals_the_ray_cast(scene):
    s = syn.building_scene(n_views=4) if scene == "building" else syn.curved_scene(n_faces=20000, n_views=4)
    for view in s.views:
        pinhole = make_view(view.name, "PINHOLE", view.width, view.height,
                            [*np.diag(view.K)[:2], *view.K[:2, 2]], view.R, view.t)
        ref, got, mismatch, off = _compare(s.vertices, s.faces, pinhole)
        assert np.isfinite(ref).mean() > 0.05  # the mesh is in view
        # Only pixel centres within rounding of a silhouette may differ.
        assert mismatch <= 2e-4 * ref.size and off <= 2e-4 * ref.size, (mismatch, off)


def test_faces_behind_the_camera_and_near_it():
    # A ground plane of two big triangles under and behind the camera, a wall in front of it.
    ground = np.array([[-50, -50, 0.0], [50, -50, 0.0], [50, 50, 0.0], [-50, 50, 0.0]])
    wall = np.array([[-3, 8, 0.0], [3, 8, 0.0], [3, 8, 4.0], [-3, 8, 4.0]])
    vertices = np.vstack([ground, wall])
    faces = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    R, t = syn.look_at(np.array([0.0, 0.0, 1.5]), np.array([0.0, 8.0, 1.0]))
    view = make_view("v", "PINHOLE", 640, 480, [500, 500, 320, 240], R, t)
    ref, got, mismatch, off = _compare(vertices, faces, view)
    assert np.isfinite(ref[-100:]).all() and np.isinf(ref[:20]).all()  # ground below, sky above
    assert mismatch == 0 and off <= 2e-4 * ref.size


def test_no_gaps_along_shared_edges():
    # A grid seen frontally with pixel centres exactly on its vertical and horizontal lines and
    # diagonals: every pixel of the grid's interior is covered.
    n = 16
    x, y = np.meshgrid(np.linspace(-1, 1, n + 1), np.linspace(-1, 1, n + 1))
    vertices = np.stack([x.ravel(), np.zeros(x.size), y.ravel()], axis=1)
    a = (np.arange(n)[:, None] * (n + 1) + np.arange(n)[None, :]).ravel()
    faces = np.concatenate([np.stack([a, a + 1, a + n + 2], 1), np.stack([a, a + n + 2, a + n + 1], 1)])
    R, t = syn.look_at(np.array([0.0, -4.0, 0.0]), np.array([0.0, 0.0, 0.0]))
    # 2 world units span 256 pixels: grid lines every 16 pixels, on pixel centres (u = k + 0.5).
    view = make_view("v", "PINHOLE", 512, 512, [512, 512, 256.5, 256.5], R, t)
    assert DepthRenderer(vertices, faces).rasterises(view, 512)
    got = _raster(vertices, faces, view, 512)
    assert np.isfinite(got[129:384, 129:384]).all()
    assert np.allclose(got[129:384, 129:384], 4.0)


@pytest.mark.parametrize("n_faces", [1000, 8000])  # rasterised, ray cast (in 300 x 225 maps)
def test_depth_maps_are_the_same_on_any_number_of_threads(n_faces):
    s = syn.curved_scene(n_faces=n_faces, n_views=5)
    assert DepthRenderer(s.vertices, s.faces).rasterises(s.views[0], 300) == (n_faces == 1000)
    one = render_depth_maps(s.vertices, s.faces, s.views, 300, threads=1)
    for n in (2, 3):
        other = render_depth_maps(s.vertices, s.faces, s.views, 300, threads=n)
        for a, b in zip(one, other):
            assert a.depth.tobytes() == b.depth.tobytes() and a.near.tobytes() == b.near.tobytes()


def test_dense_meshes_and_distorted_cameras_are_ray_cast():
    s = syn.curved_scene(n_faces=5000, n_views=2, width=400, height=300)
    renderer = DepthRenderer(s.vertices, s.faces)
    assert renderer.rasterises(s.views[0], 400)  # 5k faces, 120k pixels
    assert not renderer.rasterises(s.views[0], 200)  # 5k faces, 30k pixels
    distorted = syn.curved_scene(n_faces=2000, n_views=2, width=400, height=300, camera_model="OPENCV")
    assert not DepthRenderer(distorted.vertices, distorted.faces).rasterises(distorted.views[0], 400)


def test_a_camera_inside_the_mesh_is_ray_cast(monkeypatch):
    """Many faces reaching behind the camera: the renderer falls back to the ray cast."""
    import frontex_sfm.texturing.zbuffer as zb

    s = syn.curved_scene(n_faces=4000, n_views=1, width=400, height=300)
    inside = make_view("in", "PINHOLE", 400, 300, [300, 300, 200, 150], *syn.look_at(
        np.array([0.0, 0.0, 0.6]), np.array([1.0, 0.0, 0.6])))
    h, w = buffer_shape(inside, 400)
    assert ZBuffer(s.vertices, s.faces).depth(inside.R, inside.center, inside.K, (h, w),
                                              np.array([1.0, 1.0])) is None
    ref = render_depth(RayCaster(s.vertices, s.faces), inside, 400).depth  # the renderer's own cast
    got = DepthRenderer(s.vertices, s.faces).render(inside, 400).depth
    assert np.isfinite(ref).all()  # the vase's inside all around
    np.testing.assert_array_equal(got, ref)
    monkeypatch.setattr(zb, "MAX_CONE_FACES", 10**9)  # rasterised all the same: the same depths
    _, _, mismatch, off = _compare(s.vertices, s.faces, inside)
    assert mismatch <= 2e-4 * h * w and off <= 2e-4 * h * w
