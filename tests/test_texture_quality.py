"""Ground-truth quality of texturing: photos rendered from a mesh whose true texture is known,
the untextured mesh textured from them, rendered from viewpoints the photos did not use, and
compared with the truth (PSNR / SSIM inside the object mask)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from frontex_sfm.cameras.view import make_view, project_points
from frontex_sfm.pipeline import load_scene, texture
from frontex_sfm.synthetic import (
    building_scene,
    cast_pixels,
    curved_scene,
    look_at,
    occlusion_scene,
    psnr,
    render_projective,
    render_textured,
    render_truth,
    ssim,
    write_colmap_workspace,
)

W, H = 640, 480
PHOTO_W, PHOTO_H = 1024, 768


def _texture_workspace(scene, root: Path, **options):
    write_colmap_workspace(scene, root, supersample=2)
    loaded = load_scene(mesh=root / "meshed-poisson.ply", colmap=root / "sparse" / "0", images=root / "images")
    return loaded, texture(loaded, **options)


def _photos(loaded):
    import cv2

    return [cv2.cvtColor(cv2.imread(str(v.image_path)), cv2.COLOR_BGR2RGB) for v in loaded.views]


def _eval_view(center, target, width=W, height=H, focal=None):
    R, t = look_at(np.asarray(center, float), np.asarray(target, float))
    f = focal or 0.9 * width
    return make_view("eval", "PINHOLE", width, height, [f, f, width / 2, height / 2], R, t)


def _face_mask(scene, view, face_ids):
    hits = cast_pixels(scene.caster, view, supersample=1)
    return np.isin(hits.face[:, :, 0], face_ids)


def _render_result(mesh, view, scene=None):
    return render_textured(mesh.vertices, mesh.faces, mesh.uvs[mesh.faces], mesh.face_page, mesh.pages, view)


@pytest.fixture(scope="module")
def oblique_building(tmp_path_factory):
    """The building photographed so that its east facade is seen only at 60-75 degrees."""
    scene = building_scene(seed=1, n_views=12, width=PHOTO_W, height=PHOTO_H)
    east = scene.groups["facades"][np.isclose(scene.face_normals()[scene.groups["facades"]][:, 0], 1.0)]
    angles = scene.info["view_angle_deg"][:, east].mean(axis=1)
    keep = [i for i, a in enumerate(angles) if a >= 58.0]
    assert any(58 <= angles[i] <= 76 for i in keep)
    scene.views = [scene.views[i] for i in keep]
    root = tmp_path_factory.mktemp("oblique")
    loaded, mesh = _texture_workspace(scene, root)
    return scene, loaded, mesh, east


def test_front_texture_beats_affine_pasting_and_matches_projective(oblique_building):
    scene, loaded, mesh, east = oblique_building
    face_view = np.asarray(mesh.report["view_per_face"])
    assert (face_view[east] >= 0).all()
    photos = _photos(loaded)
    # Head-on views of the east facade (x = 6.25), which no photo took.
    for center in ([22.0, 0.5, 3.0], [20.0, -3.0, 5.0]):
        view = _eval_view(center, [6.25, 0.0, 3.5])
        mask = _face_mask(scene, view, east)
        assert mask.sum() > 0.15 * W * H
        truth, _ = render_truth(scene, view, supersample=2)
        ours, m1 = _render_result(mesh, view)
        # Affine pasting: photo coordinates of the vertices as UVs (the paper's criticism).
        corner_uv = np.zeros((len(scene.faces), 3, 2))
        for k, v in enumerate(loaded.views):
            sel = np.flatnonzero(face_view == k)
            uv, _ = project_points(v, scene.vertices[scene.faces[sel]].reshape(-1, 3))
            corner_uv[sel] = (uv / [v.width, v.height]).reshape(-1, 3, 2)
        affine, m2 = render_textured(scene.vertices, scene.faces, corner_uv, np.maximum(face_view, 0), photos, view)
        proj, m3 = render_projective(scene.vertices, scene.faces, view, loaded.views, photos, face_view)
        m = mask & m1 & m2 & m3
        p_ours, p_affine, p_proj = psnr(ours, truth, m), psnr(affine, truth, m), psnr(proj, truth, m)
        print(f"east facade from {center}: ours {p_ours:.2f} dB, affine {p_affine:.2f} dB, projective {p_proj:.2f} dB, "
              f"SSIM ours {ssim(ours, truth, m):.3f} affine {ssim(affine, truth, m):.3f}")
        assert p_ours >= p_affine + 10.0
        assert p_ours >= p_proj - 2.0


def test_whole_model_quality_from_new_views(oblique_building):
    scene, loaded, mesh, _ = oblique_building
    seen = np.flatnonzero(np.asarray(mesh.report["view_per_face"]) >= 0)
    for center in ([-15.0, -18.0, 8.0], [16.0, 14.0, 6.0]):
        view = _eval_view(center, [0.0, -1.0, 3.5])
        truth, _ = render_truth(scene, view, supersample=2)
        ours, m1 = _render_result(mesh, view)
        m = m1 & _face_mask(scene, view, seen)
        print(f"model from {center}: PSNR {psnr(ours, truth, m):.2f} dB, SSIM {ssim(ours, truth, m):.3f}")
        assert psnr(ours, truth, m) > 24.0
        assert ssim(ours, truth, m) > 0.75


@pytest.fixture(scope="module")
def occluded(tmp_path_factory):
    scene = occlusion_scene(seed=0, n_views=5, width=W, height=H)
    root = tmp_path_factory.mktemp("occl")
    write_colmap_workspace(scene, root, supersample=2)
    loaded = load_scene(mesh=root / "meshed-poisson.ply", colmap=root / "sparse" / "0", images=root / "images")
    return scene, loaded


@pytest.mark.parametrize("depth_tolerance, must_pass", [(0.01, True), (10.0, False)])
def test_occluder_is_not_painted_on_the_facade(occluded, depth_tolerance, must_pass):
    """With occlusion handled, the facade behind the pillar matches the truth; with the depth
    test disabled (a huge tolerance) the pillar gets painted on it and the same threshold
    fails, which shows the threshold can fail. The photometric outlier test (which also
    catches a pillar painted on a facade, tests/test_seams.py) is off: this is the depth test's."""
    scene, loaded = occluded
    hidden = scene.groups["occluded_face"]
    assert len(hidden) > 0 and scene.info["occluded_fraction"][hidden].max() > 0.2
    mesh = texture(loaded, depth_tolerance=depth_tolerance, outlier_rejection=False)
    # Judge the facade alone: the model and the truth rendered without the pillar in the way
    # (the textured mesh keeps the input face order).
    keep = np.setdiff1d(np.arange(len(scene.faces)), scene.groups["occluder"])
    no_pillar = type(scene)(scene.name, scene.vertices, scene.faces[keep],
                            lambda f, p: scene.texture(keep[f], p), scene.views)
    view = _eval_view([0.0, -9.0, 3.0], [0.0, 0.0, 3.0])
    ours, m1 = render_textured(mesh.vertices, mesh.faces[keep], mesh.uvs[mesh.faces[keep]],
                               mesh.face_page[keep], mesh.pages, view)
    truth, _ = render_truth(no_pillar, view, supersample=2)
    hits = cast_pixels(no_pillar.caster, view)
    face, points = hits.face[:, :, 0], hits.points[:, :, 0]
    # The facade's pixels whose surface point the pillar hides in the best photo (view 0).
    best = scene.views[scene.info["best_view"]]
    d = points.reshape(-1, 3) - best.center
    dist = np.linalg.norm(d, axis=1)
    from_best = scene.caster.cast(best.center, d / dist[:, None])
    shadow = (from_best.distance < dist - 1e-3).reshape(face.shape)
    on_facade = (face >= 0) & np.isin(keep[np.maximum(face, 0)], scene.groups["facade"])
    m = m1 & on_facade & shadow
    value = psnr(ours, truth, m)
    rest = psnr(ours, truth, m1 & on_facade & ~shadow)
    print(f"facade behind the pillar, depth_tolerance={depth_tolerance}: PSNR {value:.2f} dB over {int(m.sum())} px "
          f"(rest of the facade {rest:.2f} dB)")
    assert m.sum() > 0.02 * W * H
    # Painted from the other photos, the hidden part is nearly as good as the rest of the facade.
    assert (value > rest - 4.0) == must_pass


def test_distorted_photos_score_like_pinhole_photos(tmp_path):
    """The same scene photographed through OPENCV cameras with real distortion (photos rendered
    distorted, textured through pycolmap's camera model) scores within 0.5 dB of pinhole photos."""
    results = {}
    for model in ("PINHOLE", "OPENCV"):
        scene = building_scene(seed=2, n_views=8, width=W, height=H, camera_model=model)
        if model == "OPENCV":
            k1 = [v.camera.params[4] for v in scene.views]
            assert min(abs(np.asarray(k1))) > 0.05
        loaded, mesh = _texture_workspace(scene, tmp_path / model)
        seen = np.flatnonzero(np.asarray(mesh.report["view_per_face"]) >= 0)
        values = []
        for center in ([-15.0, -18.0, 8.0], [16.0, 14.0, 6.0], [18.0, -10.0, 4.0]):
            view = _eval_view(center, [0.0, -1.0, 3.5])
            truth, _ = render_truth(scene, view, supersample=2)
            ours, m1 = _render_result(mesh, view)
            values.append(psnr(ours, truth, m1 & _face_mask(scene, view, seen)))
        results[model] = float(np.mean(values))
    print(f"PSNR pinhole {results['PINHOLE']:.2f} dB, OPENCV {results['OPENCV']:.2f} dB")
    assert results["PINHOLE"] > 22.0
    assert abs(results["OPENCV"] - results["PINHOLE"]) < 0.5


def test_distortion_ignored_is_caught(tmp_path):
    """Texturing distorted photos as if they were pinhole (what a texturer without the camera
    model does) loses clearly more than the 0.5 dB the previous test allows."""
    scene = building_scene(seed=2, n_views=8, width=W, height=H, camera_model="OPENCV")
    write_colmap_workspace(scene, tmp_path, supersample=2)
    loaded = load_scene(mesh=tmp_path / "meshed-poisson.ply", colmap=tmp_path / "sparse" / "0", images=tmp_path / "images")
    for v in loaded.views:
        fx, fy, cx, cy = v.camera.params[:4]
        pin = make_view(v.name, "PINHOLE", v.width, v.height, [fx, fy, cx, cy], v.R, v.t, v.image_path)
        v.camera = pin.camera
    good = {}
    _, mesh_good = _texture_workspace(building_scene(seed=2, n_views=8, width=W, height=H, camera_model="OPENCV"),
                                      tmp_path / "good")
    mesh_bad = texture(loaded)
    view = _eval_view([16.0, 14.0, 6.0], [0.0, -1.0, 3.5])
    truth, _ = render_truth(scene, view, supersample=2)
    for name, mesh in (("model", mesh_good), ("ignored", mesh_bad)):
        img, m = _render_result(mesh, view)
        good[name] = psnr(img, truth, m & _face_mask(scene, view, np.arange(len(scene.faces))))
    print(f"distortion modelled {good['model']:.2f} dB, ignored {good['ignored']:.2f} dB")
    assert good["model"] - good["ignored"] > 1.0


@pytest.mark.parametrize("strategy", ["xatlas", "front_planes"])
def test_dense_curved_object(tmp_path_factory, strategy):
    """A curved object of tens of thousands of faces, with both chart strategies."""
    key = "curved"
    root = tmp_path_factory.getbasetemp() / key
    scene = curved_scene(seed=0, n_faces=20000, n_views=8, width=W, height=H)
    if not (root / "images").is_dir():
        write_colmap_workspace(scene, root, supersample=2)
    loaded = load_scene(mesh=root / "meshed-poisson.ply", colmap=root / "sparse" / "0", images=root / "images")
    assert len(loaded.faces) >= 20000
    mesh = texture(loaded, chart_strategy=strategy)
    assert mesh.report["chart_strategy"] == strategy
    seen = np.flatnonzero(np.asarray(mesh.report["view_per_face"]) >= 0)
    assert len(seen) > 0.8 * len(scene.faces)
    # Geometry kept: every exported vertex is an input vertex.
    np.testing.assert_array_equal(mesh.vertices, loaded.vertices[mesh.source_vertex])
    centre = scene.vertices.mean(axis=0)
    values = []
    for k, az in enumerate((0.3, 2.4)):
        c = centre + 1.6 * np.ptp(scene.vertices, axis=0).max() * np.array([np.cos(az), np.sin(az), 0.35])
        view = _eval_view(c, centre)
        truth, _ = render_truth(scene, view, supersample=2)
        ours, m1 = _render_result(mesh, view)
        m = m1 & _face_mask(scene, view, seen)
        values.append((psnr(ours, truth, m), ssim(ours, truth, m)))
    print(f"curved object, {strategy}: {mesh.report['charts']} charts, PSNR/SSIM {values}")
    assert min(v[0] for v in values) > 36.0
    assert min(v[1] for v in values) > 0.97


def test_several_pages_and_exports_of_a_real_run(oblique_building, tmp_path):
    """A small page size forces several pages; the model still renders right, every format
    reloads with the input geometry, and the GLB passes the Khronos glTF-Validator."""
    import os

    import gltf_validator
    import trimesh

    from frontex_sfm.mesh.wrl import read_wrl

    scene, loaded, _, _ = oblique_building
    mesh = texture(loaded, max_page_size=512, texel_size=0.04)
    assert mesh.num_pages >= 2
    assert all(p.shape[0] <= 512 and p.shape[1] <= 512 for p in mesh.pages)
    view = _eval_view([16.0, 14.0, 6.0], [0.0, -1.0, 3.5])
    truth, _ = render_truth(scene, view, supersample=2)
    ours, m = _render_result(mesh, view)
    seen = np.flatnonzero(np.asarray(mesh.report["view_per_face"]) >= 0)
    assert psnr(ours, truth, m & _face_mask(scene, view, seen)) > 20.0
    files = {fmt: mesh.save(tmp_path / f"model.{fmt}")[0] for fmt in ("glb", "obj", "wrl")}
    glb = trimesh.load(files["glb"], force="mesh", process=False)
    def rows(v):
        return np.unique(np.round(np.asarray(v, dtype=np.float64), 4), axis=0)

    # the scene is Z-up, so the GLB stands upright by its node rotation: (x, y, z) -> (x, z, -y)
    x, y, z = mesh.vertices.T
    np.testing.assert_array_equal(rows(glb.vertices), rows(np.column_stack([x, z, -y])))
    assert len(glb.faces) == len(mesh.faces)
    obj = trimesh.load(files["obj"], force="mesh", process=False)
    assert len(obj.faces) == len(mesh.faces)
    wrl = read_wrl(files["wrl"])
    np.testing.assert_array_equal(rows(wrl.vertices), rows(mesh.vertices))
    assert len(wrl.faces) == len(mesh.faces)
    missing = gltf_validator.validator_missing()
    if missing:
        if os.environ.get("CI"):
            pytest.fail(f"CI must run the Khronos glTF-Validator: {missing}")
        pytest.skip(missing)
    report = gltf_validator.validate(files["glb"])
    assert report["issues"]["numErrors"] == 0, gltf_validator.error_messages(report)


def test_faces_no_photo_sees_are_flat_and_small(oblique_building):
    """The building's footprint (never photographed) gets few texels and one flat colour per
    chart, not streaks continued from a photographed neighbour."""
    scene, _, mesh, _ = oblique_building
    view_per_face = np.asarray(mesh.report["view_per_face"])
    unseen = np.flatnonzero(view_per_face < 0)
    assert set(scene.groups["bottom"]) <= set(unseen)
    bary = np.array([[1 / 3, 1 / 3, 1 / 3], [0.6, 0.2, 0.2], [0.2, 0.6, 0.2], [0.2, 0.2, 0.6]])
    page_area = {}
    for f in scene.groups["bottom"]:
        page = mesh.pages[mesh.face_page[f]]
        h, w = page.shape[:2]
        uv = bary @ mesh.uvs[mesh.faces[f]]
        px = page[(uv[:, 1] * h).astype(int), (uv[:, 0] * w).astype(int)].astype(float)
        assert np.ptp(px, axis=0).max() <= 2.0
        corners = mesh.uvs[mesh.faces[f]] * [w, h]
        e1, e2 = corners[1] - corners[0], corners[2] - corners[0]
        page_area[f] = 0.5 * abs(e1[0] * e2[1] - e1[1] * e2[0])
    seen = np.flatnonzero(view_per_face >= 0)
    areas = 0.5 * np.linalg.norm(np.cross(*(scene.vertices[scene.faces[:, k]] - scene.vertices[scene.faces[:, 0]]
                                              for k in (1, 2))), axis=1)
    texels_per_m2 = {f: page_area[f] / areas[f] for f in page_area}
    density_seen = (mesh.report["texel_size"]) ** -2
    assert max(texels_per_m2.values()) < 0.05 * density_seen
    assert len(seen) > 0
