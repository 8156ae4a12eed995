"""Robust to mesh error (issue 13, point 5): the photos are rendered from the true surface, the
product is given a mesh displaced along its normals by a smooth error of a few photo pixels
and cameras with a fraction of a pixel of pose noise, as a Poisson mesh and SfM poses are.

What a user sees is the textured model they were given (the displaced mesh). It is judged two
ways:

* from viewpoints no photo used, PSNR / SSIM against the truth rendered on the true mesh (the
  real object seen from there) and against the truth carried onto the given mesh (each point of
  a face shows the truth at the same barycentric coordinates of the true face: the right texture
  for the wrong geometry). The given mesh's own error dominates both and no choice of photos
  undoes it: every selection scores within a few hundredths of a dB of every other, so these
  figures guard against a loss, they do not rank the methods.
* by the ground truth of seams: how far apart the two photos of a seam put the same point
  (a texture edge that crosses the seam is broken or doubled by that much), from the true
  surface and cameras. This is what shows as cut window frames and doubled lines, and what
  the choice of photos changes.

No photo holds a transient here, so every face the photometric outlier step switches to
another photo is a false alarm: photos that disagree by the few pixels of misregistration at
window frames and edges. With the earlier default ``outlier_min_fraction`` 0.1 the step
switched 4-15 faces per case, each cut out of its neighbours' photo by a ring of broken seams.
Measured here (subdivided building, 1664 faces, 10 photos of 640 x 480; displacement median
1.4-1.5 px, 90 % under 3.3 px; pose noise 0.04-0.39 px per photo), seam metres broken by > 2 px
(of all seam metres inside surfaces) and faces the outlier step switched:

==============================================  ===============  ===============  ===============
case (seed of displacement and pose noise)      1                2                3
==============================================  ===============  ===============  ===============
each face its best photo, no outlier step       28.0 of 105.5    44.0 of 92.7     16.7 of 115.8
defaults before (0.1, seam_colour_scale 10)     18.0 of 57.7, 4  36.9 of 67.8, 15 16.0 of 55.9, 10
outlier_min_fraction 0.3, seam_colour_scale 10  10.6 of 49.2, 0  21.6 of 49.5, 1  11.2 of 44.8, 0
defaults (0.3, seam_colour_scale 5)             9.5 of 46.0, 0   18.9 of 46.8, 1  8.1 of 41.6, 0
==============================================  ===============  ===============  ===============

(``seam_colour_scale`` 5: a seam between photos whose colours differ there costs more sooner, so
seams go where the photos agree; seam_cost 4 or 8 instead did not help: 43.1 and 46.3 m in all.)

PSNR / SSIM, seed 1, four new viewpoints: unperturbed defaults 25.42 dB / 0.890 (25.43 / 0.890
with the earlier defaults); perturbed, defaults 21.10 / 0.759 against the object (carried truth
21.11 / 0.746), ``--view-selection best`` 21.07 / 0.758 (21.16 / 0.747); the earlier defaults
21.03 / 0.758 (21.08 / 0.745).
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

PHOTO_W, PHOTO_H = 640, 480
EVAL_W, EVAL_H = 400, 300
SUBDIVISIONS = 3  # 4^3 faces per face of the building: a displacement field can bend the facades
EVAL_SUPERSAMPLE = 2
MESH_ERROR_PX = 2.0  # RMS displacement along the normals, photo pixels
WAVELENGTH = 6.0  # metres: low frequency against the 12.5 x 6 m facades
POSE_NOISE_PX = (0.1, 0.3)
BROKEN_PX = 2.0  # a seam is broken where its photos put a point this far apart


def _eval_views():
    """Four viewpoints between the ring's photos, one on each side (azimuth, radius, height about
    (0, -2))."""
    out = []
    for az, r, h in ((-5.0, 22.0, 3.0), (130.0, 22.0, 3.5), (-95.0, 21.5, 4.0), (200.0, 22.0, 4.0)):
        a = np.radians(az)
        R, t = look_at(np.array([r * np.cos(a), -2.0 + r * np.sin(a), h]), np.array([0.0, -2.0, 3.5]))
        out.append(make_view("eval", "PINHOLE", EVAL_W, EVAL_H, [EVAL_W, EVAL_W, EVAL_W / 2, EVAL_H / 2], R, t))
    return out


def _load(root):
    return load_scene(mesh=root / "meshed-poisson.ply", colmap=root / "sparse" / "0", images=root / "images")


SEEDS = (1, 2, 3)  # displacement and pose-noise draws: the seam figures vary between them


@pytest.fixture(scope="module")
def mesh_error(tmp_path_factory):
    """The true scene and its photos; per seed the given (displaced) mesh and noisy cameras as
    a workspace; the unperturbed workspace."""
    scene = subdivide_scene(building_scene(seed=3, n_views=10, width=PHOTO_W, height=PHOTO_H), SUBDIVISIONS)
    photos = [render_photo(scene, v, 1)[0] for v in scene.views]
    foot = pixel_footprint(scene.views, scene.vertices[scene.faces].mean(axis=1))
    root = tmp_path_factory.mktemp("mesh_error")
    write_colmap_workspace(scene, root / "true", photos=photos)
    cases = {}
    for seed in SEEDS:
        given_v, disp = displace_along_normals(scene.vertices, scene.faces, MESH_ERROR_PX * foot, WAVELENGTH,
                                               seed=seed)
        given_views = perturb_views(scene.views, scene.vertices.mean(axis=0), POSE_NOISE_PX, seed=seed)
        given = type(scene)(scene.name, given_v, scene.faces, scene.texture, given_views)
        write_colmap_workspace(given, root / f"given_{seed}", photos=photos)
        cases[seed] = dict(disp=disp, given_v=given_v, ws=_load(root / f"given_{seed}"))
    return dict(scene=scene, foot=foot, true_ws=_load(root / "true"), cases=cases, views=_eval_views(),
                renders={})


def _scores(case, mesh, reference):
    """Mean PSNR / SSIM over the eval views of the result (on the mesh it was given) against the
    reference scene's render, inside both masks, on faces a photo painted."""
    painted = np.flatnonzero(np.asarray(mesh.report["view_per_face"]) >= 0)
    values = []
    for k, view in enumerate(case["views"]):
        key = (reference.name, k)
        if key not in case["renders"]:
            case["renders"][key] = (*render_truth(reference, view, supersample=EVAL_SUPERSAMPLE),
                                    cast_pixels(reference.caster, view).face[:, :, 0])
        ref, ref_mask, ref_face = case["renders"][key]
        ours, mask = render_textured(mesh.vertices, mesh.faces, mesh.uvs[mesh.faces], mesh.face_page, mesh.pages,
                                     view, supersample=EVAL_SUPERSAMPLE)
        on = np.isin(ref_face, painted)
        m = mask & ref_mask & on
        values.append((psnr(ours, ref, m), ssim(ours, ref, m)))
    return np.mean(values, axis=0)


def _broken_seams(scene, mesh, given):
    """Metres of seam inside surfaces whose two photos put a point more than BROKEN_PX apart,
    and all such seam metres."""
    label = np.asarray(mesh.report["view_per_face"])
    dist, length = seam_misregistration(scene, given.vertices, given.views, label)
    ok = np.isfinite(dist)
    return float(length[ok & (dist > BROKEN_PX)].sum()), float(length[ok].sum())


def test_the_perturbation_is_a_few_pixels(mesh_error):
    """The given mesh is 1-3 photo pixels off (smoothly), the cameras about 0.1-0.3 px."""
    case = mesh_error
    for seed, given in case["cases"].items():
        px = np.abs(given["disp"]) / case["foot"]
        shift = np.nanmedian(reprojection_shift(case["scene"].views, given["ws"].views, case["scene"].vertices),
                             axis=1)
        print(f"seed {seed}: displacement median {np.median(px):.2f} px, 90 % {np.quantile(px, 0.9):.2f} px; "
              f"pose noise per photo {np.round(shift, 2).tolist()} px")
        assert 1.0 <= np.median(px) <= 2.0 and np.quantile(px, 0.9) <= 3.5
        # perturb_views sets 0.1-0.3 px at the scene's centre; over the vertices it varies a little.
        assert 0.1 <= np.median(shift) <= 0.3 and shift.max() <= 0.45


def test_seams_stay_where_photos_agree(mesh_error):
    """Over the three cases, the defaults break at most 60 % of the seam length that painting
    every face from its best-scoring photo breaks (no seam term, no outlier step: a fixed
    reference; the earlier defaults broke 80 % of it, the defaults now 41 %), and the outlier
    step, with no transient in any photo, switches at most one face in a thousand (earlier:
    29 of 4992, now 1)."""
    case = mesh_error
    sums = np.zeros(2)
    switched = 0
    for seed, given in case["cases"].items():
        ours = texture(given["ws"])
        plain = texture(given["ws"], view_selection="best", outlier_rejection=False)
        b_ours, t_ours = _broken_seams(case["scene"], ours, given["ws"])
        b_plain, t_plain = _broken_seams(case["scene"], plain, given["ws"])
        n_out = ours.report["seams"]["faces_outlier"]
        print(f"seed {seed}: seams broken by > {BROKEN_PX:g} px: defaults {b_ours:.1f} of {t_ours:.1f} m, each face "
              f"its best photo {b_plain:.1f} of {t_plain:.1f} m; outlier step switched {n_out} face(s)")
        sums += (b_ours, b_plain)
        switched += n_out
    assert sums[0] <= 0.6 * sums[1]
    assert switched <= 0.001 * len(case["scene"].faces) * len(SEEDS)


def test_fidelity_under_mesh_error(mesh_error):
    """Against the truth, on the real object and carried onto the given mesh, the defaults score
    as well as ``--view-selection best`` (PSNR within 0.1 dB, SSIM within 0.005), and with exact
    mesh and cameras no seam is broken and the figures are far higher (the test sees the error)."""
    case = mesh_error
    given = case["cases"][SEEDS[0]]
    carried = carried_truth(case["scene"], given["given_v"])
    clean = texture(case["true_ws"])
    results = {}
    for name, mesh, ws in (("unperturbed, defaults", clean, case["true_ws"]),
                           ("perturbed, defaults", texture(given["ws"]), given["ws"]),
                           ("perturbed, --view-selection best", texture(given["ws"], view_selection="best"),
                            given["ws"])):
        real = _scores(case, mesh, case["scene"])
        on_given = _scores(case, mesh, carried) if mesh is not clean else real
        broken, total = _broken_seams(case["scene"], mesh, ws)
        results[name] = (real, on_given, broken)
        print(f"{name}: PSNR {real[0]:.2f} dB SSIM {real[1]:.4f} against the object; carried truth PSNR "
              f"{on_given[0]:.2f} dB SSIM {on_given[1]:.4f}; seams broken by > {BROKEN_PX:g} px {broken:.1f} of "
              f"{total:.1f} m")
    (clean_real, _, clean_broken) = results["unperturbed, defaults"]
    (real, on_given, _), (real_b, on_given_b, _) = \
        results["perturbed, defaults"], results["perturbed, --view-selection best"]
    assert clean_broken == 0.0
    assert clean_real[0] >= real[0] + 3.0 and clean_real[1] >= real[1] + 0.1
    assert real[0] >= real_b[0] - 0.1 and real[1] >= real_b[1] - 0.005
    assert on_given[0] >= on_given_b[0] - 0.1 and on_given[1] >= on_given_b[1] - 0.005
