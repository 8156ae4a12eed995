"""Pinhole depth maps cast only the pixels of the mesh's footprint (visibility._footprint): the
result must be the full cast through every buffer pixel centre, bit for bit, whether the mesh
fills the photo, covers part of it, lies outside it or reaches behind the camera. The full cast
is built here directly from the pixel grid (the same directions, every pixel)."""

from __future__ import annotations

import numpy as np
import pytest

from frontex_sfm import synthetic as syn
from frontex_sfm.cameras.view import make_view
from frontex_sfm.synthetic import look_at
from frontex_sfm.texturing import visibility as vis


def _full_cast(caster, view, max_side):
    h, w = vis.buffer_shape(view, max_side)
    scale = np.array([view.width / w, view.height / h])
    K, R = view.K, view.R
    x = ((np.arange(w) + 0.5) * scale[0] - K[0, 2]) / K[0, 0]
    y = ((np.arange(h) + 0.5) * scale[1] - K[1, 2]) / K[1, 1]
    dirs = (x[None, :, None] * R[0] + (y[:, None] * R[1] + R[2])[:, None, :]).astype(np.float32)
    return caster.depth_along(view.center, dirs.reshape(-1, 3)).reshape(h, w)


def _view(center, target, f=500.0, w=640, h=480):
    R, t = look_at(np.asarray(center, float), np.asarray(target, float))
    return make_view("v", "PINHOLE", w, h, [f, f, w / 2, h / 2], R, t)


@pytest.fixture(scope="module")
def vase():
    s = syn.curved_scene(n_faces=6000, n_views=3)
    return s.vertices, s.faces, vis.RayCaster(s.vertices, s.faces)


@pytest.mark.parametrize("case", ["ring", "near", "beside", "off", "inside", "behind"])
def test_footprint_cast_equals_the_full_cast(vase, case):
    vertices, faces, caster = vase
    mid = vertices.mean(axis=0)
    top = vertices[:, 2].max()
    views = {
        "ring": _view(mid + [3.4, 0.5, 0.4], mid),  # the whole vase, small in the photo
        "near": _view(mid + [0.9, 0.2, 0.1], mid, f=400),  # it fills (and overflows) the photo
        "beside": _view(mid + [3.0, 0.0, 0.0], mid + [0.0, 1.5, 0.0]),  # at the photo's edge
        "off": _view(mid + [3.0, 0.0, 0.0], mid + [0.0, 9.0, 0.0]),  # looking away: nothing
        "inside": _view(mid + [0.0, 0.0, 0.1], mid + [1.0, 0.0, 0.1]),  # inside the vase
        "behind": _view([mid[0], mid[1], top - 0.05], mid + [2.0, 0.0, -0.5]),  # vertices behind
    }
    view = views[case]
    got = vis.render_depth(caster, view, 400, interpolate=False).depth
    ref = _full_cast(caster, view, 400)
    assert got.dtype == ref.dtype and got.tobytes() == ref.tobytes()
    if case in ("ring", "beside"):
        assert 0.01 < np.isfinite(ref).mean() < 0.6  # the footprint did leave pixels out
    if case == "off":
        assert not np.isfinite(ref).any()


def test_footprint_holds_every_hit_pixel(vase):
    """The bound itself: every pixel the full cast hits lies in its row's span, on random views."""
    vertices, faces, caster = vase
    rng = np.random.default_rng(3)
    mid = vertices.mean(axis=0)
    checked = 0
    for _ in range(12):
        d = rng.normal(size=3)
        view = _view(mid + 2.5 * d / np.linalg.norm(d), mid + rng.normal(scale=0.4, size=3))
        h, w = vis.buffer_shape(view, 300)
        span = vis._footprint(caster, view, (h, w), np.array([view.width / w, view.height / h]))
        if span is None:
            continue
        ref = _full_cast(caster, view, 300)
        rows, cols = np.nonzero(np.isfinite(ref))
        assert (cols >= span[0][rows]).all() and (cols <= span[1][rows]).all()
        checked += 1
    assert checked >= 8


def _slope_reference(d, pixel_angle):
    """surface_slope from its definition, on the whole map (float32 throughout)."""
    d = d.astype(np.float32)
    g2 = np.zeros(d.shape, np.float32)
    with np.errstate(invalid="ignore"):
        for a in (d, d.T):
            step = np.abs(np.diff(a, axis=0))
            g = np.empty(a.shape, np.float32)
            g[1:-1] = np.fmin(step[:-1], step[1:])
            g[0], g[-1] = step[0], step[-1]
            g[~np.isfinite(g)] = 0
            g2 += (g * g) if a is d else (g * g).T
        slope = np.sqrt(g2)
        cap = np.float32(vis.MAX_SLOPE_TAN * pixel_angle) * d
        finite = np.isfinite(d)
        slope[finite] = np.minimum(slope[finite], cap[finite])
    slope[~finite] = 0
    return slope


@pytest.mark.parametrize("where", ["middle", "corner", "edge", "all", "none", "speck"])
def test_surface_slope_on_its_window_equals_the_whole_map(where):
    rng = np.random.default_rng(len(where))
    h, w = 60, 80
    yy, xx = np.mgrid[0:h, 0:w]
    d = (5 + 0.05 * xx + 0.02 * yy + 0.3 * rng.random((h, w))).astype(np.float32)
    box = {"middle": (slice(20, 40), slice(30, 50)), "corner": (slice(0, 15), slice(0, 20)),
           "edge": (slice(10, 50), slice(60, 80)), "all": (slice(0, h), slice(0, w)),
           "none": (slice(0, 0), slice(0, 0)), "speck": (slice(33, 34), slice(7, 8))}[where]
    keep = np.zeros((h, w), bool)
    keep[box] = True
    keep &= rng.random((h, w)) > 0.1  # holes of background inside too
    if where == "speck":
        keep[33, 7] = True
    d[~keep] = np.inf
    got = vis.surface_slope(d, 0.002)
    ref = _slope_reference(d, 0.002)
    assert got.dtype == np.float32 and got.tobytes() == ref.tobytes()
    if where not in ("none", "speck"):
        assert (got > 0).mean() > 0.5 * keep.mean()
