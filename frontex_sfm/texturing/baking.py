"""Baking: every atlas texel painted from its photo through the exact face-to-photo map.

For a face with corners X0, X1, X2 (scene frame) at texel coordinates p0, p1, p2 the map from
texel coordinates p = (x, y) to the 3D point is affine inside the face:
``X(p) = A_f p + b_f`` with ``A_f = [X1 - X0, X2 - X0] [p1 - p0, p2 - p0]^-1`` and
``b_f = X0 - A_f p0``. For a pinhole photo the texel-to-photo map is then the exact homography
``H = K [R A_f | R b_f + t]`` (METHOD.md section 5; for a flat chart this is the paper's front
texture); for a photo with lens distortion X(p) goes through the COLMAP camera model instead.

Which photo paints a texel: the first of its face's candidate photos (best first) that sees the
texel's own 3D point (inside the image, in front, not hidden: the depth test of visibility.py)
away from a depth discontinuity of that photo (silhouettes.py: within about a depth-map pixel
plus the sample's filter radius of one, the photo's pixel may mix in the background). Where every
candidate sees the texel only at such an edge, none paints it: it is filled like the texels no
photo sees (fill.py, from the chart's painted texels), so a ridge against the sky takes the roof's
colour and not the sky's. The photo is sampled with a filter matched to the texel's footprint:
trilinear interpolation in a Gaussian pyramid (cv2.pyrDown) at the level where one texel covers
about one pixel, never point sampling.

The page's texels are found in chunks of (face, row) pairs, then two passes run, all on
``threads`` threads (texturing/parallel.py) in work items whose sizes are fixed and whose results
are combined in item order, so the output does not depend on the thread count: the visibility
pass needs only the depth maps (the faces' best photo tested in jobs of about BEST_JOB texels,
later candidates one job per photo); the painting pass streams the photos (one item per photo,
those that paint the most first; a few photos and their pyramids in memory at a time, pyramid
levels made as they are read) and paints, per page, only the texels that photo paints, their
homographies evaluated in float32 relative to each face's first corner.

Texel conventions: see atlas.py (texel (i, j) centre at (i + 0.5, j + 0.5), y down).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from .atlas import Atlas
from ..cameras.view import View, cam_to_img, world_to_cam
from .. import photos
from ..errors import FrontexError
from ..progress import Progress, log
from .adjacency import face_adjacency
from .fill import fill_holes, fill_outward, nearest_known
from .parallel import in_background, thread_map
from .sampling import (LazyPyramid, barycentric, build_pyramid, sample_pyramid,  # noqa: F401 (re-exported)
                       sample_pyramid_parts, sample_trilinear)
from .silhouettes import EDGE_MARGIN, edge_distance
from .view_selection import ViewCandidates
from .visibility import DepthMap

RASTER_WEIGHT = 1 << 18  # (face, texel row) pairs per rasterisation chunk, each weighted by its face's
# bounding-box width + 8 (about the texels a chunk reaches, plus the per-row work)
SAMPLE_CHUNK = 65_536  # texels per sampling chunk (fixed: chunking never depends on the thread count)
BEST_JOB = 1 << 19  # texels per job of the rank-0 visibility test
BIG_FACE = SAMPLE_CHUNK // 4  # texels from which a face's texels are chunked on their own
UNSEEN_FILL = ("smooth", "flat", "mark")


@dataclass
class BakeResult:
    """Pages and figures of the baking stage.

    Attributes:
        pages: list of (H, W, 3) uint8 RGB.
        texels_painted: texels painted from a photo.
        texels_unseen: chart texels that no photo sees (filled, see fill.py).
        texels_fallback: texels painted from a photo other than their face's best (the best one
            does not see them: hidden, outside the image, or only at a silhouette).
        texels_silhouette: texels every candidate photo sees only at a depth discontinuity
            (filled like the unseen ones).
        texels_per_view: (n_views,) int64 texels painted by each photo.
        skipped_photos: names of photos that could not be read.
        unseen_area: surface no photo sees, scene units squared (per face: its area times the
            share of its texels no photo sees).
        seconds: wall seconds of the parts (rasterise, choose, paint, seam offsets, fill, gutter),
            for benchmarks/bench_baking.py; cpu_seconds: the process's CPU seconds of each.
    """

    pages: list[np.ndarray]
    texels_painted: int = 0
    texels_unseen: int = 0
    texels_fallback: int = 0
    texels_silhouette: int = 0
    texels_per_view: np.ndarray | None = None
    skipped_photos: list[str] = field(default_factory=list)
    unseen_area: float = 0.0
    seconds: dict[str, float] = field(default_factory=dict)
    cpu_seconds: dict[str, float] = field(default_factory=dict)


def face_affine_maps(vertices: np.ndarray, faces: np.ndarray, corner_texel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-face affine map texel -> scene point, ``X = A p + b``.

    Returns:
        A: (F, 3, 2), b: (F, 3) (scene units per texel, scene units).
    """
    # On 1-D columns (numpy is slow along axes of length 2 and 3): A = E U^-1 with E the scene
    # edge vectors and U = [[u1, u2], [v1, v2]] the texel edge vectors.
    p = [[np.ascontiguousarray(corner_texel[:, k, d], dtype=np.float64) for d in range(2)] for k in range(3)]
    u1, v1 = p[1][0] - p[0][0], p[1][1] - p[0][1]
    u2, v2 = p[2][0] - p[0][0], p[2][1] - p[0][1]
    det = u1 * v2 - u2 * v1
    inv_det = 1.0 / np.where(np.abs(det) > 1e-12, det, 1e-12)
    i00, i01, i10, i11 = v2 * inv_det, -u2 * inv_det, -v1 * inv_det, u1 * inv_det
    A = np.empty((len(faces), 3, 2))
    b = np.empty((len(faces), 3))
    corner = [np.ascontiguousarray(faces[:, k]) for k in range(3)]
    for d in range(3):
        column = np.ascontiguousarray(vertices[:, d], dtype=np.float64)
        x0 = column[corner[0]]
        e1, e2 = column[corner[1]] - x0, column[corner[2]] - x0
        a0 = e1 * i00 + e2 * i10
        a1 = e1 * i01 + e2 * i11
        A[:, d, 0], A[:, d, 1] = a0, a1
        b[:, d] = x0 - (a0 * p[0][0] + a1 * p[0][1])
    return A, b


def face_homographies(view: View, A: np.ndarray, b: np.ndarray, faces: np.ndarray | None = None) -> np.ndarray:
    """(F, 3, 3) exact homographies texel -> photo pixel, ``K [R A | R b + t]`` (pinhole views).

    With ``faces`` (bool (F,) or indices), only those rows are computed (the others are zero).
    """
    K, R, t = view.K, view.R, view.t
    H = np.zeros((len(A), 3, 3))
    sel = slice(None) if faces is None else faces
    M = np.concatenate([R @ A[sel], (b[sel] @ R.T + t)[:, :, None]], axis=2)
    H[sel] = K @ M
    return H


def rasterize_page(corner_texel: np.ndarray, face_ids: np.ndarray, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Face id of every texel of one page, -1 where none.

    Conservative: a texel belongs to a face when its square overlaps the face's triangle, so the
    texels around a chart's border that bilinear filtering reads are painted from the face's own
    map rather than left to the gutter fill. Texels whose centre lies inside a face take that
    face; the others (border texels) take any face whose triangle their square overlaps.

    Scanline spans: with each edge as a signed distance ``d_k = a x + b y + c`` (positive
    inside), a texel row's centres inside the face form one run of x, bounded by the edges with
    ``a > 0`` (from below) and ``a < 0`` (from above); the texels whose square reaches the face
    (``d_k >= -m_k`` at the centre, ``m_k`` the half-diagonal reach of the square along the
    edge's normal) form a wider run. So the work is per face and row, then one index per texel.

    Args:
        corner_texel: (Fp, 3, 2) texel coordinates of the page's faces.
        face_ids: (Fp,) ids written into the map.
        size: (width, height) of the page.

    Returns:
        face_map: (H, W) int32; border: (H, W) bool, True for texels whose centre is outside
        their face (their sample point must be clamped onto the face).
    """
    width, height = size
    code, _ = _rasterize(corner_texel, face_ids, size)
    border = code < -1
    face_map = np.where(border, -2 - code, code)
    return face_map.reshape(height, width), border.reshape(height, width)


def _rasterize(corner_texel: np.ndarray, face_ids: np.ndarray, size: tuple[int, int], threads: int | None = 1):
    """:func:`rasterize_page` as one flat (H * W,) int32 map: the face id of texels whose centre
    is inside a face, ``-2 - id`` for border texels, -1 for none; and the texels each face's
    square reaches, in face order (then rows, then columns): a list of :class:`_Span` per chunk.

    Of the faces whose centre test a texel passes, the last in face order takes it; a texel
    whose centre is inside none goes to the last face in face order whose square reaches it.
    The page's (face, texel row) pairs are cut into chunks of about RASTER_WEIGHT (rows weighted
    by their face's bounding-box width, so one big face is several chunks and thousands of small
    ones are one); the chunks' spans are found on ``threads`` threads and written in chunk
    order, so neither the chunks nor the result depend on the thread count."""
    width, height = size
    bounds = _face_bounds(corner_texel, size)
    x_lo, x_hi, y_lo, ny = bounds[2], bounds[3], bounds[4], bounds[6]
    pair_end = np.cumsum(ny)
    pair_start = pair_end - ny
    n_pairs = int(pair_end[-1]) if len(ny) else 0
    if n_pairs == 0:
        return np.full(width * height, -1, dtype=np.int32), []
    # Chunk cuts at multiples of RASTER_WEIGHT of the cumulative row weight, inside a face at
    # the row where its share is reached.
    w = np.maximum(x_hi - x_lo, 0.0) + 8.0
    weight_end = np.cumsum(ny * w)
    targets = np.arange(RASTER_WEIGHT, weight_end[-1], RASTER_WEIGHT)
    f = np.searchsorted(weight_end, targets, side="right")
    rows_in = np.floor((targets - (weight_end[f] - ny[f] * w[f])) / w[f]).astype(np.int64)
    cuts = np.unique(np.concatenate([[0, n_pairs], pair_start[f] + np.minimum(rows_in, ny[f])]))
    chunks = list(zip(cuts[:-1].tolist(), cuts[1:].tolist()))
    first_row = (pair_start - y_lo.astype(np.int64))  # pair index - row of a face's pairs

    def spans(chunk):
        a, b = chunk
        f0 = int(np.searchsorted(pair_end, a, side="right"))
        f1 = int(np.searchsorted(pair_end, b - 1, side="right")) + 1
        part = ny[f0:f1].copy()
        part[0] -= a - int(pair_start[f0])
        part[-1] -= int(pair_end[f1 - 1]) - b
        columns = _edge_columns(bounds, slice(f0, f1))
        fl = np.repeat(np.arange(f1 - f0), part)  # intp: an int32 index is converted at every gather

        def col(key):  # a per-face column at the chunk's (face, texel row) pairs
            return columns[key][fl]

        y = np.arange(a, b, dtype=np.int64) - first_row[f0:f1][fl]
        yc = y + 0.5
        # q yc of the two lower-bound and the two upper-bound slots, shared by both runs.
        qy = [np.multiply(col(f"q{side}{j}"), yc) for side in "LU" for j in range(2)]
        # Rows cut by a horizontal edge (only faces that have one).
        cut = {name: (columns["row0" + name] != columns["y0"]).any() or (columns["row1" + name] != columns["y1"]).any()
               for name in ("in", "touch")}
        out = []
        for name in ("in", "touch"):
            first = np.maximum(qy[0] + col(f"rL{name}0"), qy[1] + col(f"rL{name}1"))
            first = np.maximum(np.ceil(first, out=first), col("x0"), out=first)
            last = np.minimum(qy[2] + col(f"rU{name}0"), qy[3] + col(f"rU{name}1"))
            last = np.minimum(np.floor(last, out=last), col("x1"), out=last)
            if cut[name]:
                last[(y < col("row0" + name)) | (y > col("row1" + name))] = -1.0
            out.append((first.astype(np.int32), np.maximum(last, first - 1).astype(np.int32)))
        (i0, i1), (t0, t1) = out
        # Each pair's touch run (left border texels, inside ones, right border ones) expanded
        # in row-major order, once: per-texel columns as running sums of their steps at the
        # runs' starts (sequential passes; no per-texel index into the pairs).
        count = t1 - t0 + 1
        nz = np.flatnonzero(count > 0)
        c = count[nz]
        n = int(c.sum())
        off = np.cumsum(c) - c
        row_start = y[nz].astype(np.int32) * np.int32(width)
        first_lin = row_start + t0[nz]
        lin = np.ones(n, dtype=np.int32)
        if n:
            lin[off] = np.diff(first_lin, prepend=np.int32(0)) - np.concatenate([[0], c[:-1] - 1]).astype(np.int32)
        np.cumsum(lin, out=lin)
        fid = np.zeros(n, dtype=np.int32)
        fid[off] = np.diff(face_ids[f0:f1].astype(np.int32)[fl[nz]], prepend=np.int32(0))
        np.cumsum(fid, out=fid)
        # Inside: +1 where a run's inside part starts, -1 past its end (distinct positions
        # among the starts and among the ends), summed.
        t0, i0, i1 = t0[nz], i0[nz], i1[nz]
        np.maximum(i0, t0, out=i0)
        np.minimum(i1, t0 + c - 1, out=i1)
        has = np.flatnonzero(i1 >= i0)
        step = np.zeros(n + 1, dtype=np.int8)
        step[off[has] + (i0[has] - t0[has])] = 1
        step[off[has] + (i1[has] - t0[has]) + 1] -= 1
        inside = np.cumsum(step[:n], dtype=np.int8).view(bool)
        # The inside texels' map entries, the others sent to the map's spare last entry (a
        # scatter without compressing the arrays first).
        to = np.where(inside, lin, np.int32(width * height))
        out = np.flatnonzero(~inside)
        return _Span(lin, fid, to, lin[out], fid[out])

    code = np.full(width * height + 1, -1, dtype=np.int32)
    done = []
    for span in thread_map(spans, chunks, threads):
        code[span.to] = span.fid
        span.to = None
        done.append(span)
    # Border texels after all inside ones: a texel whose centre is inside some face keeps it; of
    # the others, the last face whose square reaches them (in face order) takes them.
    spare = np.int32(width * height)
    for span in done:
        code[np.where(code[span.out_lin] < 0, span.out_lin, spare)] = -2 - span.out_fid
        span.out_lin = span.out_fid = None
    return code[:-1], done


@dataclass
class _Span:
    """The texels one chunk of (face, row) pairs reaches (int32 (n,) each, face order, then rows,
    then columns): ``lin`` y * W + x, ``fid`` the face; and, until the page's map is
    written, ``to``: lin for the texels whose centre is inside, else the spare entry H * W, and
    ``out_lin``, ``out_fid``: lin and fid of the others."""

    lin: np.ndarray
    fid: np.ndarray
    to: np.ndarray | None
    out_lin: np.ndarray | None
    out_fid: np.ndarray | None


def _face_bounds(corner_texel: np.ndarray, size: tuple[int, int]):
    """Per face (1-D columns: numpy is slow along axes of length 3): corners px, py (lists of 3
    float64 (F,)), the texel squares [i, i+1) that meet its bounding box x_lo, x_hi, y_lo, y_hi
    (float64 (F,), clipped to the page) and its rows ny (int64 (F,))."""
    width, height = size
    px = [np.ascontiguousarray(corner_texel[:, k, 0], dtype=np.float64) for k in range(3)]
    py = [np.ascontiguousarray(corner_texel[:, k, 1], dtype=np.float64) for k in range(3)]
    x_lo = np.clip(np.floor(np.minimum(np.minimum(px[0], px[1]), px[2])), 0, width)
    x_hi = np.clip(np.ceil(np.maximum(np.maximum(px[0], px[1]), px[2])), 0, width)
    y_lo = np.clip(np.floor(np.minimum(np.minimum(py[0], py[1]), py[2])), 0, height)
    y_hi = np.clip(np.ceil(np.maximum(np.maximum(py[0], py[1]), py[2])), 0, height)
    ny = np.maximum(y_hi - y_lo, 0).astype(np.int64)
    return px, py, x_lo, x_hi, y_lo, y_hi, ny


def _edge_columns(bounds, sl: slice) -> dict[str, np.ndarray]:
    """The per-face columns of the scanline spans of faces ``sl`` (:func:`_face_bounds`).

    Edge k (corner k to k + 1) as d_k = a x + b y + c, positive inside, (a, b) a unit normal; a
    texel square reaches m_k = (|a| + |b|) / 2 past the edge from its centre. Per edge, the
    run's bound in a row of centre yc is x - 0.5 = q yc + r: a lower bound where a > 0, an upper
    one where a < 0 (the other kind gets q = 0, r = -+inf). Edges with a = 0 (|a| < 1e-9) bound
    the rows instead: b yc + c + reach >= 0, b = +-1. "in": centres inside; "touch": squares
    that reach the face."""
    px, py = [p[sl] for p in bounds[0]], [p[sl] for p in bounds[1]]
    x_lo, x_hi, y_lo, y_hi = (v[sl] for v in bounds[2:6])
    ex = [px[(k + 1) % 3] - px[k] for k in range(3)]
    ey = [py[(k + 1) % 3] - py[k] for k in range(3)]
    orient = np.sign(ex[0] * ey[2] - ey[0] * ex[2])  # -cross(e0, -e2)
    columns = {"x0": x_lo, "x1": x_hi - 1.0, "y0": y_lo, "y1": y_hi - 1.0}
    row_first = {"in": y_lo.copy(), "touch": y_lo.copy()}
    row_last = {"in": y_hi - 1.0, "touch": y_hi - 1.0}
    q, r, lower, upper = [], {"in": [], "touch": []}, [], []
    for k in range(3):
        a, b = ey[k] * orient, -ex[k] * orient
        norm = np.maximum(np.hypot(a, b), 1e-12)
        a /= norm
        b /= norm
        c = -(a * px[k] + b * py[k])
        m = 0.5 * (np.abs(a) + np.abs(b))
        flat = np.abs(a) < 1e-9
        lower.append(a >= 1e-9)
        upper.append(a <= -1e-9)
        safe = np.where(flat, 1.0, a)
        q.append(-b / safe)
        for name, reach in (("in", 0.0), ("touch", m)):
            r[name].append(-(c + reach) / safe - 0.5)
            if flat.any():
                y_edge = -(c + reach) / np.where(flat, b, 1.0) - 0.5
                row_first[name] = np.where(flat & (b > 0), np.maximum(row_first[name], np.ceil(y_edge)), row_first[name])
                row_last[name] = np.where(flat & (b < 0), np.minimum(row_last[name], np.floor(y_edge)), row_last[name])
    # A triangle has at most two edges of each kind (their normals' x parts cannot all have one
    # sign): two slots per kind, the second a copy of the first where there is one edge, an
    # empty bound (q = 0, r = -+inf) where there is none. The max / min over the slots is the
    # one over the edges of that kind.
    for side, kind, empty in (("L", lower, -np.inf), ("U", upper, np.inf)):
        first = np.where(kind[0], 0, np.where(kind[1], 1, 2))
        second = np.where(kind[2] & (first < 2), 2, np.where(kind[1] & (first < 1), 1, first))
        none = ~(kind[0] | kind[1] | kind[2])
        for j, pick in enumerate((first, second)):
            is0, is1 = pick == 0, pick == 1

            def edge(values):  # values[pick] (np.choose is slower)
                return np.where(is0, values[0], np.where(is1, values[1], values[2]))

            columns[f"q{side}{j}"] = np.where(none, 0.0, edge(q))
            for name in ("in", "touch"):
                columns[f"r{side}{name}{j}"] = np.where(none, empty, edge(r[name]))
    for name in ("in", "touch"):
        columns["row0" + name], columns["row1" + name] = row_first[name], row_last[name]
    return columns


def _owned_texels(code: np.ndarray, spans: list[_Span], width: int, corner_texel: np.ndarray,
                  threads: int | None = 1):
    """Every texel of the page (``code``, ``spans``: :func:`_rasterize`) in the order of the
    faces (and, within a face, rows and columns): each texel lies in the span of every face
    whose square reaches it, and is kept in the span of the face that owns it. Returns (lin,
    face) int32, border (bool: the centre is outside the face) and the sample points px, py
    (float32: the centre, clamped onto the face's triangle ``corner_texel`` (F, 3, 2), indexed
    by face id, for border texels), (N,) each; one job per span on ``threads`` threads."""
    def owned(span):  # the span's texels that its faces own, as indices into the span
        c = code[span.lin]
        fid = span.fid
        mine = c == fid
        mine |= np.equal(c, -2 - fid)
        return np.flatnonzero(mine)

    keeps = list(thread_map(owned, spans, threads))
    ends = np.cumsum([len(k) for k in keeps], dtype=np.int64)
    n = int(ends[-1]) if len(ends) else 0
    # Written in place, chunk by chunk on the threads (no concatenation afterwards).
    lin = np.empty(n, dtype=np.int32)
    face = np.empty(n, dtype=np.int32)
    border = np.empty(n, dtype=bool)
    px = np.empty(n, dtype=np.float32)
    py = np.empty(n, dtype=np.float32)

    def write(job):
        span, keep, end = job
        sl = slice(end - len(keep), end)
        lin_k, face_k, px_k, py_k, border_k = lin[sl], face[sl], px[sl], py[sl], border[sl]
        np.take(span.lin, keep, out=lin_k, mode="clip")  # "raise" would buffer the output
        np.take(span.fid, keep, out=face_k, mode="clip")
        np.less(code[lin_k], 0, out=border_k)
        row = lin_k // np.int32(width)
        np.add(row, np.float32(0.5), out=py_k)
        np.multiply(row, np.int32(width), out=row)
        np.subtract(lin_k, row, out=row)
        np.add(row, np.float32(0.5), out=px_k)
        b = np.flatnonzero(border_k)
        if len(b):
            p = clamp_to_triangles(np.stack([px_k[b], py_k[b]], axis=1).astype(np.float64), corner_texel[face_k[b]])
            px_k[b], py_k[b] = p[:, 0], p[:, 1]

    for _ in thread_map(write, zip(spans, keeps, ends.tolist()), threads):
        pass
    return lin, face, border, px, py


def clamp_to_triangles(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Move points p (N, 2) that lie outside their triangles tri (N, 3, 2) onto them.

    Border texels of a chart (conservative rasterisation) then read the photo at the face's own
    edge, not past it where the photo may show the background or another surface.
    """
    return np.einsum("nk,nkd->nd", barycentric(p, tri), tri)


def texel_points(lin: np.ndarray, width: int, face: np.ndarray, border: np.ndarray,
                 corner_texel: np.ndarray) -> np.ndarray:
    """(N, 2) sample points of texels ``lin`` (y * width + x): their centres, clamped onto their
    face ``face`` (N,) where ``border`` (N,) says the centre lies outside it."""
    p = np.stack([lin % width + 0.5, lin // width + 0.5], axis=1).astype(np.float64)
    if border.any():
        p[border] = clamp_to_triangles(p[border], corner_texel[face[border]])
    return p


def texel_to_photo(view: View, A: np.ndarray, b: np.ndarray, face: np.ndarray, p: np.ndarray,
                   H: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Photo coordinates and footprint of texel sample points p (N, 2) of faces ``face`` (N,).

    Pinhole photos use the exact homography H (F, 3, 3); distorted photos map the texel's 3D
    point through the camera model. The footprint is the longer of the two columns of the
    map's Jacobian (photo pixels per texel), by finite differences for distorted photos.

    Returns:
        uv: (N, 2) COLMAP pixel coordinates; footprint: (N,) pixels.
    """
    if H is not None:
        Hf = H[face]
        m = np.einsum("nij,nj->ni", Hf[:, :, :2], p) + Hf[:, :, 2]
        uv = m[:, :2] / m[:, 2:3]
        # d(uv)/dp = (H[:2, :2] - uv H[2, :2]) / m_z
        J = (Hf[:, :2, :2] - uv[:, :, None] * Hf[:, 2:3, :2]) / m[:, 2:3, None]
        foot = np.maximum(np.linalg.norm(J[:, :, 0], axis=1), np.linalg.norm(J[:, :, 1], axis=1))
        return uv, foot
    Af, bf = A[face], b[face]
    X = np.einsum("nij,nj->ni", Af, p) + bf
    cam = world_to_cam(view, X)
    uv, _ = cam_to_img(view.camera, cam)
    dx = cam_to_img(view.camera, cam + Af[:, :, 0] @ view.R.T)[0] - uv
    dy = cam_to_img(view.camera, cam + Af[:, :, 1] @ view.R.T)[0] - uv
    foot = np.maximum(np.linalg.norm(dx, axis=1), np.linalg.norm(dy, axis=1))
    return uv, np.nan_to_num(foot, nan=1.0)


def read_photo(view: View) -> np.ndarray:
    """The photo as (H, W, 3) uint8 RGB, raw pixel order (EXIF orientation ignored, as COLMAP does);
    a truncated or damaged file raises (:mod:`frontex_sfm.photos`)."""
    return photos.read_photo(view)


def fill_empty(page: np.ndarray, painted: np.ndarray) -> np.ndarray:
    """Give every texel not painted the colour of the nearest painted texel.

    The gutters around the charts (and everything beyond them) thus continue the charts' border
    colours outward, so bilinear filtering and mipmaps never read an empty texel. One call of
    OpenCV's distance transform with labels (DIST_LABEL_PIXEL numbers the painted texels in
    raster order) does it for a whole page.

    Args:
        page: (H, W, 3) float32 colours (garbage where not painted).
        painted: (H, W) bool.
    """
    if page.dtype == np.uint8:
        return fill_outward(page, painted)
    if painted.all():
        return page
    if not painted.any():
        return np.zeros_like(page)
    _, label = cv2.distanceTransformWithLabels((~painted).astype(np.uint8), cv2.DIST_L2, 3,
                                               labelType=cv2.DIST_LABEL_PIXEL)
    return page[painted][label - 1]


@dataclass
class _Page:
    """The chart texels of one page, grouped by their face's best photo, then by face.

    The texels whose face's best photo is v are one slice ``texel_start[v + 1]:texel_start[v + 2]``
    (photo -1, faces no photo sees, first), and their faces ``faces[face_start[v + 1]:face_start[v + 2]]``
    in the same order, ``counts`` texels each: per-face values reach those texels by np.repeat
    (sequential), not by a gather per texel.
    """

    size: tuple[int, int]
    lin: np.ndarray  # (N,) int32 texel index y * W + x
    face: np.ndarray  # (N,) int32
    px: np.ndarray  # (N,) float32 sample point (texel centre, or clamped onto its face)
    py: np.ndarray
    faces: np.ndarray  # (Fp,) int64 the page's faces, in the order of their texels
    counts: np.ndarray  # (Fp,) int64 texels of each
    face_start: np.ndarray  # (n_views + 2,) start of each best photo's faces in ``faces``
    texel_start: np.ndarray  # (n_views + 2,) start of each best photo's texels

    def best_slice(self, v: int) -> tuple[slice, slice]:
        """(texels, faces) whose face's best photo is v."""
        return (slice(int(self.texel_start[v + 1]), int(self.texel_start[v + 2])),
                slice(int(self.face_start[v + 1]), int(self.face_start[v + 2])))


def _page_texels(atlas: Atlas, page_index: int, best: np.ndarray, n_views: int, threads: int | None = 1) -> _Page:
    size = atlas.page_sizes[page_index]
    on_page = np.flatnonzero(atlas.face_page == page_index)
    on_page = on_page[np.argsort(best[on_page], kind="stable")]  # by best photo, then face id
    code, spans = _rasterize(atlas.corner_texel[on_page], on_page.astype(np.int32), size, threads)
    lin, face, _, px, py = _owned_texels(code, spans, size[0], atlas.corner_texel, threads)
    del code, spans
    counts = np.bincount(face, minlength=len(best))[on_page]
    photo_of_face = best[on_page].astype(np.int64)
    face_start = _bounds(photo_of_face, n_views)
    texel_start = np.concatenate([[0], np.cumsum(counts)])[face_start]
    return _Page(size=size, lin=lin, face=face, px=px, py=py, faces=on_page, counts=counts,
                 face_start=face_start, texel_start=texel_start)


class _PhotoMaps:
    """Texel -> photo maps of some faces in one photo.

    Pinhole photos: each face's homography ``K [R | t] G_f`` with ``G_f = [[A_f, A_f o_f + b_f],
    [0, 0, 1]]``, the face's texel -> scene map shifted to its first corner o_f (so that the
    texel offsets p - o are small and float32 keeps about 1e-4 pixels), kept as 9 float32
    coefficients per face; the homogeneous third coordinate is the camera-frame depth. Other
    photos: the 3D point through the camera model (float64).

    Per-texel values come either from runs of whole faces (``counts`` texels per face, in the
    order of ``faces``: :meth:`project` with ``counts``) or per texel (``face``: a gather).
    """

    def __init__(self, view: View, baker: "_Baker", faces: np.ndarray, extra: dict | None = None):
        """``faces``: (n,) the faces whose texels will be asked for; ``extra``: more per-face
        columns (F,) to carry along, e.g. the silhouette margin."""
        self.view = view
        self.pinhole = view.is_pinhole
        self.faces = faces = np.asarray(faces, dtype=np.int64)
        self.row = None
        self.baker = baker
        ox, oy = baker.origin
        self.cols = {"ox": ox[faces], "oy": oy[faces]}
        if self.pinhole:
            P = view.K @ np.concatenate([view.R, view.t[:, None]], axis=1)
            # (3, 3, n): the faces' rows of [A, A o + b], gathered once (not once per coefficient).
            # (3, 3, n): the faces' rows of [A, A o + b], gathered once (not once per coefficient).
            # Elementwise, not a matrix product: BLAS would wake its thread pool, whose spinning
            # costs more CPU than this (3 x 3 x 3 multiply-adds per face) takes.
            G = baker.G[:3].reshape(9, -1)[:, faces].reshape(3, 3, -1)
            for i in range(3):
                for j in range(3):
                    acc = P[i, 3] * (j == 2) + P[i, 0] * G[0, j] + P[i, 1] * G[1, j] + P[i, 2] * G[2, j]
                    self.cols[f"c{3 * i + j}"] = acc.astype(np.float32)
        for key, value in (extra or {}).items():
            self.cols[key] = value[faces]

    def _rows(self, face: np.ndarray) -> np.ndarray:
        if self.row is None:
            self.row = np.full(len(self.baker.faces), -1, dtype=np.int32)
            self.row[self.faces] = np.arange(len(self.faces), dtype=np.int32)
        return self.row[face]

    def expander(self, counts: np.ndarray | None = None, faces: slice = slice(None), face: np.ndarray | None = None):
        """A function key -> per-texel column: np.repeat over ``counts`` (texels of each of the
        ``faces`` slice of ``self.faces``, in order) or a gather by the texels' ``face``."""
        if counts is not None:
            if len(counts) == 1:  # one face: its values as scalars (the same arithmetic)
                return lambda key: self.cols[key][faces][0]
            return lambda key: np.repeat(self.cols[key][faces], counts)
        r = self._rows(face)
        return lambda key: self.cols[key][r]

    def project(self, get, px: np.ndarray, py: np.ndarray, footprint: bool = False, face=None):
        """Photo coordinates (COLMAP convention) u, v and camera-frame depth z (float32 (m,) each;
        NaN where the model cannot project) of texel sample points (px, py), their per-face values
        from ``get`` (:meth:`expander`), and with ``footprint`` their footprint (photo pixels per
        texel, the longer column of the map's Jacobian), else None. ``face`` (m,): the texels'
        faces (distorted photos only)."""
        if not self.pinhole:
            p = np.stack([px, py], axis=1).astype(np.float64)
            A, b = self.baker.A, self.baker.b
            uv, foot = texel_to_photo(self.view, A, b, face, p)
            X = np.einsum("nij,nj->ni", A[face], p) + b[face]
            z = X @ self.view.R[2] + self.view.t[2]
            return (uv[:, 0].astype(np.float32), uv[:, 1].astype(np.float32), z.astype(np.float32),
                    foot.astype(np.float32) if footprint else None)
        dx = px - get("ox")
        dy = py - get("oy")
        c6, c7 = get("c6"), get("c7")
        mz = c6 * dx + c7 * dy + get("c8")
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = np.float32(1.0) / mz
            c0, c1, c3, c4 = get("c0"), get("c1"), get("c3"), get("c4")
            u = (c0 * dx + c1 * dy + get("c2")) * inv
            v = (c3 * dx + c4 * dy + get("c5")) * inv
            foot = None
            if footprint:
                j0 = np.hypot(c0 - u * c6, c3 - v * c6)
                j1 = np.hypot(c1 - u * c7, c4 - v * c7)
                foot = np.maximum(j0, j1) * np.abs(inv)
        return u, v, mz, foot


def _bounds(view: np.ndarray, n_views: int) -> np.ndarray:
    """(n_views + 2,) start of the runs of -1, 0, 1, ... in ``view`` (N,) sorted stably by value."""
    return np.concatenate([[0], np.cumsum(np.bincount(view.astype(np.int64) + 1, minlength=n_views + 1))])


def _chunks(n: int):
    """Slices of at most SAMPLE_CHUNK of range(n)."""
    return [slice(c0, min(c0 + SAMPLE_CHUNK, n)) for c0 in range(0, n, SAMPLE_CHUNK)]


def _face_chunks(counts: np.ndarray):
    """Chunks of at most SAMPLE_CHUNK texels of runs of whole faces (``counts`` texels each,
    consecutive): (texel slice, face slice, texels of each of those faces inside the chunk).
    A face of BIG_FACE texels or more has chunks of its own (its per-face values are then
    scalars, :meth:`_PhotoMaps.expander`, not repeated per texel)."""
    ends = np.cumsum(counts)
    n = int(ends[-1]) if len(ends) else 0
    big = np.flatnonzero(counts >= BIG_FACE)
    bounds = np.unique(np.concatenate([[0, n], ends[big] - counts[big], ends[big]])).tolist()
    out = []
    for sl in (slice(c0, min(c0 + SAMPLE_CHUNK, b)) for a, b in zip(bounds[:-1], bounds[1:])
               for c0 in range(a, b, SAMPLE_CHUNK)):
        f0 = int(np.searchsorted(ends, sl.start, side="right"))
        f1 = int(np.searchsorted(ends, sl.stop - 1, side="right")) + 1
        part = counts[f0:f1].copy()
        part[0] -= sl.start - (int(ends[f0 - 1]) if f0 > 0 else 0)
        part[-1] -= int(ends[f1 - 1]) - sl.stop
        out.append((sl, slice(f0, f1), part))
    return out


def _face_maps(vertices: np.ndarray, faces: np.ndarray, corner_texel: np.ndarray):
    """The per-face maps the passes share: A (F, 3, 2) and b (F, 3) of :func:`face_affine_maps`,
    the faces' first corners o (two float32 (F,) columns) and G (4, 3, F), per face
    ``[[A, A o + b], [0, 0, 1]]`` (texel offsets from o -> homogeneous scene point)."""
    A, b = face_affine_maps(vertices, faces, corner_texel)
    o = corner_texel[:, 0].astype(np.float32)
    origin = (np.ascontiguousarray(o[:, 0]), np.ascontiguousarray(o[:, 1]))
    G = np.zeros((4, 3, len(faces)))
    G[:3, :2] = A.transpose(1, 2, 0)
    G[:3, 2] = b.T + A[:, :, 0].T * origin[0].astype(np.float64) + A[:, :, 1].T * origin[1].astype(np.float64)
    G[3, 2] = 1.0
    return A, b, origin, G


class _Baker:
    """The state shared by the two passes (see module docstring)."""

    def __init__(self, vertices, faces, atlas, candidates, views, depth_maps, depth_tolerance, min_angle_cos,
                 correction, blend, strict, maps=None):
        """``maps``: :func:`_face_maps` of these faces (computed here when None)."""
        self.vertices, self.faces, self.atlas = vertices, faces, atlas
        self.candidates, self.views, self.depth_maps = candidates, views, depth_maps
        self.depth_tolerance, self.min_angle_cos = depth_tolerance, min_angle_cos
        self.correction, self.blend, self.strict = correction, blend, strict
        self.A, self.b, self.origin, self.G = maps if maps is not None else _face_maps(vertices, faces,
                                                                                      atlas.corner_texel)
        self.pages: list[_Page] = []
        self.view_of: list[np.ndarray] = []  # per page (N,) int16 photo painting each texel, -1 none
        self.extra: list[dict[int, np.ndarray]] = []  # per page: photo -> texels it paints outside its best slice
        self.painted_by: np.ndarray | None = None  # (n_views,) texels each photo paints
        self.images: list[np.ndarray] = []  # per page (H, W, 3) uint8, painted by the threads
        self.colours: list[np.ndarray] | None = None  # per page (N, 3) float32 (seam blending only)
        self._edges: dict[int, np.ndarray] = {}
        self.best_maps: list[dict[int, list]] = []  # per page: photo -> (texels, (u, v, footprint)) of its clean best texels
        self.photo_seconds: dict[int, tuple[float, float]] = {}  # photo -> (decode, pyramid) seconds

    # ------------------------------------------------------------------ visibility pass
    def _depth_test(self, v: int, rank: int, maps: _PhotoMaps, get, px, py, face=None, footprint: bool = False):
        """(seen, seen away from a silhouette) (m,) bool of texels (px, py) in photo v; with
        ``footprint`` also their (u, v, footprint) in photo v (float32 (m,) each, see
        :meth:`_PhotoMaps.project`), which the painting pass then reuses."""
        view, dm = self.views[v], self.depth_maps[v]
        h, w = dm.depth.shape
        u, vv, z, foot = maps.project(get, px, py, footprint=footprint, face=face)
        with np.errstate(invalid="ignore"):
            inside = (z > 0) & (u >= 0) & (u < view.width) & (vv >= 0) & (vv < view.height)
            ci = (u * np.float32(1.0 / dm.scale[0])).astype(np.int32)
            cj = (vv * np.float32(1.0 / dm.scale[1])).astype(np.int32)
        np.clip(ci, 0, w - 1, out=ci)
        np.clip(cj, 0, h - 1, out=cj)
        cell = cj * np.int32(w) + ci
        seen = inside & (z * np.float32(1.0 - self.depth_tolerance) <= self._near[v][cell])
        clean = seen & (self._edges[v][cell] > get("margin"))
        if footprint:
            return seen, clean, (u, vv, foot)
        return seen, clean

    def _margin(self, v: int, rank: int, faces: np.ndarray) -> np.ndarray:
        """(F,) float32 silhouette margin of ``faces`` in photo v (others 0): EDGE_MARGIN depth-map
        pixels plus the radius of the sample's filter (half its footprint: the photo's pixels per
        unit on the face over the texels')."""
        dm = self.depth_maps[v]
        margin = np.zeros(len(self.faces), dtype=np.float32)
        foot = self.candidates.pixels_per_unit[faces, rank] / self.atlas.texels_per_unit[faces]
        margin[faces] = EDGE_MARGIN + 0.5 * foot / float(np.mean(dm.scale))
        return margin

    def _prepare_photo(self, v: int) -> None:
        if v not in self._edges:  # each photo is prepared by one thread (a job of its own, or its rank-k job)
            self._edges[v] = edge_distance(self.views[v], self.depth_maps[v], self.min_angle_cos).ravel()
            # The per-texel test allows for the surface's own slope (DepthMap.reach).
            self._near[v] = self.depth_maps[v].reach.ravel()

    def best_jobs(self, photos: list[int]) -> list[tuple[int, int, int, list]]:
        """The rank-0 work in jobs of about BEST_JOB texels: (photo v, page p, start of the
        job's faces in v's best slice of p, its chunks of :func:`_face_chunks`, their face slices
        relative to that start). A photo's texels are split (not one job per photo), so one
        photo seen best by a third of the surface does not keep one thread busy alone; the split
        is fixed, not a function of the thread count."""
        jobs = []
        for v in photos:
            for p, page in enumerate(self.pages):
                ts, fs = page.best_slice(v)
                chunks = _face_chunks(page.counts[fs]) if ts.stop > ts.start else []
                group: list = []
                size = 0
                for chunk in chunks + [None]:
                    if group and (chunk is None or size + (chunk[0].stop - chunk[0].start) > BEST_JOB):
                        f0 = group[0][1].start
                        jobs.append((v, p, f0, [(sl, slice(fsl.start - f0, fsl.stop - f0), part)
                                                for sl, fsl, part in group]))
                        group, size = [], 0
                    if chunk is not None:
                        group.append(chunk)
                        size += chunk[0].stop - chunk[0].start
        return jobs

    def test_best(self, job: tuple[int, int, int, list]):
        """Rank 0, one job of :meth:`best_jobs`: texels of faces whose best photo is v, on page p.
        Returns (texel slice of the page, seen, clean (n,) bool, kept): kept are the photo
        coordinates and footprints of the clean ones (the texels photo v will paint), per chunk
        the texels (a slice where all are clean, else indices) and their (u, v, footprint), for
        the painting pass (``self.best_maps[p][v]``)."""
        v, p, f0, chunks = job
        page = self.pages[p]
        ts, fs = page.best_slice(v)
        faces = page.faces[fs.start + f0:fs.start + chunks[-1][1].stop + f0]
        first, last = chunks[0][0].start, chunks[-1][0].stop
        seen = np.zeros(last - first, dtype=bool)
        clean = np.zeros(last - first, dtype=bool)
        kept = []
        maps = _PhotoMaps(self.views[v], self, faces, {"margin": self._margin(v, 0, faces)})
        for sl, fsl, part in chunks:
            get = maps.expander(part, fsl)
            t = slice(ts.start + sl.start, ts.start + sl.stop)
            here = slice(sl.start - first, sl.stop - first)
            face = page.face[t] if not maps.pinhole else None
            seen[here], clean[here], uvf = self._depth_test(v, 0, maps, get, page.px[t], page.py[t], face,
                                                            footprint=True)
            mine = np.flatnonzero(clean[here])
            if len(mine) == sl.stop - sl.start:
                kept.append((t, uvf))
            elif len(mine):
                kept.append((mine + t.start, tuple(a[mine] for a in uvf)))
        return slice(ts.start + first, ts.start + last), seen, clean, kept

    def test_rank(self, job: tuple[int, int, list[np.ndarray]]) -> list[tuple[np.ndarray, np.ndarray]]:
        """Rank >= 1: for photo v and per page the texels (indices) whose candidate v is at that
        rank: (seen, clean), (n,) bool each."""
        v, rank, per_page = job
        self._prepare_photo(v)
        # Only the faces of the texels asked about (few: those still without a photo).
        face_ids = np.unique(np.concatenate([page.face[idx] for page, idx in zip(self.pages, per_page)]))
        maps = _PhotoMaps(self.views[v], self, face_ids, {"margin": self._margin(v, rank, face_ids)})
        out = []
        for page, idx_all in zip(self.pages, per_page):
            seen = np.zeros(len(idx_all), dtype=bool)
            clean = np.zeros(len(idx_all), dtype=bool)
            for sl in _chunks(len(idx_all)):
                idx = idx_all[sl]
                face = page.face[idx]
                seen[sl], clean[sl] = self._depth_test(v, rank, maps, maps.expander(face=face),
                                                       page.px[idx], page.py[idx], face)
            out.append((seen, clean))
        return out

    def choose(self, threads: int | None) -> tuple[int, int]:
        """The photo of every texel: its face's first candidate that sees it away from a
        silhouette; ranks are tested in turn, each only on the texels still without a photo.
        Returns (texels painted from a later candidate, texels seen only at silhouettes)."""
        cand = self.candidates.view
        n_views = len(self.views)
        self._near: dict[int, np.ndarray] = {}
        view_of = [np.full(len(p.lin), -1, dtype=np.int16) for p in self.pages]
        seen_any = [np.zeros(len(p.lin), dtype=bool) for p in self.pages]
        extra: list[dict[int, list[np.ndarray]]] = [{} for _ in self.pages]
        self.best_maps = [{} for _ in self.pages]
        photos = [v for v in range(n_views) if any(p.texel_start[v + 2] > p.texel_start[v + 1] for p in self.pages)]
        # Each photo's silhouette distances once, on the threads, before its jobs need them.
        for _ in thread_map(self._prepare_photo, photos, threads):
            pass
        jobs = self.best_jobs(photos)
        for (v, p, _, _), (ts, seen, clean, kept) in zip(jobs, thread_map(self.test_best, jobs, threads)):
            seen_any[p][ts] = seen
            view_of[p][ts] = np.where(clean, np.int16(v), np.int16(-1))
            self.best_maps[p].setdefault(v, []).extend(kept)
        fallback = 0
        pending = [np.flatnonzero(view_of[p] < 0) for p in range(len(self.pages))]
        for k in range(1, cand.shape[1]):
            groups = []  # per page: (texels sorted by their rank-k photo, bounds per photo)
            for p, page in enumerate(self.pages):
                vk = cand[page.face[pending[p]], k].astype(np.int16)
                order = np.argsort(vk, kind="stable")  # radix sort on int16
                groups.append((pending[p][order], _bounds(vk, n_views)))
            photos = [v for v in range(n_views) if any(g[1][v + 2] > g[1][v + 1] for g in groups)]
            if not photos:
                break
            jobs = ((v, k, [g[0][g[1][v + 1]:g[1][v + 2]] for g in groups]) for v in photos)
            for v, result in zip(photos, thread_map(self.test_rank, jobs, threads)):
                for p, (seen, clean) in enumerate(result):
                    idx = groups[p][0][groups[p][1][v + 1]:groups[p][1][v + 2]]
                    seen_any[p][idx[seen]] = True
                    view_of[p][idx[clean]] = v
                    extra[p].setdefault(v, []).append(idx[clean])
                    fallback += int(clean.sum())
                log.debug("visibility: candidates of rank %d tested in %s", k + 1, self.views[v].name)
            pending = [pending[p][view_of[p][pending[p]] < 0] for p in range(len(self.pages))]
        silhouette = 0
        self.painted_by = np.zeros(n_views, dtype=np.int64)
        for p in range(len(self.pages)):
            silhouette += int((seen_any[p] & (view_of[p] < 0)).sum())
            self.view_of.append(view_of[p])
            self.painted_by += np.bincount(view_of[p].astype(np.int64) + 1, minlength=n_views + 1)[1:]
            self.extra.append({v: np.concatenate(parts) for v, parts in extra[p].items()})
        self._edges.clear()
        self._near.clear()
        return fallback, silhouette

    def texels_of(self, v: int) -> int:
        return int(self.painted_by[v])

    # ------------------------------------------------------------------ painting pass
    def _lut(self, v: int) -> np.ndarray | None:
        """(256, 1, 3) uint8: photo v's pixel values levelled and rounded as the painted texels
        are (None without levelling: the values themselves)."""
        if self.correction is None:
            return None
        levels = np.repeat(np.arange(256, dtype=np.float32)[:, None], 3, axis=1)
        return _round_colours(self.correction.apply(v, levels)).reshape(256, 1, 3)

    def _colours(self, v: int, pyramid, u, vv, foot, lut):
        """Colours of samples at (u, vv) of footprint foot in photo v: (n, 3) uint8, levelled and
        rounded, or float32 levelled (seam blending, which adds offsets before rounding)."""
        base, base_rgb, rest, rest_rgb = sample_pyramid_parts(pyramid, u, vv, foot)
        if self.correction is not None:
            rest_rgb = self.correction.apply(v, rest_rgb)
        if self.colours is not None:  # float colours
            out = np.empty((len(u), 3), dtype=np.float32)
            out[base] = self.correction.apply(v, base_rgb.astype(np.float32)) if self.correction is not None \
                else base_rgb
            out[rest] = rest_rgb
            return out
        # The photo's own pixel values (most texels) through the per-value table: exact.
        base_out = base_rgb if lut is None else cv2.LUT(base_rgb.reshape(-1, 1, 3), lut).reshape(-1, 3)
        if len(rest) == 0:
            return base_out
        out = np.empty((len(u), 3), dtype=np.uint8)
        _rows(out)[base] = _rows(base_out)
        _rows(out)[rest] = _rows(_round_colours(rest_rgb))
        return out

    def paint(self, v: int):
        """Paint the texels photo v paints (into ``images``, or ``colours`` with seam blending):
        returns the number painted, 0 when the photo paints nothing, the FrontexError when it
        cannot be read (and not strict)."""
        if self.texels_of(v) == 0:
            return 0
        view = self.views[v]
        t0 = time.perf_counter()
        try:
            photo = read_photo(view)
        except FrontexError as exc:
            if self.strict:
                raise
            return exc
        t1 = time.perf_counter()
        pyramid = LazyPyramid(photo)  # levels made as the samples need them
        del photo
        self.photo_seconds[v] = (t1 - t0, time.perf_counter() - t1)
        lut = self._lut(v)
        n_painted = 0
        for p, page in enumerate(self.pages):
            idx_parts, colour_parts = [], []
            # The texels photo v paints in its best slice: those the visibility pass found
            # clean, with their photo coordinates and footprints from that pass.
            for idx, (u, vv, foot) in self.best_maps[p].pop(v, []):
                idx_parts.append(idx)
                colour_parts.append(self._colours(v, pyramid, u, vv, foot, lut))
            extra = self.extra[p].get(v)
            if extra is not None and len(extra):
                maps = _PhotoMaps(view, self, np.unique(page.face[extra]))
                for sl in _chunks(len(extra)):
                    idx = extra[sl]
                    face = page.face[idx]
                    u, vv, _, foot = maps.project(maps.expander(face=face), page.px[idx], page.py[idx],
                                                  footprint=True, face=face)
                    idx_parts.append(idx)
                    colour_parts.append(self._colours(v, pyramid, u, vv, foot, lut))
            for idx, col in zip(idx_parts, colour_parts):
                if self.colours is not None:
                    self.colours[p][idx] = col
                else:  # photos paint disjoint texels: the threads write without a lock
                    np.put(_rows(self.images[p]), page.lin[idx], _rows(col))
                n_painted += len(col)
        if self.blend is not None:
            self.blend.sample(v, view, pyramid, self.depth_maps[v],
                              self.correction.apply if self.correction is not None else None)
        return n_painted


def _rows(rgb: np.ndarray) -> np.ndarray:
    """(..., 3) uint8 as a 1-D array of 3-byte items (a view): one fancy index per texel, not three."""
    return np.ascontiguousarray(rgb).reshape(-1, 3).view(np.dtype((np.void, 3))).reshape(-1)


def _round_colours(colours: np.ndarray) -> np.ndarray:
    """(n, 3) float colours -> uint8, clipped to 0-255 and rounded half up (in place on colours)."""
    np.clip(colours, 0.0, 255.0, out=colours)
    colours += np.float32(0.5)
    return colours.astype(np.uint8)


def bake(vertices: np.ndarray, faces: np.ndarray, atlas: Atlas, candidates: ViewCandidates,
         views: list[View], depth_maps: list[DepthMap], *,
         depth_tolerance: float = 0.01, strict: bool = False, correction=None, blend=None,
         min_angle_cos: float = 0.1, threads: int | None = None, unseen_fill: str = "smooth",
         unseen_colour: tuple[int, int, int] = (255, 0, 255)) -> BakeResult:
    """Paint all pages (see module docstring).

    Args:
        vertices: (V, 3) scene frame; faces: (F, 3) the atlas's faces (same order as candidates).
        correction: optional levelling.ColourCorrection, applied to every sampled colour of its photo.
        blend: optional seam_blending.SeamBlend (built for ``candidates.view[:, 0]``): reads its
            seam points while each photo is in memory; its offsets are added to the texels
            painted by their face's first candidate after all photos, before the fill.
        min_angle_cos: the view selection's limit, which sets the silhouette test's depth step.
        threads: worker threads (None: all cores); the output is the same for every count.
        unseen_fill: "smooth", "flat" or "mark" (fill.py); unseen_colour: RGB of "mark".
    """
    if len(views) > np.iinfo(np.int16).max:
        raise FrontexError(f"{len(views)} photos: at most {np.iinfo(np.int16).max} are supported in one run.")
    if unseen_fill not in UNSEEN_FILL:
        raise ValueError(f"unseen_fill must be one of {UNSEEN_FILL}")
    seconds: dict[str, float] = {}
    cpu_seconds: dict[str, float] = {}
    clock = [time.perf_counter(), time.process_time()]

    def lap(part: str) -> None:
        now = [time.perf_counter(), time.process_time()]
        seconds[part] = seconds.get(part, 0.0) + now[0] - clock[0]
        cpu_seconds[part] = cpu_seconds.get(part, 0.0) + now[1] - clock[1]
        clock[:] = now

    # The faces' maps on a thread of their own while the pages are rasterised.
    maps = in_background(_face_maps, vertices, faces, atlas.corner_texel, threads=threads)
    best = candidates.view[:, 0]
    pages = []
    for page_index, size in enumerate(atlas.page_sizes):
        log.info("page %d/%d: rasterising %dx%d texels", page_index + 1, len(atlas.page_sizes), size[0], size[1])
        pages.append(_page_texels(atlas, page_index, best, len(views), threads))
    baker = _Baker(vertices, faces, atlas, candidates, views, depth_maps, depth_tolerance, min_angle_cos,
                   correction, blend, strict, maps())
    baker.pages = pages
    n_texels = sum(len(p.lin) for p in baker.pages)
    lap("rasterise")
    log.info("baking: %d chart texels; testing them against %d photo(s) (depth maps, silhouettes)",
             n_texels, len(views))
    fallback, silhouette = baker.choose(threads)
    lap("choose")
    result = BakeResult(pages=[], texels_per_view=np.zeros(len(views), dtype=np.int64),
                        texels_fallback=fallback, texels_silhouette=silhouette, seconds=seconds,
                        cpu_seconds=cpu_seconds)
    baker.images = [np.zeros((p.size[1], p.size[0], 3), dtype=np.uint8) for p in baker.pages]
    if blend is not None:
        baker.colours = [np.zeros((len(p.lin), 3), dtype=np.float32) for p in baker.pages]
    skipped = np.zeros(len(views), dtype=bool)
    # The photos that paint the most first (their sampling is the longest job), so the last
    # jobs on the threads are short ones; they paint disjoint texels, so the order does not
    # change the pages.
    order = sorted(range(len(views)), key=lambda v: (-baker.texels_of(v), v))
    with Progress(len(views), "photos painted", "photo") as bar:
        for v, out in zip(order, thread_map(baker.paint, order, threads)):
            name = f"photo {v + 1}/{len(views)} {views[v].name}"
            if isinstance(out, FrontexError):
                log.warning("skipping %s", out)
                skipped[v] = True
                bar.step("  %s: skipped (unreadable)", name)
                continue
            bar.step("  %s: %d texels", name, out) if out else bar.step("  %s: nothing to paint", name)
            result.texels_per_view[v] = out
            result.texels_painted += out
    result.skipped_photos = [views[v].name for v in np.flatnonzero(skipped)]  # in photo order
    lap("paint")
    # Thread seconds (summed over the photos, not wall): the floor of the painting part.
    seconds["(decode, summed)"] = sum(d for d, _ in baker.photo_seconds.values())
    # (The levels are made as the samples read them, inside the painting: this is their start.)
    seconds["(pyramid, summed)"] = sum(p for _, p in baker.photo_seconds.values())
    painted = [(vo >= 0) & ~skipped[np.maximum(vo, 0)] if skipped.any() else vo >= 0
               for vo in baker.view_of]
    if blend is not None:
        blend.solve()
        corner_offset = blend.face_corner_offsets()
        for p, page in enumerate(baker.pages):
            _add_seam_offsets(baker.colours[p], page, baker.view_of[p], atlas.corner_texel, corner_offset,
                              candidates.view[:, 0])
            sel = np.flatnonzero(painted[p])
            baker.images[p].reshape(-1, 3)[page.lin[sel]] = _round_colours(baker.colours[p][sel])
        baker.colours = None
        lap("seam offsets")
    area = 0.5 * np.linalg.norm(np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]],
                                         vertices[faces[:, 2]] - vertices[faces[:, 0]]), axis=1)
    lone: list[np.ndarray] = []

    def lone_colour() -> np.ndarray:  # only when some chart has no painted texel (face adjacency costs)
        if not lone:
            lone.append(_lone_chart_colours(faces, area, baker.pages, baker.images, painted, atlas.chart_of_face))
        return lone[0]

    texels_of_face = np.zeros(len(faces))
    unseen_of_face = np.zeros(len(faces))
    for p, page in enumerate(baker.pages):
        result.texels_unseen += int((~painted[p]).sum())
        # Texels seen only at silhouettes are filled, but not missing from the photos.
        no_photo = ~painted[p] & (baker.view_of[p] < 0)
        texels_of_face += np.bincount(page.faces, page.counts, minlength=len(faces))  # texels grouped by face
        unseen_of_face += np.bincount(page.face[no_photo], minlength=len(faces))
        result.pages.append(_finish_page(page, baker.images[p], painted[p], no_photo, atlas.chart_of_face,
                                         lone_colour, unseen_fill, unseen_colour, lap, threads))
        baker.images[p] = None
    result.texels_unseen -= silhouette
    result.unseen_area = float(np.sum(area * unseen_of_face / np.maximum(texels_of_face, 1)))
    return result


def _lone_chart_colours(faces: np.ndarray, area: np.ndarray, pages: list[_Page], images: list[np.ndarray],
                        painted: list[np.ndarray], chart_of_face: np.ndarray, rings: int = 16) -> np.ndarray:
    """(n_charts, 3) one flat colour for every chart: the area-weighted mean, over its faces, of
    the mean painted colour of the nearest faces (across mesh edges, up to ``rings`` rings) that
    have painted texels; the mean of all painted texels where none is that near. Used for the
    charts with no painted texel at all: a colour continued from a neighbour as streaks would
    look like a texture nobody photographed."""
    n_faces = len(faces)
    total = np.zeros((n_faces, 3))
    count = np.zeros(n_faces)
    for page, image, ok in zip(pages, images, painted):
        sel = np.flatnonzero(ok)[::7]  # a face's mean colour needs only some of its texels
        f = page.face[sel]
        col = image.reshape(-1, 3)[page.lin[sel]].astype(np.float64)
        count += np.bincount(f, minlength=n_faces)
        for c in range(3):
            total[:, c] += np.bincount(f, col[:, c], minlength=n_faces)
    has = count > 0
    # Half a level up, as main's baking had it (it took the means of the colours after adding
    # the 0.5 of their rounding): the held-out building views measure 30.18 / 37.12 dB with it
    # and 30.12 / 37.09 dB with the plain mean of the rounded texels; only these flat colours
    # (charts no photo sees) depend on it.
    colour = np.where(has[:, None], total / np.maximum(count, 1)[:, None] + 0.5, 0.0)
    overall = total.sum(axis=0) / max(count.sum(), 1.0)
    pairs = face_adjacency(faces)
    pairs = np.concatenate([pairs, pairs[:, ::-1]])
    for _ in range(rings):
        need = ~has
        if not need.any():
            break
        step = pairs[need[pairs[:, 0]] & has[pairs[:, 1]]]
        if len(step) == 0:
            break
        n = np.bincount(step[:, 0], minlength=n_faces)
        reached = n > 0
        for c in range(3):
            colour[reached, c] = np.bincount(step[:, 0], colour[step[:, 1], c], minlength=n_faces)[reached] / n[reached]
        has |= reached
    colour[~has] = overall
    n_charts = int(chart_of_face.max()) + 1 if len(chart_of_face) else 0
    w = np.bincount(chart_of_face, area, n_charts)
    out = np.stack([np.bincount(chart_of_face, area * colour[:, c], n_charts) for c in range(3)], axis=1)
    return out / np.maximum(w, 1e-300)[:, None]


def _finish_page(page: _Page, image: np.ndarray, painted: np.ndarray, no_photo: np.ndarray,
                 chart_of_face: np.ndarray, lone_colour, unseen_fill: str, unseen_colour,
                 lap=lambda part: None, threads: int | None = 1) -> np.ndarray:
    """The page (H, W, 3) uint8 with its painted texels: holes filled within their charts
    (fill.py), charts without any painted texel one flat colour each (``lone_colour()``), unseen
    texels marked with ``unseen_colour`` for "mark", the rest of the page filled outward from the
    charts (whose nearest-texel map, a function of the chart mask only, is computed on a thread
    of its own meanwhile)."""
    width, height = page.size
    flat = image.reshape(-1, 3)
    on_chart = np.zeros((height, width), dtype=bool)
    on_chart.reshape(-1)[page.lin] = True
    nearest = in_background(nearest_known, on_chart, threads=threads) if not on_chart.all() else None
    holes = np.flatnonzero(~painted)
    if len(holes):
        holes = holes[np.argsort(page.lin[holes], kind="stable")]  # fill_holes wants them ascending
        chart_map = np.full(width * height, -1, dtype=np.int32)
        chart_map[page.lin] = np.repeat(chart_of_face[page.faces], page.counts)  # = chart_of_face[page.face]
        unanchored = fill_holes(image, chart_map, page.lin[holes], "flat" if unseen_fill == "flat" else "smooth")
        del chart_map
        if unanchored.any():
            lone = holes[unanchored]
            flat[page.lin[lone]] = np.clip(np.rint(lone_colour()[chart_of_face[page.face[lone]]]), 0,
                                           255).astype(np.uint8)
    if unseen_fill == "mark":
        flat[page.lin[no_photo]] = np.asarray(unseen_colour, dtype=np.uint8)
    lap("fill")
    image = fill_outward(image, on_chart, nearest() if nearest is not None else None)
    lap("gutter")
    return image


def _add_seam_offsets(colour: np.ndarray, page: _Page, view_of: np.ndarray, corner_texel: np.ndarray,
                      corner_offset: np.ndarray, first: np.ndarray, min_offset: float = 0.25) -> None:
    """Add the seam-blending offsets (F, 3, 3), interpolated barycentrically inside each face, to
    the page's texel colours ``colour`` (N, 3) painted by their face's first candidate ``first``
    (F,) (in place)."""

    affected = np.abs(corner_offset).max(axis=(1, 2)) > min_offset
    for chunk in _chunks(len(page.lin)):
        face = page.face[chunk]
        sel = np.flatnonzero(affected[face] & (view_of[chunk] == first[face]))
        if len(sel) == 0:
            continue
        f = face[sel]
        p = np.stack([page.px[chunk][sel], page.py[chunk][sel]], axis=1).astype(np.float64)
        lam = barycentric(p, corner_texel[f]).astype(np.float32)
        colour[chunk.start + sel] += np.einsum("nk,nkc->nc", lam, corner_offset[f])
