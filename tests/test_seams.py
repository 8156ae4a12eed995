"""Seams with ground truth: photos of a known building, each with its own gain, offset and
gamma (as real photos have), textured with and without the seam steps (graph-cut labelling,
colour levelling, seam blending, photometric outliers), compared with the true texture.

The truth of a photometric test is the scene's true texture. Levelling can only recover the
photos' colours up to one common tone curve (its anchor: the mean of the photos' curves is the
identity), so the photometric changes here are drawn symmetric about the identity (gains
1 +- d, offsets +-o, gammas 1 +- g in mirrored pairs); PSNR is reported raw and after one
global per-channel gain and offset fitted to the truth (which removes that common curve and
nothing of the patchwork); the assertions use the fitted one.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
import trimesh

from frontex_sfm.cameras.view import make_view
from frontex_sfm.texturing.labelling import _Energy, _expand, graphcut_labels, put_first, shared_edges
from frontex_sfm.texturing.levelling import ColourCorrection, estimate_levelling
from frontex_sfm.texturing.face_colours import FaceColours
from frontex_sfm.pipeline import load_scene, texture
from frontex_sfm.synthetic import (
    Photometric,
    building_scene,
    cast_pixels,
    look_at,
    psnr,
    render_photo,
    render_textured,
    render_truth,
    sharpness,
    write_colmap_workspace,
)
from frontex_sfm.texturing.view_selection import ViewCandidates

W, H = 480, 360
PHOTO_W, PHOTO_H = 800, 600
OFF = dict(view_selection="best", levelling="off", seam_blending=False, outlier_rejection=False)


def _subdivided_building(levels: int = 3, n_views: int = 10):
    """The building with every triangle split 4^levels times (seams can then run inside a
    facade); the true texture follows each face's parent."""
    scene = building_scene(seed=3, n_views=n_views, width=PHOTO_W, height=PHOTO_H)
    v, f = scene.vertices, scene.faces
    parent = np.arange(len(f))
    for _ in range(levels):
        v, f, index = trimesh.remesh.subdivide(v, f, return_index=True)
        new_parent = np.empty(len(f), dtype=np.int64)
        for old, new in index.items():
            new_parent[new] = parent[old]
        parent = new_parent
    texture_field = scene.texture
    sub = type(scene)(scene.name, v, f, lambda face, p: texture_field(parent[face], p), scene.views)
    sub.groups = {k: np.flatnonzero(np.isin(parent, g)) for k, g in scene.groups.items()}
    sub.info = dict(scene.info)
    return sub


def _photometric(n: int, seed: int = 5) -> list[Photometric]:
    """Per-photo gain/offset/gamma in mirrored pairs about the identity."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(0, n, 2):
        d = rng.uniform(0.12, 0.25, 3) * rng.choice([-1, 1], 3)
        o = rng.uniform(0.0, 0.04, 3) * rng.choice([-1, 1], 3)
        g = rng.uniform(0.05, 0.15) * rng.choice([-1, 1])
        out.append(Photometric(gain=tuple(1 + d), offset=tuple(o), gamma=1 + g))
        out.append(Photometric(gain=tuple(1 - d), offset=tuple(-o), gamma=1 - g))
    return out[:n]


def _eval_view(center, target):
    R, t = look_at(np.asarray(center, float), np.asarray(target, float))
    f = 0.9 * W
    return make_view("eval", "PINHOLE", W, H, [f, f, W / 2, H / 2], R, t)


EVAL_CENTRES = ([-15.0, -18.0, 8.0], [16.0, 14.0, 6.0], [18.0, -10.0, 4.0], [-17.0, 12.0, 5.0])


def _affine_fit(img, truth, mask):
    """img with one per-channel gain and offset fitted (least squares) to the truth in mask."""
    out = img.astype(np.float64).copy()
    for c in range(3):
        x, y = out[..., c][mask], truth[..., c][mask].astype(np.float64)
        A = np.stack([x, np.ones_like(x)], axis=1)
        g, o = np.linalg.lstsq(A, y, rcond=None)[0]
        out[..., c] = g * out[..., c] + o
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def _quality(scene, mesh, faces_of_interest=None):
    """Mean PSNR raw and after a global affine fit, and mean sharpness, over the eval views."""
    raw, fitted, sharp, sharp_truth = [], [], [], []
    seen = np.flatnonzero(np.asarray(mesh.report["view_per_face"]) >= 0)
    if faces_of_interest is not None:
        seen = np.intersect1d(seen, faces_of_interest)
    for centre in EVAL_CENTRES:
        view = _eval_view(centre, [0.0, -1.0, 3.5])
        truth, _ = render_truth(scene, view, supersample=2)
        ours, m = render_textured(mesh.vertices, mesh.faces, mesh.uvs[mesh.faces], mesh.face_page, mesh.pages, view)
        hits = cast_pixels(scene.caster, view)
        m = m & np.isin(hits.face[:, :, 0], seen)
        raw.append(psnr(ours, truth, m))
        fitted.append(psnr(_affine_fit(ours, truth, m), truth, m))
        sharp.append(sharpness(_affine_fit(ours, truth, m), m))
        sharp_truth.append(sharpness(truth, m))
    return float(np.mean(raw)), float(np.mean(fitted)), float(np.mean(sharp)), float(np.mean(sharp_truth))


def _model_colours(mesh, face: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(N, 3) colours of the textured model at 3D points on faces ``face`` (bilinear in the atlas)."""
    from frontex_sfm.synthetic import bilinear
    from frontex_sfm.texturing.sampling import barycentric

    corners = mesh.vertices[mesh.faces[face]]  # (N, 3, 3)
    e1, e2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    # Barycentrics in the face's own 2D frame.
    u = e1 / np.linalg.norm(e1, axis=1, keepdims=True)
    n = np.cross(e1, e2)
    v = np.cross(n, u)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    proj = lambda X: np.stack([np.einsum("nd,nd->n", X, u), np.einsum("nd,nd->n", X, v)], axis=1)  # noqa: E731
    tri = np.stack([proj(corners[:, k] - corners[:, 0]) for k in range(3)], axis=1)
    lam = barycentric(proj(points - corners[:, 0]), tri)
    uv = np.einsum("nk,nkd->nd", lam, mesh.uvs[mesh.faces[face]])
    out = np.zeros((len(face), 3))
    for page in np.unique(mesh.face_page[face]).tolist():
        sel = mesh.face_page[face] == page
        img = mesh.pages[page].astype(np.float32)
        h, w = img.shape[:2]
        out[sel] = bilinear(img, uv[sel, 0] * w - 0.5, uv[sel, 1] * h - 0.5)
    return out


def seam_step(scene, mesh) -> tuple[float, int]:
    """Mean colour step across the model's seams (edges between faces painted from different
    photos) beyond the true texture's own step there, levels 0-255; and the number of seam edges.

    Each side of a seam edge is read over a strip (9 points along the edge at 4 distances,
    0.03-0.15 scene units, inside the face) and averaged: the mean over the strip is what a
    step between photos changes, while texture detail (blurred in the model, sharp in the
    truth) averages out.
    """
    label = np.asarray(mesh.report["view_per_face"])
    pairs, _ = shared_edges(scene.vertices, scene.faces)
    seam = pairs[(label[pairs[:, 0]] >= 0) & (label[pairs[:, 1]] >= 0) & (label[pairs[:, 0]] != label[pairs[:, 1]])]
    fa, fb = scene.faces[seam[:, 0]], scene.faces[seam[:, 1]]
    common = (fa[:, :, None] == fb[:, None, :]).any(axis=2)
    first, last = np.argmax(common, axis=1), 2 - np.argmax(common[:, ::-1], axis=1)
    rows = np.arange(len(seam))
    p0, p1 = scene.vertices[fa[rows, first]], scene.vertices[fa[rows, last]]
    means = []
    for k in range(2):
        c = scene.vertices[scene.faces[seam[:, k]]].mean(axis=1)
        model_sum, truth_sum, n = 0.0, 0.0, 0
        for t, inset in itertools.product(np.linspace(0.1, 0.9, 9), (0.03, 0.06, 0.1, 0.15)):
            x = p0 + t * (p1 - p0)
            d = c - x
            pts = x + inset * d / np.linalg.norm(d, axis=1, keepdims=True)
            model_sum = model_sum + _model_colours(mesh, seam[:, k], pts)
            truth_sum = truth_sum + 255.0 * scene.texture(seam[:, k], pts)
            n += 1
        means.append((model_sum / n, truth_sum / n))
    (ma, ta), (mb, tb) = means
    return float(np.abs((ma - mb) - (ta - tb)).mean()), len(seam)


@pytest.fixture(scope="module")
def photometric_building(tmp_path_factory):
    scene = _subdivided_building()
    photos = [render_photo(scene, v, 2, photometric=p)[0] for v, p in zip(scene.views, _photometric(len(scene.views)))]
    root = tmp_path_factory.mktemp("seams_pm")
    write_colmap_workspace(scene, root, photos=photos)
    loaded = load_scene(mesh=root / "meshed-poisson.ply", colmap=root / "sparse" / "0", images=root / "images")
    return scene, loaded


def test_levelling_and_blending_beat_raw_photos(photometric_building):
    scene, loaded = photometric_building
    off = texture(loaded, **OFF)
    no_level = texture(loaded, levelling="off")
    on = texture(loaded)
    blended = texture(loaded, seam_blending=True)
    results = {}
    for name, mesh in (("all off", off), ("graphcut, no levelling", no_level), ("defaults", on),
                       ("defaults + seam blending", blended)):
        raw, fitted, sharp, sharp_truth = _quality(scene, mesh)
        step, n_seams = seam_step(scene, mesh)
        results[name] = (raw, fitted, step, sharp)
        print(f"{name}: PSNR raw {raw:.2f} dB, after global affine {fitted:.2f} dB, seam step {step:.2f} levels "
              f"over {n_seams} seam edges, sharpness {sharp:.1f} (truth {sharp_truth:.1f})")
    rep = on.report["seams"]
    print("faces changed photo", rep["faces_changed_photo"], "outliers", rep["faces_outlier"],
          "gains", {k: v["gain"] for k, v in rep["colour_correction"].items() if k != "knots"})
    assert results["defaults"][1] >= results["all off"][1] + 3.0
    assert results["defaults"][1] >= results["graphcut, no levelling"][1] + 3.0
    assert results["defaults"][2] <= 0.5 * results["all off"][2]
    assert results["defaults"][2] <= 0.5 * results["graphcut, no levelling"][2]


def _transient_box(scene, view_index: int, distance: float = 2.5):
    """A box standing ``distance`` in front of the south facade (y = -4), between it and photo
    ``view_index``'s camera, about 1.6 x 2.4 m as seen (a van); returns (vertices, faces)."""
    c = scene.views[view_index].center
    target = np.array([-3.0, -4.0, 1.5])
    d = (c - target) / np.linalg.norm(c - target)
    centre = target + d * distance / max(abs(d[1]), 1e-6)
    box = trimesh.creation.box(extents=(1.6, 0.8, 2.4))
    box.apply_translation(centre - [0, 0, centre[2] - 1.2])
    return np.asarray(box.vertices), np.asarray(box.faces)


@pytest.fixture(scope="module")
def transient_building(tmp_path_factory):
    scene = _subdivided_building()
    south = scene.groups["facade_south"]
    # The photo that sees the south facade most squarely gets the transient box.
    angles = scene.view_angles()[:, south].mean(axis=1)
    best = int(np.argmin(angles))
    box = _transient_box(scene, best)
    photos = [render_photo(scene, v, 2, extra_meshes=[(box[0], box[1], (0.9, 0.1, 0.1))] if i == best else None)[0]
              for i, v in enumerate(scene.views)]
    root = tmp_path_factory.mktemp("seams_tr")
    write_colmap_workspace(scene, root, photos=photos)
    loaded = load_scene(mesh=root / "meshed-poisson.ply", colmap=root / "sparse" / "0", images=root / "images")
    return scene, loaded, best, box


@pytest.mark.parametrize("outlier_rejection, must_pass", [(True, True), (False, False)])
def test_transient_object_is_not_painted(transient_building, outlier_rejection, must_pass):
    """The van in one photo is not in the texture with the consistency test; without it the van
    is painted on the facade and the same threshold fails (so the threshold can fail)."""
    scene, loaded, best, box = transient_building
    mesh = texture(loaded, outlier_rejection=outlier_rejection)
    view = scene.views[best]
    # The facade's pixels the van hides in that photo, seen from the photo's own camera.
    with_box, _ = render_photo(scene, view, 1, extra_meshes=[(box[0], box[1], (0.9, 0.1, 0.1))])
    truth, _ = render_truth(scene, view, supersample=2)
    clean, _ = render_photo(scene, view, 1)
    hidden = np.abs(with_box.astype(int) - clean.astype(int)).max(axis=2) > 0
    hits = cast_pixels(scene.caster, view)
    on_south = np.isin(hits.face[:, :, 0], scene.groups["facade_south"])
    ours, m = render_textured(mesh.vertices, mesh.faces, mesh.uvs[mesh.faces], mesh.face_page, mesh.pages, view)
    region, rest = m & on_south & hidden, m & on_south & ~hidden
    assert region.sum() > 0.01 * view.width * view.height
    value, ref = psnr(ours, truth, region), psnr(ours, truth, rest)
    redness = float((ours[region][:, 0].astype(int) - ours[region][:, 1:].astype(int).max(axis=1) > 80).mean())
    rep = mesh.report["seams"]
    print(f"outlier_rejection={outlier_rejection}: behind the van {value:.2f} dB, rest of the facade {ref:.2f} dB, "
          f"red share {redness:.3f}; faces rejected {rep.get('faces_outlier')}, candidates {rep.get('outlier_candidates_rejected')}")
    assert (value > ref - 3.0 and redness < 0.02) == must_pass


def test_sharpness_is_kept_on_neutral_photos(tmp_path):
    """With photos of equal exposure, the seam steps must not cost sharpness or fidelity."""
    scene = _subdivided_building()
    write_colmap_workspace(scene, tmp_path, supersample=2)
    loaded = load_scene(mesh=tmp_path / "meshed-poisson.ply", colmap=tmp_path / "sparse" / "0", images=tmp_path / "images")
    facades = scene.groups["facades"]
    off = _quality(scene, texture(loaded, **OFF), facades)
    on = _quality(scene, texture(loaded), facades)
    print(f"neutral photos, facades: off PSNR {off[0]:.2f} dB sharpness {off[2]:.1f}; defaults PSNR {on[0]:.2f} dB "
          f"sharpness {on[2]:.1f} (truth {on[3]:.1f})")
    assert on[2] >= 0.97 * off[2]
    assert on[0] >= off[0] - 0.3


def _random_problem(seed: int, n: int = 9, n_views: int = 3):
    """A small mesh (a strip of n triangles) with random candidate scores and colours."""
    rng = np.random.default_rng(seed)
    top = np.arange(0, n + 2, 2)
    verts = np.array([[i, i % 2, 0.0] for i in range(n + 2)], dtype=float)
    faces = np.array([[i, i + 1, i + 2] for i in range(n)])
    K = n_views
    view = np.tile(np.arange(K, dtype=np.int32), (n, 1))
    score = rng.uniform(1.0, 10.0, (n, K)).astype(np.float32)
    view[rng.random((n, K)) < 0.25] = -1  # some photos do not see some faces
    view[:, 0] = np.argmax(np.where(view >= 0, score, -1), axis=1)
    order = np.argsort(-np.where(view >= 0, score, -1), axis=1)
    score = np.take_along_axis(np.where(view >= 0, score, 0), order, axis=1)
    view = np.take_along_axis(np.where(view >= 0, np.tile(np.arange(K), (n, 1)), -1), order, axis=1).astype(np.int32)
    view[score <= 0] = -1
    cand = ViewCandidates(view=view, score=score, pixels_per_unit=np.ones((n, K), np.float32))
    colour = rng.uniform(0, 60, (n, K, 3)).astype(np.float32)
    return verts, faces, cand, colour


@pytest.mark.parametrize("seed", range(4))
def test_graph_cut_matches_brute_force(seed):
    """Alpha-expansion on small problems: only candidate photos are chosen, the energy never
    exceeds the per-face best's, and it is within the 2x bound of the exhaustive optimum (here
    usually equal)."""
    verts, faces, cand, colour = _random_problem(seed)
    pairs, length = shared_edges(verts, faces)
    label = graphcut_labels(verts, faces, cand, seam_cost=3.0, face_colour=colour, pairs=pairs, edge_length=length)
    assert all(label[f] in cand.view[f][cand.view[f] >= 0] for f in range(len(faces)))
    energy = _Energy(cand, pairs, length * 1.0, colour, 3.0, 10.0)
    options = [cand.view[f][cand.view[f] >= 0] for f in range(len(faces))]
    best = min(energy.total(np.array(c, dtype=np.int32)) for c in itertools.product(*options))
    e = energy.total(label)
    print(f"seed {seed}: graph cut {e:.3f}, optimum {best:.3f}, per-face best {energy.total(cand.view[:, 0]):.3f}")
    assert e <= energy.total(cand.view[:, 0].copy()) + 1e-9
    assert e <= 2.0 * (1 + 4.0) * best + 1e-9
    assert e <= best * 1.05 + 1e-9


def test_expansion_is_exact_for_two_labels():
    """With two photos one expansion move is an exact min cut: it reaches the brute-force optimum."""
    for seed in range(6):
        verts, faces, cand, colour = _random_problem(seed + 10, n=10, n_views=2)
        pairs, length = shared_edges(verts, faces)
        energy = _Energy(cand, pairs, length, None, 4.0, 10.0)
        options = [cand.view[f][cand.view[f] >= 0] for f in range(len(faces))]
        best = min(energy.total(np.array(c, dtype=np.int32)) for c in itertools.product(*options))
        label = cand.view[:, 0].copy()
        for alpha in (0, 1, 0, 1):
            new = _expand(energy, label, alpha)
            label = label if new is None else new
        assert energy.total(label) == pytest.approx(best)


def test_levelling_recovers_gains_and_offsets():
    """Samples of one surface seen by photos with known gain/offset per channel: the fitted
    curves undo them up to the anchor (mean curve = identity)."""
    rng = np.random.default_rng(0)
    n_views, n_samples, K = 5, 4000, 3
    gain = rng.uniform(0.7, 1.3, (n_views, 3))
    offset = rng.uniform(-15, 15, (n_views, 3))
    view = np.stack([rng.permutation(n_views)[:K] for _ in range(n_samples)]).astype(np.int32)
    truth = rng.uniform(20, 200, (n_samples, 3))
    colour = (gain[view] * truth[:, None, :] + offset[view]).astype(np.float32)
    colour += rng.normal(0, 1.0, colour.shape).astype(np.float32)
    cand = ViewCandidates(view=view, score=np.ones((n_samples, K), np.float32),
                          pixels_per_unit=np.ones((n_samples, K), np.float32))
    fc = FaceColours(face=np.arange(n_samples), colour=colour, n_faces=n_samples)
    corr = estimate_levelling(fc, cand, n_views, n_knots=2)
    # Levelled colours of one point agree across photos, and equal h(truth) for one common
    # affine h (the anchor), here close to the identity scaled by the mean gain.
    levelled = corr.apply_candidates(colour, view)
    spread = np.abs(levelled - levelled.mean(axis=1, keepdims=True)).mean()
    raw_spread = np.abs(colour - colour.mean(axis=1, keepdims=True)).mean()
    print(f"spread across photos: raw {raw_spread:.2f}, levelled {spread:.2f} levels")
    assert spread < 0.2 * raw_spread and raw_spread > 10
    g, o = corr.gain_offset()
    np.testing.assert_allclose(g.mean(axis=0), 1.0, atol=1e-6)  # anchor
    np.testing.assert_allclose(o.mean(axis=0), 0.0, atol=1e-4)
    # The curves invert the photos' own maps up to one common map: g_i * gain_i is the same for
    # all, up to the shrinkage of the pull toward the identity (ridge 0.05: ~10 % of the gains).
    print("g * gain per photo:", np.round(g * gain, 3).tolist())
    np.testing.assert_allclose(g * gain, np.broadcast_to((g * gain).mean(axis=0), g.shape), rtol=0.15)
    # With an outlier photo sample (a transient) the robust loss keeps the fit.
    colour2 = colour.copy()
    colour2[:300, 0] = 250.0 - colour2[:300, 0]
    fc2 = FaceColours(face=np.arange(n_samples), colour=colour2, n_faces=n_samples)
    g2, _ = estimate_levelling(fc2, cand, n_views, n_knots=2).gain_offset()
    np.testing.assert_allclose(g2, g, atol=0.03)


def test_seam_blend_closes_a_step_and_fades():
    """A flat grid painted half from photo 0, half from photo 1 whose colours differ by 20
    levels at the seam: the offsets close the step at the seam and fade away from it."""
    from frontex_sfm.texturing.seam_blending import SeamBlend

    n = 32
    xs, ys = np.meshgrid(np.arange(n + 1.0), np.arange(n + 1.0))
    verts = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1)
    idx = lambda i, j: j * (n + 1) + i  # noqa: E731
    faces = np.array([[idx(i, j), idx(i + 1, j), idx(i + 1, j + 1)] for j in range(n) for i in range(n)]
                     + [[idx(i, j), idx(i + 1, j + 1), idx(i, j + 1)] for j in range(n) for i in range(n)])
    label = (verts[faces].mean(axis=1)[:, 0] >= n / 2).astype(np.int64)
    blend = SeamBlend(verts, faces, label, 2, texel_size=0.01, rings=4.0)
    blend.pair_colour[:] = np.where(blend.node_label[blend.pair_node] == 1, 120.0, 100.0)[:, None]
    blend.pair_quality[:] = 1.0
    offsets = blend.solve()
    seam = blend.seam_node
    step_after = (100 + offsets[seam & (blend.node_label == 0)]).mean() - (120 + offsets[seam & (blend.node_label == 1)]).mean()
    far = np.abs(verts[blend.node_vertex, 0] - n / 2) >= 12
    print(f"step at the seam after blending {step_after:.2f} levels; far offsets {np.abs(offsets[far]).max():.2f}")
    assert abs(step_after) < 4.0
    assert np.abs(offsets[far]).max() < 2.0
