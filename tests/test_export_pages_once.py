"""write_outputs writes each atlas page image once although VRML97 and OBJ both name it, with
the bytes each writer alone writes (ground truth: the page pixels decoded back from the file,
and the files of save_textured_mesh per format)."""

from __future__ import annotations

import os
import stat
import sys
from collections import Counter
from pathlib import Path

import cv2
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from test_export import cube_mesh  # noqa: E402

from frontex_sfm.config.options import ExportOptions  # noqa: E402
from frontex_sfm.export import _files, images, save_textured_mesh  # noqa: E402
from frontex_sfm.outputs import write_outputs  # noqa: E402


@pytest.mark.parametrize("image_format", ["png", "jpeg"])
def test_each_page_file_written_once(tmp_path, monkeypatch, image_format):
    mesh = cube_mesh()
    writes: Counter = Counter()
    real_write = _files.write_atomic

    def counting(path, chunks):
        writes[Path(path).name] += 1
        return real_write(path, chunks)

    monkeypatch.setattr(images, "write_atomic", counting)
    old = os.umask(0o022)
    try:
        out = write_outputs(mesh, tmp_path / "out", ExportOptions(formats=["wrl", "obj", "glb"], report=False,
                                                                   image_format=image_format))
    finally:
        os.umask(old)
    ext = "png" if image_format == "png" else "jpg"
    pages = [f"model_page{k}.{ext}" for k in range(len(mesh.pages))]
    assert {n: writes[n] for n in pages} == {n: 1 for n in pages}
    names = {p.name for p in out}
    assert set(pages) <= names and {"model.wrl", "model.obj", "model.mtl", "model.glb"} <= names
    for k, name in enumerate(pages):
        path = tmp_path / "out" / name
        assert stat.S_IMODE(path.stat().st_mode) == 0o644  # the umask's mode
        if image_format == "png":  # lossless: the page's own pixels
            assert np.array_equal(cv2.imread(str(path))[:, :, ::-1], mesh.pages[k])
    # the same bytes as each writer alone writes
    for fmt in ("wrl", "obj"):
        alone = tmp_path / fmt
        alone.mkdir()
        save_textured_mesh(mesh, alone / f"model.{fmt}", image_format=image_format)
        for name in pages + [f"model.{fmt}"]:
            assert (alone / name).read_bytes() == (tmp_path / "out" / name).read_bytes()


def test_page_rewritten_when_its_file_went(tmp_path):
    mesh = cube_mesh()
    with images.EncodedPages(mesh.pages) as encoded:
        path = tmp_path / "p.png"
        encoded.write(0, path)
        path.unlink()
        encoded.write(0, path)  # written again, not taken for done
        assert path.read_bytes() == images.encode_page(mesh.pages[0]).data
