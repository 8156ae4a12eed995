"""The seam steps' work on threads gives the values of the serial work: the band pass cut into
independent parts of free faces, the outlier test in chunks of samples, the patches' cells found
while the shared edges are."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from frontex_sfm.texturing import labelling as lab
from frontex_sfm.texturing.face_colours import FaceColours
from frontex_sfm.texturing.labelling import _Energy, graphcut_labels, labelling_geometry, shared_edges

sys.path.insert(0, str(Path(__file__).parent))
from test_labelling_coarse import _problem  # noqa: E402
from test_seams_fast_paths import _candidates  # noqa: E402


def test_band_parts_are_whole_pieces_of_the_free_faces():
    vertices, faces, cand, colour = _problem(2, n=60)
    pairs, _ = shared_edges(vertices, faces)
    rng = np.random.default_rng(3)
    free = rng.random(len(faces)) < 0.35
    parts = lab._band_parts(pairs, free, 2)
    assert len(parts) == 2
    union = np.zeros(len(faces), dtype=bool)
    for part in parts:
        assert not (union & part).any()
        union |= part
    assert np.array_equal(union, free)
    # No edge joins two free faces of different parts.
    a, b = pairs[:, 0], pairs[:, 1]
    both = free[a] & free[b]
    assert not (both & (parts[0][a] != parts[0][b])).any()
    sizes = [int(p.sum()) for p in parts]
    assert min(sizes) > 0.25 * free.sum()


@pytest.mark.parametrize("seed", [0, 4])
def test_band_pass_in_parts_gives_the_labels_of_one_part(seed, monkeypatch):
    """The coarse-to-fine labelling (patch pass, then the band) with the band in parts, on 1
    and 2 threads, gives the labels of the band in one piece, byte for byte."""
    vertices, faces, cand, colour = _problem(seed)
    kw = dict(face_colour=colour, coarse_min_faces=1000)
    one = graphcut_labels(vertices, faces, cand, threads=2, **kw)
    assert one.tobytes() == graphcut_labels(vertices, faces, cand, threads=1, **kw).tobytes()
    calls = []
    real = lab._band_parts

    def whole(pairs, free, n):
        calls.append(len(real(pairs, free, n)))
        return [free]

    monkeypatch.setattr(lab, "_band_parts", whole)
    joint = graphcut_labels(vertices, faces, cand, threads=1, **kw)
    assert calls == [2]  # the band had two parts
    assert joint.tobytes() == one.tobytes()
    pairs, length = shared_edges(vertices, faces)
    energy = _Energy(cand, pairs, length * 1.5, colour, 2.0, 10.0)
    assert energy.total(one) < energy.total(cand.view[:, 0].astype(np.int32))


def test_outliers_in_chunks_are_the_outliers_of_all_samples(monkeypatch):
    from frontex_sfm.texturing import consistency
    from frontex_sfm.texturing.consistency import photo_outliers

    rng = np.random.default_rng(11)
    F = 2500
    cand = _candidates(rng, F, missing=0.2)
    face = np.repeat(np.arange(F), 2)
    colour = rng.normal(120, 5, (2 * F, 4, 3)).astype(np.float32)
    colour[rng.random((2 * F, 4)) < 0.15] += 80  # transients
    colour[cand.view[face] < 0] = np.nan
    samples = FaceColours(face=face, colour=colour, n_faces=F)
    whole = photo_outliers(samples, colour, cand)
    monkeypatch.setattr(consistency, "CHUNK", 333)
    for threads in (1, 2):
        assert np.array_equal(photo_outliers(samples, colour, cand, threads=threads), whole)
    assert whole.sum() > 100


def test_patch_cells_on_a_thread_give_the_same_geometry():
    vertices, faces, cand, _ = _problem(1)
    serial = labelling_geometry(vertices, faces, None, 1000, 1)
    threaded = labelling_geometry(vertices, faces, None, 1000, 2)
    assert serial[2] is not None
    for a, b in zip(serial, threaded):
        assert a.tobytes() == b.tobytes()
