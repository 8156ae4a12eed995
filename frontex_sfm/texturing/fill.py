"""Filling the texels of a chart that no photo paints, from the chart's own painted texels.

``smooth`` (default): a membrane. The unpainted texels of a chart take the harmonic
interpolation of its painted texels around them: the discrete Laplace equation over the
4-neighbourhood, restricted to texels of the same chart (so neighbouring charts in the page,
which are unrelated surfaces, never bleed in), with the painted neighbours as boundary values.
It is smooth inside the hole, invents no structure (no streaks, no staircases) and meets the
painted texels at their colours. Thin holes (every texel within THIN texels of the hole's border,
e.g. the bands along silhouettes) are relaxed by JACOBI_STEPS Jacobi sweeps, the others solved
on a grid COARSE times coarser (SuperLU), interpolated and relaxed at full resolution.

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

from .parallel import resolve_threads, thread_map

THIN = 3  # texels: holes no deeper than this are relaxed, not solved
JACOBI_STEPS = 24  # sweeps for thin holes (error x ~0.7 per sweep at depth 3: 1e-4 after 24)
COARSE = 4  # thick holes: the membrane solved on cells of COARSE x COARSE texels first
FINE_STEPS = 32  # then Jacobi sweeps at full resolution (about 2 COARSE^2)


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


def fill_holes(page: np.ndarray, chart_map: np.ndarray, holes: np.ndarray, mode: str = "smooth",
               threads: int | None = 1) -> np.ndarray:
    """Fill the hole texels of every chart from the chart's painted texels (in place).

    Args:
        page: (H, W, 3) uint8 colours; painted texels hold their colours.
        chart_map: (H * W,) int32 chart of every texel, -1 outside charts. Chart texels that are
            not holes count as painted.
        holes: (M,) linear indices (y * W + x) of the texels to fill, ascending.
        mode: "smooth" (membrane) or "flat" (mean of the painted texels around each hole).
        threads: for the sweeps (the result is the same for every count).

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
        # A hole is thick when THIN erosions (a texel survives when its 4 neighbours in the chart
        # are holes that survived) leave some of it.
        alive = np.ones(n + 1, dtype=bool)
        alive[n] = False
        jn = np.where(inner, j, n)
        for _ in range(THIN):
            alive[:n] = alive[jn].all(axis=0)
        thick = np.bincount(comp, alive[:n], n_comp)[comp] > 0
        degree = (nb >= 0).sum(axis=0).astype(np.float64)
        # Start: the mean of each texel's painted neighbours, else of its hole's border; thick
        # holes from the coarse solution. Then Jacobi sweeps over all of them together.
        total = np.stack([np.bincount(comp, rhs[:, c], n_comp) for c in range(3)], axis=1)
        comp_mean = total / np.maximum(np.bincount(comp, n_boundary, n_comp), 1)[:, None]
        values = np.where(n_boundary[:, None] > 0, rhs / np.maximum(n_boundary, 1)[:, None], comp_mean[comp])
        thick_idx = np.flatnonzero(solve & thick)
        if len(thick_idx):
            values[thick_idx] = _two_grid(thick_idx, holes, width, comp, nb, boundary, flat)
        steps = JACOBI_STEPS if len(thick_idx) == 0 else FINE_STEPS
        # Holes of different components never meet: the sweeps run on groups of whole components
        # on the threads, each texel's sums the same as in one system.
        parts = _component_groups(np.flatnonzero(solve), comp, threads)
        for idx, x in zip(parts, thread_map(lambda idx: _relax(graph[idx][:, idx], rhs[idx], degree[idx], values[idx],
                                                                steps), parts, threads)):
            values[idx] = x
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


def _component_groups(idx: np.ndarray, comp: np.ndarray, threads: int | None) -> list[np.ndarray]:
    """``idx`` (ascending) cut into ``threads`` groups of whole components ``comp[idx]`` of about
    equal size (one group when small), each ascending."""
    n = resolve_threads(threads)
    if n == 1 or len(idx) < 20_000:
        return [idx]
    c = comp[idx]
    cum = np.cumsum(np.bincount(c))
    cuts = np.searchsorted(cum, cum[-1] * np.arange(1, n) / n)
    group = np.searchsorted(cuts, c, side="left")
    return [part for part in (idx[group == g] for g in range(n)) if len(part)]


def _relax(inner: sp.csr_matrix, rhs: np.ndarray, degree: np.ndarray, x: np.ndarray, steps: int) -> np.ndarray:
    """``steps`` Jacobi sweeps ``x <- (rhs + inner x) / degree`` of the membrane (inner: the
    hole-to-hole adjacency, rhs: the sum of the painted neighbours' colours)."""
    x = x.astype(np.float32)
    b = rhs.astype(np.float32)
    inv = (1.0 / degree).astype(np.float32)[:, None]
    inner = inner.astype(np.float32)
    for _ in range(steps):
        x = (b + inner @ x) * inv
    return x


def _two_grid(idx: np.ndarray, holes: np.ndarray, width: int, comp: np.ndarray, nb: np.ndarray,
              boundary: np.ndarray, flat: np.ndarray) -> np.ndarray:
    """The membrane on the thick holes ``idx`` (whole anchored components): solved exactly on a
    grid COARSE times coarser (cells of one hole component; a cell holding painted border texels
    is fixed at their mean), interpolated bilinearly (within the component), then relaxed by
    Jacobi sweeps at full resolution (by the caller), which settle the detail near the border.
    Returns the interpolated (n, 3) start values."""
    lin = holes[idx]
    # Fine texels: the holes, then their painted border texels (colour known).
    d_idx, h_idx = np.nonzero(boundary[:, idx])
    b_lin = nb[d_idx, idx[h_idx]]
    all_lin = np.concatenate([lin, b_lin])
    all_comp = np.concatenate([comp[idx], comp[idx[h_idx]]])
    x, y = all_lin % width, all_lin // width
    cx, cy = x // COARSE, y // COARSE
    key = (all_comp.astype(np.int64) * (width // COARSE + 2) + cy) * (width // COARSE + 2) + cx
    cells, cell = np.unique(key, return_inverse=True)
    n_cells = len(cells)
    is_b = np.zeros(len(all_lin), dtype=bool)
    is_b[len(lin):] = True
    n_fixed = np.bincount(cell, is_b, n_cells)
    fixed = n_fixed > 0
    colour = np.stack([np.bincount(cell[is_b], flat[b_lin, c].astype(np.float64), n_cells) for c in range(3)], axis=1)
    colour /= np.maximum(n_fixed, 1)[:, None]
    # Coarse 4-neighbourhood of cells of one component.
    rows, cols = [], []
    for step in (1, width // COARSE + 2):
        pos = np.searchsorted(cells, cells + step)
        ok = (pos < n_cells) & (cells[np.minimum(pos, n_cells - 1)] == cells + step)
        rows.append(np.flatnonzero(ok))
        cols.append(pos[ok])
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    G = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_cells, n_cells)).tocsr()
    G = G + G.T
    free = np.flatnonzero(~fixed)
    value = colour.copy()
    if len(free):
        A = (sp.diags(np.asarray(G.sum(axis=1)).ravel()[free]) - G[free][:, free]).tocsc()
        B = G[free][:, np.flatnonzero(fixed)] @ colour[fixed]
        value[free] = splu(A, permc_spec="MMD_AT_PLUS_A").solve(B)
    # Bilinear interpolation of the cell values at the hole texels (cells of the same component).
    fx = (x[:len(lin)] + 0.5) / COARSE - 0.5
    fy = (y[:len(lin)] + 0.5) / COARSE - 0.5
    x0, y0 = np.floor(fx).astype(np.int64), np.floor(fy).astype(np.int64)
    tx, ty = fx - x0, fy - y0
    base = all_comp[:len(lin)].astype(np.int64) * (width // COARSE + 2)
    acc = np.zeros((len(lin), 3))
    wsum = np.zeros(len(lin))
    for ox, oy, wgt in ((0, 0, (1 - tx) * (1 - ty)), (1, 0, tx * (1 - ty)), (0, 1, (1 - tx) * ty), (1, 1, tx * ty)):
        k = (base + y0 + oy) * (width // COARSE + 2) + x0 + ox
        pos = np.minimum(np.searchsorted(cells, k), n_cells - 1)
        ok = (cells[pos] == k) & (x0 + ox >= 0) & (y0 + oy >= 0)
        wk = np.where(ok, wgt, 0.0) + 1e-9 * ok
        acc += wk[:, None] * value[pos]
        wsum += wk
    return np.where(wsum[:, None] > 0, acc / np.maximum(wsum, 1e-300)[:, None], value[cell[:len(lin)]])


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
