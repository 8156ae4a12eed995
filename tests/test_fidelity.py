"""Fidelity by default (issue 13): per-chart texel density, partly seen faces painted, smooth fill
of unseen texels, no background at silhouettes. Ground truth from synthetic scenes; every
threshold here fails on the code before these changes (figures in the docstrings)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from frontex_sfm.batch.samples import write_colmap_sample
from frontex_sfm.cameras.view import make_view, project_points
from frontex_sfm.pipeline import load_scene, texture
from frontex_sfm.synthetic import (
    DEFAULT_BACKGROUND,
    building_scene,
    cast_pixels,
    look_at,
    psnr,
    render_projective,
    render_textured,
    render_truth,
    telephoto_scene,
    write_colmap_workspace,
)


def _load(root: Path):
    return load_scene(mesh=root / "meshed-poisson.ply", colmap=root / "sparse" / "0", images=root / "images")


def _view(center, target, width=640, height=480, focal=1.0):
    R, t = look_at(np.asarray(center, float), np.asarray(target, float))
    f = focal * width
    return make_view("eval", "PINHOLE", width, height, [f, f, width / 2, height / 2], R, t)


def _render(mesh, view, supersample=1):
    return render_textured(mesh.vertices, mesh.faces, mesh.uvs[mesh.faces], mesh.face_page, mesh.pages, view,
                           supersample=supersample)


def _seen_by(scene, views, face_view, hits) -> np.ndarray:
    """(H, W) bool: the pixel's surface point is seen (in front, inside, not hidden) by its face's
    photo ``face_view`` (render_projective makes no occlusion test of its own)."""
    face = hits.face[:, :, 0].ravel()
    pts = hits.points[:, :, 0].reshape(-1, 3)
    ok = np.zeros(len(face), dtype=bool)
    for k in np.unique(face_view[face_view >= 0]).tolist():
        sel = np.flatnonzero((face >= 0) & (face_view[np.maximum(face, 0)] == k))
        d = pts[sel] - views[k].center
        dist = np.linalg.norm(d, axis=1)
        h = scene.caster.cast(views[k].center, d / dist[:, None])
        ok[sel] = h.distance > dist * (1 - 1e-3)
    return ok.reshape(hits.face.shape[:2])


def test_per_chart_density_matches_projective_resampling(tmp_path):
    """Two telephoto photos see the upper south facade and the east facade at about twice the
    resolution the ring of photos offers the rest. With the defaults, the textured model seen from
    new viewpoints (about as close as the telephoto photos) is within 0.5 dB of exact projective
    resampling of the same photos from the true cameras (after: -0.23, +0.2, -0.45 dB). Before
    per-chart densities (one texel size, the area-weighted median of the best photos'
    resolution, and bilinear lookups): 5.6, 9.4 and 3.0 dB below."""
    scene = telephoto_scene(width=800, height=600)
    write_colmap_workspace(scene, tmp_path, supersample=2)
    loaded = _load(tmp_path)
    mesh = texture(loaded)
    density = mesh.report["texel_density"]
    assert density["mode"] == "per_chart" and not density["capped"]
    lo, hi = density["texel_size_range"]
    assert hi > 1.8 * lo  # telephoto charts are denser
    face_view = np.asarray(mesh.report["view_per_face"])
    photos = [cv2.cvtColor(cv2.imread(str(v.image_path)), cv2.COLOR_BGR2RGB) for v in loaded.views]
    gaps = []
    for view in (_view([2.0, -20.0, 6.0], [-1.0, -4.0, 5.5], focal=1.3),
                 _view([20.0, -4.0, 5.0], [6.25, 0.5, 4.0], focal=1.3),
                 _view([-14.0, -16.0, 6.0], [-3.0, -4.0, 4.0], focal=1.2)):
        truth, _ = render_truth(scene, view, supersample=2)
        ours, m1 = _render(mesh, view, supersample=2)
        proj, m2 = render_projective(scene.vertices, scene.faces, view, loaded.views, photos, face_view,
                                     supersample=2)
        hits = cast_pixels(scene.caster, view)
        m = m1 & m2 & np.isin(hits.face[:, :, 0], np.flatnonzero(face_view >= 0)) \
            & _seen_by(scene, loaded.views, face_view, hits)
        assert m.mean() > 0.3
        gaps.append(psnr(ours, truth, m) - psnr(proj, truth, m))
    print(f"density {density}; ours - projective: {np.round(gaps, 2)} dB")
    assert np.mean(gaps) > -0.5
    assert min(gaps) > -1.0


@pytest.fixture(scope="module")
def house_b(tmp_path_factory):
    """The house_b sample of configs/ (same generator and seed), textured as the README says."""
    root = tmp_path_factory.mktemp("house_b")
    write_colmap_sample(root, seed=2)
    scene = building_scene(seed=2, n_views=4, width=320, height=240)
    loaded = _load(root)
    return scene, loaded, texture(loaded, texel_size=0.05)


def test_face_past_the_image_border_is_painted_where_seen(house_b):
    """Face 16 (the annex's south wall) runs past the border of photo_003, its only usable photo
    (photo_000 sees it too obliquely). It is painted where photo_003 sees it, and there it is as
    good as the other faces: within 2 dB. Before (border factor 0 for a centroid outside the
    image): no photo, one flat colour, 14.85 dB there against 17.61 dB on the other faces."""
    scene, loaded, mesh = house_b
    face_view = np.asarray(mesh.report["view_per_face"])
    assert face_view[16] == 3
    view = _view([3.75, -17.0, 1.8], [3.75, -9.0, 1.8], width=480, height=360, focal=0.9)
    truth, _ = render_truth(scene, view, supersample=2)
    ours, m1 = _render(mesh, view)
    hits = cast_pixels(scene.caster, view)
    face = hits.face[:, :, 0]
    # Pixels whose surface point photo_003 sees (inside its image, not hidden).
    pts = hits.points[:, :, 0].reshape(-1, 3)
    photo = loaded.views[3]
    uv, front = project_points(photo, pts)
    inside = (front & (uv[:, 0] >= 1) & (uv[:, 0] < photo.width - 1) & (uv[:, 1] >= 1)
              & (uv[:, 1] < photo.height - 1)).reshape(face.shape)
    seen = _seen_by(scene, loaded.views, face_view, hits)
    seen_3 = _seen_by(scene, loaded.views, np.full(len(face_view), 3), hits)
    on_16 = m1 & (face == 16) & inside & seen_3
    others = m1 & (face >= 0) & (face != 16) & seen & np.isin(face, np.flatnonzero(face_view >= 0))
    assert on_16.sum() > 2000 and others.sum() > 2000
    p16, p_rest = psnr(ours, truth, on_16), psnr(ours, truth, others)
    print(f"face 16 where photo_003 sees it: {p16:.2f} dB over {int(on_16.sum())} px; other faces {p_rest:.2f} dB")
    assert p16 > p_rest - 2.0


@pytest.fixture(scope="module")
def small_building(tmp_path_factory):
    root = tmp_path_factory.mktemp("building")
    scene = building_scene(seed=0, n_views=10, width=640, height=480)
    write_colmap_workspace(scene, root, supersample=2)
    return scene, _load(root)


def test_unseen_strip_is_filled_smoothly(small_building):
    """The strip of the main south facade behind the annex roof, which no photo sees, is filled
    without streaks: inside it (3 texels or more from any painted texel) no texel differs from
    its neighbour by more than the fill's own gradient there (half the difference over 4 texels
    along the same line) plus 2 levels for rounding. The texels no photo sees are found with
    ``unseen_fill="mark"`` (same atlas, marked magenta). Before (nearest painted texel): 8130 of
    43468 texel pairs were such steps, up to 147 levels."""
    _, loaded = small_building
    marked = texture(loaded, unseen_fill="mark")
    smooth = texture(loaded)
    assert marked.report["unseen_area"] > 0.5 and 0 < marked.report["unseen_share"] < 0.5
    assert smooth.report["unseen_area"] == marked.report["unseen_area"]
    page_m, page_s = marked.pages[0], smooth.pages[0]
    # Chart texels (the gutters around the charts are filled outward, with magenta too).
    on_chart = np.zeros(page_m.shape[:2], dtype=np.uint8)
    size = np.array([page_m.shape[1], page_m.shape[0]])
    for f in np.flatnonzero(smooth.face_page == 0):
        cv2.fillPoly(on_chart, [np.round(smooth.uvs[smooth.faces[f]] * size - 0.5).astype(np.int32)], 1)
    unseen = (page_m == [255, 0, 255]).all(axis=2) & (on_chart > 0)
    # The smooth fill's texels no photo sees, and their distance from painted texels.
    depth = cv2.distanceTransform(unseen.astype(np.uint8), cv2.DIST_L1, 3)
    value = page_s.astype(np.float64)
    steps = []
    for axis in (0, 1):
        a = np.moveaxis(value, axis, 0)
        d = np.moveaxis(depth, axis, 0)
        step = np.abs(a[3:-2] - a[2:-3]).max(axis=-1)  # between texels i and i + 1 (i = 2 .. n-4)
        wide = np.abs(a[4:-1] - a[:-5]).max(axis=-1) / 4.0  # over i - 2 .. i + 2
        inner = (d[2:-3] >= 3) & (d[3:-2] >= 3)
        lone = _flat_chart_mask(np.moveaxis(page_s, axis, 0))
        inner &= ~(lone[2:-3] & lone[3:-2])
        steps.append((step[inner], wide[inner]))
    step = np.concatenate([s for s, _ in steps])
    wide = np.concatenate([w for _, w in steps])
    assert len(step) > 2000
    bad = step > 2.0 * wide + 2.0
    print(f"unseen strip: {len(step)} texel pairs, {int(bad.sum())} steps beyond the fill's gradient, "
          f"largest step {step.max():.0f} levels")
    assert not bad.any()


def _flat_chart_mask(page: np.ndarray) -> np.ndarray:
    """Texels whose 5 x 5 neighbourhood is one colour (charts of faces no photo sees: flat)."""
    grey = page.astype(np.float32).sum(axis=2)
    k = np.ones((5, 5), np.uint8)
    return cv2.dilate(grey, k) == cv2.erode(grey, k)


def test_ridge_against_the_sky_takes_no_sky_colour(tmp_path):
    """The house_a sample (4 photos of 320 x 240 from the street): the roof ridge is seen only
    against the sky. Seen from above, the roof near the ridge shows no sky colour: the sky's share
    in every pixel of a band along the ridge (projection of the error onto sky - truth) stays below
    0.15 in 99.5 % of them and its mean below 0.03. Before: a sky fringe, 99.5th percentile 0.62,
    mean 0.078 (after: 0.12 and -0.01)."""
    write_colmap_sample(tmp_path, seed=1)
    scene = building_scene(seed=1, n_views=4, width=320, height=240)
    mesh = texture(_load(tmp_path))
    view = _view([0.0, -1.0, 24.0], [0.0, 0.0, 9.0], width=640, height=480, focal=1.2)
    truth, _ = render_truth(scene, view, supersample=2)
    ours, m1 = _render(mesh, view, supersample=2)
    hits = cast_pixels(scene.caster, view)
    face = hits.face[:, :, 0]
    roof = np.isin(face, scene.groups["roof"])
    pts = hits.points[:, :, 0]
    band = roof & m1 & (np.abs(pts[:, :, 1]) < 0.6) & (np.abs(pts[:, :, 0]) < 6.0)
    assert band.sum() > 1000
    sky = np.asarray(DEFAULT_BACKGROUND) * 255.0
    t = truth[band].astype(np.float64)
    o = ours[band].astype(np.float64)
    d = sky - t
    share = np.einsum("ij,ij->i", o - t, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-9)
    print(f"ridge band: sky share mean {share.mean():.3f}, 99.5th percentile {np.quantile(share, 0.995):.3f}")
    assert np.quantile(share, 0.995) < 0.15
    assert share.mean() < 0.03
