"""YAML and CSV correspondence readers: contents, equivalence, and the errors users make."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from frontex_sfm.cameras.correspondences import load_correspondences, photo_size
from frontex_sfm.errors import FrontexError, InputFileError

SAMPLE = Path(__file__).resolve().parents[1] / "configs" / "calibrate_sample"

YAML_OK = """\
points:
  A: [0, 0, 0]
  010: [1.5, 0, 0]
  C: {X: 0, Y: 2, Z: 0.25}
photos:
  - image: img/one.jpg
    width: 640
    height: 480
    points: {A: [10.5, 20.25], "010": [30, 40]}
  - image: /abs/two.jpg
    points:
      C: [1, 2]
"""


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_yaml_contents(tmp_path):
    c = load_correspondences(_write(tmp_path, "c.yaml", YAML_OK))
    assert list(c.points) == ["A", "010", "C"]          # 010 stays a name (YAML 1.1 says octal 8)
    assert np.array_equal(c.points["C"], [0, 2, 0.25])
    one, two = c.photos
    assert one.name == "img/one.jpg" and one.image_path == tmp_path / "img" / "one.jpg"
    assert (one.width, one.height) == (640, 480)
    assert np.array_equal(one.observations["010"], [30, 40])
    assert two.image_path == Path("/abs/two.jpg") and two.width is None
    ids, X, uv = c.arrays(one)
    assert ids == ["A", "010"] and X.shape == (2, 3) and uv.shape == (2, 2)


def test_sample_yaml_and_csv_hold_the_same_data():
    a = load_correspondences(SAMPLE / "house.yaml")
    b = load_correspondences(SAMPLE / "house.csv")
    assert [p.name for p in a.photos] == [p.name for p in b.photos]
    for pa, pb in zip(a.photos, b.photos):
        assert (pa.width, pa.height) == (pb.width, pb.height)
        assert list(pa.observations) == list(pb.observations)
        for pid in pa.observations:
            assert np.array_equal(pa.observations[pid], pb.observations[pid])
            assert np.array_equal(a.points[pid], b.points[pid])


def test_csv_without_size_columns_and_relative_paths(tmp_path):
    p = _write(tmp_path, "c.csv", "photo,point_id,X,Y,Z,u,v\nsub/a.jpg,P1,1,2,3,4,5\nsub/a.jpg,P2,1,2,4,6,7\n"
                                   "b.jpg,P1,1,2,3,8,9\n")
    c = load_correspondences(p)
    assert [ph.name for ph in c.photos] == ["sub/a.jpg", "b.jpg"]
    assert c.photos[0].image_path == tmp_path / "sub" / "a.jpg"
    assert c.photos[0].width is None
    assert list(c.points) == ["P1", "P2"]


@pytest.mark.parametrize("text,line,words", [
    ("points:\n  A: [0, 0, 0\nphotos: []\n", 3, "YAML"),
    ("points:\n  A: [0, 0, 0]\n  A: [1, 0, 0]\nphotos: []\n", 3, "'A' appears twice"),
    ("points:\n  A: [0, 0]\nphotos: []\n", 2, "three numbers"),
    ("points:\n  A: [0, 0, 0]\nphotos:\n  - image: a.jpg\n    points:\n      B: [1, 2]\n", 6, "unknown point id"),
    ("points:\n  A: [0, 0, 0]\nphotos:\n  - image: a.jpg\n    points:\n      A: [1, 2]\n      A: [1, 3]\n",
     7, "appears twice"),
    ("points:\n  A: [0, 0, 0]\nphotos:\n  - image: a.jpg\n    points: {A: [1, x]}\n", 5, "[u, v]"),
    ("points:\n  A: [0, 0, 0]\nphotos:\n  - image: a.jpg\n    widht: 3\n    points: {A: [1, 2]}\n", 5, "widht"),
    ("points:\n  A: [0, 0, 0]\nphotos:\n  - image: a.jpg\n    points: {A: [1, 2]}\n"
     "  - image: a.jpg\n    points: {A: [1, 2]}\n", 6, "appears twice"),
])
def test_yaml_errors_name_the_line(tmp_path, text, line, words):
    _errors_name_the_line(tmp_path, "bad.yaml", text, line, words)


@pytest.mark.parametrize("text,line,words", [
    ("photo,point,X,Y,Z,u,v\na.jpg,P,1,2,3,4,5\n", 1, "exactly photo,point_id,X,Y,Z,u,v"),
    ("photo,point_id,X,Y,Z,u,v\na.jpg,P,1,2,3,4,5\na.jpg,Q,1,2,three,4,5\n", 3, "numbers"),
    ("photo,point_id,X,Y,Z,u,v\na.jpg,P,1,2,3,4,5\na.jpg,Q,1,2,3,4\n", 3, "fields"),
    ("photo,point_id,X,Y,Z,u,v\na.jpg,P,1,2,3,4,5\nb.jpg,P,1,2,3.5,4,5\n", 3, "X, Y, Z"),
    ("photo,point_id,X,Y,Z,u,v\na.jpg,P,1,2,3,4,5\na.jpg,P,1,2,3,6,7\n", 3, "given twice"),
    ("photo,point_id,X,Y,Z,u,v,width,height\na.jpg,P,1,2,3,4,5,640,-1\n", 2, "positive"),
])
def test_csv_errors_name_the_line(tmp_path, text, line, words):
    _errors_name_the_line(tmp_path, "bad.csv", text, line, words)


def _errors_name_the_line(tmp_path, name, text, line, words):
    p = _write(tmp_path, name, text)
    with pytest.raises(InputFileError) as err:
        load_correspondences(p)
    msg = str(err.value)
    assert str(p) in msg and f"line {line}" in msg and words in msg, msg


def test_missing_file_and_unknown_format(tmp_path):
    with pytest.raises(FrontexError, match="does not exist"):
        load_correspondences(tmp_path / "nope.yaml")
    with pytest.raises(FrontexError, match="format"):
        load_correspondences(_write(tmp_path, "c.txt", "x"))


def test_photo_size_reads_the_image_header_or_says_what_to_do(tmp_path):
    from PIL import Image

    Image.new("RGB", (321, 123)).save(tmp_path / "real.png")
    (tmp_path / "broken.jpg").write_bytes(b"not a jpeg")
    text = ("points:\n  A: [0, 0, 0]\nphotos:\n"
            "  - image: real.png\n    points: {A: [1, 2]}\n"
            "  - image: broken.jpg\n    points: {A: [1, 2]}\n"
            "  - image: missing.jpg\n    points: {A: [1, 2]}\n"
            "  - image: missing.jpg.sized\n    width: 50\n    height: 40\n    points: {A: [1, 2]}\n")
    real, broken, missing, sized = load_correspondences(_write(tmp_path, "c.yaml", text)).photos
    assert photo_size(real) == (321, 123)
    assert photo_size(sized) == (50, 40)
    for photo, words in ((broken, "could not be read"), (missing, "not found")):
        with pytest.raises(InputFileError) as err:
            photo_size(photo)
        assert words in str(err.value) and photo.name in str(err.value) and "width" in str(err.value)


def test_camera_key_and_column(tmp_path):
    text = ("points:\n  A: [0, 0, 0]\nphotos:\n"
            "  - image: a.jpg\n    camera: nikon_24\n    points: {A: [1, 2]}\n"
            "  - image: b.jpg\n    camera: 7\n    points: {A: [1, 2]}\n"
            "  - image: c.jpg\n    points: {A: [1, 2]}\n")
    a, b, c = load_correspondences(_write(tmp_path, "c.yaml", text)).photos
    assert (a.camera, b.camera, c.camera) == ("nikon_24", "7", None)
    csv = ("photo,point_id,X,Y,Z,u,v,camera,width,height\n"
           "a.jpg,A,0,0,0,1,2,nikon_24,640,480\n"
           "a.jpg,B,1,0,0,3,4,,640,480\n"          # an empty cell: the photo's other rows say
           "b.jpg,A,0,0,0,1,2,,640,480\n")
    a, b = load_correspondences(_write(tmp_path, "c.csv", csv)).photos
    assert (a.camera, b.camera, a.width) == ("nikon_24", None, 640)
    only = load_correspondences(_write(tmp_path, "d.csv", "photo,point_id,X,Y,Z,u,v,camera\na.jpg,A,0,0,0,1,2,x\n"))
    assert only.photos[0].camera == "x" and only.photos[0].width is None


@pytest.mark.parametrize("name,text,line,words", [
    ("c.yaml", "points:\n  A: [0, 0, 0]\nphotos:\n  - image: a.jpg\n    camera: [1, 2]\n    points: {A: [1, 2]}\n",
     5, "camera of photo 'a.jpg' must be a name"),
    ("c.csv", "photo,point_id,X,Y,Z,u,v,camera\na.jpg,A,0,0,0,1,2,x\na.jpg,B,0,1,0,1,2,y\n", 3,
     "camera 'y' here but 'x'"),
    ("c.csv", "photo,point_id,X,Y,Z,u,v,width\na.jpg,A,0,0,0,1,2,5\n", 1, "width,height"),
    ("c.csv", "photo,point_id,X,Y,Z,u,v,lens\na.jpg,A,0,0,0,1,2,5\n", 1, "camera"),
])
def test_camera_errors_name_the_line(tmp_path, name, text, line, words):
    _errors_name_the_line(tmp_path, name, text, line, words)
