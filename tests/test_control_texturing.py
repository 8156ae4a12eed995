"""A mesh in the CAD / survey frame, textured from a COLMAP model in another (arbitrary
similarity) frame through control points: check + alignment + texturing, end to end."""

from __future__ import annotations

import numpy as np
import pycolmap
import pytest
import yaml

from frontex_sfm.cameras.view import make_view, project_points
from frontex_sfm.config.options import CheckOptions
from frontex_sfm.errors import FrontexError
from frontex_sfm.pipeline import load_scene, texture
from frontex_sfm.synthetic import building_scene, cast_pixels, look_at, psnr, render_textured, render_truth, write_colmap_workspace

W, H = 640, 480


@pytest.fixture(scope="module")
def cad_and_sfm(tmp_path_factory):
    rng = np.random.default_rng(7)
    scene = building_scene(seed=3, n_views=8, width=W, height=H)
    root = tmp_path_factory.mktemp("cad")
    write_colmap_workspace(scene, root, supersample=2)
    # The SfM model lives in an arbitrary frame: X_sfm = s R X_cad + t.
    rec = pycolmap.Reconstruction(str(root / "sparse" / "0"))
    q = rng.normal(size=4)
    sfm_from_cad = pycolmap.Sim3d(0.37, pycolmap.Rotation3d(q / np.linalg.norm(q)), np.array([120.0, -45.0, 300.0]))
    rec.transform(sfm_from_cad)
    (root / "sfm").mkdir()
    rec.write(str(root / "sfm"))
    # Control points: surveyed points on the facades and roof (CAD frame), clicked with 0.5 px noise.
    tri = scene.vertices[scene.faces]
    faces = rng.choice(np.concatenate([scene.groups["facades"], scene.groups["roof"]]), 40)
    bary = rng.dirichlet([2, 2, 2], 40)
    points = np.einsum("nk,nkd->nd", bary, tri[faces])
    marks = []
    for view in scene.views:
        d = points - view.center
        dist = np.linalg.norm(d, axis=1)
        hit = scene.caster.cast(view.center, d / dist[:, None])
        uv, front = project_points(view, points)
        seen = front & (hit.distance > dist - 1e-3) & (uv[:, 0] > 5) & (uv[:, 0] < W - 5) & (uv[:, 1] > 5) & (uv[:, 1] < H - 5)
        uv = uv + rng.normal(scale=0.5, size=uv.shape)
        marks.append({"image": view.name, "width": W, "height": H,
                      "points": {f"P{i:02d}": [float(uv[i, 0]), float(uv[i, 1])] for i in np.flatnonzero(seen)}})
    control = {"points": {f"P{i:02d}": [float(x) for x in p] for i, p in enumerate(points)}, "photos": marks}
    (root / "control.yaml").write_text(yaml.safe_dump(control, sort_keys=False))
    return scene, root


def test_cad_mesh_textured_through_control_points(cad_and_sfm):
    scene, root = cad_and_sfm
    loaded = load_scene(mesh=root / "meshed-poisson.ply", colmap=root / "sfm", images=root / "images",
                        control=root / "control.yaml", check_options=CheckOptions(align_to_control=True))
    result = loaded.notes["check"]
    assert result.failed == []
    assert abs(float(result.sim3.scale) - 1 / 0.37) < 0.01 / 0.37
    # The aligned cameras are the true ones (in the CAD frame) to within the click noise.
    for v in loaded.views:
        true = next(t for t in scene.views if t.name == v.name)
        assert np.linalg.norm(v.center - true.center) < 0.05
    mesh = texture(loaded)
    R, t = look_at(np.array([-15.0, -18.0, 8.0]), np.array([0.0, -1.0, 3.5]))
    view = make_view("eval", "PINHOLE", W, H, [0.9 * W, 0.9 * W, W / 2, H / 2], R, t)
    truth, _ = render_truth(scene, view, supersample=2)
    ours, m = render_textured(mesh.vertices, mesh.faces, mesh.uvs[mesh.faces], mesh.face_page, mesh.pages, view)
    seen = np.flatnonzero(np.asarray(mesh.report["view_per_face"]) >= 0)
    m &= np.isin(cast_pixels(scene.caster, view).face[:, :, 0], seen)
    value = psnr(ours, truth, m)
    print(f"CAD mesh from SfM photos through control points: PSNR {value:.2f} dB")
    assert value > 23.0
    assert mesh.report["check"]["failed"] == []


def test_without_alignment_the_frames_do_not_meet(cad_and_sfm):
    scene, root = cad_and_sfm
    loaded = load_scene(mesh=root / "meshed-poisson.ply", colmap=root / "sfm", images=root / "images")
    with pytest.raises(FrontexError, match="different frames"):
        texture(loaded)


def test_cli_texture_with_control_points(cad_and_sfm, tmp_path):
    from frontex_sfm.cli import main

    scene, root = cad_and_sfm
    out = tmp_path / "out"
    code = main(["texture", "--colmap", str(root / "sfm"), "--images", str(root / "images"),
                 "--mesh", str(root / "meshed-poisson.ply"), "--control", str(root / "control.yaml"),
                 "--align-to-control", "-o", str(out), "--formats", "glb", "-q"])
    assert code == 0
    assert (out / "model.glb").is_file() and (out / "check" / "check.json").is_file()
