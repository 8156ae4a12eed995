"""Texel density per chart from the photo that paints it.

A photo resolves a face best along the direction in which the face is least foreshortened: there,
one scene unit covers ``s1`` photo pixels, ``s1`` the larger singular value of the Jacobian of the
photo's projection (full COLMAP camera model) restricted to the face's plane, at the face's
centroid. A texel no larger than ``1 / s1`` scene units keeps everything the photo holds about
the face; this is the face's *photo density* (texels per scene unit).

Charts take one density each: faces are grouped as the front-plane charts are (connected faces
with the same best photo and normal direction bin, :func:`frontex_sfm.texturing.atlas.proto_charts`);
a group's density is the area-weighted ``CHART_QUANTILE`` of its faces' photo densities, rounded
up to a step of a quarter octave (so charts fall into a few density buckets, and a chart is at
most 19 % denser than its photo needs). Faces no photo sees get ``UNSEEN_SCALE`` of the
area-weighted median density of the others. When the charts would not fit ``max_pages`` pages of
``max_page_size`` (at PACKING_EFFICIENCY), all densities are scaled down by one common factor.

An explicit texel size gives every seen face the same density ``1 / texel_size``.

Units: densities in texels per scene unit; areas in scene units squared.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..cameras.view import View, project_points
from ..errors import FrontexError
from ..progress import log
from .atlas import PACKING_EFFICIENCY, UNSEEN_SCALE, proto_charts
from .parallel import in_background

CHART_QUANTILE = 0.75  # a chart is at full resolution on three quarters of its area
STEPS_PER_OCTAVE = 4  # density buckets: 2^(k/4) texels per unit
FULL_RESOLUTION_TOLERANCE = 0.98  # a face at >= 98 % of its photo density counts as full resolution


@dataclass
class TexelDensity:
    """Density of every face and the figures the report gives about it.

    Attributes:
        texels_per_unit: (F,) float64 texels per scene unit of every face's chart.
        photo_density: (F,) float64 photo density of every face (0 where no photo sees it).
        mode: "per_chart" (texel_size auto) or "fixed" (an explicit texel size).
        cap_scale: the common factor applied to fit the pages (1.0 when the cap did not bind).
        texel_size: area-weighted median texel size (scene units) of the seen faces.
        texel_size_range: (finest, coarsest) texel size of the seen faces' charts.
        full_resolution_share: share of the seen faces whose density is at least their photo's.
        charts: (F,) the :func:`proto_charts` groups (per_chart mode; None for fixed), for the
            front_planes atlas, which uses the same charts.
    """

    texels_per_unit: np.ndarray
    photo_density: np.ndarray
    mode: str
    cap_scale: float
    texel_size: float
    texel_size_range: tuple[float, float]
    full_resolution_share: float
    charts: np.ndarray | None = None

    @property
    def capped(self) -> bool:
        return self.cap_scale < 1.0

    def report(self) -> dict:
        return {"mode": self.mode, "texel_size_range": [float(self.texel_size_range[0]), float(self.texel_size_range[1])],
                "faces_at_full_resolution": round(self.full_resolution_share, 4),
                "capped": self.capped, "cap_scale": round(self.cap_scale, 4)}


def photo_density_of(view: View, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) photo pixels per scene unit along each face's least foreshortened direction in
    ``view``, at the centroid, through the full camera model (pinhole: the projection's exact
    Jacobian; others: central differences of 1e-4 of the depth); 0 where the photo cannot
    project the face."""
    return _density_at(view, *_face_frames(vertices, faces))


def _face_frames(vertices: np.ndarray, faces: np.ndarray):
    """Per face, as 1-D columns (x, y, z lists of (F,) arrays): centroid, and two orthonormal
    in-plane directions t1 (along the first edge) and t2."""
    corner = [[vertices[faces[:, k], d] for d in range(3)] for k in range(3)]
    centroid = [(corner[0][d] + corner[1][d] + corner[2][d]) / 3.0 for d in range(3)]
    e1 = [corner[1][d] - corner[0][d] for d in range(3)]
    e2 = [corner[2][d] - corner[0][d] for d in range(3)]
    n = _cross(e1, e2)
    t1 = _unit(e1)
    t2 = _unit(_cross(n, t1))
    return centroid, t1, t2


def _cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _unit(a):
    norm = np.maximum(np.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]), 1e-300)
    return [a[d] / norm for d in range(3)]


def _rotate(view: View, p, translate: bool):
    """R p (+ t): camera-frame columns of world columns p."""
    R, t = view.R, view.t
    return [R[i, 0] * p[0] + R[i, 1] * p[1] + R[i, 2] * p[2] + (t[i] if translate else 0.0) for i in range(3)]


def _density_at(view: View, centroid, t1, t2) -> np.ndarray:
    """:func:`photo_density_of` from the faces' frames (:func:`_face_frames`, columns)."""
    if view.is_pinhole:
        # u = fx X / Z + cx, v = fy Y / Z + cy: d(u, v) / d(scene) along t = J (R t).
        K = view.K
        X, Y, Z = _rotate(view, centroid, True)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / Z
            cols = []
            for t in (t1, t2):
                dX, dY, dZ = _rotate(view, t, False)
                cols.append((K[0, 0] * (dX - X * inv * dZ) * inv, K[1, 1] * (dY - Y * inv * dZ) * inv))
        a = cols[0][0] ** 2 + cols[0][1] ** 2
        b = cols[0][0] * cols[1][0] + cols[0][1] * cols[1][1]
        d = cols[1][0] ** 2 + cols[1][1] ** 2
        s1 = np.sqrt(0.5 * (a + d) + np.sqrt(0.25 * (a - d) ** 2 + b * b))
        return np.nan_to_num(np.where(Z > 1e-12, s1, 0.0), nan=0.0, posinf=0.0)
    c = np.stack(centroid, axis=1)
    h = 1e-4 * np.maximum(np.abs(c @ view.R[2] + view.t[2]), 1e-12)[:, None]
    cols = []
    for t in (t1, t2):
        t = np.stack(t, axis=1)
        plus, _ = project_points(view, c + h * t)
        minus, _ = project_points(view, c - h * t)
        cols.append((plus - minus) / (2 * h))
    a = np.einsum("ij,ij->i", cols[0], cols[0])
    b = np.einsum("ij,ij->i", cols[0], cols[1])
    d = np.einsum("ij,ij->i", cols[1], cols[1])
    s1 = np.sqrt(0.5 * (a + d) + np.sqrt(0.25 * (a - d) ** 2 + b * b))
    return np.nan_to_num(s1, nan=0.0, posinf=0.0)


def photo_density(views: list[View], vertices: np.ndarray, faces: np.ndarray, label: np.ndarray) -> np.ndarray:
    """(F,) :func:`photo_density_of` each face in its photo ``label`` (F,) (-1: 0)."""
    out = np.zeros(len(faces))
    centroid, t1, t2 = _face_frames(vertices, faces)
    order = np.argsort(label, kind="stable")
    bounds = np.concatenate([[0], np.cumsum(np.bincount(label.astype(np.int64) + 1, minlength=len(views) + 1))])
    for v in range(len(views)):
        sel = order[bounds[v + 1]:bounds[v + 2]]
        if len(sel):
            out[sel] = _density_at(views[v], *([[c[sel] for c in col] for col in (centroid, t1, t2)]))
    return out


def _weighted_quantile_per_group(values: np.ndarray, weights: np.ndarray, group: np.ndarray, q: float) -> np.ndarray:
    """(n_groups,) weighted q-quantile of ``values`` within each group id (0..n_groups-1)."""
    n_groups = int(group.max()) + 1
    order = np.lexsort((values, group))
    g, w = group[order], weights[order]
    cum = np.cumsum(w)
    start = np.searchsorted(g, np.arange(n_groups))
    base = np.concatenate([[0.0], cum])[start]
    total = np.bincount(g, w, n_groups)
    target = base + q * total
    # First element of each group whose cumulative weight reaches the target.
    pos = np.searchsorted(cum, target, side="left")
    end = np.searchsorted(g, np.arange(n_groups), side="right") - 1
    return values[order][np.clip(np.minimum(pos, end), start, None)]


def _density_step(density: np.ndarray) -> np.ndarray:
    """Quarter-octave step of densities (> 0): the smallest k with 2^(k / STEPS_PER_OCTAVE) >= density."""
    return np.ceil(np.log2(density) * STEPS_PER_OCTAVE - 1e-9)


def _chart_steps(density: np.ndarray, seen: np.ndarray, weight: np.ndarray, group: np.ndarray) -> np.ndarray:
    """(n_groups,) density step (:func:`_density_step`) of each group's weighted CHART_QUANTILE
    of its seen faces' densities. The step is monotone in the density, so it is the same
    quantile of the faces' steps, which take few values: a (group, step) histogram of the
    weights and its running sums replace a sort of all faces. Groups no photo sees get a step
    below every other (their faces are given a density of their own)."""
    n_groups = int(group.max()) + 1
    valid = seen & (density > 0)
    if not valid.any():
        return np.zeros(n_groups)
    face_step = np.zeros(len(density), dtype=np.int64)
    face_step[valid] = _density_step(density[valid]).astype(np.int64)
    lo = int(face_step[valid].min()) - 1  # bin 0: faces without a density
    n_bins = int(face_step[valid].max()) - lo + 1
    if n_groups * n_bins > 50_000_000:  # a very wide range of densities: sort instead
        chart = _weighted_quantile_per_group(np.where(seen, density, 0.0), weight, group, CHART_QUANTILE)
        return _density_step(np.maximum(chart, 1e-300))
    face_bin = np.where(valid, face_step - lo, 0)
    hist = np.bincount(group * n_bins + face_bin, weight, n_groups * n_bins).reshape(n_groups, n_bins)
    cum = np.cumsum(hist, axis=1)
    first = np.argmax(cum >= CHART_QUANTILE * cum[:, -1:], axis=1)
    return (first + lo).astype(np.float64)


def _median_texel_size(tpu: np.ndarray, areas: np.ndarray) -> float:
    order = np.argsort(tpu, kind="stable")
    cum = np.cumsum(areas[order])
    return float(1.0 / tpu[order][np.searchsorted(cum, 0.5 * cum[-1])])


def plan_density(views: list[View], vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray,
                 areas: np.ndarray, label: np.ndarray, *, texel_size: float | str, max_page_size: int,
                 max_pages: int, threads: int | None = None) -> TexelDensity:
    """Texels per unit of every face (see module docstring).

    Args:
        vertices: (V, 3) scene frame; faces: (F, 3); normals: (F, 3); areas: (F,) units^2;
        label: (F,) the photo that paints each face (-1 none).
        texel_size: "auto" or scene units per texel.
        threads: with more than one (None: all cores), the charts are grouped on a thread of
            their own while the photo densities are computed (the same result either way).
    """
    seen = label >= 0
    if not seen.any():
        raise FrontexError("No photo sees any face of the mesh, so no texel size can be chosen. "
                           "Check that the mesh and the cameras are in the same frame (align them "
                           "with control points: frontex check --write-aligned).")
    grouped = in_background(proto_charts, faces, normals, label, threads=threads) if texel_size == "auto" else None
    density = photo_density(views, vertices, faces, label)
    seen &= density > 0
    charts = None
    if texel_size == "auto":
        mode = "per_chart"
        charts = grouped()
        group = charts
        weight = np.where(seen, areas, 0.0) + 1e-300
        steps = _chart_steps(density, seen, weight, group)
        tpu = np.where(seen, 2.0 ** (steps[group] / STEPS_PER_OCTAVE), 0.0)
    else:
        mode = "fixed"
        tpu = np.where(seen, 1.0 / float(texel_size), 0.0)
    median = _median_texel_size(tpu[seen], areas[seen])
    reference = 1.0 / median
    tpu = np.where(seen, tpu, UNSEEN_SCALE * reference)
    cap_scale = 1.0
    if mode == "per_chart":
        capacity = max_pages * float(max_page_size) ** 2 * PACKING_EFFICIENCY
        need = float(np.sum(areas * tpu ** 2))
        if need > capacity:
            cap_scale = float(np.sqrt(capacity / need))
            tpu = tpu * cap_scale
            log.info("texel density: the photos resolve %.4g-%.4g units per texel; all charts scaled by %.3g "
                     "to fit %d page(s) of %d", 1 / tpu[seen].max() * cap_scale, 1 / tpu[seen].min() * cap_scale,
                     cap_scale, max_pages, max_page_size)
    full = float(np.mean(tpu[seen] >= FULL_RESOLUTION_TOLERANCE * density[seen]))
    sizes = 1.0 / tpu[seen]
    return TexelDensity(texels_per_unit=tpu, photo_density=density, mode=mode, cap_scale=cap_scale,
                        # the same seen densities unless scaled: the same median
                        texel_size=median if cap_scale == 1.0 else _median_texel_size(tpu[seen], areas[seen]),
                        texel_size_range=(float(sizes.min()), float(sizes.max())),
                        full_resolution_share=full, charts=charts)
