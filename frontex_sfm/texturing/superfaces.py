"""Super-faces: small connected patches of faces, for the coarse level of the seam-aware labelling.

On a dense mesh (hundreds of thousands of faces, each a few photo pixels) the labelling's regions
are thousands of faces wide, so the graph cut is solved first over patches of about
``target`` faces and then refined over single faces near the patches' seams (labelling.py).

A patch is a connected set of faces (through shared edges) whose centroids fall in one cell of a
regular grid and whose normals point to the same one of the six axis directions: the cell side is
``sqrt(target x mean face area)``, so a cell that a surface crosses holds about ``target`` faces;
the normal test keeps the two sides of a thin wall (seen by different photos) apart.

A patch's problem has the form of a face's: its score for a photo is the sum of its faces' scores
(0 for faces that photo does not see), its K best photos are its candidates, its colour in a photo
is the mean of its faces' colours there, and two patches share the sum of the photo-pixel lengths
of the face edges between them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .grouping import group_keys
from .view_selection import ViewCandidates


@dataclass
class SuperFaces:
    """Patches of faces and the labelling problem over them.

    Attributes:
        patch: (F,) int64 patch of every face.
        candidates: the patches' candidate photos (view, score; pixels_per_unit unused, 0).
        colour: (P, K, 3) float32 mean colour of each patch in each candidate photo (NaN: unknown),
            or None.
        pairs: (E', 2) int64 adjacent patches; edge_px: (E',) float64 photo pixels of edge between.
    """

    patch: np.ndarray
    candidates: ViewCandidates
    colour: np.ndarray | None
    pairs: np.ndarray
    edge_px: np.ndarray


def patch_faces(vertices: np.ndarray, faces: np.ndarray, pairs: np.ndarray, target: int = 16,
                key: np.ndarray | None = None) -> np.ndarray:
    """(F,) int64 patch index of every face (module docstring), patches numbered in order of
    their first face (deterministic). ``key``: :func:`cell_keys` of the same faces and target,
    if already computed (it needs no ``pairs``, so a caller can make it while they are found)."""
    if key is None:
        key = cell_keys(vertices, faces, target)
    inside = key[pairs[:, 0]] == key[pairs[:, 1]]
    a, b = pairs[inside, 0], pairs[inside, 1]
    graph = sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(len(faces), len(faces))).tocsr()
    _, patch = connected_components(graph, directed=False)
    return patch.astype(np.int64)


def cell_keys(vertices: np.ndarray, faces: np.ndarray, target: int = 16) -> np.ndarray:
    """(F,) int64 key of every face's grid cell and normal direction (module docstring): faces
    of one patch share it."""
    # Corner coordinates as 1-D columns (gathers of contiguous columns, not of (F, 3, 3) rows);
    # the same sums and products as the mean of the corners and np.cross.
    p = [[np.ascontiguousarray(vertices[:, d])[faces[:, k]] for d in range(3)] for k in range(3)]
    centroid = np.stack([(p[0][d] + p[1][d] + p[2][d]) / 3.0 for d in range(3)], axis=1)
    e1 = [p[1][d] - p[0][d] for d in range(3)]
    e2 = [p[2][d] - p[0][d] for d in range(3)]
    cross = np.stack([e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
                      e1[0] * e2[1] - e1[1] * e2[0]], axis=1)
    mean_area = max(0.5 * float(np.linalg.norm(cross, axis=1).mean()), 1e-300)
    side = np.sqrt(target * mean_area)
    cell = np.floor((centroid - centroid.min(axis=0)) / side).astype(np.int64)
    axis = np.argmax(np.abs(cross), axis=1)
    direction = 2 * axis + (cross[np.arange(len(faces)), axis] < 0)
    dims = cell.max(axis=0) + 1
    return ((cell[:, 0] * dims[1] + cell[:, 1]) * dims[2] + cell[:, 2]) * 6 + direction


def rank_photos(owner: np.ndarray, photo: np.ndarray, score: np.ndarray, n_patch: int, n_photos: int, K: int,
                dense: bool | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The K best photos of every patch, best first (ties: lower photo index first), from the
    distinct (patch ``owner``, ``photo``) entries (N,) with their ``score`` (N,), sorted by
    (owner, photo). Returns the patch, rank and entry of each kept one (each (M,)).

    ``dense`` (None: where the patches x photos table is not much larger than the entries): by
    a stable row sort of that table, else by a lexsort of the entries; both give the same."""
    n = len(owner)
    if dense is None:
        dense = n_patch * n_photos <= 4 * n + 1024
    if dense:
        table = np.full((n_patch, n_photos), np.inf)  # absent entries sort last
        table[owner, photo] = -score
        index = np.zeros((n_patch, n_photos), dtype=np.int64)
        index[owner, photo] = np.arange(n)
        top = np.argsort(table, axis=1, kind="stable")[:, :K].ravel()
        o = np.repeat(np.arange(n_patch), min(K, n_photos))
        r = np.tile(np.arange(min(K, n_photos)), n_patch)
        present = np.isfinite(table[o, top])
        return o[present], r[present], index[o, top][present]
    order = np.lexsort((photo, -score, owner))
    owner_o = owner[order]
    start = np.searchsorted(owner_o, np.arange(n_patch))
    rank = np.arange(len(order)) - start[owner_o]
    keep = rank < K
    return owner_o[keep], rank[keep], order[keep]


def build_superfaces(patch: np.ndarray, candidates: ViewCandidates, face_colour: np.ndarray | None,
                     pairs: np.ndarray, edge_px: np.ndarray, entries: tuple | None = None) -> SuperFaces:
    """The labelling problem over the patches ``patch`` (F,) of faces (module docstring).

    ``entries``: the distinct (patch, photo) pairs of the faces' candidates if the caller has
    them, ``(owner (N,), photo (N,), inverse (F K,), colour (N + 1, 3))`` sorted by patch, then
    photo, ``inverse`` the pair of every (face, candidate) (N: no photo) and ``colour`` the
    colour every face of the pair shows in ``face_colour`` (colours read by patches,
    face_colours.PatchEntries): the same problem without grouping and averaging every face's
    entries (the mean of equal colours is that colour)."""
    n_patch = int(patch.max()) + 1 if len(patch) else 0
    view = candidates.view
    F, K = view.shape
    n_photos = int(view.max()) + 1 if (view >= 0).any() else 1
    if entries is not None:
        owner, photo, inverse, entry_colour = entries
        n_keys = len(owner)
    else:
        # One key per (face, candidate) entry, in the row-major order of the (F, K) arrays (flat,
        # no gathers); entries without a photo go to one spare key past the rest, which is dropped.
        spare = n_patch * n_photos
        key = np.where(view >= 0, patch[:, None] * n_photos + view, spare).ravel()
        keys, inverse = group_keys(key, spare + 1)
        n_keys = len(keys) - 1 if len(keys) and keys[-1] == spare else len(keys)
        keys = keys[:n_keys]
        owner, photo = keys // n_photos, keys % n_photos
    score = np.bincount(inverse, weights=candidates.score.ravel(), minlength=n_keys)[:n_keys]
    o, r, sel = rank_photos(owner, photo, score, n_patch, n_photos, K)
    p_view = np.full((n_patch, K), -1, dtype=np.int32)
    p_score = np.zeros((n_patch, K), dtype=np.float32)
    p_view[o, r] = photo[sel]
    p_score[o, r] = score[sel]
    p_view[p_score <= 0] = -1
    colour = None
    if face_colour is not None and entries is not None:
        colour = np.full((n_patch, K, 3), np.nan, dtype=np.float32)
        colour[o, r] = entry_colour[sel]
        colour[p_view < 0] = np.nan
    elif face_colour is not None:
        c = face_colour.reshape(-1, 3)  # entry f K + k, as key
        known = np.isfinite(c[:, 0])
        n = np.bincount(inverse, weights=known, minlength=n_keys)[:n_keys]
        mean = np.full((n_keys, 3), np.nan)
        for ch in range(3):
            s = np.bincount(inverse, weights=np.where(known, c[:, ch], 0.0), minlength=n_keys)[:n_keys]
            mean[n > 0, ch] = s[n > 0] / n[n > 0]
        colour = np.full((n_patch, K, 3), np.nan, dtype=np.float32)
        colour[o, r] = mean[sel]
        colour[p_view < 0] = np.nan
    pa, pb = patch[pairs[:, 0]], patch[pairs[:, 1]]
    between = pa != pb
    lo, hi = np.minimum(pa[between], pb[between]), np.maximum(pa[between], pb[between])
    pkeys, pinv = group_keys(lo * n_patch + hi, n_patch * n_patch)
    p_edge_px = np.bincount(pinv, weights=edge_px[between], minlength=len(pkeys))
    p_pairs = np.stack([pkeys // n_patch, pkeys % n_patch], axis=1).astype(np.int64)
    p_candidates = ViewCandidates(view=p_view, score=p_score, pixels_per_unit=np.zeros((n_patch, K), np.float32))
    return SuperFaces(patch=patch, candidates=p_candidates, colour=colour, pairs=p_pairs, edge_px=p_edge_px)
