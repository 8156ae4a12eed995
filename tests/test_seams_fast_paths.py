"""The seam steps' shortcuts give exactly what the plain definitions give (same bytes): the
shortcuts exist for speed only (benchmarks/bench_seams.py), so any difference is a bug."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from frontex_sfm.texturing.consistency import _median_of_valid
from frontex_sfm.texturing.face_colours import FaceColours, lattice_barycentrics, sample_points
from frontex_sfm.texturing.labelling import graphcut_labels, labelling_geometry, put_first
from frontex_sfm.texturing.levelling import _knot_interval
from frontex_sfm.texturing.superfaces import rank_photos
from frontex_sfm.texturing.view_selection import ViewCandidates


def _candidates(rng, F: int, K: int = 4, n_views: int = 9, missing: float = 0.25) -> ViewCandidates:
    view = np.array([rng.permutation(n_views)[:K] for _ in range(F)], dtype=np.int32)
    view[rng.random((F, K)) < missing] = -1
    order = np.argsort(view < 0, axis=1, kind="stable")
    view = np.take_along_axis(view, order, axis=1)
    score = np.where(view >= 0, rng.uniform(1, 50, (F, K)), 0).astype(np.float32)
    score = -np.sort(-score, axis=1)
    return ViewCandidates(view=view, score=score, pixels_per_unit=rng.uniform(0.5, 3, (F, K)).astype(np.float32))


def test_one_sample_per_face_means_are_the_samples():
    """A face's mean of one sample is the sample: the shortcut against the bincount path, which
    the same samples given twice per face take (the mean of x and x is x)."""
    rng = np.random.default_rng(0)
    S, K = 3000, 4
    colour = rng.uniform(0, 255, (S, K, 3)).astype(np.float32)
    colour[rng.random((S, K)) < 0.3] = np.nan
    face = np.sort(rng.choice(5000, S, replace=False))
    one = FaceColours(face=face, colour=colour, n_faces=5000).face_means()
    two = FaceColours(face=np.repeat(face, 2), colour=np.repeat(colour, 2, axis=0), n_faces=5000).face_means()
    assert one.tobytes() == two.tobytes()
    assert np.isnan(one[np.setdiff1d(np.arange(5000), face)]).all()


@pytest.mark.parametrize("dense", [True, False])
def test_patch_photo_ranking_is_the_lexsort(dense):
    """The K best photos per patch (ties: lower photo first) by the table and by the lexsort."""
    rng = np.random.default_rng(1)
    n_patch, n_photos, K = 300, 7, 4
    present = rng.random((n_patch, n_photos)) < 0.5
    owner, photo = np.nonzero(present)  # sorted by (owner, photo)
    score = rng.integers(0, 6, len(owner)).astype(np.float64)  # many ties
    got = rank_photos(owner, photo, score, n_patch, n_photos, K, dense=dense)
    order = np.lexsort((photo, -score, owner))
    rank = np.zeros(len(order), np.int64)
    for i, e in enumerate(order):
        rank[i] = i - np.searchsorted(owner[order], owner[e])
    keep = rank < K
    want = (owner[order][keep], rank[keep], order[keep])
    key = lambda o, r, _: np.lexsort((r, o))  # noqa: E731 (the same set, in either order)
    for a, b in zip((x[key(*got)] for x in got), (x[key(*want)] for x in want)):
        np.testing.assert_array_equal(a, b)


def test_median_of_valid_is_nanmedian():
    rng = np.random.default_rng(2)
    for K in (2, 3, 4, 6, 10):
        colour = rng.uniform(0, 255, (2000, K, 3)).astype(np.float32)
        valid = rng.random((2000, K)) < 0.7
        valid[:, 0] = True
        want = np.nanmedian(np.where(valid[:, :, None], colour, np.nan), axis=1).astype(np.float32)
        assert _median_of_valid(colour, valid).tobytes() == want.tobytes()


def test_put_first_is_the_stable_sort():
    rng = np.random.default_rng(3)
    cand = _candidates(rng, 4000)
    label = cand.view[np.arange(4000), rng.integers(0, 4, 4000)]
    label[rng.random(4000) < 0.1] = -1  # also labels that are -1 (several matches) or no candidate
    order = np.argsort(~(cand.view == label[:, None]), axis=1, kind="stable")
    got = put_first(cand, label)
    for a, b in ((got.view, cand.view), (got.score, cand.score), (got.pixels_per_unit, cand.pixels_per_unit)):
        assert a.tobytes() == np.take_along_axis(b, order, axis=1).tobytes()


def test_knot_interval_is_the_binary_search():
    knots = np.linspace(0.0, 255.0, 5)
    x = np.concatenate([np.random.default_rng(4).uniform(-10, 265, 5000), knots, [np.nan, -0.0, 255.0]])
    j, a = _knot_interval(x, knots)
    want = np.clip(np.searchsorted(knots, x, side="right") - 1, 0, len(knots) - 2)
    np.testing.assert_array_equal(j, want)
    wa = np.clip((x - knots[want]) / (knots[want + 1] - knots[want]), 0.0, 1.0)
    assert a.tobytes() == wa.tobytes()


def test_sample_points_are_the_einsum_lattice():
    rng = np.random.default_rng(5)
    vertices = rng.uniform(-3, 3, (400, 3))
    faces = np.array([rng.choice(400, 3, replace=False) for _ in range(600)])
    areas = 0.5 * np.linalg.norm(np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]],
                                          vertices[faces[:, 2]] - vertices[faces[:, 0]]), axis=1)
    cand = _candidates(rng, 600, missing=0.1)
    cand.pixels_per_unit[:] = rng.uniform(1, 40, (600, 1)).astype(np.float32)  # several lattice levels
    face, points, spacing = sample_points(vertices, faces, cand, areas, spacing_px=6.0, max_samples=100_000)
    seen = np.flatnonzero(cand.view[:, 0] >= 0)
    level = np.clip(np.floor(np.sqrt(areas[seen]) * cand.pixels_per_unit[seen, 0] / 6.0), 1, 24).astype(np.int64)
    assert len(np.unique(level)) > 2
    want_face, want_points = [], []
    for n in np.unique(level):
        sel = seen[level == n]
        bary = lattice_barycentrics(int(n))
        want_face.append(np.repeat(sel, len(bary)))
        want_points.append(np.einsum("sk,fkd->fsd", bary, vertices[faces[sel]]).reshape(-1, 3))
    order = np.argsort(np.concatenate(want_face), kind="stable")
    np.testing.assert_array_equal(face, np.concatenate(want_face)[order])
    assert points.tobytes() == np.concatenate(want_points)[order].tobytes()


def test_labelling_geometry_ahead_gives_the_same_labels():
    """Patches and shared edges computed ahead (on the seams' thread) change nothing."""
    sys.path.insert(0, str(Path(__file__).parent))
    from test_labelling_coarse import _problem

    vertices, faces, cand, colour = _problem(0)
    pairs, length, patch = labelling_geometry(vertices, faces, cand.best)
    assert patch is not None  # the problem takes the patch pass
    ahead = graphcut_labels(vertices, faces, cand, face_colour=colour, pairs=pairs, edge_length=length, patch=patch)
    plain = graphcut_labels(vertices, faces, cand, face_colour=colour)
    assert ahead.tobytes() == plain.tobytes()


@pytest.mark.parametrize("n", [5, 40, 300])
def test_entries_of_a_photo_are_the_matches(n):
    from frontex_sfm.texturing.grouping import entries_of

    values = np.random.default_rng(6).integers(-1, n, 20000).astype(np.int32)
    find = entries_of(values, n)
    for v in range(n):
        np.testing.assert_array_equal(find(v), np.flatnonzero(values == v))


def test_outliers_with_one_sample_per_face_are_the_counted_ones():
    """The one-sample shortcut of photo_outliers against its counting path (the same samples
    given twice per face: the same shares)."""
    from frontex_sfm.texturing.consistency import photo_outliers

    rng = np.random.default_rng(7)
    F = 3000
    cand = _candidates(rng, F, missing=0.2)
    colour = rng.normal(120, 5, (F, 4, 3)).astype(np.float32)
    colour[rng.random((F, 4)) < 0.15] += 80  # transients
    colour[cand.view < 0] = np.nan
    face = np.arange(F)
    one = photo_outliers(FaceColours(face=face, colour=colour, n_faces=F), colour, cand)
    two = photo_outliers(FaceColours(face=np.repeat(face, 2), colour=np.repeat(colour, 2, 0), n_faces=F),
                         np.repeat(colour, 2, 0), cand)
    assert one.any() and np.array_equal(one, two)


@pytest.mark.parametrize("size", [50, 10**9])
def test_group_keys_and_unique_are_numpys(size):
    from frontex_sfm.texturing.grouping import group_keys, unique_sorted

    key = np.random.default_rng(8).integers(0, size, 5000)
    keys, inverse = group_keys(key, size)
    want_keys, want_inverse = np.unique(key, return_inverse=True)
    np.testing.assert_array_equal(keys, want_keys)
    np.testing.assert_array_equal(inverse, want_inverse.ravel())
    np.testing.assert_array_equal(unique_sorted(key), want_keys)
    assert len(unique_sorted(key[:0])) == 0 and len(group_keys(key[:0], size)[0]) == 0
