"""load_mesh keeps the input vertices exactly and in order, and rejects bad files clearly."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from frontex_sfm.errors import InputFileError
from frontex_sfm.mesh.load import load_mesh


@pytest.fixture(scope="module")
def shuffled_mesh() -> tuple[np.ndarray, np.ndarray]:
    """An icosphere with shuffled vertex order and coordinates on a 1/8 grid.

    Multiples of 1/8 below 2**20 are exact in float32 and in the few decimals trimesh writes,
    so every format can hold them exactly and any reordering or merging shows.
    """
    rng = np.random.default_rng(3)
    sphere = trimesh.creation.icosphere(subdivisions=2)
    v = np.round(sphere.vertices * 800.0 + rng.integers(-4, 5, sphere.vertices.shape)) / 8.0 + [1000.0, -500.0, 20.0]
    perm = rng.permutation(len(v))
    inverse = np.argsort(perm)
    return v[perm], inverse[sphere.faces]


@pytest.mark.parametrize("suffix", ["ply", "obj", "off", "glb"])
def test_same_vertices_same_order(tmp_path, shuffled_mesh, suffix):
    v, f = shuffled_mesh
    path = tmp_path / f"m.{suffix}"
    trimesh.Trimesh(v, f, process=False).export(path)
    got_v, got_f = load_mesh(path)
    assert got_v.dtype == np.float64 and got_f.dtype == np.int64
    np.testing.assert_array_equal(got_v, v)
    np.testing.assert_array_equal(got_f, f)


def test_stl_corners_are_merged_exactly(tmp_path, shuffled_mesh):
    v, f = shuffled_mesh
    path = tmp_path / "m.stl"
    trimesh.Trimesh(v, f, process=False).export(path)
    got_v, got_f = load_mesh(path)
    assert len(got_v) == len(v)  # every corner merged with its copies, nothing else
    np.testing.assert_array_equal(got_v[got_f], v[f])  # the same triangles, bit for bit
    first_seen = np.unique(f.ravel(), return_index=True)[1]
    np.testing.assert_array_equal(got_v, v[f.ravel()[np.sort(first_seen)]])  # first-occurrence order


def test_obj_polygons_relative_indices_and_extras(tmp_path):
    text = """# quad, pentagon with negative indices, extra vertex values and texture refs
v 0 0 0 0.5 0.5 0.5
v 1 0 0 0.5 0.5 0.5
v 1 1 0 0.5 0.5 0.5
v 0 1 0 0.5 0.5 0.5
vt 0 0
f 1/1 2/1 3/1 4/1
v 3 0 0 1 1 1
v 4 0 0 1 1 1
v 4.5 1 0 1 1 1
v 3.5 2 0 1 1 1
v 2.5 1 0 1 1 1
f -5//1 -4//1 -3//1 -2//1 -1//1
"""
    path = tmp_path / "p.obj"
    path.write_text(text)
    v, f = load_mesh(path)
    np.testing.assert_array_equal(v[:, 0], [0, 1, 1, 0, 3, 4, 4.5, 3.5, 2.5])
    np.testing.assert_array_equal(f, [[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7], [4, 7, 8]])


def test_quads_are_triangulated(tmp_path):
    path = tmp_path / "q.off"
    path.write_text("OFF\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n")
    v, f = load_mesh(path)
    assert f.shape == (2, 3)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    assert np.isclose(0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum(), 1.0)


def test_wrl_through_load_mesh(tmp_path):
    path = tmp_path / "t.wrl"
    path.write_text("#VRML V2.0 utf8\nShape { geometry IndexedFaceSet { coord Coordinate "
                    "{ point [ 0 0 0, 2 0 0, 0 3 0 ] } coordIndex [ 0 1 2 -1 ] } }\n")
    v, f = load_mesh(path)
    np.testing.assert_array_equal(v, [[0, 0, 0], [2, 0, 0], [0, 3, 0]])
    np.testing.assert_array_equal(f, [[0, 1, 2]])


def test_errors(tmp_path):
    with pytest.raises(InputFileError, match="does not exist"):
        load_mesh(tmp_path / "none.ply")
    (tmp_path / "m.xyz").write_text("0 0 0\n")
    with pytest.raises(InputFileError, match="not supported"):
        load_mesh(tmp_path / "m.xyz")
    cloud = tmp_path / "cloud.ply"
    trimesh.PointCloud(np.random.default_rng(0).random((10, 3))).export(cloud)
    with pytest.raises(InputFileError, match="no faces"):
        load_mesh(cloud)
    (tmp_path / "garbage.ply").write_bytes(b"this is not a ply file\n\x00\x01")
    with pytest.raises(InputFileError, match="garbage.ply"):
        load_mesh(tmp_path / "garbage.ply")
    (tmp_path / "verts.obj").write_text("v 0 0 0\nv 1 0 0\n")
    with pytest.raises(InputFileError, match="no faces"):
        load_mesh(tmp_path / "verts.obj")
    (tmp_path / "bad.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n")
    with pytest.raises(InputFileError, match="outside"):
        load_mesh(tmp_path / "bad.obj")
    (tmp_path / "nan.obj").write_text("v 0 0 0\nv 1 zz 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(InputFileError) as info:
        load_mesh(tmp_path / "nan.obj")
    assert info.value.line == 2
    (tmp_path / "empty.stl").write_bytes(b"")
    with pytest.raises(InputFileError, match="empty.stl"):
        load_mesh(tmp_path / "empty.stl")
