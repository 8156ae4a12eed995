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

Dense meshes (faces of a few photo pixels, which get their centroid alone) are read by patches
of faces instead (``patches``, superfaces.patch_faces): one sample per patch in every photo
that is a candidate of one of its faces, each face taking its patch's colours; a fraction of
the reads, and what the levelling and the seam costs compare is a patch's average colour.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .. import photos
from ..cameras.view import View
from ..progress import Progress, log
from .grouping import entries_of, group_keys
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
        entries: for colours read by patches (sample_face_colours with ``patches``), a
            :class:`PatchEntries`, of which ``colour`` is the gather; else None.
    """

    face: np.ndarray
    colour: np.ndarray
    n_faces: int
    entries: "PatchEntries | None" = None

    def level(self, correction, view: np.ndarray, threads: int | None = 1) -> np.ndarray:
        """``correction.apply_candidates(self.colour, view, threads)`` (levelling.ColourCorrection)
        for the candidates ``view`` (S, K) the colours were read from: with ``entries``, each
        (patch, photo) entry is levelled once (:meth:`PatchEntries.level`) and gathered (the
        same values)."""
        if self.entries is None:
            return correction.apply_candidates(self.colour, view, threads=threads)
        return self.gather(self.entries.level(correction, threads))

    def gather(self, table: np.ndarray) -> np.ndarray:
        """(S, K, 3) colours of the face samples from a table (N + 1, 3) of the patch entries."""
        out = table[self.entries.inverse].reshape(self.n_faces, -1, 3)
        return out if len(self.face) == self.n_faces else out[self.face]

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


@dataclass
class PatchEntries:
    """The (patch, photo) entries of colours read by patches, sorted by patch, then photo.

    Attributes:
        owner: (N,) patch of each entry; photo: (N,) its photo.
        table: (N + 1, 3) float32 colour of each entry (NaN: not seen; the last row: NaN, no photo).
        inverse: (F K,) the entry of every (face, candidate) pair (N: no photo), row-major.
    """

    owner: np.ndarray
    photo: np.ndarray
    table: np.ndarray
    inverse: np.ndarray

    def level(self, correction, threads: int | None = 1) -> np.ndarray:
        """The table levelled by ``correction`` (levelling.ColourCorrection), each entry in its photo."""
        t = self.table
        return np.concatenate([correction.apply_candidates(t[:-1, None, :], self.photo[:, None],
                                                           threads=threads)[:, 0], t[-1:]])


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


DENSE_SHARE = 0.9  # colours by patches where at least this share of the seen faces is dense


def dense_faces(areas: np.ndarray, candidates: ViewCandidates, spacing_px: float = 6.0) -> bool:
    """Whether the faces are small in their photos, so that sample_points gives most of them their
    centroid alone (a side under 2 ``spacing_px`` photo pixels in the best photo, for DENSE_SHARE
    of the seen faces): there a patch's sample loses no detail that the face samples would read
    (relief: median side 1.8 px, object 3.3 px); larger faces keep their face samples."""
    seen = np.flatnonzero(candidates.view[:, 0] >= 0)
    if len(seen) == 0:
        return False
    side_px = np.sqrt(np.maximum(areas[seen], 0.0)) * candidates.pixels_per_unit[seen, 0]
    return bool(np.count_nonzero(side_px < 2 * spacing_px) >= DENSE_SHARE * len(seen))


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
                        max_samples: int = 1_500_000, threads: int | None = 1,
                        patches: Callable[[], np.ndarray | None] | None = None,
                        patch_max_side: int = 1000) -> FaceColours:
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
        patches: for dense meshes, returns the (F,) patch of every face (superfaces.patch_faces)
            or None; called once, after the first photo is decoded (so it may wait for the
            thread that computes them). With patches, each patch is read once in every photo
            that is a candidate of one of its faces, at one point with a footprint of the
            patch's size (:func:`_patch_samples`), and every face takes its patch's colours in
            its own candidate photos (one sample per face, ``face`` = the seen faces). On a mesh
            whose faces cover a few photo pixels each this reads a fraction of the entries
            (relief: 0.24 M instead of 1.6 M); a patch's average colour is what the levelling
            and the seam costs compare between photos.
        patch_max_side: ``max_side`` of the patch samples. Their footprints of several photo
            pixels would do with 500 (relief and object then decode at 1/2: seams 0.15 CPU s
            less on object, PSNR the same), but the full-size decodes that the seam steps make
            are kept for baking (photos.py), which would then decode them again.
    """
    K = candidates.view.shape[1]
    # World footprint: blur_px reduced pixels of the coarsest candidate; the reduction factor is
    # per photo, so the footprint is set with the largest factor of the run.
    face_factors = np.array([reduction_factor(v, max_side) for v in views], dtype=np.int64)
    patch_factors = np.array([reduction_factor(v, patch_max_side) for v in views], dtype=np.int64)
    lock = threading.Lock()
    shared: dict = {}

    def setup() -> _Samples:
        with lock:
            if not shared:
                patch = None if patches is None else patches()
                if patch is None:
                    shared["s"] = _face_samples(vertices, faces, areas, candidates, len(views),
                                                int(face_factors.max(initial=1)), spacing_px=spacing_px,
                                                blur_px=blur_px, max_samples=max_samples)
                    shared["factors"] = face_factors
                else:
                    shared["s"] = _patch_samples(vertices, faces, areas, candidates, patch, len(views),
                                                 int(patch_factors.max(initial=1)), blur_px)
                    shared["factors"] = patch_factors
        return shared["s"]

    def sample_photo(v: int):
        if patches is None:
            s = setup()
            entries = s.entries_of(v)  # the photo's entries (few photos: on its thread)
            if len(entries) == 0:
                return None
            image = read_reduced(views[v], int(face_factors[v]))
        else:  # the patches may still be on their way: decode first
            image = read_reduced(views[v], int(patch_factors[v]))
            s = setup()
            entries = s.entries_of(v)
            if len(entries) == 0:
                return None
            if shared["factors"][v] != patch_factors[v]:  # no patches after all: face samples
                image = read_reduced(views[v], int(face_factors[v]))
        factors = shared["factors"]
        if image is None:
            log.debug("face colours: %s cannot be read; skipped", views[v].name)
            return None
        rows = entries // K if s.owner is None else s.owner[entries]
        vis, uv = points_visible(views[v], depth_maps[v], s.points[rows], depth_tolerance)
        entries, rows, uv = entries[vis], rows[vis], uv[vis]
        pyramid = build_pyramid(image)
        foot = s.radius[rows] * s.ppu[entries] / factors[v]  # (flat gathers)
        return entries, sample_trilinear(pyramid, uv / factors[v], foot)

    # Photos are read and sampled on threads (decoding and remapping release the GIL), at most
    # a few in memory at once; their samples are stored in photo order.
    with Progress(len(views), "photos sampled", "photo") as bar:
        for v, result in enumerate(thread_map(sample_photo, range(len(views)), threads)):
            n = 0
            if result is not None:
                entries, values = result
                shared["s"].table[entries] = values
                n = len(entries)
            bar.step("  colour samples %d/%d: %s, %d samples", v + 1, len(views), views[v].name, n)
    return setup().colours(candidates)


@dataclass
class _Samples:
    """The sample points of :func:`sample_face_colours` and their entries (a point read in one
    photo), which the photos fill in.

    Attributes:
        points: (P, 3) scene frame; radius: (P,) scene units, each point's footprint.
        photo: (N,) photo of each entry (-1: none); owner: (N,) its point, or None for the
            face samples, whose entry s K + k is point s in candidate k.
        ppu: (N,) photo pixels per scene unit of each entry.
        table: (N + 1, 3) float32 colours of the entries (NaN: not read; the last: no photo).
        face: (S,) face of each face sample; inverse: (F K,) the entry of every (face,
            candidate) pair for the patch samples (the last row: no photo), else None.
    """

    points: np.ndarray
    radius: np.ndarray
    photo: np.ndarray
    owner: np.ndarray | None
    ppu: np.ndarray
    table: np.ndarray
    face: np.ndarray
    inverse: np.ndarray | None
    n_photos: int

    def __post_init__(self):
        self.entries_of = entries_of(self.photo, self.n_photos)

    def colours(self, candidates: ViewCandidates) -> FaceColours:
        F, K = candidates.view.shape
        if self.inverse is None:
            return FaceColours(face=self.face, colour=self.table[:-1].reshape(len(self.face), K, 3), n_faces=F)
        colour = self.table[self.inverse].reshape(F, K, 3)
        return FaceColours(face=self.face, colour=colour if len(self.face) == F else colour[self.face], n_faces=F,
                           entries=PatchEntries(owner=self.owner, photo=self.photo, table=self.table,
                                                inverse=self.inverse))


def _face_samples(vertices: np.ndarray, faces: np.ndarray, areas: np.ndarray, candidates: ViewCandidates,
                  n_photos: int, max_factor: int, *, spacing_px: float, blur_px: float, max_samples: int) -> _Samples:
    """The sample points of every face (:func:`sample_points`) and their entries: point s in
    each candidate photo k of its face (entry s K + k)."""
    K = candidates.view.shape[1]
    face, points, spacing = sample_points(vertices, faces, candidates, areas, spacing_px=spacing_px,
                                          max_samples=max_samples)
    cand = candidates.view[face]  # (S, K)
    ppu = candidates.pixels_per_unit[face].astype(np.float64)
    ppu_min = np.full(len(face), np.inf)  # the smallest over the candidates, column by column
    for k in range(K):
        np.minimum(ppu_min, np.where(cand[:, k] >= 0, ppu[:, k], np.inf), out=ppu_min)
    radius = np.maximum(blur_px * max_factor / np.maximum(ppu_min, 1e-12), 0.5 * spacing)
    return _Samples(points=points, radius=radius, photo=cand.ravel(), owner=None, ppu=ppu.ravel(),
                    table=np.full((len(face) * K + 1, 3), np.nan, dtype=np.float32), face=face, inverse=None,
                    n_photos=n_photos)


def _patch_samples(vertices: np.ndarray, faces: np.ndarray, areas: np.ndarray, candidates: ViewCandidates,
                   patch: np.ndarray, n_photos: int, max_factor: int, blur_px: float) -> _Samples:
    """The sample of every patch: the centroid of its face nearest to the mean of its faces'
    centroids (ties: the lower face index), read with a footprint of half the patch's size (the
    square root of its area) and at least ``blur_px`` reduced pixels of its coarsest photo; its
    entries are the distinct (patch, photo) pairs of its faces' candidates, each with the mean
    pixels per unit of those faces."""
    F, K = candidates.view.shape
    n_patch = int(patch.max()) + 1 if F else 0
    cols = [np.ascontiguousarray(vertices[:, d]) for d in range(3)]
    centroid = np.stack([(cols[d][faces[:, 0]] + cols[d][faces[:, 1]] + cols[d][faces[:, 2]]) / 3.0
                         for d in range(3)], axis=1)
    count = np.bincount(patch, minlength=n_patch)
    mean = np.stack([np.bincount(patch, weights=centroid[:, d], minlength=n_patch) for d in range(3)], axis=1)
    mean /= np.maximum(count, 1)[:, None]
    d2 = ((centroid - mean[patch]) ** 2).sum(axis=1)
    nearest = np.full(n_patch, np.inf)
    np.minimum.at(nearest, patch, d2)
    tied = np.flatnonzero(d2 == nearest[patch])
    rep = np.full(n_patch, F - 1, dtype=np.int64)
    np.minimum.at(rep, patch[tied], tied)
    points = centroid[rep]
    # Entries: the distinct (patch, photo) of the faces' candidates; the spare key past the rest
    # collects the pairs without a photo.
    view = candidates.view
    spare = n_patch * n_photos
    key = np.where(view >= 0, patch[:, None] * n_photos + view, spare).ravel()
    keys, inverse = group_keys(key, spare + 1)
    n_keys = len(keys) - 1 if len(keys) and keys[-1] == spare else len(keys)
    inverse = np.where(inverse < n_keys, inverse, n_keys)
    owner, photo = keys[:n_keys] // n_photos, keys[:n_keys] % n_photos
    has = view.ravel() >= 0
    n = np.bincount(inverse, weights=has, minlength=n_keys + 1)[:n_keys]
    ppu = np.bincount(inverse, weights=np.where(has, candidates.pixels_per_unit.ravel(), 0.0),
                      minlength=n_keys + 1)[:n_keys] / np.maximum(n, 1)
    ppu_min = np.full(n_patch, np.inf)
    np.minimum.at(ppu_min, owner, ppu)
    size = np.sqrt(np.maximum(np.bincount(patch, weights=areas, minlength=n_patch), 0.0))
    radius = np.maximum(blur_px * max_factor / np.maximum(ppu_min, 1e-12), 0.5 * size)
    return _Samples(points=points, radius=radius, photo=photo, owner=owner, ppu=ppu,
                    table=np.full((n_keys + 1, 3), np.nan, dtype=np.float32),
                    face=np.flatnonzero(view[:, 0] >= 0), inverse=inverse, n_photos=n_photos)
