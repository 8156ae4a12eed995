"""Seam-aware view selection: the photo of every face by graph-cut energy minimisation.

A labelling ``l`` (one photo per face, among the face's candidates, which all see it) minimises

    E(l) = sum_f D_f(l_f) + sum_{(f, g) adjacent} V_fg(l_f, l_g)

* Data term ``D_f(l) = s_f,best - s_f(l)``: the view score lost (view_selection.py: the face's
  visible pixel area times foreshortening and border factors, photo pixels^2) against the
  face's best photo. Only candidates with a positive score can be chosen, so a photo that does
  not see a face (occluded, behind, outside) never paints it.
* Smoothness ``V_fg(a, b) = seam_cost * L_fg * (1 + min(d_ab / colour_scale, 4))`` for a != b,
  0 for a == b: ``L_fg`` the shared edge's length in photo pixels (its 3D length times the
  faces' best pixels per unit), ``d_ab`` the largest channel difference between the (levelled)
  colours photos a and b show along the edge (the two faces' mean colours in each photo), so a
  seam costs more where the two photos look different there. V is a metric (a Potts term plus
  a truncated distance), as alpha-expansion needs.

Minimised by alpha-expansion (Boykov, Veksler, Zabih 2001) starting from the per-face best photo:
each move lets every face that has photo alpha among its candidates switch to alpha, solved
exactly as one s-t min cut (PyMaxflow); moves for every photo, repeated until no move lowers
E (or ``max_cycles``). E never increases, and the result is within a factor 2 x (max V / min
non-zero V) of the optimum.
"""

from __future__ import annotations

import functools

import maxflow
import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .adjacency import face_adjacency_edges
from .grouping import sorted_entries, unique_sorted
from .parallel import in_background, thread_map
from .superfaces import build_superfaces, cell_keys, patch_faces
from ..progress import log
from .view_selection import ViewCandidates

COLOUR_CAP = 4.0  # the colour factor of the smoothness term is truncated here (keeps V a metric)


def shared_edges(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Adjacent face pairs and the 3D length of the edge they share.

    Returns:
        pairs: (E, 2) int64 face indices; length: (E,) float64 scene units.
    """
    pairs, edge = face_adjacency_edges(faces)
    # Per coordinate column (1-D gathers), summed in the order np.linalg.norm sums.
    a, b = edge[:, 0], edge[:, 1]
    d2 = np.zeros(len(edge))
    for k in range(3):
        col = np.ascontiguousarray(vertices[:, k])
        d = col[a] - col[b]
        d2 += d * d
    length = np.sqrt(d2)
    return pairs.astype(np.int64), length


class _Energy:
    """The terms of E for vectorised evaluation (see module docstring).

    Stored for the expansion moves' many lookups as contiguous columns (one-dimensional gathers
    are several times cheaper than gathers of (N, K) or (N, 3) rows): the candidate photos per
    column k, the face colours per channel, the two faces of every edge. Colours go around as
    tuples of three (N,) float64 channels."""

    def __init__(self, candidates: ViewCandidates, pairs: np.ndarray, edge_px: np.ndarray,
                 face_colour: np.ndarray | None, seam_cost: float, colour_scale: float):
        self.view = candidates.view
        self.K = self.view.shape[1]
        self._view_cols = [np.ascontiguousarray(self.view[:, k]) for k in range(self.K)]
        score = candidates.score.astype(np.float64)
        self.data = np.where(self.view >= 0, score[:, :1] - score, np.inf)  # (F, K)
        self._data_flat = np.ascontiguousarray(self.data).ravel()  # row f K + k
        self.pairs = pairs
        self._f = np.ascontiguousarray(pairs[:, 0])
        self._g = np.ascontiguousarray(pairs[:, 1])
        self.weight = seam_cost * edge_px  # (E,)
        self.colour = face_colour  # (F, K, 3) levelled face means per candidate, or None
        # Per channel (F K,) float64: a face's colour in its candidate column k is entry f K + k.
        self._channels = None if face_colour is None else tuple(
            np.ascontiguousarray(np.asarray(face_colour[:, :, c], dtype=np.float64)).ravel() for c in range(3))
        self.colour_scale = colour_scale
        self._photo_entries = None

    def photo_column(self, alpha: int) -> np.ndarray:
        """``column(None, alpha)`` for one photo alpha >= 0, and the faces that have it (sorted)
        with their flat entries f K + k: from one sort of all entries by photo (made on the first
        call), instead of K passes over all faces per photo."""
        if self._photo_entries is None:  # each photo's entries in face order
            flat = self.view.ravel()
            self._photo_entries = sorted_entries(flat, int(flat.max(initial=-1)) + 1)
        order, bounds = self._photo_entries
        out = np.full(len(self.view), -1, dtype=np.int64)
        if alpha + 1 >= len(bounds):
            return out, np.zeros(0, np.int64), np.zeros(0, np.int64)
        entries = order[bounds[alpha]:bounds[alpha + 1]]
        faces, k = np.divmod(entries, self.K)
        out[faces] = k
        return out, faces, entries

    def column(self, faces: np.ndarray | None, label) -> np.ndarray:
        """(N,) int64 candidate column k with ``view[f, k] == label`` of faces (N,) (None: all),
        -1 where the photo is not a candidate; ``label`` one photo or one per face."""
        n = len(self.view) if faces is None else len(faces)
        label = np.asarray(label)
        out = np.full(n, -1, dtype=np.int64)
        # Candidates of a face are distinct photos: at most one column matches.
        for k in range(self.K - 1, -1, -1):
            col = self._view_cols[k] if faces is None else self._view_cols[k][faces]
            out[col == label] = k
        out[np.broadcast_to(label < 0, out.shape)] = -1
        return out

    def colour_at(self, faces: np.ndarray, column: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Colour (three (N,) float64 channels) of faces (N,) in their candidate ``column`` (N,)
        (NaN: -1)."""
        index = faces * self.K + np.maximum(column, 0)
        missing = column < 0
        out = tuple(ch[index] for ch in self._channels)
        for ch in out:
            ch[missing] = np.nan
        return out

    def data_cost(self, faces: np.ndarray, label: np.ndarray) -> np.ndarray:
        """D_f(label_f) for faces (N,) and photos label (N,); inf where not a candidate."""
        k = self.column(faces, label)
        return np.where(k >= 0, self._data_flat[faces * self.K + np.maximum(k, 0)], np.inf)

    def edge_colour(self, edges: np.ndarray, label: np.ndarray) -> np.ndarray:
        """(N, 3) colour photo ``label`` shows along edges ``edges``: the mean of the two faces'
        colours in that photo where known; NaN if neither is."""
        f, g = self._f[edges], self._g[edges]
        return np.stack(_mean_known(self.colour_at(f, self.column(f, label)),
                                    self.colour_at(g, self.column(g, label))), axis=1)

    def smooth_cost(self, edges: np.ndarray, la: np.ndarray, lb: np.ndarray) -> np.ndarray:
        """V_fg(la, lb) for edges (N,) with labels la of the first face, lb of the second."""
        if self.colour is None:
            return self.smooth_from_colours(edges, la != lb, None, None)
        f, g = self._f[edges], self._g[edges]
        ca = _mean_known(self.colour_at(f, self.column(f, la)), self.colour_at(g, self.column(g, la)))
        cb = _mean_known(self.colour_at(f, self.column(f, lb)), self.colour_at(g, self.column(g, lb)))
        return self.smooth_from_colours(edges, la != lb, ca, cb)

    def smooth_from_colours(self, edges: np.ndarray, differ: np.ndarray, ca, cb) -> np.ndarray:
        """V_fg for edges (N,) whose two labels differ where ``differ`` (N,), from the colours
        (channel triples of (N,)) the two photos show along each edge (None without colours)."""
        if self.colour is None:
            return np.where(differ, self.weight[edges], 0.0)
        # Largest channel difference (NaN stays NaN).
        d = np.maximum(np.maximum(np.abs(ca[0] - cb[0]), np.abs(ca[1] - cb[1])), np.abs(ca[2] - cb[2]))
        # Unknown colour (neither face seen at its samples): the middle of the range.
        d = np.where(np.isfinite(d), np.minimum(d / self.colour_scale, COLOUR_CAP), COLOUR_CAP / 2)
        return np.where(differ, self.weight[edges] * (1.0 + d), 0.0)

    def total(self, label: np.ndarray) -> float:
        seen = label >= 0
        current = self.column(None, label)
        s = np.flatnonzero(seen)
        d = self._data_flat[s * self.K + current[s]].sum()
        f, g = self._f, self._g
        e = np.flatnonzero(seen[f] & seen[g] & (label[f] != label[g]))  # edges of equal photos cost 0
        f, g = f[e], g[e]
        lf, lg = label[f], label[g]
        differ = np.ones(len(e), dtype=bool)
        if self.colour is None:
            v = self.smooth_from_colours(e, differ, None, None)
        else:
            c_f = _mean_known(self.colour_at(f, current[f]), self.colour_at(g, self.column(g, lf)))
            c_g = _mean_known(self.colour_at(f, self.column(f, lg)), self.colour_at(g, current[g]))
            v = self.smooth_from_colours(e, differ, c_f, c_g)
        return float(d + v.sum())


def _mean_known(cf, cg):
    """Mean of two colours (channel triples of (N,)) where both are known, the known one where
    one is, NaN else (a colour is known or NaN in all three channels)."""
    only_g = np.isnan(cf[0])
    only_f = np.isnan(cg[0])
    return tuple(np.where(only_f, a, np.where(only_g, b, (a + b) / 2)) for a, b in zip(cf, cg))


def _label_colours(energy: _Energy, label: np.ndarray, current: np.ndarray, f: np.ndarray, h: np.ndarray):
    """The colours (channel triples) the labels of faces f and h show along the edges (f, h):
    photo label[f] and photo label[h], each the mean of the two faces' colours in it where known."""
    lf, lh = label[f], label[h]
    c_f = _mean_known(energy.colour_at(f, current[f]), energy.colour_at(h, energy.column(h, lf)))
    c_h = _mean_known(energy.colour_at(f, energy.column(f, lh)), energy.colour_at(h, current[h]))
    return c_f, c_h


class _EdgeColours:
    """The two label colours of every edge between seen faces (_label_colours), kept across the
    moves of one run: a move changes them only on the edges at the faces it switched, so those
    are recomputed (the same values as a fresh lookup) instead of every edge in every move."""

    def __init__(self, energy: _Energy, label: np.ndarray, current: np.ndarray, seen_edge: np.ndarray):
        self.energy = energy
        E = len(energy._f)
        self.c_f = tuple(np.full(E, np.nan) for _ in range(3))
        self.c_h = tuple(np.full(E, np.nan) for _ in range(3))
        self.seen = seen_edge
        # Edges at every face: both ends of the seen edges, grouped by face (CSR).
        seen = np.flatnonzero(seen_edge)
        ends = np.concatenate([energy._f[seen], energy._g[seen]])
        order = np.argsort(ends, kind="stable")
        self._edge_of = np.concatenate([seen, seen])[order]
        self._start = np.searchsorted(ends[order], np.arange(len(label) + 1))
        self.update(label, current, seen)

    def at(self, edges: np.ndarray):
        return tuple(ch[edges] for ch in self.c_f), tuple(ch[edges] for ch in self.c_h)

    def update(self, label: np.ndarray, current: np.ndarray, edges: np.ndarray) -> None:
        """Recompute the colours of ``edges`` (seen edges) for the labelling ``label``."""
        if len(edges) == 0:
            return
        c_f, c_h = _label_colours(self.energy, label, current, self.energy._f[edges], self.energy._g[edges])
        for dst, src in zip(self.c_f + self.c_h, c_f + c_h):
            dst[edges] = src

    def edges_at(self, faces: np.ndarray) -> np.ndarray:
        """The seen edges at ``faces`` (sorted, each once)."""
        start, stop = self._start[faces], self._start[faces + 1]
        n = stop - start
        if n.sum() == 0:
            return np.zeros(0, dtype=np.int64)
        offset = np.repeat(start - np.concatenate([[0], np.cumsum(n)[:-1]]), n)
        return unique_sorted(self._edge_of[offset + np.arange(int(n.sum()))])


def _expand(energy: _Energy, label: np.ndarray, alpha: int, free: np.ndarray | None = None,
            current: np.ndarray | None = None, seen_edge: np.ndarray | None = None,
            edge_colour: "_EdgeColours | None" = None) -> np.ndarray | None:
    """One alpha-expansion move: the new labelling, or None if no face switches. With ``free``
    (F,) bool only those faces may switch (the others keep their photo). ``current`` (F,): the
    candidate column of every face's label (energy.column(None, label)) and ``seen_edge`` (E,):
    both faces of the edge seen, if the caller keeps them; ``edge_colour``: the colours the two
    labels of every edge show along it (_EdgeColours, kept up to date with ``label``), if kept."""
    at_alpha, alpha_faces, alpha_entries = energy.photo_column(alpha)  # candidate column of alpha
    if current is None:
        current = energy.column(None, label)
    var_mask = (at_alpha >= 0) & (label != alpha) & (label >= 0)
    if free is not None:
        var_mask &= free
    var = np.flatnonzero(var_mask)
    if len(var) == 0:
        return None
    K = energy.K
    node = np.full(len(label), -1, dtype=np.int64)
    node[var] = np.arange(len(var))
    cur_var = current[var]
    cost0 = np.where(cur_var >= 0, energy._data_flat[var * K + np.maximum(cur_var, 0)], np.inf)  # keep
    cost1 = energy._data_flat[var * K + at_alpha[var]]  # switch to alpha
    # Edges with at least one variable end (both ends must be seen faces).
    pf, ph = energy._f, energy._g
    if seen_edge is None:
        seen_edge = (label[pf] >= 0) & (label[ph] >= 0)
    vf, vg = var_mask[pf], var_mask[ph]
    edges = np.flatnonzero(seen_edge & (vf | vg))
    f, h = pf[edges], ph[edges]
    lf, lh = label[f], label[h]
    # The three seam costs every such edge can take, V(lf, lh), V(lf, alpha) and V(alpha, lh),
    # from the colours photos lf, lh and alpha show along the edge, each looked up once.
    if energy.colour is not None:
        if edge_colour is not None:
            c_f, c_h = edge_colour.at(edges)
        else:
            c_f, c_h = _label_colours(energy, label, current, f, h)
        # Every face's colour in alpha (NaN: not a candidate), then gathered at both ends.
        face_a = []
        for ch in energy._channels:
            col = np.full(len(label), np.nan)
            col[alpha_faces] = ch[alpha_entries]
            face_a.append(col)
        c_a = _mean_known(tuple(col[f] for col in face_a), tuple(col[h] for col in face_a))
    else:
        c_f = c_h = c_a = None
    A = energy.smooth_from_colours(edges, lf != lh, c_f, c_h)
    B = energy.smooth_from_colours(edges, lf != alpha, c_f, c_a)
    C = energy.smooth_from_colours(edges, lh != alpha, c_a, c_h)
    vfe, vge = vf[edges], vg[edges]
    one = vfe ^ vge
    # One variable end: a unary term of that face.
    if one.any():
        f_is_var = vfe[one]
        v_face = np.where(f_is_var, f[one], h[one])
        np.add.at(cost0, node[v_face], A[one])
        np.add.at(cost1, node[v_face], np.where(f_is_var, C[one], B[one]))
    g = maxflow.Graph[float]()
    g.add_nodes(len(var))
    both = ~one
    if both.any():
        fb, hb, Ab, Cb = f[both], h[both], A[both], C[both]
        # E(x_f, x_h) = A + (C - A) x_f - C x_h + k (1 - x_f) x_h with k = B + C - A >= 0 for a
        # metric (clamped at 0 against rounding).
        k = np.maximum(B[both] + Cb - Ab, 0.0)
        np.add.at(cost1, node[fb], Cb - Ab)
        np.add.at(cost1, node[hb], -Cb)
        g.add_edges(node[fb], node[hb], k, np.zeros_like(k))
    m = np.minimum(cost0, cost1)
    ids = np.arange(len(var))
    # A node in the sink segment (x = 1, alpha) pays its source capacity.
    g.add_grid_tedges(ids, cost1 - m, cost0 - m)
    g.maxflow()
    switch = g.get_grid_segments(ids)
    if not switch.any():
        return None
    new = label.copy()
    new[var[switch]] = alpha
    return new


COARSE_MIN_FACES = 20_000  # from this many faces on, the graph is cut over patches first
PATCH_FACES = 16  # about this many faces per patch
BAND_RINGS = 3  # the face-level pass frees faces this many rings around the patch-level seams
# The face-level pass after a patch pass runs this many cycles of moves (the patch pass, and the
# band around the per-face best's seams, max_cycles): its start is the patch-level labelling, so
# a second cycle finds little (measured: relief 601 switches after 32,902, energy 1.6063e5
# instead of 1.6001e5, 0.15 CPU s less; object 38 faces, 3.3075e4 instead of 3.3057e4).
BAND_CYCLES = 1
# The patch pass runs this many cycles (at most max_cycles): the band pass after it moves the
# seams by single faces anyway, so a second patch cycle finds little (measured, relief: 334
# patch switches after 35,832; face-level energy +0.14 %, 1.7173e5 -> 1.7196e5, 0.10 CPU s less).
COARSE_CYCLES = 1
# The patch pass runs only where the per-face best is speckled: at least this share of the edges
# between seen faces has two different best photos. Where the best photos already form large
# regions the patches' start loses to them (measured: 1M-face vase, 0.7 % of edges, patch start
# 1.283e5 against 1.268e5 for the per-face best; 112k-face object, 1.9 %: 3.65e4 against 3.74e4;
# 400k-face relief, 20 %: 1.75e5 against 8.52e5), and the band around the best's own seams gives
# the same labels for a fraction of the time (1M faces: 0.45 s instead of 3.1 s).
COARSE_MIN_SEAM_SHARE = 0.01


def _seam_share(best: np.ndarray, pairs: np.ndarray) -> float:
    """Share of the edges between seen faces whose two faces have different photos ``best``."""
    seen_edge = (best[pairs[:, 0]] >= 0) & (best[pairs[:, 1]] >= 0)
    return float((seen_edge & (best[pairs[:, 0]] != best[pairs[:, 1]])).sum()) / max(int(seen_edge.sum()), 1)


def labelling_geometry(vertices: np.ndarray, faces: np.ndarray, best: np.ndarray | None = None,
                       coarse_min_faces: int = COARSE_MIN_FACES,
                       threads: int | None = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """What :func:`graphcut_labels` needs of the mesh alone, so a caller can compute it ahead
    (on a thread, while the colour samples are read): the shared edges (:func:`shared_edges`)
    and, where the labelling will run the patch pass for the per-face best photos ``best`` (F,)
    (None: wherever the mesh is large enough), the patches (superfaces.patch_faces), else None.
    graphcut_labels decides again from its own candidates and computes the patches if missing.
    ``threads`` > 1 (None: all cores): with ``best`` None, the patches' cells are found on a
    thread of their own while the shared edges are (the same result)."""
    key = None
    if best is None and len(faces) >= coarse_min_faces:
        key = in_background(cell_keys, vertices, faces, PATCH_FACES, threads=threads)
    pairs, length = shared_edges(vertices, faces)
    patch = None
    if len(faces) >= coarse_min_faces and (best is None or _seam_share(best, pairs) >= COARSE_MIN_SEAM_SHARE):
        patch = patch_faces(vertices, faces, pairs, PATCH_FACES, key=None if key is None else key())
    return pairs, length, patch


def graphcut_labels(vertices: np.ndarray, faces: np.ndarray, candidates: ViewCandidates, *,
                    seam_cost: float = 2.0, colour_scale: float = 10.0, face_colour: np.ndarray | None = None,
                    max_cycles: int = 2, pairs: np.ndarray | None = None,
                    edge_length: np.ndarray | None = None, coarse_min_faces: int = COARSE_MIN_FACES,
                    patch: np.ndarray | None = None, patch_entries: tuple | None = None,
                    threads: int | None = 1) -> np.ndarray:
    """The photo of every face by alpha-expansion (module docstring).

    On meshes of ``coarse_min_faces`` faces or more, coarse to fine: the same energy is first
    minimised over patches of about PATCH_FACES faces (superfaces.py) for COARSE_CYCLES cycles,
    each face takes its patch's photo where that photo sees it (else its best photo), and the
    face-level moves then free only the faces within BAND_RINGS rings of a seam or of such a
    face, for BAND_CYCLES cycles. The result's energy
    is never above the per-face best's (the better of the two starts is kept). Where the per-face
    best has seams on less than COARSE_MIN_SEAM_SHARE of the edges, the patch pass is left out
    and the face-level moves free the faces within BAND_RINGS rings of the best's seams.

    Args:
        vertices: (V, 3); faces: (F, 3); candidates: from select_views (rejected photos removed).
        seam_cost: photo pixels^2 of view score a seam costs per photo pixel of its length.
        colour_scale: colour difference (levels, 0-255) across a seam that doubles its cost.
        face_colour: (F, K, 3) levelled mean colour of each face in each candidate photo
            (face_colours.FaceColours.face_means), or None for a plain Potts term.
        max_cycles: at most this many rounds of moves over all photos.
        pairs, edge_length: from :func:`shared_edges` if already computed.
        coarse_min_faces: meshes with fewer faces are cut at face level only.
        patch: (F,) the patches of superfaces.patch_faces (PATCH_FACES) if already computed
            (:func:`labelling_geometry`); used only where the patch pass runs.
        patch_entries: the (patch, photo) entries of ``patch`` with their colours, from colours
            read by those patches (superfaces.build_superfaces's ``entries``), or None.
        threads: the band pass's parts at once (None: all cores); the result does not depend on it.

    Returns:
        (F,) int32 photo index per face (-1 for faces no photo sees).
    """
    if pairs is None or edge_length is None:
        pairs, edge_length = shared_edges(vertices, faces)
    ppu = candidates.pixels_per_unit[:, 0].astype(np.float64)
    edge_px = edge_length * 0.5 * (ppu[pairs[:, 0]] + ppu[pairs[:, 1]])
    energy = _Energy(candidates, pairs, edge_px, face_colour, seam_cost, colour_scale)
    best = candidates.view[:, 0].astype(np.int32).copy()
    e0 = functools.cache(in_background(energy.total, best, threads=threads))  # (read-only: beside the patch pass)
    label, free, band_cycles = best, None, max_cycles
    seam_share = _seam_share(best, pairs)
    if len(faces) >= coarse_min_faces and seam_share < COARSE_MIN_SEAM_SHARE:
        # Large regions already: the face-level moves around the per-face best's own seams.
        free = best < 0
        differ = best[pairs[:, 0]] != best[pairs[:, 1]]
        free[pairs[differ].ravel()] = True
        for _ in range(BAND_RINGS):
            grow = free[pairs[:, 0]] != free[pairs[:, 1]]
            free[pairs[grow].ravel()] = True
        log.debug("graph cut: %.2g%% of the edges between seen faces on a seam of the per-face best: %d of %d "
                  "faces free at face level, no patch pass", 100 * seam_share, int(free.sum()), len(faces))
    elif len(faces) >= coarse_min_faces:
        if patch is None:
            patch, patch_entries = patch_faces(vertices, faces, pairs, PATCH_FACES), None
        coarse = build_superfaces(patch, candidates, face_colour, pairs, edge_px, patch_entries)
        c_energy = _Energy(coarse.candidates, coarse.pairs, coarse.edge_px, coarse.colour, seam_cost, colour_scale)
        c_label = _expansions(c_energy, coarse.candidates.view[:, 0].astype(np.int32), min(max_cycles, COARSE_CYCLES))
        label = c_label[patch]
        unseen = energy.column(None, label) < 0
        label = np.where(unseen, best, label).astype(np.int32)
        e_start = energy.total(label)
        log.debug("graph cut: start from the patches' photos %.4g, per-face best %.4g", e_start, e0())
        if e_start > e0():
            label = best
        else:  # the face-level pass refines the patches' labelling
            band_cycles = min(max_cycles, BAND_CYCLES)
        # Faces near a patch-level seam or not seen by their patch's photo, and their rings.
        free = unseen | (best < 0)
        differ = label[pairs[:, 0]] != label[pairs[:, 1]]
        free[pairs[differ].ravel()] = True
        for _ in range(BAND_RINGS):
            grow = free[pairs[:, 0]] != free[pairs[:, 1]]
            free[pairs[grow].ravel()] = True
        log.debug("graph cut: %d patches, %d of %d faces free at face level", len(c_label), int(free.sum()),
                  len(faces))
    if free is None:
        label = _expansions(energy, label, max_cycles)
    else:
        label = _band_expansions(candidates, pairs, edge_px, face_colour, seam_cost, colour_scale, label, free,
                                 band_cycles, threads)
    e = energy.total(label)
    log.info("graph-cut labelling: energy %.4g -> %.4g (per-face best), %d faces changed photo",
             e0(), e, int((label != candidates.view[:, 0]).sum()))
    return label


def _band_expansions(candidates: ViewCandidates, pairs: np.ndarray, edge_px: np.ndarray,
                     face_colour: np.ndarray | None, seam_cost: float, colour_scale: float, label: np.ndarray,
                     free: np.ndarray, max_cycles: int, threads: int | None = 1) -> np.ndarray:
    """Expansion moves in which only the ``free`` faces may switch, solved on the sub-problem of
    the free faces, their fixed neighbours and the edges at free faces (edges between two fixed
    faces cost the same in every move), so a move costs in proportion to the band, not the mesh.

    Free faces that no chain of free faces joins do not interact (a move's graph falls apart
    into their pieces), so the band is cut into BAND_PARTS parts of whole connected pieces,
    solved on ``threads`` threads (None: all cores); the parts are the same on any count."""
    parts = _band_parts(pairs, free, BAND_PARTS)
    out = label.copy()
    for faces, labels in thread_map(lambda part: _band_part(candidates, pairs, edge_px, face_colour, seam_cost,
                                                            colour_scale, label, part, max_cycles),
                                    parts, threads):
        out[faces] = labels
    return out


BAND_PARTS = 2  # the band pass's independent parts (whole connected pieces of free faces)


def _band_parts(pairs: np.ndarray, free: np.ndarray, n: int) -> list[np.ndarray]:
    """``free`` (F,) split into at most ``n`` masks of whole connected pieces (through edges
    between two free faces), in order of their first face, of about equal face counts."""
    idx = np.flatnonzero(free)
    if n <= 1 or len(idx) < 2:
        return [free]
    index = np.full(len(free), -1, dtype=np.int64)
    index[idx] = np.arange(len(idx))
    both = free[pairs[:, 0]] & free[pairs[:, 1]]
    a, b = index[pairs[both, 0]], index[pairs[both, 1]]
    graph = sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(len(idx), len(idx))).tocsr()
    n_pieces, piece = connected_components(graph, directed=False)  # numbered by first face
    if n_pieces < 2:
        return [free]
    size = np.bincount(piece, minlength=n_pieces)
    part_of_piece = np.minimum((np.cumsum(size) - size) * n // len(idx), n - 1)
    part = part_of_piece[piece]
    out = []
    for p in range(n):
        mask = np.zeros(len(free), dtype=bool)
        mask[idx[part == p]] = True
        if mask.any():
            out.append(mask)
    return out


def _band_part(candidates: ViewCandidates, pairs: np.ndarray, edge_px: np.ndarray, face_colour: np.ndarray | None,
               seam_cost: float, colour_scale: float, label: np.ndarray, free: np.ndarray,
               max_cycles: int) -> tuple[np.ndarray, np.ndarray]:
    """The moves of :func:`_band_expansions` on the free faces ``free``: the faces of the
    sub-problem and their new labels."""
    at_free = free[pairs[:, 0]] | free[pairs[:, 1]]
    sub_pairs = pairs[at_free]
    keep = free.copy()
    keep[sub_pairs.ravel()] = True
    faces = np.flatnonzero(keep)
    index = np.full(len(free), -1, dtype=np.int64)
    index[faces] = np.arange(len(faces))
    sub = ViewCandidates(view=candidates.view[faces], score=candidates.score[faces],
                         pixels_per_unit=candidates.pixels_per_unit[faces])
    energy = _Energy(sub, index[sub_pairs], edge_px[at_free], None if face_colour is None else face_colour[faces],
                     seam_cost, colour_scale)
    return faces, _expansions(energy, label[faces], max_cycles, free[faces])


def _expansions(energy: _Energy, label: np.ndarray, max_cycles: int, free: np.ndarray | None = None) -> np.ndarray:
    """Alpha-expansion moves for every photo, repeated until none changes a label (or max_cycles)."""
    photos = np.flatnonzero(np.bincount(energy.view[energy.view >= 0], minlength=1)).tolist()
    label = label.copy()
    current = energy.column(None, label)
    # Seen faces stay seen (a move only switches seen faces), so the edges between two stay too.
    seen_edge = (label[energy._f] >= 0) & (label[energy._g] >= 0)
    edge_colour = None if energy.colour is None else _EdgeColours(energy, label, current, seen_edge)
    for cycle in range(max_cycles):
        changed = 0
        for alpha in photos:
            # An exact min cut never raises E (keeping every label is one of the cuts).
            new = _expand(energy, label, int(alpha), free, current, seen_edge, edge_colour)
            if new is not None:
                switched = np.flatnonzero(new != label)
                changed += len(switched)
                current[switched] = energy.column(switched, int(alpha))
                label = new
                if edge_colour is not None:
                    edge_colour.update(label, current, edge_colour.edges_at(switched))
        log.debug("graph cut cycle %d: %d switches", cycle + 1, changed)
        if changed == 0:
            break
    return label


def put_first(candidates: ViewCandidates, label: np.ndarray) -> ViewCandidates:
    """Candidates reordered so that each face's chosen photo ``label`` (F,) comes first (baking
    paints every texel from its face's first candidate that sees it); the others keep their order."""
    view = candidates.view
    K = view.shape[1]
    # The stable argsort of ~first along the rows, built directly: a face's candidates are
    # distinct photos, so a seen face has at most one match, at column p, and its order is
    # p, 0, ..., p - 1, p + 1, ... (no match or p = 0: as is, most faces). Faces with more
    # matches (-1 for unseen) are sorted.
    p = np.full(len(view), -1, dtype=np.int64)
    n_match = np.zeros(len(view), dtype=np.int64)
    for k in range(K - 1, -1, -1):
        match = view[:, k] == label
        p[match] = k
        n_match += match
    many = np.flatnonzero(n_match > 1)
    moved = np.flatnonzero(p > 0)
    moved = moved[n_match[moved] == 1]
    j = np.arange(K)[None, :]
    pm = p[moved][:, None]
    order = np.where(j == 0, pm, np.where(j <= pm, j - 1, j))
    if len(many):
        rows = np.concatenate([moved, many])
        order = np.concatenate([order, np.argsort(view[many] != label[many, None], axis=1, kind="stable")])
    else:
        rows = moved

    def take(a: np.ndarray) -> np.ndarray:
        out = a.copy()
        out[rows] = np.take_along_axis(a[rows], order, axis=1)
        return out

    return ViewCandidates(view=take(view), score=take(candidates.score),
                          pixels_per_unit=take(candidates.pixels_per_unit))
