"""``threads`` (``--threads``) changes the speed, never the output: a dense model (coarse-to-fine
graph cut, z-buffer depth maps) and one with distorted cameras (Embree depth maps) textured on
1, 2 and 3 threads give the same bytes in every written file."""

from __future__ import annotations

import pytest

from frontex_sfm import synthetic as syn
from frontex_sfm.config.options import ExportOptions
from frontex_sfm.pipeline import load_scene, texture, write_outputs


@pytest.fixture(scope="module", params=["PINHOLE", "OPENCV"])
def workspace(request, tmp_path_factory):
    n_faces = 24000 if request.param == "PINHOLE" else 4000  # the first above the coarse graph cut's 20k
    scene = syn.curved_scene(n_faces=n_faces, n_views=5, width=400, height=300, camera_model=request.param)
    root = tmp_path_factory.mktemp(f"ws_{request.param}")
    syn.write_colmap_workspace(scene, root, image_ext=".jpg", supersample=1)
    return root


def _run(root, threads, out):
    scene = load_scene(mesh=root / "meshed-poisson.ply", colmap=root / "sparse" / "0", images=root / "images")
    mesh = texture(scene, threads=threads)
    written = write_outputs(mesh, out, ExportOptions(formats=["glb", "wrl", "obj"]))
    return {p.name: p.read_bytes() for p in written}


def test_same_bytes_on_any_thread_count(workspace, tmp_path):
    one = _run(workspace, 1, tmp_path / "t1")
    assert {"model.glb", "model.wrl", "model.obj", "report.json"} <= set(one)
    for n in (2, 3):
        other = _run(workspace, n, tmp_path / f"t{n}")
        assert other.keys() == one.keys()
        for name in one:
            assert other[name] == one[name], f"{name} differs between 1 and {n} threads"
