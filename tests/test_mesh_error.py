"""Robust to mesh error (issue 13, point 5): the photos are rendered from the true surface, the
product is given a mesh displaced along its normals by a smooth error of a few photo pixels
and cameras with a fraction of a pixel of pose noise, as a Poisson mesh and SfM poses are.

What a user sees is the textured model they were given (the displaced mesh). It is judged two
ways, from viewpoints no photo used:

* against the truth rendered on the true mesh (the real object seen from there), and against
  the truth carried onto the given mesh (each point of a face shows the truth at the same
  barycentric coordinates of the true face: the right texture for the wrong geometry). The
  first mixes in the given mesh's own error, which no texture can undo: the carried truth
  itself scores only ~19.6 dB against the real object here, about what every texturing does.
* by the ground truth of seams: how far apart the two photos of a seam put the same point
  (a texture edge that crosses the seam is broken or doubled by that much), from the true
  surface and cameras. This is what shows as cut window frames and doubled lines.

Measured (subdivided building, 6656 faces, 10 photos of 800 x 600; displacement median 1.4 px,
90 % under 3.1 px; pose noise 0.07-0.31 px per photo): unperturbed defaults 26.43 dB / SSIM
0.930; perturbed, the defaults before this test (outlier_min_fraction 0.1) 19.69 dB / 0.711
(carried truth 20.93 dB / 0.753), 46.0 m of seam inside surfaces broken by more than 2 px out of
83.3 m; ``--view-selection best`` 19.70 / 0.712 (21.03 / 0.756), 26.2 of 109.7 m; defaults now
(outlier_min_fraction 0.3) 19.67 / 0.710 (21.03 / 0.755), 19.0 of 59.0 m. The photometric
outlier step took the few-pixel disagreement of misregistered photos at window frames for a
transient and switched those faces to other photos, cutting the windows.
"""

from __future__ import annotations

import numpy as np
import pytest

from frontex_sfm.cameras.view import make_view
from frontex_sfm.pipeline import load_scene, texture
from frontex_sfm.synthetic import (
    building_scene,
    carried_truth,
    cast_pixels,
    displace_along_normals,
    look_at,
    perturb_views,
    pixel_footprint,
    psnr,
    render_photo,
    render_textured,
    render_truth,
    reprojection_shift,
    seam_misregistration,
    ssim,
    subdivide_scene,
    write_colmap_workspace,
)

PHOTO_W, PHOTO_H = 800, 600
EVAL_W, EVAL_H = 800, 600
MESH_ERROR_PX = 2.0  # RMS displacement along the normals, photo pixels
WAVELENGTH = 6.0  # metres: low frequency against the 12.5 x 6 m facades
POSE_NOISE_PX = (0.1, 0.3)
BROKEN_PX = 2.0  # a seam is broken where its photos put a point this far apart


def _eval_views():
    """Six viewpoints between the ring's photos (azimuth, radius, height about (0, -2))."""
    out = []
    for az, r, h in ((-5.0, 22.0, 3.0), (49.0, 21.0, 5.0), (130.0, 22.0, 3.5), (-95.0, 21.5, 4.0),
                     (-60.0, 23.0, 6.0), (200.0, 22.0, 4.0)):
        a = np.radians(az)
        R, t = look_at(np.array([r * np.cos(a), -2.0 + r * np.sin(a), h]), np.array([0.0, -2.0, 3.5]))
        out.append(make_view("eval", "PINHOLE", EVAL_W, EVAL_H, [EVAL_W, EVAL_W, EVAL_W / 2, EVAL_H / 2], R, t))
    return out


def _load(root):
    return load_scene(mesh=root / "meshed-poisson.ply", colmap=root / "sparse" / "0", images=root / "images")


@pytest.fixture(scope="module")
def mesh_error(tmp_path_factory):
    scene = subdivide_scene(building_scene(seed=3, n_views=10, width=PHOTO_W, height=PHOTO_H), 4)
    photos = [render_photo(scene, v, 2)[0] for v in scene.views]
    foot = pixel_footprint(scene.views, scene.vertices[scene.faces].mean(axis=1))
    given_v, disp = displace_along_normals(scene.vertices, scene.faces, MESH_ERROR_PX * foot, WAVELENGTH, seed=1)
    given_views = perturb_views(scene.views, scene.vertices.mean(axis=0), POSE_NOISE_PX, seed=1)
    given = type(scene)(scene.name, given_v, scene.faces, scene.texture, given_views)
    root = tmp_path_factory.mktemp("mesh_error")
    write_colmap_workspace(scene, root / "true", photos=photos)
    write_colmap_workspace(given, root / "given", photos=photos)
    return dict(scene=scene, given=given, carried=carried_truth(scene, given_v), foot=foot, disp=disp,
                true_ws=_load(root / "true"), given_ws=_load(root / "given"), views=_eval_views(), renders={})


def _scores(case, mesh, reference):
    """Mean PSNR / SSIM over the eval views of the result (on the mesh it was given) against the
    reference scene's render, inside both masks, on faces a photo painted."""
    painted = np.flatnonzero(np.asarray(mesh.report["view_per_face"]) >= 0)
    values = []
    for k, view in enumerate(case["views"]):
        key = (reference.name, k)
        if key not in case["renders"]:
            case["renders"][key] = (*render_truth(reference, view, supersample=2),
                                    cast_pixels(reference.caster, view).face[:, :, 0])
        ref, ref_mask, ref_face = case["renders"][key]
        ours, mask = render_textured(mesh.vertices, mesh.faces, mesh.uvs[mesh.faces], mesh.face_page, mesh.pages,
                                     view, supersample=2)
        on = np.isin(ref_face, painted)
        m = mask & ref_mask & on
        values.append((psnr(ours, ref, m), ssim(ours, ref, m)))
    return np.mean(values, axis=0)


def _broken_seams(case, mesh, given):
    """Metres of seam inside surfaces whose two photos put a point more than BROKEN_PX apart,
    and all such seam metres."""
    label = np.asarray(mesh.report["view_per_face"])
    dist, length = seam_misregistration(case["scene"], given.vertices, given.views, label)
    ok = np.isfinite(dist)
    return float(length[ok & (dist > BROKEN_PX)].sum()), float(length[ok].sum())


def test_the_perturbation_is_a_few_pixels(mesh_error):
    """The given mesh is 1-3 photo pixels off (smoothly), the cameras 0.1-0.3 px."""
    case = mesh_error
    px = np.abs(case["disp"]) / case["foot"]
    shift = np.nanmedian(reprojection_shift(case["scene"].views, case["given_ws"].views, case["scene"].vertices), axis=1)
    print(f"displacement: median {np.median(px):.2f} px, 90 % {np.quantile(px, 0.9):.2f} px; "
          f"pose noise per photo {np.round(shift, 2).tolist()} px")
    assert 1.0 <= np.median(px) <= 2.0 and np.quantile(px, 0.9) <= 3.5
    assert 0.1 <= np.median(shift) <= 0.3 and shift.max() <= 0.35


def test_defaults_are_robust_to_mesh_error(mesh_error):
    """With the mesh and pose error, the defaults break less seam length than painting every face
    from its best-scoring photo (no seam term, no outlier step: a fixed reference; before this
    test the defaults broke 46 m against its 26 m), and score as well as ``--view-selection
    best`` against the truth, on the real object and carried onto the given mesh."""
    case = mesh_error
    clean = texture(case["true_ws"])
    ours = texture(case["given_ws"])
    best = texture(case["given_ws"], view_selection="best")
    plain = texture(case["given_ws"], view_selection="best", outlier_rejection=False)
    broken_plain, total_plain = _broken_seams(case, plain, case["given_ws"])
    print(f"each face from its best-scoring photo: seams broken by > {BROKEN_PX:g} px {broken_plain:.1f} of "
          f"{total_plain:.1f} m")
    results = {}
    for name, mesh in (("unperturbed, defaults", clean), ("perturbed, defaults", ours),
                       ("perturbed, --view-selection best", best)):
        real = _scores(case, mesh, case["scene"])
        carried = _scores(case, mesh, case["carried"]) if mesh is not clean else real
        broken, total = _broken_seams(case, mesh, case["given_ws"] if mesh is not clean else case["true_ws"])
        results[name] = (real, carried, broken, total)
        print(f"{name}: PSNR {real[0]:.2f} dB SSIM {real[1]:.4f} against the object; carried truth PSNR "
              f"{carried[0]:.2f} dB SSIM {carried[1]:.4f}; seams broken by > {BROKEN_PX:g} px {broken:.1f} of "
              f"{total:.1f} m")
    (real, carried, broken, _), (real_b, carried_b, _, _) = \
        results["perturbed, defaults"], results["perturbed, --view-selection best"]
    rep = ours.report["seams"]
    print(f"outliers: {rep['faces_outlier']} faces changed photo, {rep['outlier_candidates_rejected']} candidates")
    assert results["unperturbed, defaults"][2] == 0.0  # exact cameras and mesh: no seam is broken
    assert broken <= 0.9 * broken_plain
    assert real[0] >= real_b[0] - 0.1 and real[1] >= real_b[1] - 0.005
    assert carried[0] >= carried_b[0] - 0.1 and carried[1] >= carried_b[1] - 0.005
