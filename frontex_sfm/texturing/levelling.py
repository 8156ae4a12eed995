"""Global colour levelling: one smooth tone curve per photo and colour channel, so that every
photo agrees with the others where they see the same surface.

Real photos of one object differ in exposure, white balance and tone curve. Each photo ``i``
gets, per RGB channel, a piecewise-linear curve ``f_i(x)`` through ``N`` knots at fixed input
levels ``t_0 = 0 < ... < t_{N-1} = 255`` (0-255 scale), with free output levels ``w_i``. With two
knots this is a gain and an offset; the default five knots also absorb gamma differences.
The curves minimise, by least squares over all surface samples that two photos both see
(face_colours.py; the colour a face shows across a seam is what these samples measure, and
using every co-observed sample, not only the final seams, lets the levelling run before the
labelling, which then weighs seams by the levelled colours):

    sum_{s, i, j} rho( f_i(x_si) - f_j(x_sj) )  +  smoothness of each curve  +  ridge sum_n a_n (w_n - t_n)^2

(a_n the data weight of knot n: the pull toward the identity keeps noisy pairs from shrinking all
curves toward a constant)

subject to the anchor ``mean_i f_i = identity`` at every knot (photos with no shared samples
keep the identity and are left out of the mean), so the levelled colours do not drift from the
photos' average. rho is least squares at first, then a Cauchy loss (iteratively reweighted)
so that samples where one photo shows something the others do not (a passer-by, a specular
highlight) do not bend the curves. Samples near black or white (clipped) are not used.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .face_colours import FaceColours
from .grouping import entries_of, group_keys
from .parallel import thread_map
from ..progress import log
from .view_selection import ViewCandidates

CLIP_LOW, CLIP_HIGH = 3.0, 252.0  # samples outside these levels may be clipped by the camera
# Samples used for the curves: the unknowns are n_knots per photo and channel, so the budget
# follows the photo count. Measured on the bench scenes against 100,000 samples: relief (10
# photos, 30,000) and object (24 photos, about 50,000) curves move by at most 0.15 / 0.23 levels
# (mean 0.03 / 0.04), a fraction of one output level, held-out PSNR unchanged to 0.01 dB, at a
# third / two thirds of the time (relief 0.41 -> 0.11 CPU s, object 0.20 -> 0.13).
SAMPLES_PER_PHOTO = 2_000
MIN_SAMPLES, MAX_SAMPLES = 30_000, 100_000


@dataclass
class ColourCorrection:
    """Per-photo, per-channel piecewise-linear tone curves (0-255 scale).

    Attributes:
        knots: (N,) float64 input levels, 0 first and 255 last.
        values: (n_views, 3, N) float64 output levels at the knots.
    """

    knots: np.ndarray
    values: np.ndarray

    @classmethod
    def identity(cls, n_views: int, n_knots: int = 2) -> "ColourCorrection":
        knots = np.linspace(0.0, 255.0, n_knots)
        return cls(knots=knots, values=np.tile(knots, (n_views, 3, 1)))

    def apply(self, view_index: int, rgb: np.ndarray) -> np.ndarray:
        """(M, 3) colours of photo ``view_index`` (0-255) -> levelled (M, 3) float32."""
        out = np.empty(rgb.shape, dtype=np.float32)
        for c in range(3):
            out[..., c] = np.interp(rgb[..., c], self.knots, self.values[view_index, c])
        return out

    def apply_candidates(self, colour: np.ndarray, view: np.ndarray, threads: int | None = 1) -> np.ndarray:
        """Level (S, K, 3) samples whose photo is ``view`` (S, K) (-1: left as is, NaN stays NaN),
        ``threads`` photos at once (None: all cores; each photo's entries are its own)."""
        out = colour.copy()
        flat, rows = view.ravel(), colour.reshape(-1, colour.shape[-1])
        levelled = out.reshape(rows.shape)
        entries_of_photo = entries_of(flat, len(self.values))

        def level(v: int) -> None:
            entries = entries_of_photo(v)  # (few photos: found on the photo's own thread)
            if len(entries):
                levelled[entries] = self.apply(v, rows[entries])

        for _ in thread_map(level, range(len(self.values)), threads):
            pass
        return out

    def gain_offset(self) -> tuple[np.ndarray, np.ndarray]:
        """(n_views, 3) gain and offset of the straight line closest to each curve (least squares
        over the knots), i.e. ``f(x) ~ gain x + offset``."""
        t = self.knots
        A = np.stack([t, np.ones_like(t)], axis=1)
        coef = np.linalg.lstsq(A, self.values.reshape(-1, len(t)).T, rcond=None)[0]
        return coef[0].reshape(-1, 3), coef[1].reshape(-1, 3)

    def summary(self, names: list[str]) -> dict:
        """For the report: per photo the gain/offset per channel and the curve at the knots."""
        gain, offset = self.gain_offset()
        return {name: {"gain": np.round(gain[i], 4).tolist(), "offset": np.round(offset[i], 2).tolist(),
                       "curve": np.round(self.values[i], 2).tolist()}
                for i, name in enumerate(names)} | {"knots": self.knots.tolist()}


def _knot_interval(x: np.ndarray, knots: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x (M,) -> knot interval j (M,) and position s (M,) in [0, 1] inside it: the
    linear-interpolation basis has weight 1 - s at knot j and s at knot j + 1."""
    # np.clip(np.searchsorted(knots, x, side="right") - 1, 0, len(knots) - 2), by a comparison
    # per inner knot (a few passes instead of a binary search per element); NaN as searchsorted.
    j = np.zeros(len(x), dtype=np.int64)
    for knot in knots[1:-1]:
        j += x >= knot
    if len(knots) > 2:
        j[np.isnan(x)] = len(knots) - 2
    a = (x - knots[j]) / (knots[j + 1] - knots[j])
    return j, np.clip(a, 0.0, 1.0)


def _hat_basis(x: np.ndarray, knots: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Linear-interpolation basis: x (M,) -> (index (M, 2), weight (M, 2)) into the knots."""
    j, a = _knot_interval(x, knots)
    return np.stack([j, j + 1], axis=1), np.stack([1.0 - a, a], axis=1)


class _PairSystem:
    """The pair equations ``f_a(x_a) - f_b(x_b) = 0`` of one channel, linear in the knot values
    (unknown ``photo * n_knots + knot``). Row r reads knots j, j+1 of photo a with hat weights
    (1 - s, s) and knots k, k+1 of photo b with (1 - t, t) (:func:`_knot_interval`). Rows with the same (a, j, b, k) form
    a group (at most (n_views (n_knots - 1))^2 of them) whose share of the normal matrix
    ``A^T W A`` follows from six weighted sums (of 1, s, s^2, t, t^2, s t), so every reweighting
    round is six bincounts over the rows instead of a sparse product.
    """

    def __init__(self, a: np.ndarray, j: np.ndarray, s: np.ndarray, b: np.ndarray, k: np.ndarray,
                 t: np.ndarray, n_views: int, n_knots: int):
        self.n = n_views * n_knots
        self.s, self.t = s, t
        side = n_views * (n_knots - 1)
        key = (a * (n_knots - 1) + j) * side + b * (n_knots - 1) + k
        keys, self.group = group_keys(key, side * side)
        (pa, pj), (pb, pk) = np.divmod(keys // side, n_knots - 1), np.divmod(keys % side, n_knots - 1)
        self.ca, self.cb = pa * n_knots + pj, pb * n_knots + pk  # (G,) first column of each side
        self.st = self.s * self.t
        self.ss, self.tt = self.s * self.s, self.t * self.t

    def normal_matrix(self, weight: np.ndarray) -> np.ndarray:
        """(n, n) ``A^T diag(weight) A``."""
        G = len(self.ca)
        sums = [np.bincount(self.group, weights=weight * v if v is not None else weight, minlength=G)
                for v in (None, self.s, self.ss, self.t, self.tt, self.st)]
        w, s, ss, t, tt, st = sums
        ca, cb = self.ca, self.cb
        # Row values (1 - s, s, -(1 - t), -t) at columns (ca, ca + 1, cb, cb + 1).
        diagonal = [(ca, w - 2 * s + ss), (ca + 1, ss), (cb, w - 2 * t + tt), (cb + 1, tt)]
        off = [(ca, ca + 1, s - ss), (cb, cb + 1, t - tt), (ca, cb, -(w - s - t + st)), (ca, cb + 1, -(t - st)),
               (ca + 1, cb, -(s - st)), (ca + 1, cb + 1, -st)]
        out = np.zeros((self.n, self.n))
        for i, v in diagonal:
            np.add.at(out, (i, i), v)
        for i, j, v in off:
            np.add.at(out, (i, j), v)
            np.add.at(out, (j, i), v)
        return out

    def residual(self, x: np.ndarray) -> np.ndarray:
        """(P,) ``A x``: f_a(x_a) - f_b(x_b) for the knot values x (n,)."""
        ca, cb = self.ca, self.cb
        base = (x[ca] - x[cb])[self.group]
        return base + self.s * (x[ca + 1] - x[ca])[self.group] - self.t * (x[cb + 1] - x[cb])[self.group]


def pair_equations(colours: FaceColours, candidates: ViewCandidates, max_samples: int = 300_000,
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pairs of photos seeing the same sample: (view_a, view_b, colour_a, colour_b).

    Returns (P,) int64, (P,) int64, (P, 3) float64, (P, 3) float64. At most ``max_samples``
    samples (every m-th of those seen by two photos) are used.
    """
    view = candidates.view[colours.face]  # (S, K)
    valid = np.isfinite(colours.colour[:, :, 0]) & (view >= 0)
    shared = np.flatnonzero(valid.sum(axis=1) >= 2)
    if len(shared) > max_samples:
        shared = shared[:: -(-len(shared) // max_samples)]
    K = view.shape[1]
    va, vb, ca, cb = [], [], [], []
    for k1 in range(K):
        for k2 in range(k1 + 1, K):
            s = shared[valid[shared, k1] & valid[shared, k2]]
            va.append(view[s, k1])
            vb.append(view[s, k2])
            ca.append(colours.colour[s, k1])
            cb.append(colours.colour[s, k2])
    if not va:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3))
    return (np.concatenate(va).astype(np.int64), np.concatenate(vb).astype(np.int64),
            np.concatenate(ca).astype(np.float64), np.concatenate(cb).astype(np.float64))


def estimate_levelling(colours: FaceColours, candidates: ViewCandidates, n_views: int, *, n_knots: int = 5,
                       smoothness: float = 1.0, ridge: float = 0.05, iterations: int = 4,
                       max_samples: int | None = None, threads: int | None = 1) -> ColourCorrection:
    """Per-photo, per-channel tone curves from the samples two photos share (module docstring).

    Args:
        colours: face samples in the candidate photos (face_colours.py).
        candidates: the candidate photos the samples were read from.
        n_views: number of photos.
        n_knots: 2 = gain and offset per channel; more = a smooth curve (gamma too).
        smoothness: weight of the curves' second differences, relative to the mean data weight
            per unknown (keeps curves smooth and monotone where data are thin).
        ridge: weight of the pull toward the identity, relative to each unknown's own data
            weight (photos without shared samples stay the identity).
        iterations: reweighting rounds (the first is plain least squares, then Cauchy loss).
        max_samples: at most this many samples (every m-th of those two photos share); None:
            SAMPLES_PER_PHOTO per photo, within MIN_SAMPLES and MAX_SAMPLES (module constants).
        threads: channels solved at once (None: all cores); the result does not depend on it.
    """
    knots = np.linspace(0.0, 255.0, n_knots)
    correction = ColourCorrection(knots=knots, values=np.tile(knots, (n_views, 3, 1)))
    if max_samples is None:
        max_samples = min(MAX_SAMPLES, max(MIN_SAMPLES, SAMPLES_PER_PHOTO * n_views))
    va, vb, ca, cb = pair_equations(colours, candidates, max_samples)
    if len(va) == 0:
        return correction
    n_unknown = n_views * n_knots
    # Second-difference operator of every photo's curve (identity has none).
    D = sp.kron(sp.eye(n_views), sp.diags([1.0, -2.0, 1.0], [0, 1, 2], shape=(max(n_knots - 2, 0), n_knots)))
    DtD = (D.T @ D).toarray() if n_knots > 2 else np.zeros((n_unknown, n_unknown))
    identity = np.tile(knots, n_views)
    debug = log.isEnabledFor(logging.DEBUG)

    def solve_channel(c: int):
        """Knot values (n_views n_knots,) of channel c and the residual MAD, or None."""
        ok = (ca[:, c] > CLIP_LOW) & (ca[:, c] < CLIP_HIGH) & (cb[:, c] > CLIP_LOW) & (cb[:, c] < CLIP_HIGH)
        a, b = va[ok], vb[ok]
        if len(a) == 0:
            return None
        system = _PairSystem(a, *_knot_interval(ca[ok, c], knots), b, *_knot_interval(cb[ok, c], knots),
                             n_views, n_knots)
        used = np.bincount(np.concatenate([a, b]), minlength=n_views) > 0
        free = np.repeat(used, n_knots)
        # Anchor: for every knot the mean over the used photos is the identity (hard, via KKT).
        C = np.zeros((n_knots, n_unknown))
        for n in range(n_knots):
            C[n, np.flatnonzero(used) * n_knots + n] = 1.0 / used.sum()
        weight = np.ones(len(a))
        w = identity.copy()
        mad = float("nan")
        for it in range(iterations):
            AtA = system.normal_matrix(weight)
            scale = max(np.trace(AtA) / max(free.sum(), 1), 1e-9)  # mean data weight per unknown
            # The pull toward the identity is proportional to each unknown's own data weight:
            # without it, noisy pairs make shrinking every curve toward a constant (and one
            # thinly observed photo absorbing the anchor) look like a better fit.
            # Per photo, all its knots are pulled with the mean weight of its knots' data, so a
            # knot outside the photo's colour range cannot swing the curve's slope.
            per_photo = np.diag(AtA).reshape(n_views, n_knots).mean(axis=1)
            pull = ridge * (np.repeat(per_photo, n_knots) + 1e-3 * scale)
            M = AtA + scale * smoothness * DtD + np.diag(pull)
            rhs = pull * identity
            # Photos without shared samples: fixed at the identity.
            M[~free] = 0.0
            M[~free, ~free] = 1.0
            rhs = np.where(free, rhs, identity)
            M[free[:, None] & ~free[None, :]] = 0.0
            kkt = np.block([[M, C.T], [C, np.zeros((n_knots, n_knots))]])
            sol = np.linalg.solve(kkt, np.concatenate([rhs, knots]))
            w = sol[:n_unknown]
            if it + 1 < iterations or debug:  # the last round's residuals only go to the log
                r = system.residual(w)
                mad = 1.4826 * np.median(np.abs(r))
                cauchy = max(2.5 * mad, 2.0)
                weight = 1.0 / (1.0 + (r / cauchy) ** 2)
        return w, len(a), mad

    # The three channels are independent: solved on threads (large numpy work), stored in order.
    for c, result in enumerate(thread_map(solve_channel, range(3), threads)):
        if result is not None:
            w, n_pairs, mad = result
            correction.values[:, c, :] = w.reshape(n_views, n_knots)
            if debug:
                log.debug("levelling channel %d: %d pairs, residual MAD %.2f levels", c, n_pairs, mad)
    return correction
