"""front_planes charts on a curved surface: small proto-charts merge into their neighbours without
folding or stretching their faces beyond the merge limit, and the page is no larger than the
packed charts need."""

from __future__ import annotations

import numpy as np

from frontex_sfm.texturing.atlas import MERGE_COS, SMALL_CHART_FACES, _connected_charts, _direction_bin, \
    front_plane_charts, proto_charts
from frontex_sfm.texturing.baking import rasterize_page


def _bumpy_grid(n: int = 60, amplitude: float = 0.12, seed: int = 3):
    """A height field z = f(x, y) on [0, 1]^2 as 2 n^2 triangles, normals up (+z side), with bumps
    whose normals cross the 26 direction bins' borders everywhere (many tiny proto-charts)."""
    rng = np.random.default_rng(seed)
    x, y = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    z = amplitude * (np.sin(7.0 * x + 1.0) * np.cos(5.0 * y) + 0.3 * np.sin(19.0 * x * y))
    z += 0.002 * rng.standard_normal(z.shape)
    vertices = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    i, j = np.meshgrid(np.arange(n), np.arange(n))
    a = (j * (n + 1) + i).ravel()
    faces = np.concatenate([np.stack([a, a + 1, a + n + 2], 1), np.stack([a, a + n + 2, a + n + 1], 1)])
    e1 = vertices[faces[:, 1]] - vertices[faces[:, 0]]
    e2 = vertices[faces[:, 2]] - vertices[faces[:, 0]]
    cross = np.cross(e1, e2)
    areas = 0.5 * np.linalg.norm(cross, axis=1)
    normals = cross / (2.0 * areas[:, None])
    return vertices, faces, normals, areas


def test_small_charts_merge_without_folds_or_overstretch():
    vertices, faces, normals, areas = _bumpy_grid()
    label = np.zeros(len(faces), dtype=np.int64)
    unmerged = _connected_charts(faces, (label + 1) * 32 + _direction_bin(normals))
    chart = proto_charts(faces, normals, label)
    n_before, n_after = int(unmerged.max()) + 1, int(chart.max()) + 1
    small_before = int((np.bincount(unmerged) <= SMALL_CHART_FACES).sum())
    small_after = int((np.bincount(chart) <= SMALL_CHART_FACES).sum())
    assert small_before > 20  # the surface does make many small proto-charts
    assert n_after < n_before and small_after < small_before / 4
    # Every chart is still connected: a merged chart is a union of neighbours.
    assert int(_connected_charts(faces, chart).max()) + 1 == n_after

    tpu = np.full(len(faces), 400.0)  # texels per unit
    atlas = front_plane_charts(vertices, faces, normals, areas, label, tpu, max_page_size=4096, gutter=2,
                               texel_size=1.0 / 400.0, charts=chart)
    c = atlas.corner_texel
    signed = 0.5 * ((c[:, 1, 0] - c[:, 0, 0]) * (c[:, 2, 1] - c[:, 0, 1])
                    - (c[:, 2, 0] - c[:, 0, 0]) * (c[:, 1, 1] - c[:, 0, 1]))
    true = areas * tpu ** 2
    # Laid flat on its chart's plane a face keeps its orientation (no fold) and, as a projection,
    # at most its area; a merged face is within the merge limit (MERGE_COS, 37 degrees) of its
    # new chart's mean normal as it was before the merge, which the merged faces then move a
    # little: 45 degrees (0.7 of the area) bound every face here (0.77 measured; 0.85 unmerged),
    # and the texels lost on average stay small (0.962 of the area kept; 0.980 unmerged).
    orientation = np.sign(signed)
    assert np.all(orientation == orientation[0])
    ratio = np.abs(signed) / true
    assert ratio.min() >= 0.7 and ratio.max() <= 1.0 + 1e-9
    assert ratio.mean() >= 0.95 and MERGE_COS >= 0.7

    # No two charts share a texel: rasterised, every texel centre inside a face belongs to the
    # face's own chart only (overlapping charts would put centres inside faces of two charts).
    width, height = atlas.page_sizes[0]
    face_map, border = rasterize_page(c, np.arange(len(faces), dtype=np.int32), (width, height))
    inside = (face_map >= 0) & ~border
    painted = np.bincount(face_map[inside], minlength=len(faces))
    assert abs(painted.sum() - np.abs(signed).sum()) < 0.02 * np.abs(signed).sum()

    # The page is cut to what the shelves use (a multiple of 16 rows): its last rows below the
    # lowest chart are at most 15 plus the gutter.
    assert (face_map[-(16 + 2 + 1):] >= 0).any()
    assert height <= width
    # ... and it is smaller than the unmerged charts' page (their gutters and rectangles).
    unmerged_atlas = front_plane_charts(vertices, faces, normals, areas, label, tpu, max_page_size=4096, gutter=2,
                                        texel_size=1.0 / 400.0, charts=unmerged)
    assert width * height < 0.85 * np.prod(unmerged_atlas.page_sizes[0])
