"""Coarse-to-fine graph cut (patches first, then faces near the seams): on a mesh large enough to
take that path, its energy stays within a few percent of the face-level alpha-expansion's, never
above the per-face best's, and it only chooses photos that see a face."""

from __future__ import annotations

import numpy as np
import pytest

from frontex_sfm.texturing.labelling import _Energy, graphcut_labels, shared_edges
from frontex_sfm.texturing.superfaces import build_superfaces, patch_faces
from frontex_sfm.texturing.view_selection import ViewCandidates


def _grid(n: int):
    """An n x n grid of unit cells in the plane z = 0, two triangles per cell."""
    x, y = np.meshgrid(np.arange(n + 1.0), np.arange(n + 1.0))
    vertices = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    a = (np.arange(n)[:, None] * (n + 1) + np.arange(n)[None, :]).ravel()
    faces = np.concatenate([np.stack([a, a + 1, a + n + 2], 1), np.stack([a, a + n + 2, a + n + 1], 1)])
    return vertices, faces


def _problem(seed: int, n: int = 110, n_views: int = 3):
    """Photos that each score best on one vertical band of the grid (smooth ramps plus noise, so
    the per-face best is speckled near the band borders), colours that differ between photos,
    and a disc of faces that photo 0 does not see (an occluder's shadow)."""
    rng = np.random.default_rng(seed)
    vertices, faces = _grid(n)
    centroid = vertices[faces].mean(axis=1)
    u = centroid[:, 0] / n
    centres = (np.arange(n_views) + 0.5) / n_views
    score = 4.0 - 6.0 * np.abs(u[:, None] - centres[None, :]) + rng.normal(0, 0.6, (len(faces), n_views))
    hidden = np.hypot(centroid[:, 0] - 0.2 * n, centroid[:, 1] - 0.5 * n) < 0.1 * n
    score[hidden, 0] = -1.0
    score = np.where(score > 0.05, score, 0.0)
    order = np.argsort(-score, axis=1, kind="stable")
    view = np.where(np.take_along_axis(score, order, 1) > 0, order, -1).astype(np.int32)
    cand = ViewCandidates(view=view, score=np.take_along_axis(score, order, 1).astype(np.float32),
                          pixels_per_unit=np.full(view.shape, 1.5, np.float32))
    base = rng.uniform(40, 200, (n_views, 3))
    colour = (base[np.maximum(view, 0)] + rng.normal(0, 2.0, view.shape + (3,))).astype(np.float32)
    colour[view < 0] = np.nan
    return vertices, faces, cand, colour


def test_patches_are_connected_and_about_the_target_size():
    vertices, faces = _grid(60)
    pairs, _ = shared_edges(vertices, faces)
    patch = patch_faces(vertices, faces, pairs, target=16)
    sizes = np.bincount(patch)
    assert 6 <= sizes.mean() <= 32
    # Every patch is connected through edges inside it: one component per patch.
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    inside = patch[pairs[:, 0]] == patch[pairs[:, 1]]
    g = coo_matrix((np.ones(inside.sum()), tuple(pairs[inside].T)), shape=(len(faces),) * 2)
    n_comp, comp = connected_components(g, directed=False)
    assert n_comp == len(sizes)


def test_patch_problem_sums_its_faces():
    vertices, faces, cand, colour = _problem(0, n=30)
    pairs, length = shared_edges(vertices, faces)
    patch = patch_faces(vertices, faces, pairs, target=16)
    sf = build_superfaces(patch, cand, colour, pairs, length)
    p = 5
    members = np.flatnonzero(patch == p)
    for k in range(sf.candidates.view.shape[1]):
        photo = sf.candidates.view[p, k]
        if photo < 0:
            continue
        total = sum(cand.score[f][cand.view[f] == photo].sum() for f in members)
        assert sf.candidates.score[p, k] == pytest.approx(total, rel=1e-5)
    assert (np.diff(sf.candidates.score, axis=1) <= 0).all()  # best first
    between = patch[pairs[:, 0]] != patch[pairs[:, 1]]
    assert sf.edge_px.sum() == pytest.approx(length[between].sum())


@pytest.mark.parametrize("seed", range(3))
def test_coarse_to_fine_energy_is_close_to_face_level(seed):
    vertices, faces, cand, colour = _problem(seed)
    pairs, length = shared_edges(vertices, faces)
    kw = dict(seam_cost=2.0, face_colour=colour, pairs=pairs, edge_length=length)
    exact = graphcut_labels(vertices, faces, cand, coarse_min_faces=10**9, **kw)
    coarse = graphcut_labels(vertices, faces, cand, coarse_min_faces=1000, **kw)
    energy = _Energy(cand, pairs, length * 1.5, colour, 2.0, 10.0)
    e_best, e_exact, e_coarse = energy.total(cand.view[:, 0]), energy.total(exact), energy.total(coarse)
    print(f"seed {seed}: per-face best {e_best:.1f}, face level {e_exact:.1f}, coarse to fine {e_coarse:.1f}")
    seen = cand.view[:, 0] >= 0
    assert all(coarse[f] in cand.view[f][cand.view[f] >= 0] for f in np.flatnonzero(seen))
    assert (coarse[~seen] == -1).all()
    assert e_coarse <= e_best
    assert e_coarse <= 1.03 * e_exact
    assert e_exact < 0.8 * e_best  # the problem has seams worth removing


def test_large_regions_skip_the_patch_pass_and_stay_close_to_face_level(monkeypatch):
    """A per-face best that is already large regions (seams on < 1 % of the edges): no patch
    pass (superfaces are not built), and the band around the best's seams gets within a few
    percent of the face-level alpha-expansion's energy."""
    import frontex_sfm.texturing.labelling as lb

    vertices, faces = _grid(200)
    rng = np.random.default_rng(5)
    centroid = vertices[faces].mean(axis=1)
    u = centroid[:, 0] / 200
    centres = np.array([0.25, 0.75])
    # Two photos, one straight border between their halves, faint noise: speckle only there.
    score = 4.0 - 4.0 * np.abs(u[:, None] - centres[None, :]) + rng.normal(0, 0.03, (len(faces), 2))
    score = np.where(score > 0.05, score, 0.0)
    order = np.argsort(-score, axis=1, kind="stable")
    view = np.where(np.take_along_axis(score, order, 1) > 0, order, -1).astype(np.int32)
    cand = ViewCandidates(view=view, score=np.take_along_axis(score, order, 1).astype(np.float32),
                          pixels_per_unit=np.full(view.shape, 1.5, np.float32))
    base = rng.uniform(40, 200, (2, 3))
    colour = (base[np.maximum(view, 0)] + rng.normal(0, 2.0, view.shape + (3,))).astype(np.float32)
    colour[view < 0] = np.nan
    pairs, length = shared_edges(vertices, faces)
    best = cand.view[:, 0]
    ok = (best[pairs[:, 0]] >= 0) & (best[pairs[:, 1]] >= 0)
    share = (ok & (best[pairs[:, 0]] != best[pairs[:, 1]])).sum() / ok.sum()
    assert 0 < share < lb.COARSE_MIN_SEAM_SHARE
    kw = dict(seam_cost=2.0, face_colour=colour, pairs=pairs, edge_length=length)
    exact = graphcut_labels(vertices, faces, cand, coarse_min_faces=10**9, **kw)
    monkeypatch.setattr(lb, "build_superfaces", lambda *a, **k: pytest.fail("patch pass on large regions"))
    banded = graphcut_labels(vertices, faces, cand, coarse_min_faces=1000, **kw)
    energy = _Energy(cand, pairs, length * 1.5, colour, 2.0, 10.0)
    e_best, e_exact, e_band = energy.total(best), energy.total(exact), energy.total(banded)
    assert all(banded[f] in cand.view[f][cand.view[f] >= 0] for f in range(len(faces)))
    assert e_band <= e_best
    assert e_band <= 1.03 * e_exact
    print(f"seam share {share:.4f}: per-face best {e_best:.1f}, face level {e_exact:.1f}, band {e_band:.1f}")
    assert e_exact < 0.99 * e_best  # the speckle was worth removing


def test_kept_edge_colours_give_the_labels_of_fresh_lookups(monkeypatch):
    """The expansion moves keep the colours of every edge's two labels across moves (updated at
    the switched faces only): the labels are the same, byte for byte, as with every move looking
    all colours up afresh, and the kept colours equal a fresh lookup at the end."""
    from frontex_sfm.texturing import labelling as lab

    vertices, faces, cand, colour = _problem(3, n=60, n_views=4)
    pairs, length = shared_edges(vertices, faces)
    energy = _Energy(cand, pairs, length * 1.5, colour, 2.0, 10.0)
    start = cand.view[:, 0].astype(np.int32)
    kept = lab._expansions(energy, start, 3)
    made = []
    real = lab._EdgeColours

    class Recording(real):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            made.append(self)

    monkeypatch.setattr(lab, "_EdgeColours", Recording)
    assert np.array_equal(lab._expansions(energy, start, 3), kept) and len(made) == 1
    monkeypatch.setattr(lab, "_EdgeColours", lambda *a, **k: None)  # every move looks colours up
    fresh = lab._expansions(energy, start, 3)
    assert fresh.tobytes() == kept.tobytes() and (kept != start).sum() > 50
    seen = np.flatnonzero(made[0].seen)
    want = lab._label_colours(energy, kept, energy.column(None, kept), energy._f[seen], energy._g[seen])
    got = made[0].at(seen)
    for a, b in zip(got[0] + got[1], want[0] + want[1]):
        np.testing.assert_array_equal(a, b)
