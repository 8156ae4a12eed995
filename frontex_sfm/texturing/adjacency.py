"""Face adjacency of a triangle mesh, shared by the atlas (charts) and the labelling (seams)."""

from __future__ import annotations

import numpy as np


def face_adjacency(faces: np.ndarray) -> np.ndarray:
    """(E, 2) pairs of faces that share an edge (non-manifold edges give every pair)."""
    return face_adjacency_edges(faces)[0]


def face_adjacency_edges(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pairs of faces that share an edge, (E, 2) as :func:`face_adjacency`, and the edge's two
    vertices (E, 2), lower index first."""
    faces = np.asarray(faces, dtype=np.int64)
    # Edge j of face f (corners j, j + 1) is entry 3 f + j, its ends as (F, 3) columns filled
    # from 1-D corner columns (several times cheaper than a gather and min / max over rows).
    lo, hi = np.empty((len(faces), 3), np.int64), np.empty((len(faces), 3), np.int64)
    c0, c1, c2 = (np.ascontiguousarray(faces[:, k]) for k in range(3))
    for j, (a, b) in enumerate(((c0, c1), (c1, c2), (c2, c0))):
        np.minimum(a, b, out=lo[:, j])
        np.maximum(a, b, out=hi[:, j])
    lo, hi = lo.ravel(), hi.ravel()
    owner = np.repeat(np.arange(len(faces)), 3)
    n = int(faces.max()) + 1 if len(faces) else 1
    # One int64 key per edge: a stable argsort of it is the lexicographic order (lo, hi).
    order = np.argsort(lo * n + hi, kind="stable") if n < 2**31 else np.lexsort((hi, lo))
    lo, hi, owner = lo[order], hi[order], owner[order]
    same = (lo[1:] == lo[:-1]) & (hi[1:] == hi[:-1])
    pairs = np.stack([owner[:-1][same], owner[1:][same]], axis=1)
    return pairs, np.stack([lo[:-1][same], hi[:-1][same]], axis=1)
