"""xatlas runs in a child process (texturing/xatlas_process.py): its charts keep every face's
texel density and never overlap; a child that crashes is replaced and gives the same atlas; a
child that hangs is killed, and after the last attempt the atlas falls back to front planes."""

from __future__ import annotations

import logging
import time

import numpy as np
import pytest

from frontex_sfm.texturing import xatlas_process
from frontex_sfm.texturing.atlas import build_atlas, xatlas_charts
from frontex_sfm.texturing.baking import rasterize_page


def _grid_cube(n: int = 4):
    """The unit cube, each side an n x n grid of squares split in two: 12 n^2 faces, outward normals."""
    u, v = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    square = np.stack([u.ravel(), v.ravel()], axis=1)
    i, j = np.meshgrid(np.arange(n), np.arange(n))
    a = (j * (n + 1) + i).ravel()
    grid_faces = np.concatenate([np.stack([a, a + 1, a + n + 2], 1), np.stack([a, a + n + 2, a + n + 1], 1)])
    vertices, faces = [], []
    for axis in range(3):
        for side in (0.0, 1.0):
            p = np.zeros((len(square), 3))
            others = [k for k in range(3) if k != axis]
            p[:, others[0]], p[:, others[1]], p[:, axis] = square[:, 0], square[:, 1], side
            f = grid_faces + sum(len(x) for x in vertices)
            # (others[0], others[1], axis) is right-handed for axis 0 and 2, left-handed for 1.
            outward = (side == 1.0) == (axis != 1)
            faces.append(f if outward else f[:, ::-1])
            vertices.append(p)
    vertices, faces = np.concatenate(vertices), np.concatenate(faces)
    # Weld the sides' shared edges so that the cube is one closed mesh.
    _, index, inverse = np.unique(np.round(vertices, 9), axis=0, return_index=True, return_inverse=True)
    return vertices[index], inverse.reshape(-1)[faces]


def _texel_areas(corner: np.ndarray) -> np.ndarray:
    return 0.5 * np.abs((corner[:, 1, 0] - corner[:, 0, 0]) * (corner[:, 2, 1] - corner[:, 0, 1])
                        - (corner[:, 2, 0] - corner[:, 0, 0]) * (corner[:, 1, 1] - corner[:, 0, 1]))


def _cube_case():
    vertices, faces = _grid_cube()
    e1, e2 = vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]]
    cross = np.cross(e1, e2)
    areas = 0.5 * np.linalg.norm(cross, axis=1)
    normals = cross / (2.0 * areas[:, None])
    # Two densities, as density.py gives them: the top at 2x the others (which share the reference).
    tpu = np.where(normals[:, 2] > 0.5, 400.0, 200.0)
    return vertices, faces, normals, areas, tpu


def test_xatlas_charts_keep_each_density_and_do_not_overlap():
    vertices, faces, normals, areas, tpu = _cube_case()
    atlas = xatlas_charts(vertices, faces, tpu, max_page_size=4096, gutter=2, texel_size=1.0 / 200.0)
    assert atlas.strategy == "xatlas" and len(atlas.page_sizes) == 1
    # Flat charts are laid out without distortion: every face covers its area at its density.
    ratio = _texel_areas(atlas.corner_texel) / (areas * tpu ** 2)
    assert np.all(np.abs(ratio - 1.0) < 0.02), (ratio.min(), ratio.max())
    # No chart mixes the two densities (one mesh for xatlas, but no shared vertex between them).
    per_chart = np.zeros((atlas.num_charts, 2), dtype=np.int64)
    np.add.at(per_chart, (atlas.chart_of_face, (tpu > 300).astype(int)), 1)
    assert np.all((per_chart > 0).sum(axis=1) == 1)
    # The atlas vertices point at mesh vertices where the faces' corners are.
    assert np.array_equal(atlas.vertex_source[atlas.atlas_faces], faces)
    # No two faces share a texel: the rasterised page paints each face's own area only.
    width, height = atlas.page_sizes[0]
    face_map, border = rasterize_page(atlas.corner_texel, np.arange(len(faces), dtype=np.int32), (width, height))
    inside = (face_map >= 0) & ~border
    painted = np.bincount(face_map[inside], minlength=len(faces))
    total = _texel_areas(atlas.corner_texel).sum()
    assert abs(painted.sum() - total) < 0.02 * total
    assert np.all(atlas.corner_texel >= 0) and np.all(atlas.corner_texel[..., 0] <= width)
    assert np.all(atlas.corner_texel[..., 1] <= height)


def test_a_crashed_child_is_replaced_and_gives_the_same_atlas(tmp_path, monkeypatch, caplog):
    vertices, faces, _, _, tpu = _cube_case()
    first = xatlas_charts(vertices, faces, tpu, max_page_size=4096, gutter=2, texel_size=1.0 / 200.0)
    marker = tmp_path / "crashed-once"
    # The first child kills itself with SIGSEGV, as xatlas's races do; the next one works.
    monkeypatch.setattr(xatlas_process, "CHILD_CODE", (
        f"import os, pathlib\nm = pathlib.Path({str(marker)!r})\n"
        "if not m.exists():\n    m.write_text('x')\n    os.kill(os.getpid(), 11)\n"
        + xatlas_process.CHILD_CODE.replace("; ", "\n")))
    with caplog.at_level(logging.WARNING, logger="frontex_sfm"):
        again = xatlas_charts(vertices, faces, tpu, max_page_size=4096, gutter=2, texel_size=1.0 / 200.0,
                              child=xatlas_process.start())
    assert marker.exists()
    assert "attempt 1 of 3 failed (exit status -11" in caplog.text
    for name in ("corner_texel", "face_page", "vertex_source", "atlas_faces", "chart_of_face"):
        assert np.array_equal(getattr(first, name), getattr(again, name)), name
    assert first.page_sizes == again.page_sizes


def test_a_hanging_child_is_killed_and_the_atlas_falls_back_to_front_planes(monkeypatch, caplog):
    vertices, faces, normals, areas, tpu = _cube_case()
    monkeypatch.setattr(xatlas_process, "CHILD_CODE", "import time; time.sleep(600)  # {parent}")
    monkeypatch.setattr(xatlas_process, "TIMEOUT_S", 0.5)
    monkeypatch.setattr(xatlas_process, "TIMEOUT_S_PER_FACE", 0.0)
    start = time.monotonic()
    with caplog.at_level(logging.WARNING, logger="frontex_sfm"):
        atlas = build_atlas(vertices, faces, normals, areas, np.zeros(len(faces), dtype=np.int64),
                            texels_per_unit=tpu, texel_size=1.0 / 200.0, max_page_size=4096, gutter=2,
                            strategy="xatlas")
    assert time.monotonic() - start < 60
    assert caplog.text.count("failed (no answer in 0 s)") == 3
    assert "xatlas failed (3 attempts, the last: no answer" in caplog.text and "front planes instead" in caplog.text
    assert atlas.strategy == "front_planes"
    ratio = _texel_areas(atlas.corner_texel) / (areas * tpu ** 2)
    assert np.all(np.abs(ratio - 1.0) < 0.02)


def test_an_unused_child_leaves_when_dropped():
    child = xatlas_process.start()
    proc = child._proc
    assert proc is not None and proc.poll() is None
    del child
    deadline = time.monotonic() + 30
    while proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.returncode == 0


@pytest.mark.parametrize("n", [1, 3])
def test_mesh_of_one_or_more_densities_is_one_connected_piece_per_density(n):
    from frontex_sfm.texturing.atlas import _one_mesh_per_density

    vertices, faces = _grid_cube(2)
    level = np.arange(len(faces)) % n
    positions, local, order, used = _one_mesh_per_density(vertices, faces, level, np.arange(1, n + 1) * 0.5)
    assert np.array_equal(used[local], faces[order])
    # The levels' copies of a vertex lie apart (x ranges do not meet), each scaled by its level.
    for k in range(n):
        pts = positions[local[level[order] == k]].reshape(-1, 3).astype(np.float64)
        src = vertices[faces[order][level[order] == k]].reshape(-1, 3)
        assert np.allclose(pts[:, 1:] - pts[:1, 1:], (src[:, 1:] - src[:1, 1:]) * 0.5 * (k + 1), atol=1e-5)
        if k:
            prev = positions[local[level[order] == k - 1]].reshape(-1, 3)
            assert pts[:, 0].min() > prev[:, 0].max()
