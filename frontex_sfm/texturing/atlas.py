"""Atlas: charts of faces laid flat, each at its own texel density, packed into pages.

Every face comes with its density (texels per scene unit, constant within a chart; chosen by
density.py); a chart's texels are squares of ``1 / density`` scene units on its faces.

Texel coordinates (used throughout baking): x to the right, y down, in texels from the
top-left corner of a page; texel (i, j) covers [i, i+1) x [j, j+1), its centre is (i+0.5, j+0.5).
glTF uv = texel / page size.

Strategies (``chart_strategy``):

* ``xatlas``: xatlas computes charts and packs them (tightest pages; its charts take 0.3 s at 5k
  faces, 1.4 s at 20k and grow faster than the faces, so ``auto`` uses it up to 5,000 faces).
  Faces of each density are scaled by their density over the reference density given to
  xatlas's packer and share no vertex with other densities, so xatlas's charts never mix
  densities. All go in as one xatlas mesh, in a child process (xatlas_process.py: several
  meshes crash xatlas 0.0.11, and its destructor can hang).
* ``front_planes``: for dense meshes. Faces sharing the chosen photo and a normal direction bin
  (26 directions, so normals in a chart stay within about 25 degrees of each other) form
  connected charts; each chart is laid flat on its own front plane (the plane of its mean
  normal, its long axis along the page's x), so every face keeps nearly its true shape at one
  texel density, and the charts' rectangles are packed on shelves. xatlas's packer was measured
  too slow for 10^5 charts (and 3.6 s for the relief's 2,640), so shelves are packed here.
  Charts of at most SMALL_CHART_FACES faces (a curved surface leaves thousands of one or two
  faces along the bins' borders, each paying a gutter of its own) join the neighbouring chart
  of their photo when all their faces are within 37 degrees of its mean normal; the page is the
  narrowest width at which the shelves fit in no more height, cut to the last shelf (relief
  scene: 15,783 charts on 3072 x 3072 become 2,640 on 2368 x 2112, the same held-out PSNR).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..errors import FrontexError
from ..progress import log
from . import xatlas_process
from .adjacency import face_adjacency

PACKING_EFFICIENCY = 0.6  # fraction of a page charts fill, for sizing; measured 0.6-0.8
UNSEEN_SCALE = 0.125  # faces no photo sees get charts at 1/8 of the texel density (1/64 of the texels)
SMALL_CHART_FACES = 16  # proto-charts of at most this many faces are merged into a neighbour ...
MERGE_COS = 0.8  # ... when each of their faces is within 37 degrees of its mean normal
MERGE_PASSES = 2


@dataclass
class Atlas:
    """Charts and their place on the pages.

    Attributes:
        corner_texel: (F, 3, 2) float64 texel coordinates of each face corner (see module doc).
        face_page: (F,) int64 page of each face.
        page_sizes: list of (width, height) in texels, one per page.
        vertex_source: (V',) int64 mesh vertex behind each atlas vertex (split along chart seams).
        atlas_faces: (F, 3) int64 faces over the atlas vertices.
        chart_of_face: (F,) int64.
        texel_size: scene units per texel of the reference density (the area-weighted median
            of the seen faces' charts).
        strategy: "xatlas" or "front_planes".
        texels_per_unit: (F,) float64 density of each face's chart, texels per scene unit.
    """

    corner_texel: np.ndarray
    face_page: np.ndarray
    page_sizes: list[tuple[int, int]]
    vertex_source: np.ndarray
    atlas_faces: np.ndarray
    chart_of_face: np.ndarray
    texel_size: float
    strategy: str
    texels_per_unit: np.ndarray

    @property
    def num_charts(self) -> int:
        return int(self.chart_of_face.max()) + 1 if len(self.chart_of_face) else 0

    def vertex_uvs(self) -> np.ndarray:
        """(V', 2) glTF uvs (texel / page size) of the atlas vertices."""
        uv = np.zeros((len(self.vertex_source), 2))
        sizes = np.asarray(self.page_sizes, dtype=np.float64)[self.face_page]  # (F, 2)
        uv[self.atlas_faces.ravel()] = (self.corner_texel / sizes[:, None, :]).reshape(-1, 2)
        return uv


# ----------------------------------------------------------------------------------- xatlas
def xatlas_charts(vertices: np.ndarray, faces: np.ndarray, texels_per_unit: np.ndarray, max_page_size: int,
                  gutter: int, texel_size: float, child: xatlas_process.XatlasChild | None = None) -> Atlas:
    """Charts and packing by xatlas, each face at its density ``texels_per_unit`` (F,).

    Faces of each density are scaled by ``density / reference`` (the packer runs at the reference
    density ``1 / texel_size``) and share no vertex with faces of another density, so each chart
    keeps its faces' density; faces no photo sees come at a low density (density.py) and are
    filled from their neighbours. xatlas runs in a child process (xatlas_process.py); ``child``
    is one started early.

    Raises:
        xatlas_process.XatlasFailed: the child died or hung on every attempt.
    """
    tpu = 1.0 / float(texel_size)
    levels, level_of_face = np.unique(texels_per_unit, return_inverse=True)
    areas = 0.5 * np.linalg.norm(np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]],
                                          vertices[faces[:, 2]] - vertices[faces[:, 0]]), axis=1)
    needed = float(np.sum(areas * texels_per_unit ** 2)) / PACKING_EFFICIENCY
    positions, local_faces, order, used = _one_mesh_per_density(vertices, faces, level_of_face, levels / tpu)

    # One page of the size the charts need when they fit, else fixed-size pages.
    fits = needed < 0.8 * max_page_size ** 2
    result = xatlas_process.charts(
        positions, local_faces, max_page_size=max_page_size, child=child,
        resolutions=[0, int(max_page_size)] if fits else [int(max_page_size)],
        pack_options={"padding": int(gutter), "texels_per_unit": float(tpu), "bilinear": True,
                      "rotate_charts": True, "create_image": False})
    size = np.array([result.width, result.height], dtype=np.float64)
    indices = np.asarray(result.indices, dtype=np.int64)
    if indices.shape != (len(faces), 3):
        raise RuntimeError(f"xatlas returned {len(indices)} faces for {len(faces)}")
    corner = np.zeros((len(faces), 3, 2))
    atlas_faces = np.zeros((len(faces), 3), dtype=np.int64)
    face_page = np.zeros(len(faces), dtype=np.int64)
    corner[order] = np.asarray(result.uvs, dtype=np.float64)[indices] * size
    atlas_faces[order] = indices
    face_page[order] = np.asarray(result.page_of_vertex, dtype=np.int64)[indices[:, 0]]
    # Chart ids in xatlas restart per page: make them global.
    chart_key = face_page * 2 ** 32
    chart_key[order] += np.asarray(result.chart_of_vertex, dtype=np.int64)[indices[:, 0]]
    _, chart_global = np.unique(chart_key, return_inverse=True)
    return Atlas(
        corner_texel=corner,
        face_page=face_page,
        page_sizes=[(result.width, result.height)] * result.pages,
        vertex_source=used[np.asarray(result.vmapping, dtype=np.int64)],
        atlas_faces=atlas_faces,
        chart_of_face=chart_global.astype(np.int64),
        texel_size=float(texel_size),
        strategy="xatlas",
        texels_per_unit=np.asarray(texels_per_unit, dtype=np.float64),
    )


def _one_mesh_per_density(vertices: np.ndarray, faces: np.ndarray, level_of_face: np.ndarray,
                          scales: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """All faces as one xatlas mesh in which faces of different densities share no vertex.

    Faces of density level k keep their own copy of their vertices, scaled by ``scales[k]``
    (density over the packer's reference density) and moved along x clear of the other levels,
    so xatlas (which welds colocal vertices) can never grow a chart across two densities.

    Args:
        vertices: (V, 3) scene coordinates; faces: (F, 3); level_of_face: (F,) in [0, K);
        scales: (K,) float.
    Returns:
        positions (V', 3) float32, local_faces (F, 3) uint32 over them, in the face order
        ``order`` (F,) (faces level by level), and ``used`` (V',) the mesh vertex of each position.
    """
    # xatlas works in float32: shift to the centroid so survey coordinates keep their precision.
    centre = vertices.mean(axis=0)
    order = np.argsort(level_of_face, kind="stable")
    parts_used, parts_pos, parts_faces = [], [], []
    start_x, n_used = 0.0, 0
    for k, scale in enumerate(np.asarray(scales, dtype=np.float64)):
        idx = order[level_of_face[order] == k]
        used, local = np.unique(faces[idx], return_inverse=True)
        pos = (vertices[used] - centre) * scale
        lo, hi = pos[:, 0].min(), pos[:, 0].max()
        pos[:, 0] += start_x - lo
        start_x += (hi - lo) + max(1.0, hi - lo)  # a gap at least as wide as the part
        parts_used.append(used)
        parts_pos.append(pos)
        parts_faces.append(local.reshape(-1, 3) + n_used)
        n_used += len(used)
    positions = np.concatenate(parts_pos).astype(np.float32)
    return positions, np.concatenate(parts_faces).astype(np.uint32), order, np.concatenate(parts_used)


# ----------------------------------------------------------------------------- front planes
def _direction_bins() -> np.ndarray:
    """(26, 3) unit directions: the faces, edges and corners of a cube."""
    d = np.array([(x, y, z) for x in (-1, 0, 1) for y in (-1, 0, 1) for z in (-1, 0, 1) if (x, y, z) != (0, 0, 0)],
                 dtype=np.float64)
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def proto_charts(faces: np.ndarray, normals: np.ndarray, label: np.ndarray) -> np.ndarray:
    """(F,) int64 chart of connected faces with the same photo ``label`` (F,) and normal
    direction bin (normals (F, 3)): the charts of front_planes, and the groups that share one
    texel density (density.py). Small charts (at most SMALL_CHART_FACES faces; a curved surface
    leaves many of one or two faces along the bins' borders) are merged into the neighbouring
    chart of the same photo they share the most edges with, where every face's normal is within
    MERGE_COS of that chart's mean normal (:func:`_merge_small_charts`)."""
    pairs = face_adjacency(faces)
    pairs = pairs[label[pairs[:, 0]] == label[pairs[:, 1]]]
    chart = _connected_charts(faces, (label.astype(np.int64) + 1) * 32 + _direction_bin(normals), pairs)
    for _ in range(MERGE_PASSES):
        chart, merged = _merge_small_charts(normals, chart, pairs)
        if not merged:
            break
    return chart


def _merge_small_charts(normals: np.ndarray, chart: np.ndarray, pairs: np.ndarray) -> tuple[np.ndarray, int]:
    """One pass of the small-chart merge of :func:`proto_charts` over the face ``pairs`` (E, 2)
    that share an edge and a photo: (F,) charts renumbered 0.. in order of their first face, and
    the number of charts merged. A small chart goes into a chart that is not small, so one pass
    never chains merges; the second pass takes the small charts whose neighbours were small."""
    n_charts = int(chart.max()) + 1
    size = np.bincount(chart, minlength=n_charts)
    small = size <= SMALL_CHART_FACES
    a, b = chart[pairs[:, 0]], chart[pairs[:, 1]]
    across = np.flatnonzero(a != b)  # the pairs across charts (few)
    a, b = a[across], b[across]
    # Both directions of each pair: (small chart, chart that is not small).
    src = np.concatenate([a, b])
    dst = np.concatenate([b, a])
    keep = small[src] & ~small[dst]
    if not keep.any():
        return chart, 0
    key, shared = np.unique(src[keep] * n_charts + dst[keep], return_counts=True)
    src, dst = key // n_charts, key % n_charts
    # Per small chart the neighbour with the most shared edges (the lowest id of equals).
    order = np.lexsort((dst, -shared, src))
    first = order[np.concatenate([[True], src[order][1:] != src[order][:-1]])]
    target = np.full(n_charts, -1, dtype=np.int64)
    target[src[first]] = dst[first]
    mean = np.stack([np.bincount(chart, normals[:, d], n_charts) for d in range(3)], axis=1)
    mean /= np.maximum(np.linalg.norm(mean, axis=1, keepdims=True), 1e-300)
    movers = np.flatnonzero(target[chart] >= 0)
    t = target[chart[movers]]
    cos = np.einsum("ij,ij->i", normals[movers], mean[t])
    worst = np.full(n_charts, np.inf)
    np.minimum.at(worst, chart[movers], cos)
    target[~(worst >= MERGE_COS)] = -1  # NaN (a degenerate face's normal) does not merge
    merged = int((target >= 0).sum())
    if merged == 0:
        return chart, 0
    # The charts that are left keep their order, numbered 0.. without gaps.
    new_id = np.where(target >= 0, target, np.arange(n_charts))
    alive = np.zeros(n_charts, dtype=bool)
    alive[new_id] = True
    rank = np.cumsum(alive) - 1
    return rank[new_id][chart], merged


def _direction_bin(normals: np.ndarray) -> np.ndarray:
    """(F,) index of the :func:`_direction_bins` direction nearest each normal (F, 3).

    The nearest of the 26 directions (a vector of -1, 0, 1 per axis, normalised) keeps the k
    largest components of the normal by magnitude, with their signs, for the k in 1, 2, 3 with
    the largest score (sum of those k magnitudes) / sqrt(k); so three scores per face rather
    than 26, on 1-D columns. Exact ties (measure zero) go to the first axis."""
    comp = [np.ascontiguousarray(normals[:, k], dtype=np.float64) for k in range(3)]
    mag = [np.abs(c) for c in comp]
    top = np.where(mag[1] > mag[0], 1, 0)
    top = np.where(mag[2] > np.maximum(mag[0], mag[1]), 2, top)  # the largest magnitude's axis
    low = np.where(mag[1] < mag[0], 1, 0)
    low = np.where(mag[2] < np.minimum(mag[0], mag[1]), 2, low)  # the smallest one's
    low = np.where(low == top, (top + 2) % 3, low)  # all equal: any other axis
    total = mag[0] + mag[1] + mag[2]
    largest = np.maximum(np.maximum(mag[0], mag[1]), mag[2])
    smallest = np.minimum(np.minimum(mag[0], mag[1]), mag[2])
    s1, s2, s3 = largest, (total - smallest) / np.sqrt(2.0), total / np.sqrt(3.0)
    k = np.where(s2 > s1, 2, 1)
    k = np.where(s3 > np.maximum(s1, s2), 3, k)
    index = np.zeros(len(normals), dtype=np.int64)
    for axis, weight in enumerate((9, 3, 1)):
        keep = np.where(k == 1, top == axis, np.where(k == 2, low != axis, True))
        digit = np.where(keep, np.where(comp[axis] < 0, 0, 2), 1)  # -1, 0, +1 as 0, 1, 2
        index += weight * digit
    return index - (index > 13)  # (0, 0, 0), entry 13, is not a direction


def _connected_charts(faces: np.ndarray, group: np.ndarray, pairs: np.ndarray | None = None) -> np.ndarray:
    """Chart id (F,) = connected component of faces with the same group key (``pairs``: the
    face adjacency, or some of it)."""
    pairs = face_adjacency(faces) if pairs is None else pairs
    pairs = pairs[group[pairs[:, 0]] == group[pairs[:, 1]]]
    n = len(faces)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    return labels.astype(np.int64)


def _chart_frames(normals: np.ndarray, areas: np.ndarray, chart: np.ndarray, n_charts: int):
    """Per chart: mean unit normal n and in-plane axes (a, c), (n_charts, 3) each."""
    n = np.stack([np.bincount(chart, normals[:, d] * areas, n_charts) for d in range(3)], axis=1)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    up = np.where(np.abs(n[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[0.0, 1.0, 0.0]])
    a = np.cross(up, n)
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    c = np.cross(n, a)
    return n, a, c


def _flatten(vertices, faces, normals, areas, chart, tpu):
    """Lay every chart flat on its front plane: (F, 3, 2) texel coordinates from each chart's min corner.

    ``tpu`` is texels per unit, a scalar or (F,) per face (constant within a chart). The work is
    on 1-D columns (per corner and axis): numpy is slow along axes of length 2 or 3."""
    n_charts = int(chart.max()) + 1
    _, a, c = _chart_frames(normals, areas, chart, n_charts)
    centre = vertices[faces[:, 0]].mean(axis=0)  # shifted: float precision
    scale = np.broadcast_to(np.asarray(tpu, dtype=np.float64), (len(faces),))
    a_f = [a[chart, d] for d in range(3)]
    c_f = [c[chart, d] for d in range(3)]
    xs, ys = [], []
    for k in range(3):
        X = [vertices[faces[:, k], d] - centre[d] for d in range(3)]
        xs.append((X[0] * a_f[0] + X[1] * a_f[1] + X[2] * a_f[2]) * scale)
        ys.append((X[0] * c_f[0] + X[1] * c_f[1] + X[2] * c_f[2]) * scale)
    # Rotate each chart to its principal axes so its bounding rectangle is tight and wide
    # (area-weighted moments of the corners).
    sw = 3.0 * np.bincount(chart, areas, n_charts) + 1e-300
    mx = (np.bincount(chart, areas * (xs[0] + xs[1] + xs[2]), n_charts) / sw)[chart]
    my = (np.bincount(chart, areas * (ys[0] + ys[1] + ys[2]), n_charts) / sw)[chart]
    dx = [x - mx for x in xs]
    dy = [y - my for y in ys]
    sxx = np.bincount(chart, areas * (dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2]), n_charts)
    syy = np.bincount(chart, areas * (dy[0] * dy[0] + dy[1] * dy[1] + dy[2] * dy[2]), n_charts)
    sxy = np.bincount(chart, areas * (dx[0] * dy[0] + dx[1] * dy[1] + dx[2] * dy[2]), n_charts)
    theta = 0.5 * np.arctan2(2 * sxy, sxx - syy)
    cs, sn = np.cos(theta)[chart], np.sin(theta)[chart]
    rx = [cs * dx[k] + sn * dy[k] for k in range(3)]
    ry = [-sn * dx[k] + cs * dy[k] for k in range(3)]
    lo_x = np.full(n_charts, np.inf)
    lo_y = np.full(n_charts, np.inf)
    np.minimum.at(lo_x, chart, np.minimum(np.minimum(rx[0], rx[1]), rx[2]))
    np.minimum.at(lo_y, chart, np.minimum(np.minimum(ry[0], ry[1]), ry[2]))
    out = np.empty((len(faces), 3, 2))
    for k in range(3):
        out[:, k, 0] = rx[k] - lo_x[chart]
        out[:, k, 1] = ry[k] - lo_y[chart]
    return out


def _chart_extent(local: np.ndarray, chart: np.ndarray, n_charts: int) -> np.ndarray:
    """(n_charts, 2) width and height of each chart's bounding rectangle, texels."""
    ext = np.zeros((n_charts, 2))
    for d in range(2):
        top = np.maximum(np.maximum(local[:, 0, d], local[:, 1, d]), local[:, 2, d])
        column = np.zeros(n_charts)
        np.maximum.at(column, chart, top)
        ext[:, d] = column
    return ext


def _split_large_charts(local, chart, limit):
    """Cut charts wider or taller than ``limit`` texels into grid cells of that size (by face centroid)."""
    centre = local.mean(axis=1)
    cell = np.floor(centre / limit).astype(np.int64)
    key = np.stack([chart, cell[:, 0], cell[:, 1]], axis=1)
    _, new_chart = np.unique(key, axis=0, return_inverse=True)
    return new_chart.ravel().astype(np.int64)


def shelf_pack(extent: np.ndarray, page_size: int, gutter: int,
               page_height: int | None = None) -> tuple[np.ndarray, np.ndarray, int]:
    """Pack rectangles (n, 2) of texels on shelves, tallest first, ``gutter`` texels around each,
    on pages ``page_size`` wide and ``page_height`` (default: ``page_size``) tall.

    Returns:
        offset: (n, 2) top-left texel of each rectangle's content on its page.
        page: (n,) page index.
        n_pages: int.
    """
    page_height = page_size if page_height is None else int(page_height)
    size = np.ceil(extent).astype(np.int64) + 2 * gutter + 1
    if (size[:, 0] > page_size).any() or (size[:, 1] > page_height).any():
        raise FrontexError(f"a chart of {size.max()} texels does not fit a page of {page_size}; "
                           "raise max_page_size or the texel size")
    order = np.lexsort((np.arange(len(size)), -size[:, 0], -size[:, 1]))
    w, h = size[order, 0], size[order, 1]
    cum = np.concatenate([[0], np.cumsum(w)])
    offset = np.zeros((len(size), 2), dtype=np.int64)
    page = np.zeros(len(size), dtype=np.int64)
    y = p = 0
    start = 0
    # One step per shelf, not per chart: tallest first, so a shelf is as tall as its first
    # chart, and it takes the charts whose widths add up to at most the page.
    while start < len(order):
        end = int(np.searchsorted(cum, cum[start] + page_size, side="right")) - 1
        shelf_h = int(h[start])
        if y + shelf_h > page_height:
            y, p = 0, p + 1
        idx = order[start:end]
        offset[idx, 0] = cum[start:end] - cum[start] + gutter
        offset[idx, 1] = y + gutter
        page[idx] = p
        y += shelf_h
        start = end
    return offset, page, p + 1


def _used_height(extent: np.ndarray, offset: np.ndarray, gutter: int) -> int:
    """Texel rows a packing (:func:`shelf_pack` ``offset``) of rectangles ``extent`` uses,
    gutter below the lowest included."""
    return int((offset[:, 1] + np.ceil(extent[:, 1]) + gutter + 1).max()) if len(offset) else 1


def front_plane_charts(vertices, faces, normals, areas, label, texels_per_unit, max_page_size, gutter,
                       texel_size: float, charts: np.ndarray | None = None) -> Atlas:
    """Charts of connected faces with the same chosen photo and normal bin (``charts``, computed
    here when None), on their front planes, each at its faces' density ``texels_per_unit`` (F,)
    (constant within such a chart)."""
    chart = proto_charts(faces, normals, label) if charts is None else np.asarray(charts, dtype=np.int64)
    tpu = np.asarray(texels_per_unit, dtype=np.float64)
    local = _flatten(vertices, faces, normals, areas, chart, tpu)
    limit = 0.5 * (max_page_size - 2 * gutter - 2)
    ext = _chart_extent(local, chart, int(chart.max()) + 1)
    if (ext > limit).any():
        chart = _split_large_charts(local, chart, limit)
        local = _flatten(vertices, faces, normals, areas, chart, tpu)
    n_charts = int(chart.max()) + 1
    ext = _chart_extent(local, chart, n_charts)
    # One page only as large as the charts need: the narrowest width (a multiple of 64, up to
    # max_page_size) at which the shelves fit in a height no larger than the width, the height
    # then cut to the last shelf (a multiple of 16). Charts that fill more than one page go on
    # square pages of max_page_size.
    need = float(np.sum((np.ceil(ext) + 2 * gutter + 1).prod(axis=1)))
    widest = int(np.ceil(ext[:, 0].max())) + 2 * gutter + 1
    side = int(min(max_page_size, max(64, widest, np.floor(np.sqrt(need) / 64) * 64)))
    height = side
    while True:
        offset, page, n_pages = shelf_pack(ext, side, gutter, page_height=max_page_size)
        if n_pages == 1:
            used = _used_height(ext, offset, gutter)
            if used <= side or side >= max_page_size:
                height = min(max_page_size, int(np.ceil(used / 16) * 16))
                break
        elif side >= max_page_size:
            offset, page, n_pages = shelf_pack(ext, side, gutter)
            break
        side = min(max_page_size, side + 64)
    corner = local + offset[chart][:, None, :]
    key = chart[:, None] * len(vertices) + faces
    uniq, inverse = np.unique(key.ravel(), return_inverse=True)
    return Atlas(
        corner_texel=corner,
        face_page=page[chart],
        page_sizes=[(side, height)] if n_pages == 1 else [(side, side)] * n_pages,
        vertex_source=(uniq % len(vertices)).astype(np.int64),
        atlas_faces=inverse.reshape(-1, 3).astype(np.int64),
        chart_of_face=chart,
        texel_size=float(texel_size),
        strategy="front_planes",
        texels_per_unit=tpu,
    )


def uses_xatlas(num_faces: int, strategy: str, xatlas_max_faces: int) -> bool:
    """Whether :func:`build_atlas` calls xatlas for a mesh of ``num_faces`` faces."""
    return strategy == "xatlas" or (strategy == "auto" and num_faces <= xatlas_max_faces)


def build_atlas(vertices, faces, normals, areas, label, *, texels_per_unit: np.ndarray, texel_size: float,
                max_page_size: int, gutter: int, strategy: str = "auto", xatlas_max_faces: int = 5000,
                charts: np.ndarray | None = None, xatlas_child: xatlas_process.XatlasChild | None = None) -> Atlas:
    """Charts + packing with the chosen strategy (see module docstring).

    Args:
        vertices: (V, 3); faces: (F, 3) faces to texture; normals: (F, 3); areas: (F,);
        label: (F,) chosen photo per face (-1 none), used by front_planes.
        texels_per_unit: (F,) density of every face (density.py: constant over the faces of
            one :func:`proto_charts` group). texel_size: the reference texel size, for the record.
        charts: optional (F,) :func:`proto_charts` of these faces (already computed by density.py).
        xatlas_child: a child process started early (:func:`uses_xatlas`) for xatlas.

    When xatlas fails on every attempt (xatlas_process.py) the charts are front planes, with a
    warning: a mesh that crashes xatlas still gets its texture.
    """
    texels_per_unit = np.asarray(texels_per_unit, dtype=np.float64)
    if uses_xatlas(len(faces), strategy, xatlas_max_faces):
        try:
            return xatlas_charts(vertices, faces, texels_per_unit, max_page_size, gutter, texel_size, xatlas_child)
        except xatlas_process.XatlasFailed as exc:
            log.warning("atlas: xatlas failed (%s); the charts are front planes instead (chart_strategy "
                        "front_planes, which skips xatlas)", exc)
    return front_plane_charts(vertices, faces, normals, areas, label, texels_per_unit, max_page_size, gutter,
                              texel_size, charts)
