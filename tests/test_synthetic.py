"""Tests of the synthetic ground-truth toolkit (scenes, renderers, metrics, workspace).

Small images (320 x 240) keep the suite fast; every check compares with geometry or values the
test constructs itself.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import trimesh

from frontex_sfm.cameras.colmap_source import load_colmap_views, read_reconstruction
from frontex_sfm.cameras.view import project_points
from frontex_sfm.synthetic import (
    Photometric,
    benchmark_scene,
    building_scene,
    cast_pixels,
    curved_scene,
    occlusion_scene,
    psnr,
    render_photo,
    render_projective,
    render_textured,
    render_truth,
    sharpness,
    ssim,
    undistort_photo,
    write_colmap_workspace,
)
from frontex_sfm.synthetic.texture_fields import bake_atlas
from frontex_sfm.synthetic.workspace import _pinhole_view

W, H = 320, 240


@pytest.fixture(scope="module")
def building():
    return building_scene(seed=0, n_views=6, width=W, height=H)


@pytest.fixture(scope="module")
def building_cv():
    return building_scene(seed=0, n_views=6, width=W, height=H, camera_model="OPENCV")


# ---------------------------------------------------------------------------------------------
# Texture fields and scenes


def test_texture_is_deterministic_in_range_and_continuous_across_facade_diagonal(building):
    sc = building
    rng = np.random.default_rng(1)
    faces = rng.choice(len(sc.faces), 5000)
    b = rng.dirichlet([1, 1, 1], len(faces))
    pts = np.einsum("nc,ncd->nd", b, sc.vertices[sc.faces[faces]])
    c1 = sc.texture(faces, pts)
    assert c1.shape == (5000, 3) and c1.min() >= 0 and c1.max() <= 1
    np.testing.assert_array_equal(c1, building_scene(seed=0, n_views=6, width=W, height=H).texture(faces, pts))
    assert np.abs(c1 - building_scene(seed=5, n_views=6, width=W, height=H).texture(faces, pts)).max() > 0.1
    # The two triangles of the south facade share one front frame: on their common diagonal
    # both give the same colour, and 1 mm apart the colour barely changes.
    f0, f1 = sc.groups["facade_south"]
    shared = np.intersect1d(sc.faces[f0], sc.faces[f1])
    assert len(shared) == 2
    t = np.linspace(0.01, 0.99, 400)[:, None]
    on_edge = sc.vertices[shared[0]] * (1 - t) + sc.vertices[shared[1]] * t
    np.testing.assert_allclose(sc.texture(np.full(400, f0), on_edge), sc.texture(np.full(400, f1), on_edge),
                               atol=1e-6)
    # Rich texture: plenty of variation along the diagonal (windows, bricks).
    assert sc.texture(np.full(400, f0), on_edge).std(axis=0).mean() > 0.05


def test_building_scene_geometry_and_oblique_views(building):
    sc = building
    assert sc.vertices.dtype == np.float64 and sc.faces.dtype == np.int64
    assert len(sc.faces) < 100 and len(sc.views) == 6
    assert set(sc.groups) >= {"facades", "roof", "bottom"}
    ang = sc.view_angles()[:, sc.groups["facades"]]
    assert ((ang > 60) & (ang < 75)).any(), "some facade must be seen at 60-75 degrees"
    assert (ang < 20).any(), "and some head-on"
    # Z up: the ridge is the highest point, cameras at street level.
    assert sc.vertices[:, 2].max() == pytest.approx(9.0)
    assert all(abs(v.center[2] - 1.7) < 1e-9 for v in sc.views)


def test_every_face_seen_in_a_photo_faces_that_camera(building):
    """Faces are CCW seen from outside: every face a pixel ray hits has its normal towards the camera."""
    sc = building
    n = sc.face_normals()
    for view in sc.views[:3]:
        hits = cast_pixels(sc.caster, view)
        f = hits.face[hits.face >= 0]
        pts = hits.points[hits.face >= 0]
        assert len(f) > 1000
        towards = np.einsum("ij,ij->i", n[f], view.center - pts)
        assert (towards > 0).all()


def test_pixel_ray_hits_the_face_it_should(building):
    sc = building
    view = sc.views[int(np.argmin(sc.view_angles()[:, sc.groups["facade_south"][0]]))]  # most frontal
    hits = cast_pixels(sc.caster, view)
    facade = sc.groups["facade_south"]  # two triangles
    # A point on the upper south facade (above the 3.6 m annex) must be seen on that facade ...
    visible = np.array([[-3.0, -4.0, 4.5], [0.5, -4.0, 5.0], [-5.0, -4.0, 1.0]])
    uv, _ = project_points(view, visible)
    px = np.floor(uv).astype(int)
    got = hits.face[px[:, 1], px[:, 0], 0]
    assert np.isin(got, facade).all()
    np.testing.assert_allclose(hits.points[px[:, 1], px[:, 0], 0, 1], -4.0, atol=1e-9)
    # ... a point of the south facade behind the annex must be hidden by an annex face.
    uv, _ = project_points(view, np.array([[4.0, -4.0, 1.5]]))
    c, r = np.floor(uv[0]).astype(int)
    assert hits.face[r, c, 0] in sc.groups["annex"]


def test_distorted_camera_rays_reproject_to_pixel_centres(building_cv):
    sc = building_cv
    view = sc.views[0]
    assert view.camera.model.name == "OPENCV"
    hits = cast_pixels(sc.caster, view)
    rr, cc = np.nonzero(hits.face[..., 0] >= 0)
    assert len(rr) > 5000
    uv, front = project_points(view, hits.points[rr, cc, 0])
    assert front.all()
    centres = np.column_stack([cc + 0.5, rr + 0.5])
    assert np.abs(uv - centres).max() < 1e-6
    # The distortion is real: a pinhole projection of the same points is off by pixels.
    pin = _pinhole_view(view)
    uv_pin, _ = project_points(pin, hits.points[rr, cc, 0])
    assert np.abs(uv_pin - centres).max() > 2.0


def test_distorted_photo_undistorts_to_the_pinhole_photo(building_cv):
    sc = building_cv
    view = sc.views[1]
    pin = _pinhole_view(view)
    img_cv, _ = render_photo(sc, view, 2)
    img_pin, mask_pin = render_photo(sc, pin, 2)
    und = undistort_photo(img_cv, view, pin)
    inner = mask_pin.copy()
    inner[:8], inner[-8:], inner[:, :8], inner[:, -8:] = False, False, False, False
    # Compared after a 1 px Gaussian blur: at 320 x 240 the bricks alias, and the resampling
    # in undistort_photo would otherwise dominate. Correct distortion model: the undistorted
    # photo matches (measured 34.3 dB); ignoring distortion does not (27.1 dB).
    def blur(x):
        return cv2.GaussianBlur(x, (0, 0), 1.0)

    good = psnr(blur(und), blur(img_pin), inner)
    assert good > 32.0
    assert psnr(blur(img_cv), blur(img_pin), inner) < good - 5.0


def test_occlusion_scene_hides_part_of_facade_in_its_best_view():
    sc = occlusion_scene(width=W, height=H)
    best = sc.info["best_view"]
    facade = sc.groups["facade"]
    ang = sc.view_angles()[:, facade].mean(axis=1)
    dist = [np.linalg.norm(v.center - sc.vertices[sc.faces[facade]].mean(axis=(0, 1))) for v in sc.views]
    assert best == int(np.argmin(ang)) == int(np.argmin(dist))
    occluded = sc.groups["occluded_face"]
    assert 0 < len(occluded) < len(facade) and np.isin(occluded, facade).all()
    # The pillar really covers facade pixels in the best photo, and another photo sees the faces.
    hits = cast_pixels(sc.caster, sc.views[best])
    assert np.isin(hits.face, sc.groups["occluder"]).sum() > 200
    others = [cast_pixels(sc.caster, v).face for v in sc.views[1:]]
    for f in occluded:
        assert any((o == f).sum() > 20 for o in others)


def test_curved_and_benchmark_scenes():
    sc = curved_scene(n_faces=20000, n_views=4, width=W, height=H)
    assert 18000 <= len(sc.faces) <= 22000
    mesh = sc.mesh()
    assert mesh.is_watertight and mesh.volume > 0  # closed, outward (CCW seen from outside)
    img, mask = render_photo(sc, sc.views[0], 1)
    assert 0.1 < mask.mean() < 0.9 and img[mask].std() > 10
    bench = benchmark_scene()
    assert abs(len(bench.faces) - 1_000_000) < 10_000
    assert len(bench.views) == 30 and (bench.views[0].width, bench.views[0].height) == (4000, 3000)


# ---------------------------------------------------------------------------------------------
# Renderers


def test_textured_render_of_baked_truth_reproduces_truth(building):
    sc = building
    cuv, fpage, pages = bake_atlas(sc.vertices, sc.faces, sc.texture, 0.02, supersample=1)
    for view in sc.views[:2]:
        truth, m1 = render_truth(sc, view, 4)
        tex, m2 = render_textured(sc.vertices, sc.faces, cuv, fpage, pages, view, 4)
        assert (m1 == m2).all()
        assert psnr(truth, tex, m1) > 31.0  # measured 33.7 and 34.8 dB
        assert ssim(truth, tex, m1) > 0.95  # measured 0.977 and 0.982
        # A wrong UV convention (v up instead of down) must fail clearly.
        flipped = cuv.copy()
        flipped[..., 1] = 1.0 - flipped[..., 1]
        bad, _ = render_textured(sc.vertices, sc.faces, flipped, fpage, pages, view, 4)
        assert psnr(truth, bad, m1) < 15.0  # measured 11.2 and 10.0 dB


def test_projective_baseline_beats_affine_pasting_on_an_oblique_facade(building):
    sc = building
    facade = sc.groups["facade_north"]  # 12.5 x 6 m, two triangles
    ang = sc.view_angles()[:, facade[0]]
    src = int(np.argmin(np.where((ang > 60) & (ang < 80), ang, np.inf)))
    evalv = int(np.argmin(ang))
    assert 60 < ang[src] < 80 and ang[evalv] < 30
    # Source photo sharp (1280 x 960) so that resampling, not photo resolution, is judged.
    hi = building_scene(seed=0, n_views=6, width=4 * W, height=4 * H)
    photo, _ = render_photo(hi, hi.views[src], 2)
    face_view = np.full(len(sc.faces), -1)
    face_view[facade] = 0
    proj, mproj = render_projective(sc.vertices, sc.faces, sc.views[evalv], [hi.views[src]], [photo], face_view, 2)
    truth, mt = render_truth(sc, sc.views[evalv], 2)
    hits = cast_pixels(sc.caster, sc.views[evalv])
    on_face = np.isin(hits.face[..., 0], facade) & mproj & mt
    assert on_face.sum() > 2000
    # Affine pasting: photo coordinates of the vertices / photo size as UVs, the photo as page.
    uv, _ = project_points(hi.views[src], sc.vertices)
    corner_uvs = (uv / [4 * W, 4 * H])[sc.faces]
    aff, _ = render_textured(sc.vertices, sc.faces, corner_uvs, np.zeros(len(sc.faces), int), [photo],
                             sc.views[evalv], 2)
    p_proj, p_aff = psnr(truth, proj, on_face), psnr(truth, aff, on_face)
    assert p_proj > 28.0  # measured 30.8 dB
    assert p_proj > p_aff + 8.0  # affine pasting: 12.6 dB (windows bent at the diagonal)


def test_photometric_change_and_transient_geometry(building):
    sc = building
    view = sc.views[0]
    base, mask = render_photo(sc, view, 1)
    pm = Photometric(gain=(1.2, 1.0, 0.7), offset=(0.0, 0.02, 0.0), gamma=1.0)
    img, _ = render_photo(sc, view, 1, photometric=pm)
    b = base[mask].astype(float) / 255
    i = img[mask].astype(float) / 255
    expect = np.clip(b * [1.2, 1.0, 0.7] + [0, 0.02, 0], 0, 1)
    assert np.abs(i - expect).max() <= 1.0 / 255 + 1e-9
    g, _ = render_photo(sc, view, 1, photometric={"gamma": 2.2})
    np.testing.assert_allclose(g[mask] / 255, (base[mask] / 255) ** (1 / 2.2), atol=1.5 / 255)
    # A car-sized box in front of the most frontal facade, in this photo only.
    car = trimesh.creation.box(extents=[4.0, 1.8, 1.5])
    car.apply_translation(view.center + 6.0 * view.R[2] - [0, 0, 1.0])
    colour = (0.9, 0.1, 0.1)
    with_car, mask_car = render_photo(sc, view, 1, extra_meshes=[(car.vertices, car.faces, colour)])
    red = np.all(with_car == np.rint(np.array(colour) * 255).astype(np.uint8), axis=2)
    assert red.sum() > 500 and mask_car[red].all()
    assert (with_car[~red] == base[~red]).all()
    again, _ = render_photo(sc, view, 1)
    assert (again == base).all()  # the scene itself is unchanged


# ---------------------------------------------------------------------------------------------
# Metrics


def test_psnr_and_ssim_sanity():
    rng = np.random.default_rng(3)
    base = rng.uniform(60, 190, (120, 160, 3))
    img = np.rint(cv2.GaussianBlur(base, (0, 0), 2.0)).astype(np.uint8)
    assert psnr(img, img) == float("inf")
    assert ssim(img, img) == pytest.approx(1.0)
    for sigma in (3.0, 10.0):
        noisy = np.rint(img + rng.normal(0, sigma, img.shape)).astype(np.uint8)
        expected = 10 * np.log10(255.0 ** 2 / (sigma ** 2 + 1 / 12))  # rounding adds 1/12
        assert abs(psnr(img, noisy) - expected) < 0.3
    s3 = ssim(img, np.rint(img + rng.normal(0, 3, img.shape)).clip(0, 255).astype(np.uint8))
    s10 = ssim(img, np.rint(img + rng.normal(0, 10, img.shape)).clip(0, 255).astype(np.uint8))
    assert 1.0 > s3 > s10 > 0.0
    # Mask: only masked pixels count.
    other = img.copy()
    other[:, 80:] = 0
    mask = np.zeros(img.shape[:2], bool)
    mask[:, :80] = True
    assert psnr(img, other, mask) == float("inf")
    assert ssim(img, other, mask) == pytest.approx(1.0)
    assert psnr(img, other) < 15
    # Sharpness falls with blur.
    assert sharpness(img) > 2 * sharpness(cv2.GaussianBlur(img, (0, 0), 2.0))


# ---------------------------------------------------------------------------------------------
# Workspace


def test_workspace_sparse_layout_reloads(tmp_path):
    sc = building_scene(seed=0, n_views=4, width=W, height=H)
    for v in sc.views[:2]:
        v.name = "street/" + v.name  # names with a sub-folder
    root = write_colmap_workspace(sc, tmp_path / "ws", image_ext=".jpg", supersample=1)
    views = load_colmap_views(root / "sparse" / "0", root / "images")
    assert [v.name for v in views] == [v.name.replace(".png", ".jpg") for v in sc.views]
    for v, orig in zip(views, sc.views):
        img = cv2.imread(str(v.image_path))
        assert img is not None and img.shape == (H, W, 3)
        np.testing.assert_allclose(v.R, orig.R, atol=1e-12)
        np.testing.assert_allclose(v.t, orig.t, atol=1e-12)
        np.testing.assert_allclose(v.camera.params, orig.camera.params)
    rec = read_reconstruction(root / "sparse" / "0")
    assert rec.num_points3D() > 100
    assert rec.compute_mean_reprojection_error() < 1e-6
    mesh = trimesh.load(root / "meshed-poisson.ply", process=False)
    np.testing.assert_allclose(mesh.vertices, sc.vertices, atol=1e-6)
    np.testing.assert_array_equal(mesh.faces, sc.faces)


def test_workspace_dense_layout_is_undistorted(tmp_path):
    sc = building_scene(seed=0, n_views=3, width=W, height=H, camera_model="OPENCV")
    root = write_colmap_workspace(sc, tmp_path / "ws", layout="dense", supersample=1)
    dense = root / "dense" / "0"
    views = load_colmap_views(dense / "sparse", dense / "images")
    assert len(views) == 3 and all(v.camera.model.name == "PINHOLE" for v in views)
    assert all(v.image_path.exists() for v in views)
    assert (dense / "meshed-poisson.ply").exists()
    # The undistorted photo is the pinhole render of the same pose.
    img = cv2.imread(str(views[0].image_path))[:, :, ::-1]
    ref, mask = render_photo(sc, _pinhole_view(sc.views[0]), 1)
    assert (img == ref).all()
