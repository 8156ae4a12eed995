"""Pinhole depth maps cast one checkerboard colour and take the other from four agreeing cast
neighbours (visibility._pinhole_depth, ``interpolate``): against the cast of every pixel, the
same hit / miss pattern everywhere, the same depths to float32 rounding on planes (oblique ones
too) away from creases, the curvature's small error on a dense curved mesh, every pixel of
occluders one pixel wide (vertical, horizontal) in front of a wall, and the same 3 x 3 minimum
(what the visibility test reads) but at a pixel or two per occluder corner; with clearly fewer
rays. Where the two pairs of neighbours agree but the pixel is not on their plane (a corner of
an occluder: two neighbours on it, two behind it, in an L), the interpolated depth lies between
theirs."""

from __future__ import annotations

import numpy as np
import pytest

from frontex_sfm import synthetic as syn
from frontex_sfm.cameras.view import make_view
from frontex_sfm.synthetic import look_at
from frontex_sfm.texturing import visibility as vis

F, W, H = 400.0, 320, 240


def _view(center, target, f=F, w=W, h=H):
    R, t = look_at(np.asarray(center, float), np.asarray(target, float))
    return make_view("v", "PINHOLE", w, h, [f, f, w / 2, h / 2], R, t)


def _quad(corners):
    """Two triangles of the quad with corners a, b, c, d in order."""
    return np.asarray(corners, float), np.array([[0, 1, 2], [0, 2, 3]])


def _merge(*parts):
    vertices, faces, n = [], [], 0
    for v, f in parts:
        vertices.append(v)
        faces.append(f + n)
        n += len(v)
    return np.concatenate(vertices), np.concatenate(faces)


def _both(vertices, faces, view, monkeypatch):
    """(exact, interpolated) depth maps and the rays each cast."""
    caster = vis.RayCaster(vertices, faces)
    rays = []
    cast = vis.RayCaster.depth_along

    def counting(self, origin, directions):
        rays[-1] += len(np.asarray(directions).reshape(-1, 3))
        return cast(self, origin, directions)

    monkeypatch.setattr(vis.RayCaster, "depth_along", counting)
    out = []
    for interpolate in (False, True):
        rays.append(0)
        out.append(vis.render_depth(caster, view, max_side=W, interpolate=interpolate).depth)
    return out[0], out[1], rays


def _relative_error(ref, got):
    assert (np.isfinite(ref) == np.isfinite(got)).all()  # the same hits and misses
    hit = np.isfinite(ref)
    return np.abs(got[hit] - ref[hit]) / ref[hit]


def test_planes_are_exact_and_cost_half_the_rays(monkeypatch):
    # A wall seen at 70 degrees from its normal and a floor below it: planes, a crease, a step
    # to the sky.
    wall = _quad([[-4, 6, -1], [4, 2, -1], [4, 2, 3], [-4, 6, 3]])
    floor = _quad([[-4, 6, -1], [4, 2, -1], [4, -3, -1], [-4, -3, -1]])
    vertices, faces = _merge(wall, floor)
    view = _view([0.0, -2.0, 0.5], [0.5, 3.0, 0.3])
    ref, got, rays = _both(vertices, faces, view, monkeypatch)
    assert np.isfinite(ref).mean() > 0.3
    rel = _relative_error(ref, got)
    assert (rel > 2e-6).mean() < 0.01 and rel.max() < 1e-4  # above rounding only along the crease
    assert rays[1] < 0.6 * rays[0]


def test_one_pixel_occluders_are_kept(monkeypatch):
    # A wall 10 m away; in front of it at 5 m a vertical and a horizontal bar each one buffer
    # pixel wide (5 / F m), off the pixel grid by a quarter pixel.
    wall = _quad([[-20, 10, -20], [20, 10, -20], [20, 10, 20], [-20, 10, 20]])
    px = 5.0 / F
    vertical = _quad([[0.25 * px, 5, -3], [1.25 * px, 5, -3], [1.25 * px, 5, 3], [0.25 * px, 5, 3]])
    horizontal = _quad([[-3, 5, 0.25 * px], [3, 5, 0.25 * px], [3, 5, 1.25 * px], [-3, 5, 1.25 * px]])
    vertices, faces = _merge(wall, vertical, horizontal)
    view = _view([0.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    ref, got, rays = _both(vertices, faces, view, monkeypatch)
    bars = ref < 7.5
    assert 200 < bars.sum() < 1200  # the bars cover a column and a row of the map
    np.testing.assert_array_equal(got[bars], ref[bars])
    rel = _relative_error(ref, got)
    assert (rel > 2e-6).sum() <= 4  # the inner corners where the bars cross
    scale = np.array([1.0, 1.0])
    near_ref, near_got = vis._depth_map(ref, scale, view).near, vis._depth_map(got, scale, view).near
    assert (near_ref != near_got).sum() <= 8
    assert rays[1] < 0.6 * rays[0]


@pytest.mark.parametrize("where", ["ring", "near"])
def test_a_dense_curved_mesh_within_its_curvature(where, monkeypatch):
    s = syn.curved_scene(n_faces=20000, n_views=1)
    mid = s.vertices.mean(axis=0)
    center = mid + ([3.4, 0.5, 0.4] if where == "ring" else [1.0, 0.2, 0.1])
    view = _view(center, mid, f=300 if where == "ring" else 200)
    ref, got, rays = _both(s.vertices, s.faces, view, monkeypatch)
    rel = _relative_error(ref, got)
    # Off by the surface's bend over a pixel: a small share of the 1 % depth tolerance.
    assert rel.max() < 5e-3 and np.percentile(rel, 99) < 2e-4
    assert rays[1] < 0.9 * rays[0]  # (a small map of a coarse mesh: many creases per pixel)
    # The strict visibility test at each pixel's own depth agrees with the exact map's.
    near_ref = vis._depth_map(ref, np.array([1.0, 1.0]), view).near
    near_got = vis._depth_map(got, np.array([1.0, 1.0]), view).near
    hit = np.isfinite(ref)
    assert ((ref[hit] * 0.99 <= near_ref[hit]) == (ref[hit] * 0.99 <= near_got[hit])).mean() > 0.999


def test_a_camera_with_lens_distortion(monkeypatch):
    s = syn.curved_scene(n_faces=20000, n_views=1)
    mid = s.vertices.mean(axis=0)
    R, t = look_at(mid + np.array([2.0, 0.4, 0.3]), mid)
    view = make_view("d", "OPENCV", W, H, [F, F, W / 2, H / 2, -0.2, 0.05, 0.001, -0.001], R, t)
    assert not view.is_pinhole
    ref, got, rays = _both(s.vertices, s.faces, view, monkeypatch)
    assert np.isfinite(ref).mean() > 0.1
    rel = _relative_error(ref, got)
    assert rel.max() < 5e-3 and np.percentile(rel, 99) < 2e-4
    assert rays[1] < 0.6 * rays[0]  # (no footprint: every pixel of the photo is a candidate)
