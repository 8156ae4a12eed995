"""The VRML97 reader against hand-written files with known polygons."""

from __future__ import annotations

import gzip
import logging

import numpy as np
import pytest

from frontex_sfm.errors import InputFileError
from frontex_sfm.mesh.wrl import read_wrl

QUAD_PENTAGON = """#VRML V2.0 utf8
# a unit square and a regular-ish pentagon beside it
Shape {
  appearance Appearance { texture ImageTexture { url [ "tex.png" "alt.png" ] } }
  geometry IndexedFaceSet {
    coord Coordinate {
      point [ 0 0 0, 1 0 0, 1 1 0, 0 1 0,   # square   ] not the end
              3 0 0, 4 0 0, 4.5 1 0, 3.5 2 0, 2.5 1 0 ]
    }
    coordIndex [ 0, 1, 2, 3, -1,
                 4, 5, 6, 7, 8 ]
    texCoord TextureCoordinate { point [ 0 0, 1 0, 1 1, 0 1 ] }
    texCoordIndex [ 0 1 2 3 -1 0 1 2 3 0 ]
  }
}
"""


def write(tmp_path, text: str, name: str = "m.wrl"):
    path = tmp_path / name
    path.write_text(text)
    return path


def polygon_area(p: np.ndarray) -> float:
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def triangle_areas(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return 0.5 * np.cross(b - a, c - a)[:, 2]  # signed, +z is counter-clockwise


def test_quad_and_pentagon_fans(tmp_path):
    mesh = read_wrl(write(tmp_path, QUAD_PENTAGON))
    assert mesh.vertices.shape == (9, 3)
    np.testing.assert_array_equal(mesh.faces, [[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7], [4, 7, 8]])
    areas = triangle_areas(mesh.vertices, mesh.faces)
    assert (areas > 0).all()  # counter-clockwise kept
    assert np.isclose(areas[:2].sum(), polygon_area(mesh.vertices[:4]))
    assert np.isclose(areas[2:].sum(), polygon_area(mesh.vertices[4:]))
    np.testing.assert_array_equal(mesh.tex_faces, [[0, 1, 2], [0, 2, 3], [0, 1, 2], [0, 2, 3], [0, 3, 0]])
    np.testing.assert_array_equal(mesh.texcoords, [[0, 0], [1, 0], [1, 1], [0, 1]])
    assert mesh.texture_urls == ["tex.png"]
    np.testing.assert_array_equal(mesh.face_shape, np.zeros(5))


def test_shared_coordinates_groups_and_options(tmp_path, caplog):
    text = """#VRML V2.0 utf8
Group { children [
  Transform { translation 10 0 0 children [
    Shape { geometry IndexedFaceSet {
      coord DEF C Coordinate { point [ 0 0 0 1 0 0 1 1 0 0 1 0 ] }
      coordIndex [ 0 1 2 -1 ] } }
  ] }
  Shape { geometry IndexedFaceSet { ccw FALSE coord USE C coordIndex [ 0 2 3 -1 ] } }
  Shape { geometry Box { size 1 1 1 } }
] }
ROUTE a.b TO c.d
Shape { geometry IndexedFaceSet {
  coord Coordinate { point [ 5 5 5, 6 5 5, 5 6 5 ] }
  texCoord TextureCoordinate { point [ 0 0 1 0 0 1 ] }
  coordIndex [ 0 1 2 ] } }
"""
    with caplog.at_level(logging.WARNING, logger="frontex_sfm"):
        mesh = read_wrl(write(tmp_path, text))
    assert "Transform" in caplog.text and "Box" in caplog.text
    np.testing.assert_array_equal(mesh.vertices[:4], [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])  # untransformed
    assert len(mesh.vertices) == 7  # the USEd Coordinate is stored once
    # ccw FALSE: (0 2 3) is clockwise seen from +z there, so it is flipped to (0 3 2)
    np.testing.assert_array_equal(mesh.faces, [[0, 1, 2], [0, 3, 2], [4, 5, 6]])
    np.testing.assert_array_equal(mesh.face_shape, [0, 1, 2])
    assert mesh.texture_urls == [None, None, None]
    # texCoordIndex omitted: coordIndex is used; shapes without texCoord get -1
    np.testing.assert_array_equal(mesh.tex_faces, [[-1, -1, -1], [-1, -1, -1], [0, 1, 2]])


def test_gzip_and_exact_numbers(tmp_path):
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(50, 3)) * 1e6
    body = ",\n".join(" ".join(repr(x) for x in p) for p in pts.tolist())
    text = f"#VRML V2.0 utf8\nShape {{ geometry IndexedFaceSet {{ coord Coordinate {{ point [ {body} ] }}\n" \
           "coordIndex [ 0 1 2 -1 3 4 5 6 -1 ] } }\n"
    path = tmp_path / "g.wrl"
    path.write_bytes(gzip.compress(text.encode()))
    mesh = read_wrl(path)
    np.testing.assert_array_equal(mesh.vertices, pts)
    np.testing.assert_array_equal(mesh.faces, [[0, 1, 2], [3, 4, 5], [3, 5, 6]])


@pytest.mark.parametrize("text, line, words", [
    ("#VRML V2.0 utf8\nShape { geometry IndexedFaceSet {\ncoord Coordinate { point [ 0 0 0,\n1 x 0,\n 1 1 0 ] }\n"
     "coordIndex [ 0 1 2 ] } }\n", 4, "'x'"),
    ("#VRML V2.0 utf8\nShape { geometry IndexedFaceSet {\ncoord Coordinate { point [ 0 0 0 1 0 0 1 1 0 ] }\n"
     "coordIndex [ 0 1 2 -1\n0 2 7 -1 ] } }\n", 5, "7"),
    ("#VRML V2.0 utf8\nShape { geometry IndexedFaceSet {\ncoord Coordinate { point [ 0 0 0 1 0 0 1 1 0 ] }\n"
     "coordIndex [ 0 1.5 2 ] } }\n", 4, "1.5"),
    ("#VRML V2.0 utf8\nShape { geometry IndexedFaceSet {\ncoord Coordinate { point [ 0 0 0 1 0 0 1 1 ] }\n"
     "coordIndex [ 0 1 2 ] } }\n", 3, "multiple of 3"),
    ("#VRML V2.0 utf8\nShape {\n geometry IndexedFaceSet {\n coord USE Nothing } }\n", 4, "DEF"),
    ("#VRML V2.0 utf8\nShape {\n geometry IndexedFaceSet {\n coord Coordinate { point [ 0 0 0 ] }\n", 5, "'}'"),
    ("#VRML V1.0 ascii\nSeparator { }\n", 1, "1.0"),
    ("solid stl\n", 1, "VRML V2.0"),
    ("#VRML V2.0 utf8\nGroup { }\n", None, "no IndexedFaceSet"),
])
def test_malformed_files_name_the_line(tmp_path, text, line, words):
    path = write(tmp_path, text)
    with pytest.raises(InputFileError) as info:
        read_wrl(path)
    message = str(info.value)
    assert str(path) in message and words in message
    assert info.value.line == line


def test_missing_file(tmp_path):
    with pytest.raises(InputFileError, match="does not exist"):
        read_wrl(tmp_path / "nope.wrl")
