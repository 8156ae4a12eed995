"""Decoded photos kept for their second read (frontex_sfm.photos.DecodeKeeper, keeping_decodes).

Ground truth: a fresh decode of the same file (what every read returned before the keeper), so
the pixels of a kept photo are those of a new decode, whatever the order and threads; the bytes
kept never exceed the budget; a changed file is decoded again.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np
import pytest

from frontex_sfm import photos
from frontex_sfm.cameras.view import make_view
from frontex_sfm.photos import DecodeKeeper, decode, keeping_decodes, read_photo, read_reduced

SIZE = (241, 321)  # rows, columns
NBYTES = SIZE[0] * SIZE[1] * 3


def _photo(tmp_path: Path, name: str, seed: int) -> Path:
    rng = np.random.default_rng(seed)
    image = cv2.GaussianBlur(rng.integers(0, 256, (*SIZE, 3)).astype(np.uint8), (0, 0), 1.5)
    path = tmp_path / name
    cv2.imwrite(str(path), image, [cv2.IMWRITE_JPEG_QUALITY, 92] if name.endswith(".jpg") else [])
    return path


def _view(path: Path):
    h, w = SIZE
    return make_view(path.name, "PINHOLE", w, h, [300.0, 300.0, w / 2, h / 2], np.eye(3), np.zeros(3),
                     image_path=path)


@pytest.fixture
def keeper(monkeypatch):
    """A fresh keeper in place of the module's, holding four photos at most."""
    k = DecodeKeeper(budget=4 * NBYTES)
    monkeypatch.setattr(photos, "_kept", k)
    return k


@pytest.mark.parametrize("suffix", [".jpg", ".png"])
def test_kept_photo_is_the_fresh_decode(tmp_path, keeper, suffix):
    views = [_view(_photo(tmp_path, f"p{i}{suffix}", i)) for i in range(3)]
    fresh = [decode(v.image_path) for v in views]

    @keeping_decodes
    def run():
        first = [read_reduced(v, 1) for v in views]
        assert keeper.bytes_kept == 3 * NBYTES and len(keeper) == 3
        # the first reader may not change what the second gets
        assert all(not im.flags.writeable for im in first)
        with pytest.raises(ValueError):
            first[0][0, 0] = 0
        second = [read_photo(v) for v in views]
        assert len(keeper) == 0 and keeper.bytes_kept == 0  # handed over, forgotten
        return first, second

    first, second = run()
    for f, s, want in zip(first, second, fresh):
        assert np.array_equal(f, want) and np.array_equal(s, want)
        assert s.flags.writeable and np.shares_memory(f, s)  # the one decode, not a second
    # a read after the hand-over decodes anew (and outside a run nothing is kept)
    again = read_reduced(views[0], 1)
    assert again.flags.writeable and not np.shares_memory(again, second[0]) and len(keeper) == 0


def test_budget_keeps_the_first_photos_and_never_more(tmp_path, keeper):
    views = [_view(_photo(tmp_path, f"p{i}.png", i)) for i in range(7)]

    @keeping_decodes
    def run():
        sizes = []
        for v in views:
            read_reduced(v, 1)
            sizes.append(keeper.bytes_kept)
        kept_for = [keeper.take(v.image_path) is not None for v in views]
        return sizes, kept_for

    sizes, kept_for = run()
    assert max(sizes) <= keeper.budget
    # photos are read in the same order twice: the first four are served, the rest decoded again
    assert kept_for == [True] * 4 + [False] * 3
    assert len(keeper) == 0


def test_reduced_reads_and_other_runs_keep_nothing(tmp_path, keeper):
    view = _view(_photo(tmp_path, "a.jpg", 1))
    read_reduced(view, 1)  # no run open
    assert len(keeper) == 0

    @keeping_decodes
    def run():
        read_reduced(view, 2)  # only full-size decodes are read again (by baking)
        return len(keeper)

    assert run() == 0

    @keeping_decodes
    def fail():
        read_reduced(view, 1)
        assert len(keeper) == 1
        raise RuntimeError("stage failed")

    with pytest.raises(RuntimeError):
        fail()
    assert len(keeper) == 0 and keeper.bytes_kept == 0  # dropped when the run ends, however


def test_changed_file_is_decoded_again(tmp_path, keeper):
    path = _photo(tmp_path, "c.png", 1)
    view = _view(path)

    @keeping_decodes
    def run():
        read_reduced(view, 1)
        st = path.stat()
        _photo(tmp_path, "c.png", 2)  # replaced between the two reads
        os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
        return read_photo(view)

    assert np.array_equal(run(), decode(path))
    assert not np.array_equal(decode(path), decode(_photo(tmp_path, "d.png", 1)))


def test_threads_get_the_same_pixels(tmp_path, keeper):
    views = [_view(_photo(tmp_path, f"p{i}.jpg", i)) for i in range(6)]
    fresh = [decode(v.image_path) for v in views]

    @keeping_decodes
    def run():
        with ThreadPoolExecutor(3) as pool:
            list(pool.map(lambda v: read_reduced(v, 1), views))
            got = list(pool.map(read_photo, views))
        assert keeper.bytes_kept == 0  # the four kept were handed over
        return got

    assert all(np.array_equal(g, w) for g, w in zip(run(), fresh))
