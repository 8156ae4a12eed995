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

import maxflow
import numpy as np

from .adjacency import face_adjacency
from ..progress import log
from .view_selection import ViewCandidates

COLOUR_CAP = 4.0  # the colour factor of the smoothness term is truncated here (keeps V a metric)


def shared_edges(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Adjacent face pairs and the 3D length of the edge they share.

    Returns:
        pairs: (E, 2) int64 face indices; length: (E,) float64 scene units.
    """
    pairs = face_adjacency(faces)
    fa, fb = faces[pairs[:, 0]], faces[pairs[:, 1]]
    common = (fa[:, :, None] == fb[:, None, :]).any(axis=2)  # (E, 3) corners of fa also in fb
    # The two shared corners: first and last True of each row.
    first = np.argmax(common, axis=1)
    last = 2 - np.argmax(common[:, ::-1], axis=1)
    rows = np.arange(len(pairs))
    length = np.linalg.norm(vertices[fa[rows, first]] - vertices[fa[rows, last]], axis=1)
    return pairs.astype(np.int64), length


class _Energy:
    """The terms of E for vectorised evaluation (see module docstring)."""

    def __init__(self, candidates: ViewCandidates, pairs: np.ndarray, edge_px: np.ndarray,
                 face_colour: np.ndarray | None, seam_cost: float, colour_scale: float):
        self.view = candidates.view
        score = candidates.score.astype(np.float64)
        self.data = np.where(self.view >= 0, score[:, :1] - score, np.inf)  # (F, K)
        self.pairs = pairs
        self.weight = seam_cost * edge_px  # (E,)
        self.colour = face_colour  # (F, K, 3) levelled face means per candidate, or None
        self.colour_scale = colour_scale

    def data_cost(self, faces: np.ndarray, label: np.ndarray) -> np.ndarray:
        """D_f(label_f) for faces (N,) and photos label (N,); inf where not a candidate."""
        match = self.view[faces] == label[:, None]
        cost = np.where(match, self.data[faces], np.inf).min(axis=1)
        return cost

    def _edge_colour(self, edges: np.ndarray, label: np.ndarray) -> np.ndarray:
        """(N, 3) colour photo ``label`` shows along edges ``edges``: the mean of the two faces'
        colours in that photo where known; NaN if neither is."""
        f, g = self.pairs[edges, 0], self.pairs[edges, 1]
        cf = _lookup(self.view, self.colour, f, label)
        cg = _lookup(self.view, self.colour, g, label)
        both = np.stack([cf, cg])
        n = np.isfinite(both[..., 0]).sum(axis=0)
        s = np.nansum(both, axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(n[:, None] > 0, s / np.maximum(n, 1)[:, None], np.nan)

    def smooth_cost(self, edges: np.ndarray, la: np.ndarray, lb: np.ndarray) -> np.ndarray:
        """V_fg(la, lb) for edges (N,) with labels la of the first face, lb of the second."""
        factor = np.ones(len(edges))
        differ = la != lb
        if self.colour is not None and differ.any():
            e = edges[differ]
            d = np.abs(self._edge_colour(e, la[differ]) - self._edge_colour(e, lb[differ])).max(axis=1)
            # Unknown colour (neither face seen at its samples): the middle of the range.
            d = np.where(np.isfinite(d), np.minimum(d / self.colour_scale, COLOUR_CAP), COLOUR_CAP / 2)
            factor[differ] += d
        return np.where(differ, self.weight[edges] * factor, 0.0)

    def total(self, label: np.ndarray) -> float:
        all_faces = np.arange(len(label))
        seen = label >= 0
        d = self.data_cost(all_faces[seen], label[seen]).sum()
        e = np.flatnonzero(seen[self.pairs[:, 0]] & seen[self.pairs[:, 1]])
        v = self.smooth_cost(e, label[self.pairs[e, 0]], label[self.pairs[e, 1]]).sum()
        return float(d + v)


def _lookup(view: np.ndarray, colour: np.ndarray, faces: np.ndarray, label: np.ndarray) -> np.ndarray:
    """colour[f, k] for the column k where view[f, k] == label (NaN if label is not a candidate)."""
    match = view[faces] == label[:, None]
    k = np.argmax(match, axis=1)
    out = colour[faces, k].astype(np.float64)
    out[~match.any(axis=1)] = np.nan
    return out


def _expand(energy: _Energy, label: np.ndarray, alpha: int) -> np.ndarray | None:
    """One alpha-expansion move: the new labelling, or None if no face switches."""
    view, pairs = energy.view, energy.pairs
    var_mask = (view == alpha).any(axis=1) & (label != alpha) & (label >= 0)
    var = np.flatnonzero(var_mask)
    if len(var) == 0:
        return None
    node = np.full(len(label), -1, dtype=np.int64)
    node[var] = np.arange(len(var))
    alpha_arr = np.full(len(var), alpha, dtype=label.dtype)
    cost0 = energy.data_cost(var, label[var])  # keep the current photo
    cost1 = energy.data_cost(var, alpha_arr)  # switch to alpha
    # Edges with at least one variable end (both ends must be seen faces).
    ok = (label[pairs[:, 0]] >= 0) & (label[pairs[:, 1]] >= 0)
    vf, vg = var_mask[pairs[:, 0]], var_mask[pairs[:, 1]]
    e_both = np.flatnonzero(ok & vf & vg)
    e_one = np.flatnonzero(ok & (vf ^ vg))
    # One variable end: a unary term of that face.
    if len(e_one):
        f_is_var = vf[e_one]
        v_face = np.where(f_is_var, pairs[e_one, 0], pairs[e_one, 1])
        fixed = np.where(f_is_var, pairs[e_one, 1], pairs[e_one, 0])
        lv, lfix = label[v_face], label[fixed]
        a_arr = np.full(len(e_one), alpha, dtype=label.dtype)
        # V is symmetric in its labels up to the edge's orientation; keep the orientation.
        keep = np.where(f_is_var, energy.smooth_cost(e_one, lv, lfix), energy.smooth_cost(e_one, lfix, lv))
        switch = np.where(f_is_var, energy.smooth_cost(e_one, a_arr, lfix), energy.smooth_cost(e_one, lfix, a_arr))
        np.add.at(cost0, node[v_face], keep)
        np.add.at(cost1, node[v_face], switch)
    g = maxflow.Graph[float]()
    g.add_nodes(len(var))
    if len(e_both):
        f, h = pairs[e_both, 0], pairs[e_both, 1]
        a_arr = np.full(len(e_both), alpha, dtype=label.dtype)
        A = energy.smooth_cost(e_both, label[f], label[h])
        B = energy.smooth_cost(e_both, label[f], a_arr)
        C = energy.smooth_cost(e_both, a_arr, label[h])
        # E(x_f, x_h) = A + (C - A) x_f - C x_h + k (1 - x_f) x_h with k = B + C - A >= 0 for a
        # metric (clamped at 0 against rounding).
        k = np.maximum(B + C - A, 0.0)
        np.add.at(cost1, node[f], C - A)
        np.add.at(cost1, node[h], -C)
        g.add_edges(node[f], node[h], k, np.zeros_like(k))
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


def graphcut_labels(vertices: np.ndarray, faces: np.ndarray, candidates: ViewCandidates, *,
                    seam_cost: float = 2.0, colour_scale: float = 10.0, face_colour: np.ndarray | None = None,
                    max_cycles: int = 2, pairs: np.ndarray | None = None,
                    edge_length: np.ndarray | None = None) -> np.ndarray:
    """The photo of every face by alpha-expansion (module docstring).

    Args:
        vertices: (V, 3); faces: (F, 3); candidates: from select_views (rejected photos removed).
        seam_cost: photo pixels^2 of view score a seam costs per photo pixel of its length.
        colour_scale: colour difference (levels, 0-255) across a seam that doubles its cost.
        face_colour: (F, K, 3) levelled mean colour of each face in each candidate photo
            (face_colours.FaceColours.face_means), or None for a plain Potts term.
        max_cycles: at most this many rounds of moves over all photos.
        pairs, edge_length: from :func:`shared_edges` if already computed.

    Returns:
        (F,) int32 photo index per face (-1 for faces no photo sees).
    """
    if pairs is None or edge_length is None:
        pairs, edge_length = shared_edges(vertices, faces)
    ppu = candidates.pixels_per_unit[:, 0].astype(np.float64)
    edge_px = edge_length * 0.5 * (ppu[pairs[:, 0]] + ppu[pairs[:, 1]])
    energy = _Energy(candidates, pairs, edge_px, face_colour, seam_cost, colour_scale)
    label = candidates.view[:, 0].astype(np.int32).copy()
    photos = np.unique(candidates.view[candidates.view >= 0]).tolist()
    e0 = energy.total(label)
    for cycle in range(max_cycles):
        changed = 0
        for alpha in photos:
            # An exact min cut never raises E (keeping every label is one of the cuts).
            new = _expand(energy, label, int(alpha))
            if new is not None:
                changed += int((new != label).sum())
                label = new
        log.debug("graph cut cycle %d: %d face switches", cycle + 1, changed)
        if changed == 0:
            break
    e = energy.total(label)
    log.info("graph-cut labelling: energy %.4g -> %.4g (per-face best), %d faces changed photo",
             e0, e, int((label != candidates.view[:, 0]).sum()))
    return label


def put_first(candidates: ViewCandidates, label: np.ndarray) -> ViewCandidates:
    """Candidates reordered so that each face's chosen photo ``label`` (F,) comes first (baking
    paints every texel from its face's first candidate that sees it); the others keep their order."""
    first = candidates.view == label[:, None]
    order = np.argsort(~first, axis=1, kind="stable")
    take = lambda a: np.take_along_axis(a, order, axis=1)  # noqa: E731
    return ViewCandidates(view=take(candidates.view), score=take(candidates.score),
                          pixels_per_unit=take(candidates.pixels_per_unit))
