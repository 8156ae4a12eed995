"""Photo reading (frontex_sfm.photos): the pixels are OpenCV's, a truncated file is an error.

Ground truth for the pixels is OpenCV's ``imread`` (what texturing read before, so outputs do
not change); for the damage, the file's own bytes cut short.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from frontex_sfm.cameras.view import make_view
from frontex_sfm.photos import PhotoError, decode, photo_problem, read_photo, read_reduced

_CV = {1: cv2.IMREAD_COLOR, 2: cv2.IMREAD_REDUCED_COLOR_2, 4: cv2.IMREAD_REDUCED_COLOR_4,
       8: cv2.IMREAD_REDUCED_COLOR_8}


def _photo(tmp_path: Path, name: str, gray: bool = False, size=(483, 641)) -> Path:
    rng = np.random.default_rng(3)
    image = cv2.GaussianBlur(rng.integers(0, 256, (*size, 3)).astype(np.uint8), (0, 0), 2)
    if gray:
        image = image[:, :, 0]
    path = tmp_path / name
    cv2.imwrite(str(path), image, [cv2.IMWRITE_JPEG_QUALITY, 90] if name.endswith(".jpg") else [])
    return path


def _opencv(path: Path, factor: int) -> np.ndarray:
    return cv2.cvtColor(cv2.imread(str(path), _CV[factor] | cv2.IMREAD_IGNORE_ORIENTATION), cv2.COLOR_BGR2RGB)


@pytest.mark.parametrize("name, gray", [("c.jpg", False), ("g.jpg", True), ("c.png", False)])
@pytest.mark.parametrize("factor", [1, 2, 4, 8])
def test_pixels_are_opencvs(tmp_path, name, gray, factor):
    path = _photo(tmp_path, name, gray)
    got = decode(path, factor)
    want = _opencv(path, factor)
    assert got.shape == want.shape and got.dtype == np.uint8 and got.flags.writeable
    assert np.array_equal(got, want)


def _view(path: Path, width: int = 641, height: int = 483):
    return make_view(path.name, "PINHOLE", width, height, [500.0, 500.0, width / 2, height / 2], np.eye(3),
                     np.zeros(3), image_path=path)


@pytest.mark.parametrize("name", ["c.jpg", "c.png"])
def test_truncated_photo_is_refused(tmp_path, name):
    path = _photo(tmp_path, name)
    view = _view(path)
    assert photo_problem(view) is None and read_photo(view).shape == (483, 641, 3)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    if name.endswith(".jpg"):  # what OpenCV alone does: an image, its lower half grey
        assert cv2.imread(str(path)) is not None
    assert "truncated or damaged" in photo_problem(view)
    with pytest.raises(PhotoError, match=f"photo {name}: .*{name}"):
        read_photo(view)
    assert read_reduced(view, 4) is None


def test_wrong_size_is_named(tmp_path):
    path = _photo(tmp_path, "c.jpg")
    view = _view(path, 640, 480)
    assert "is 641x483 pixels but its camera says 640x480" in photo_problem(view)
    with pytest.raises(PhotoError, match="641x483"):
        read_photo(view)
