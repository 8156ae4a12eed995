"""Colour samples of every face in each of its candidate photos, for levelling, the
photo-consistency test and the seam-aware labelling.

Each face gets a few sample points (its centroid; larger faces a regular lattice of points
inside it, more where the face covers more photo pixels, within a total budget). Every sample is
read in each candidate photo of its face that sees it (the depth test of visibility.py), from a
low-resolution copy of the photo (JPEG photos are decoded at 1/2, 1/4 or 1/8 size directly by
libjpeg, so this pass costs a fraction of baking). All candidate photos read a sample with the
same footprint in scene units, so the blur is the same in every photo and colour differences
between photos are photometric, not differences of detail. Photos are streamed: one photo in
memory at a time; the result is (S, K, 3) float32 for S samples and K candidates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import photos
from ..cameras.view import View
from ..progress import Progress, log
from .grouping import entries_of
from .parallel import thread_map
from .sampling import build_pyramid, sample_trilinear
from .view_selection import ViewCandidates
from .visibility import DepthMap, points_visible



@dataclass
class FaceColours:
    """Colour samples of faces in their candidate photos.

    Attributes:
        face: (S,) int64 face of each sample.
        colour: (S, K, 3) float32 RGB in 0-255 of sample s in the photo ``candidates.view[face[s], k]``,
            NaN where that photo does not see the sample (or there is no k-th candidate).
        n_faces: number of faces F.
    """

    face: np.ndarray
    colour: np.ndarray
    n_faces: int

    def face_means(self, colour: np.ndarray | None = None, threads: int | None = 1) -> np.ndarray:
        """(F, K, 3) float32 mean colour of each face in each candidate photo (NaN: not seen).

        ``colour`` replaces the stored samples (e.g. levelled ones), same shape. ``threads``:
        candidate columns at once (None: all cores); the result does not depend on it.
        """
        colour = self.colour if colour is None else colour
        S, K, _ = colour.shape
        valid = np.isfinite(colour[:, :, 0])
        out = np.full((self.n_faces, K, 3), np.nan, dtype=np.float32)
        if S and bool((self.face[1:] > self.face[:-1]).all()):
            # One sample per face (dense meshes: only centroids): the mean is the sample itself
            # (the same float32 values as the sums below), without 4 K passes over all samples.
            out[self.face] = np.where(valid[:, :, None], colour, np.nan)
            return out

        def column(k: int) -> None:
            n = np.bincount(self.face, weights=valid[:, k], minlength=self.n_faces)
            seen = n > 0
            for c in range(3):
                s = np.bincount(self.face, weights=np.where(valid[:, k], colour[:, k, c], 0.0), minlength=self.n_faces)
                out[seen, k, c] = s[seen] / n[seen]

        for _ in thread_map(column, range(K), threads):
            pass
        return out


def lattice_barycentrics(n: int) -> np.ndarray:
    """(n^2, 3) barycentric coordinates of the centroids of the n^2 sub-triangles of a face split
    n times along each edge (all strictly inside the face; n = 1 gives the centroid)."""
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    up = (i + j) <= n - 1
    down = (i + j) <= n - 2
    a = np.concatenate([(i[up] + 1 / 3) / n, (i[down] + 2 / 3) / n])
    b = np.concatenate([(j[up] + 1 / 3) / n, (j[down] + 2 / 3) / n])
    return np.stack([1.0 - a - b, a, b], axis=1)


def reduction_factor(view: View, max_side: int) -> int:
    """Largest of 1, 2, 4, 8 that keeps the photo's long side at least ``max_side`` pixels."""
    r = 1
    while r < 8 and max(view.width, view.height) / (2 * r) >= max_side:
        r *= 2
    return r


def read_reduced(view: View, factor: int) -> np.ndarray | None:
    """The photo at 1/factor of its size, (h, w, 3) uint8 RGB, or None if it cannot be read."""
    return photos.read_reduced(view, factor)


def sample_points(vertices: np.ndarray, faces: np.ndarray, candidates: ViewCandidates, areas: np.ndarray,
                  *, spacing_px: float, max_samples: int, max_level: int = 24) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sample points of every face seen by a photo.

    The lattice level n of a face is about its side in its best photo over ``spacing_px``
    (the low-resolution copy's pixels), lowered everywhere until the total is within
    ``max_samples``; every seen face keeps at least its centroid.

    Returns:
        face: (S,) int64; points: (S, 3) scene frame; spacing: (S,) scene units between the
        face's samples (its side length for a centroid).
    """
    seen = np.flatnonzero(candidates.view[:, 0] >= 0)
    side_px = np.sqrt(np.maximum(areas[seen], 0.0)) * candidates.pixels_per_unit[seen, 0]
    level = np.clip(np.floor(side_px / spacing_px), 1, max_level).astype(np.int64)
    while (level ** 2).sum() > max_samples and level.max() > 1:
        level = np.maximum(1, level * 3 // 4)
    if len(seen) > max_samples:  # even centroids exceed the budget: every m-th face
        seen, level = seen[:: -(-len(seen) // max_samples)], level[:: -(-len(seen) // max_samples)]
    faces_out, points_out, spacing_out = [], [], []
    side = np.sqrt(np.maximum(areas, 0.0))
    levels = np.flatnonzero(np.bincount(level, minlength=1)).tolist()
    columns = [np.ascontiguousarray(vertices[:, d]) for d in range(3)]
    for n in levels:
        sel = seen[level == n] if len(levels) > 1 else seen
        bary = lattice_barycentrics(n)
        # sum_k bary[s, k] corner_k, in the order of np.einsum("sk,fkd->fsd") (the same
        # values), from 1-D gathers of the corners' coordinate columns.
        pts = np.empty((len(sel), len(bary), 3))
        corner = [faces[sel, k] for k in range(3)]
        for d, col in enumerate(columns):
            c = [col[corner[k]][:, None] for k in range(3)]
            pts[:, :, d] = bary[:, 0] * c[0] + bary[:, 1] * c[1] + bary[:, 2] * c[2]
        faces_out.append(np.repeat(sel, len(bary)))
        points_out.append(pts.reshape(-1, 3))
        spacing_out.append(np.repeat(side[sel] / n, len(bary)))
    if not faces_out:
        return np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros(0)
    if len(faces_out) == 1:  # one level: already face-major
        return faces_out[0], points_out[0], spacing_out[0]
    face = np.concatenate(faces_out)
    order = np.argsort(face, kind="stable")  # deterministic, face-major
    return face[order], np.concatenate(points_out)[order], np.concatenate(spacing_out)[order]


def sample_face_colours(views: list[View], depth_maps: list[DepthMap], vertices: np.ndarray, faces: np.ndarray,
                        areas: np.ndarray, candidates: ViewCandidates, *, depth_tolerance: float = 0.01,
                        max_side: int = 1000, spacing_px: float = 6.0, blur_px: float = 1.5,
                        max_samples: int = 1_500_000, threads: int | None = 1) -> FaceColours:
    """Read the colour of every face's sample points in each of its candidate photos.

    Args:
        views, depth_maps: the photos and their depth maps (visibility.py).
        vertices: (V, 3), faces: (F, 3), areas: (F,) scene units^2; candidates: from select_views.
        max_side: photos are read at 1/2, 1/4 or 1/8 size while their long side stays >= this.
        spacing_px: target distance of a face's samples in its best photo's reduced copy, pixels.
        blur_px: the common footprint is this many reduced pixels of the face's coarsest
            candidate photo (and at least half the sample spacing), in scene units for all.
        max_samples: budget of sample points.
        threads: photos sampled at once (None: all cores); the result does not depend on it.
    """
    K = candidates.view.shape[1]
    face, points, spacing = sample_points(vertices, faces, candidates, areas, spacing_px=spacing_px,
                                          max_samples=max_samples)
    colour = np.full((len(face), K, 3), np.nan, dtype=np.float32)
    if len(face) == 0:
        return FaceColours(face=face, colour=colour, n_faces=len(faces))
    cand = candidates.view[face]  # (S, K)
    ppu = candidates.pixels_per_unit[face].astype(np.float64)
    # World footprint: blur_px reduced pixels of the coarsest candidate; the reduction factor is
    # per photo, so the footprint is set with the largest factor of the run.
    factors = np.array([reduction_factor(v, max_side) for v in views])
    ppu_min = np.full(len(face), np.inf)  # the smallest over the candidates, column by column
    for k in range(K):
        np.minimum(ppu_min, np.where(cand[:, k] >= 0, ppu[:, k], np.inf), out=ppu_min)
    radius = np.maximum(blur_px * factors.max() / np.maximum(ppu_min, 1e-12), 0.5 * spacing)
    entries_of_photo = entries_of(cand.ravel(), len(views))
    ppu_flat, colour_flat = ppu.ravel(), colour.reshape(-1, 3)  # views: entry s K + k

    def sample_photo(v: int):
        entries = entries_of_photo(v)  # the photo's (sample, candidate) entries (few photos: on its thread)
        if len(entries) == 0:
            return None
        rows = entries // K
        image = read_reduced(views[v], int(factors[v]))
        if image is None:
            log.debug("face colours: %s cannot be read; skipped", views[v].name)
            return None
        vis, uv = points_visible(views[v], depth_maps[v], points[rows], depth_tolerance)
        entries, rows, uv = entries[vis], rows[vis], uv[vis]
        pyramid = build_pyramid(image)
        foot = radius[rows] * ppu_flat[entries] / factors[v]  # (flat gathers: entry s K + k)
        return entries, sample_trilinear(pyramid, uv / factors[v], foot)

    # Photos are read and sampled on threads (decoding and remapping release the GIL), at most
    # a few in memory at once; their samples are stored in photo order.
    with Progress(len(views), "photos sampled", "photo") as bar:
        for v, result in enumerate(thread_map(sample_photo, range(len(views)), threads)):
            n = 0
            if result is not None:
                entries, values = result
                colour_flat[entries] = values
                n = len(entries)
            bar.step("  colour samples %d/%d: %s, %d samples", v + 1, len(views), views[v].name, n)
    return FaceColours(face=face, colour=colour, n_faces=len(faces))
