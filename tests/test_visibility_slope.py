"""The depth test sees obliquely photographed surfaces, and still hides what is behind thin things.

Ground truth by construction: a large ground plane (a roof, a street) photographed from a low
camera so the plane is seen at 70-85 degrees from the ray in a 320 x 240 photo (the samples'
photo size), and a thin pole (a box 1.5 photo pixels wide) standing in front of it. Every point of
the plane that projects into the photo away from the pole is seen; every point straight behind
the pole is hidden. Both depth-map paths are tested: rasterised (few faces) and Embree ray cast.
"""

from __future__ import annotations

import numpy as np
import pytest

from frontex_sfm.cameras.view import make_view, project_points
from frontex_sfm.synthetic.scenes import look_at
from frontex_sfm.texturing.visibility import DepthRenderer, RayCaster, points_visible, render_depth

W, H, F = 320, 240, 320.0
POLE_Y = -30.0  # 10 m in front of the camera


def _box(lo, hi):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    faces = [(a, b, c) for a, b, c, d in quads] + [(a, c, d) for a, b, c, d in quads]
    return corners, np.array(faces)


def _scene(subdivide: int):
    """Ground plane z = 0 (x, y in [-60, 60]) as a grid of 2 * subdivide^2 triangles, a camera 2 m
    above it looking along +y at a point 20 m ahead, and a pole 1.5 px wide 10 m ahead."""
    g = np.linspace(-60.0, 60.0, subdivide + 1)
    gx, gy = np.meshgrid(g, g)
    verts = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], axis=1)
    i = np.arange(subdivide)[:, None] * (subdivide + 1) + np.arange(subdivide)[None, :]
    i = i.ravel()
    faces = np.concatenate([np.stack([i, i + 1, i + subdivide + 2], 1), np.stack([i, i + subdivide + 2, i + subdivide + 1], 1)])
    center = np.array([0.0, -40.0, 2.0])
    R, t = look_at(center, [0.0, -20.0, 0.0])
    view = make_view("low", "PINHOLE", W, H, [F, F, W / 2, H / 2], R, t)
    pole_w = 1.5 * (POLE_Y + 40.0) / F  # 1.5 photo pixels at the pole's distance
    pv, pf = _box([-pole_w / 2, POLE_Y - pole_w / 2, 0.0], [pole_w / 2, POLE_Y + pole_w / 2, 3.0])
    vertices = np.concatenate([verts, pv])
    faces = np.concatenate([faces, pf + len(verts)])
    return vertices, faces, view, pole_w


def _plane_points(view, rng, n=200000):
    """Points of the plane through random photo pixels (below the horizon, on the plane's
    extent), their pixels, and their angle from the ray (degrees)."""
    uv = np.stack([rng.uniform(1, W - 1, n), rng.uniform(1, H - 1, n)], axis=1)
    xy = (uv - view.K[:2, 2]) / np.diag(view.K)[:2]
    rays = np.concatenate([xy, np.ones((n, 1))], axis=1) @ view.R  # world-frame directions
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -view.center[2] / rays[:, 2]
    p = view.center + s[:, None] * rays
    keep = (s > 0) & (np.abs(p[:, :2]) < 59.0).all(axis=1)
    ray = rays[keep]
    angle = np.degrees(np.arccos(np.abs(ray[:, 2]) / np.linalg.norm(ray, axis=1)))
    return p[keep], uv[keep], angle


@pytest.mark.parametrize("path", ["raster", "ray cast"])
def test_oblique_plane_is_seen_and_thin_pole_still_hides(path):
    vertices, faces, view, pole_w = _scene(subdivide=4 if path == "raster" else 120)
    if path == "raster":
        renderer = DepthRenderer(vertices, faces)
        assert renderer.rasterises(view)
        dm = renderer.render(view)
    else:
        dm = render_depth(RayCaster(vertices, faces), view)
    rng = np.random.default_rng(3)
    p, uv, angle = _plane_points(view, rng)

    # Behind the pole: plane points whose ray passes through the pole's middle half.
    pole_uv, _ = project_points(view, np.array([[0.0, POLE_Y, 0.5], [0.0, POLE_Y, 2.5]]))
    pole_u = pole_uv[:, 0].mean()
    behind = (np.abs(uv[:, 0] - pole_u) < 0.375) & (p[:, 1] > POLE_Y + 1.0)
    # Away from the pole by 3 photo pixels (its silhouette may hide a pixel or two on each side).
    clear = np.abs(uv[:, 0] - pole_u) > 3.0
    vis, _ = points_visible(view, dm, p, slope=True)  # baking's per-texel test

    assert behind.sum() >= 20
    assert not vis[behind].any(), f"{vis[behind].sum()} of {behind.sum()} points behind the pole seen"
    # Without the slope allowance: 86 % seen at 60-70 degrees, 39 % at 70-80, 1 % at 80-85
    # (both paths); with it: all of them.
    for lo, hi in ((60, 70), (70, 80), (80, 85)):
        band = clear & (angle >= lo) & (angle < hi)
        assert band.sum() >= 500
        share = vis[band].mean()
        assert share >= 0.995, f"{share:.3f} of the plane seen at {lo}-{hi} degrees from the ray"
