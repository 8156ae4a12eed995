"""Filling the texels of a chart that no photo paints, from the chart's own painted texels.

``smooth`` (default): a membrane. The unpainted texels of a chart take the harmonic
interpolation of its painted texels around them: the discrete Laplace equation over the
4-neighbourhood, restricted to texels of the same chart (so neighbouring charts in the page,
which are unrelated surfaces, never bleed in), with the painted neighbours as boundary values.
It is smooth inside the hole, invents no structure (no streaks, no staircases) and meets the
painted texels at their colours. Solved by a two-grid method: the Galerkin system on cells of
COARSE x COARSE texels (SuperLU) gives the start and the corrections of CYCLES cycles of Jacobi
sweeps at full resolution. On the building scene (164k holes) it is within 3 levels of the
exact membrane (SuperLU on the full system: mean 0.10) in 0.15 CPU s; the former coarse start and
32 plain sweeps were within 21 (mean 0.63) in 0.22 s.

``flat``: every connected hole takes the mean colour of the painted texels around it.

Holes with no painted texel of their chart around them (a chart whose faces no photo sees at all)
are left to the caller (baking gives such charts one flat colour).
"""

from __future__ import annotations

import cv2
import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import splu

COARSE = 4  # texels: the coarse grid's cells are COARSE x COARSE texels of one hole
CYCLES = 3  # two-grid cycles after the coarse start
SWEEPS = 3  # Jacobi sweeps before and after each coarse correction


def _neighbours(hole_lin: np.ndarray, chart_map: np.ndarray, width: int) -> np.ndarray:
    """(4, n) linear index of each hole texel's 4 neighbours in the same chart, -1 where none."""
    n_texels = chart_map.size
    x = hole_lin % width
    chart = chart_map[hole_lin]
    out = np.full((4, len(hole_lin)), -1, dtype=np.int64)
    for d, (step, ok) in enumerate(((-1, x > 0), (1, x < width - 1), (-width, hole_lin >= width),
                                    (width, hole_lin < n_texels - width))):
        nb = np.where(ok, hole_lin + step, 0)
        same = ok & (chart_map[nb] == chart)
        out[d, same] = nb[same]
    return out


def fill_holes(page: np.ndarray, chart_map: np.ndarray, holes: np.ndarray, mode: str = "smooth") -> np.ndarray:
    """Fill the hole texels of every chart from the chart's painted texels (in place), on one
    thread (one system: the same result for every thread count).

    Args:
        page: (H, W, 3) uint8 colours; painted texels hold their colours.
        chart_map: (H * W,) int32 chart of every texel, -1 outside charts. Chart texels that are
            not holes count as painted.
        holes: (M,) linear indices (y * W + x) of the texels to fill, ascending.
        mode: "smooth" (membrane) or "flat" (mean of the painted texels around each hole).

    Returns:
        (M,) bool: the holes that had no painted texel of their chart around them (not filled).
    """
    height, width = page.shape[:2]
    flat = page.reshape(-1, 3)
    n = len(holes)
    if n == 0:
        return np.zeros(0, dtype=bool)
    position = np.full(chart_map.size, -1, dtype=np.int32)
    position[holes] = np.arange(n, dtype=np.int32)
    nb = _neighbours(holes, chart_map, width)
    j = np.where(nb >= 0, position[np.maximum(nb, 0)], -1)  # (4, n) neighbour's hole index
    inner = (nb >= 0) & (j >= 0)
    boundary = (nb >= 0) & (j < 0)
    rhs = np.zeros((n, 3))
    for d in range(4):
        rhs[boundary[d]] += flat[nb[d, boundary[d]]]
    n_boundary = boundary.sum(axis=0)
    graph = _hole_graph(j, inner)
    n_comp, comp = connected_components(graph, directed=False)
    anchored = np.bincount(comp, n_boundary, n_comp) > 0
    solve = anchored[comp]
    if mode == "flat":
        total = np.stack([np.bincount(comp, rhs[:, c], n_comp) for c in range(3)], axis=1)
        values = (total / np.maximum(np.bincount(comp, n_boundary, n_comp), 1)[:, None])[comp]
    else:
        degree = (nb >= 0).sum(axis=0).astype(np.float64)
        values = np.zeros((n, 3))
        idx = np.flatnonzero(solve)
        if len(idx):
            values[idx] = _two_grid(idx, holes, width, comp, graph, degree, rhs)
    keep = np.flatnonzero(solve)
    flat[holes[keep]] = np.clip(np.rint(values[keep]), 0, 255).astype(np.uint8)
    return ~solve


def _hole_graph(j: np.ndarray, inner: np.ndarray) -> sp.csr_matrix:
    """(n, n) hole-to-hole adjacency (ones) from the (4, n) neighbour hole indices ``j`` where
    ``inner``, built as CSR directly: the holes are in raster order, so a texel's neighbours up,
    left, right, down (rows 2, 0, 1, 3 of ``j``) come in ascending order, the sorted indices a
    COO-to-CSR conversion would give (and the same order of the sums in the sweeps)."""
    order = (2, 0, 1, 3)
    jt = j[order, :].T  # (n, 4)
    ok = inner[order, :].T
    indptr = np.zeros(len(jt) + 1, dtype=np.int32)
    np.cumsum(ok.sum(axis=1), out=indptr[1:])
    indices = jt[ok].astype(np.int32)
    n = len(jt)
    return sp.csr_matrix((np.ones(len(indices)), indices, indptr), shape=(n, n))


def _two_grid(idx: np.ndarray, holes: np.ndarray, width: int, comp: np.ndarray, graph: sp.csr_matrix,
              degree: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """The membrane ``A x = rhs`` (A = diag(degree) - hole adjacency ``graph``) on the anchored
    holes ``idx`` (whole components), (len(idx), 3) float: a two-grid solve. Coarse space: the
    cells of COARSE x COARSE texels of one hole component (piecewise constant prolongation P,
    Galerkin matrix P^T A P factored once by SuperLU). Start from the coarse solution, then
    CYCLES times: SWEEPS Jacobi sweeps, the coarse correction of the residual, SWEEPS sweeps.
    One fixed sequence of operations on one system: the same for every thread count."""
    lin = holes[idx]
    x, y = lin % width, lin // width
    stride = width // COARSE + 2
    key = (comp[idx].astype(np.int64) * stride + y // COARSE) * stride + x // COARSE
    cells, cell = np.unique(key, return_inverse=True)
    m = len(idx)
    P = sp.csr_matrix((np.ones(m), cell.astype(np.int64), np.arange(m + 1)), shape=(m, len(cells)))
    G = graph if m == graph.shape[0] else _principal_submatrix(graph, idx)
    A = (sp.diags(degree[idx]) - G).tocsr()
    lu = splu((P.T @ A @ P).tocsc(), permc_spec="MMD_AT_PLUS_A")
    b = rhs[idx]
    x = P @ lu.solve(P.T @ b)
    b32 = b.astype(np.float32)
    inv = (1.0 / degree[idx]).astype(np.float32)[:, None]
    G32 = G.astype(np.float32)
    x = x.astype(np.float32)
    for _ in range(CYCLES):
        for _ in range(SWEEPS):
            x = (b32 + G32 @ x) * inv
        x = x + (P @ lu.solve(P.T @ (b - A @ x.astype(np.float64)))).astype(np.float32)
        for _ in range(SWEEPS):
            x = (b32 + G32 @ x) * inv
    return x


def _principal_submatrix(graph: sp.csr_matrix, idx: np.ndarray) -> sp.csr_matrix:
    """``graph[idx][:, idx]`` for ascending ``idx`` made of whole connected components (so
    every neighbour of a kept row is kept): the rows, their column indices renumbered (still
    ascending), with no search of the columns."""
    rows = graph[idx]
    position = np.full(graph.shape[1], -1, dtype=np.int32)
    position[idx] = np.arange(len(idx), dtype=np.int32)
    return sp.csr_matrix((rows.data, position[rows.indices], rows.indptr), shape=(len(idx), len(idx)))


def nearest_known(known: np.ndarray) -> np.ndarray:
    """(H, W) int32 label of the known texel nearest each texel of ``known`` (H, W) bool: 1 + its
    index among the known texels in raster order (OpenCV's distance transform, DIST_LABEL_PIXEL).
    It depends on the mask only, so it can be computed while the colours are still being made."""
    _, label = cv2.distanceTransformWithLabels((~known).astype(np.uint8), cv2.DIST_L2, 3,
                                               labelType=cv2.DIST_LABEL_PIXEL)
    return label


def fill_outward(page: np.ndarray, known: np.ndarray, label: np.ndarray | None = None) -> np.ndarray:
    """Give every texel not ``known`` (H, W) bool the colour of the nearest known texel.

    The gutters around the charts (and everything beyond them) thus continue the charts' border
    colours outward, so bilinear filtering and mipmaps never read an empty texel. One call of
    OpenCV's distance transform with labels (:func:`nearest_known`, or its result ``label``
    computed beforehand) for a whole page.

    Args:
        page: (H, W, 3) uint8 colours (anything where not known).
    """
    if known.all():
        return page
    if not known.any():
        return np.zeros_like(page)
    if label is None:
        label = nearest_known(known)
    # Texels moved as 4-byte words (RGBA): one gather instead of three; entry 0 of the table
    # stands for label 0, which the transform never gives.
    words = cv2.cvtColor(page, cv2.COLOR_RGB2RGBA).view(np.uint32).reshape(-1)
    table = np.zeros(int(np.count_nonzero(known)) + 1, dtype=np.uint32)
    table[1:] = words[known.reshape(-1)]
    out = np.take(table, label.reshape(-1)).view(np.uint8)
    return cv2.cvtColor(out.reshape(page.shape[0], page.shape[1], 4), cv2.COLOR_RGBA2RGB)
