"""The direct binary PLY reader gives what trimesh gives, and leaves every other PLY to trimesh."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from frontex_sfm.errors import InputFileError
from frontex_sfm.mesh.load import load_mesh
from frontex_sfm.mesh.ply import read_binary_ply


def _header(order: str, vertex_props: list[tuple[str, str]], n_v: int, n_f: int, count="uchar", index="int"):
    lines = ["ply", f"format {order} 1.0", "comment test", f"element vertex {n_v}"]
    lines += [f"property {t} {n}" for t, n in vertex_props]
    lines += [f"element face {n_f}", f"property list {count} {index} vertex_indices", "end_header"]
    return ("\n".join(lines) + "\n").encode()


def _write(path, vertices, faces, order="<", props=(("float", "x"), ("float", "y"), ("float", "z")),
           count="uchar", index="int", corners=3):
    types = {"float": "f4", "double": "f8", "uchar": "u1", "int": "i4", "uint": "u4"}
    vdt = np.dtype([(n, order + types[t]) for t, n in props])
    rec = np.zeros(len(vertices), vdt)
    for _, n in props:
        rec[n] = vertices[:, "xyz".index(n)] if n in ("x", "y", "z") else 7
    fdt = np.dtype([("n", order + types[count]), ("i", order + types[index], (corners,))])
    frec = np.zeros(len(faces), fdt)
    frec["n"], frec["i"] = corners, faces
    name = {"<": "binary_little_endian", ">": "binary_big_endian"}[order]
    path.write_bytes(_header(name, list(props), len(vertices), len(faces), count, index) + rec.tobytes() + frec.tobytes())


@pytest.fixture
def mesh():
    m = trimesh.creation.icosphere(subdivisions=2)
    return np.asarray(m.vertices) * [1.0, 2.0, 3.0] + [1e5, 2e5, 10.0], np.asarray(m.faces)


@pytest.mark.parametrize("order", ["<", ">"])
@pytest.mark.parametrize("props", [
    (("float", "x"), ("float", "y"), ("float", "z")),
    (("double", "x"), ("double", "y"), ("double", "z"), ("uchar", "red")),
    (("uchar", "flags"), ("float", "z"), ("float", "x"), ("float", "y"), ("float", "nx")),
])
def test_fast_reader_equals_trimesh(tmp_path, mesh, order, props):
    vertices, faces = mesh
    path = tmp_path / "m.ply"
    _write(path, vertices, faces, order=order, props=props)
    got = read_binary_ply(path)
    assert got is not None
    ref = trimesh.load(path, process=False, force="mesh")
    np.testing.assert_array_equal(got[0], np.asarray(ref.vertices, np.float64))
    np.testing.assert_array_equal(got[1], np.asarray(ref.faces))
    v, f = load_mesh(path)
    np.testing.assert_array_equal(v, got[0])
    np.testing.assert_array_equal(f, got[1])


def test_other_plys_go_to_trimesh(tmp_path, mesh):
    vertices, faces = mesh
    # ASCII, quads and an extra element are not the simple layout: trimesh reads them.
    ascii_path = tmp_path / "a.ply"
    trimesh.Trimesh(vertices, faces, process=False).export(ascii_path, encoding="ascii")
    assert read_binary_ply(ascii_path) is None
    v, f = load_mesh(ascii_path)
    assert len(f) == len(faces)
    quads = tmp_path / "q.ply"
    _write(quads, vertices, np.array([[0, 1, 2, 3], [2, 3, 4, 5]]), corners=4)
    assert read_binary_ply(quads) is None
    v, f = load_mesh(quads)
    assert len(f) == 4  # two quads, triangulated by trimesh


def test_truncated_file_is_a_clear_error(tmp_path, mesh):
    vertices, faces = mesh
    path = tmp_path / "t.ply"
    _write(path, vertices, faces)
    path.write_bytes(path.read_bytes()[:-50])
    assert read_binary_ply(path) is None
    with pytest.raises(InputFileError):
        load_mesh(path)


def test_index_out_of_range_is_a_clear_error(tmp_path, mesh):
    vertices, faces = mesh
    path = tmp_path / "o.ply"
    bad = faces.copy()
    bad[3, 1] = len(vertices) + 5
    _write(path, vertices, bad)
    with pytest.raises(InputFileError, match="outside"):
        load_mesh(path)
