"""Photometric outliers: a photo that shows something on a face that the other photos of the
face do not (a passer-by or a parked car in front of a facade, which the mesh does not contain,
so the depth test cannot know) must not paint that face.

For every sample point of a face seen by at least ``min_photos`` of its candidate photos, the
levelled colours are compared with their per-channel median; a photo is off at the sample when
its colour is more than ``threshold`` levels (0-255, largest channel difference) from the
median. The median of three or more photos belongs to the majority, so a colour that only one
photo sees is the one that is off. A candidate photo is rejected for a face when it is off at
at least ``min_fraction`` of the face's tested samples; the face then takes its next photo.
A face's last remaining candidate is never rejected.

``min_fraction`` tells a transient from mesh error: a passer-by covers most of the samples of
the faces behind it in one photo, while a mesh a few photo pixels off the true surface (as
Poisson and Delaunay meshes are) makes every photo show texture edges a few pixels away, so a
photo is off only at the samples on such edges, a small share. At 0.3 the outlier step leaves
those faces alone (tests/test_mesh_error.py: 0-1 faces switched per case against 4-15 at 0.1,
each a patch cut out of its neighbours' photo by broken seams) and still rejects the van of
tests/test_seams.py.
"""

from __future__ import annotations

import numpy as np

from .face_colours import FaceColours
from .parallel import thread_map
from .view_selection import ViewCandidates


CHUNK = 1 << 16  # samples per work item of the outlier test (fixed: the same items on any thread count)


def photo_outliers(colours: FaceColours, levelled: np.ndarray, candidates: ViewCandidates, *,
                   threshold: float = 40.0, min_fraction: float = 0.3, min_photos: int = 3,
                   threads: int | None = 1) -> np.ndarray:
    """(F, K) bool: candidate k of face f is a photometric outlier (module docstring).

    Args:
        colours: the face samples (for their faces).
        levelled: (S, K, 3) the samples' colours after levelling (NaN: not seen).
        candidates: the candidates the samples were read from.
        threads: chunks of CHUNK samples tested at once (None: all cores); each sample's test
            is its own, so the result does not depend on it.
    """
    n_faces, K = candidates.view.shape
    view = candidates.view

    def test(start: int):
        """The tested samples among [start, start + CHUNK) and whether each photo is off there."""
        lev = levelled[start:start + CHUNK]
        valid = np.isfinite(lev[:, :, 0]) & (view[colours.face[start:start + CHUNK]] >= 0)
        tested = valid.sum(axis=1) >= min_photos
        every = bool(tested.all())  # (dense meshes: no copies of all samples)
        c = lev if every else lev[tested]
        v = valid if every else valid[tested]
        if len(c) == 0:
            return np.flatnonzero(tested) + start, np.zeros((0, K), dtype=bool), v
        median = _median_of_valid(c, v)  # (T, 3)
        dev = np.abs(c - median[:, None, :])
        off = (np.maximum(np.maximum(dev[:, :, 0], dev[:, :, 1]), dev[:, :, 2]) > threshold) & v  # (T, K)
        return np.flatnonzero(tested) + start, off, v

    parts = list(thread_map(test, range(0, len(levelled), CHUNK), threads))
    out = np.zeros((n_faces, K), dtype=bool)
    if not parts or not any(len(p[0]) for p in parts):
        return out
    rows = np.concatenate([p[0] for p in parts])
    off = np.concatenate([p[1] for p in parts])
    v = np.concatenate([p[2] for p in parts])
    face = colours.face[rows]
    if 0 < min_fraction <= 1 and bool((face[1:] > face[:-1]).all()):
        # One tested sample per face: off at its only sample is off at all of them (off implies
        # tested), the counts below without their passes.
        out[face] = off
    else:
        for k in range(K):
            n_tested = np.bincount(face, weights=v[:, k], minlength=n_faces)
            n_off = np.bincount(face, weights=off[:, k], minlength=n_faces)
            out[:, k] = (n_tested > 0) & (n_off >= min_fraction * np.maximum(n_tested, 1))
    # Never leave a face without a photo.
    has = candidates.view >= 0
    left = (has & ~out).sum(axis=1)
    out[left == 0] = False
    return out & has


def _median_of_valid(colour: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Per-channel median (T, 3) over the valid (T, K) of colours (T, K, 3), every row with at
    least one valid: ``np.nanmedian`` over K's few columns, the same values. The K columns are
    sorted by an odd-even transposition network of element-wise min/max (invalid entries as
    +inf, last), which for small K is many times faster than a sort along the short axis."""
    K = colour.shape[1]
    n = valid.sum(axis=1)
    if K > 8:
        s = np.sort(np.where(valid[:, :, None], colour, np.inf), axis=1)
        lo = np.take_along_axis(s, ((n - 1) // 2)[:, None, None], axis=1)[:, 0]
        hi = np.take_along_axis(s, (n // 2)[:, None, None], axis=1)[:, 0]
        return (lo + hi) * np.asarray(0.5, dtype=colour.dtype)
    # Channel-major contiguous columns (T, 3) per candidate: the network's min / max run on
    # contiguous memory, and the two middle entries are picked by the few values n takes.
    cols = [np.where(valid[:, k, None], colour[:, k], np.inf) for k in range(K)]
    for r in range(K):
        for k in range(r % 2, K - 1, 2):
            cols[k], cols[k + 1] = np.minimum(cols[k], cols[k + 1]), np.maximum(cols[k], cols[k + 1])
    lo_index, hi_index = (n - 1) // 2, n // 2

    def pick(index: np.ndarray) -> np.ndarray:
        values = np.flatnonzero(np.bincount(index, minlength=1)).tolist() or [0]
        out = cols[max(values[0], 0)].copy()
        for i in values[1:]:
            np.copyto(out, cols[i], where=(index == i)[:, None])
        return out

    return (pick(lo_index) + pick(hi_index)) * np.asarray(0.5, dtype=colour.dtype)


def drop_candidates(candidates: ViewCandidates, rejected: np.ndarray) -> tuple[ViewCandidates, np.ndarray]:
    """Candidates without the rejected ones, the rest moved up in their order (best first).

    Returns the new candidates and the (F, K) column order (new column j = old column order[:, j]).
    """
    view = np.where(rejected, -1, candidates.view)
    score = np.where(rejected, 0.0, candidates.score).astype(np.float32)
    ppu = np.where(rejected, 0.0, candidates.pixels_per_unit).astype(np.float32)
    order = np.argsort(view < 0, axis=1, kind="stable")  # kept first, in their order
    take = lambda a: np.take_along_axis(a, order, axis=1)  # noqa: E731
    return ViewCandidates(view=take(view), score=take(score), pixels_per_unit=take(ppu)), order
