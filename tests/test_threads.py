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


def test_cli_threads_1_and_default_write_the_same_bytes(pinhole_ws, tmp_path, cli):
    """The issue's promise as a user checks it: ``--threads 1`` and the default (all cores) give
    the same bytes in every file, report.json and report.html included (the provenance leaves
    the speed-only flag out)."""
    _, ws = pinhole_ws
    outputs = []
    for name, extra in (("default", []), ("one", ["--threads", "1"]), ("two", ["--threads=2"])):
        out = tmp_path / "out"
        code, err = cli("texture", "--colmap", ws / "sparse" / "0", "--images", ws / "images",
                        "--mesh", ws / "meshed-poisson.ply", "-o", out, "-q", *extra)
        assert code == 0, err
        outputs.append({p.name: p.read_bytes() for p in sorted(out.iterdir()) if p.is_file()})
        (tmp_path / name).mkdir()
        out.rename(tmp_path / name / "out")
    assert "report.json" in outputs[0] and "report.html" in outputs[0]
    for other in outputs[1:]:
        assert other.keys() == outputs[0].keys()
        for name in outputs[0]:
            assert other[name] == outputs[0][name], f"{name} differs with another thread count"
