"""Small hostile or broken input files: bounded work, one paragraph naming the file, exit 2.

The commands run in a subprocess with an address-space limit (2 GB, where a normal run of these
commands needs under 1.5 GB) and a timeout (120 s, where these cases now take under 2 s), so a
reader that blows up or loops fails the test instead of the machine. Each case names the limit
or the problem in its message.
"""

from __future__ import annotations

import gzip
import resource
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

REPO = Path(__file__).resolve().parents[1]
SAMPLE_WS = REPO / "configs" / "samples" / "street" / "house_a"
MEMORY_LIMIT = 2 << 30
TIMEOUT_S = 120


def _limits() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


def frontex(*args, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """``frontex ARGS`` in a subprocess with the memory limit; a hang fails by the timeout."""
    return subprocess.run([sys.executable, "-m", "frontex_sfm", *map(str, args)], capture_output=True, text=True,
                          timeout=TIMEOUT_S, preexec_fn=_limits, cwd=cwd)


def user_error(result: subprocess.CompletedProcess, command: str, *needles) -> str:
    err = result.stderr
    assert result.returncode == 2, err[-3000:]
    assert "Traceback" not in err and "MemoryError" not in err and "RecursionError" not in err
    lines = [line for line in err.splitlines() if line.startswith(f"frontex {command}: error: ")]
    assert len(lines) == 1, err[-3000:]
    for needle in needles:
        assert str(needle) in lines[0], (needle, lines[0])
    return lines[0]


def texture(mesh: Path, out: Path, *extra):
    return frontex("texture", "--colmap", SAMPLE_WS / "sparse" / "0", "--images", SAMPLE_WS / "images",
                   "--mesh", mesh, "-o", out, "-q", *extra)


# ----------------------------------------------------------------------------------------------
# 4. YAML: alias bombs, deep nesting, huge files


def _alias_bomb(levels: int = 9) -> str:
    lines = ["  l0: &l0 [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0]"]
    lines += [f"  l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 10)}]" for i in range(1, levels)]
    return "points:\n" + "\n".join(lines) + "\n  A: *l8\nphotos: []\n"


def test_yaml_alias_bomb_in_a_correspondences_file(tmp_path):
    path = tmp_path / "bomb.yaml"
    path.write_text(_alias_bomb())
    line = user_error(frontex("calibrate", path, "-o", tmp_path / "out"), "calibrate", path, "aliases",
                      "100000", "line 3")
    assert len(line) < 500  # the message does not print the expanded tree
    jobs = tmp_path / "jobs.yaml"
    jobs.write_text("defaults: &d\n  texture: {gutter: 4}\n" + _alias_bomb().replace("points:", "x:")
                    .replace("photos: []", "") + "jobs:\n  - workspace: ws\n")
    user_error(frontex("run", jobs), "run", jobs, "aliases", "100000")


def test_recursive_yaml_alias(tmp_path):
    path = tmp_path / "loop.yaml"
    path.write_text("points: &p {A: [0, 0, 0], B: *p}\nphotos: []\n")
    user_error(frontex("calibrate", path, "-o", tmp_path / "out"), "calibrate", path, "inside its own anchor")


@pytest.mark.parametrize("style", ["flow", "block"])
def test_deeply_nested_yaml(tmp_path, style):
    deep = ("[" * 5000 + "]" * 5000) if style == "flow" else "\n" + "".join("  " * (i + 1) + "-\n" for i in range(1000))
    corr = tmp_path / "deep.yaml"
    corr.write_text(f"points:\n  A: {deep}\nphotos: []\n")
    user_error(frontex("calibrate", corr, "-o", tmp_path / "out"), "calibrate", corr, "deeper than 64 levels")
    jobs = tmp_path / "jobs.yaml"
    jobs.write_text(f"jobs: {deep}\n")
    user_error(frontex("run", jobs), "run", jobs, "deeper than 64 levels")


def test_huge_correspondences_file_is_refused_before_reading(tmp_path):
    path = tmp_path / "big.yaml"
    with open(path, "w") as fh:
        fh.write("points:\n")
        fh.truncate(55 << 20)  # 55 MB (sparse: no disk space used)
    user_error(frontex("calibrate", path, "-o", tmp_path / "out"), "calibrate", path, "55 MB", "8 MB")
    csv = tmp_path / "big.csv"
    with open(csv, "w") as fh:
        fh.write("photo,point_id,X,Y,Z,u,v\n")
        fh.truncate(65 << 20)
    user_error(frontex("calibrate", csv, "-o", tmp_path / "out"), "calibrate", csv, "65 MB", "64 MB")


@pytest.mark.parametrize("data, needle", [
    ("photo,point_id,X,Y,Z,u,v\n".encode("utf-16"), "is UTF-16 text"),
    (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(200), "is a binary file"),
    ("photo,point_id,X,Y,Z,u,v\nphotö.jpg,A,0,0,0,1,1\n".encode("latin-1"), "line 2: is not UTF-8 text"),
], ids=["utf16", "binary", "latin1"])
def test_text_files_in_other_encodings(tmp_path, data, needle):
    for name, command in (("points.csv", ("calibrate",)), ("points.yaml", ("calibrate",)), ("jobs.yaml", ("run",))):
        path = tmp_path / name
        path.write_bytes(data)
        args = (*command, path) + (("-o", tmp_path / "out") if command[0] == "calibrate" else ())
        user_error(frontex(*args), command[0], path, needle)


def test_yaml_number_with_an_exponent_is_explained(tmp_path):
    path = tmp_path / "exp.yaml"
    path.write_text("points:\n  A: [8e0, 0.0, 0.0]\nphotos: []\n")
    user_error(frontex("calibrate", path, "-o", tmp_path / "out"), "calibrate", path, "line 2",
               "YAML reads '8e0' as text", "8.0")


# ----------------------------------------------------------------------------------------------
# 4. VRML: instancing bombs, deep nesting, gzip bombs


def _instancing_bomb(levels: int = 30) -> str:
    lines = ["#VRML V2.0 utf8",
             "DEF L0 Group { children [ Shape { geometry IndexedFaceSet { coord Coordinate "
             "{ point [ 0 0 0, 1 0 0, 0 1 0 ] } coordIndex [ 0 1 2 -1 ] } } ] }"]
    lines += [f"DEF L{i} Group {{ children [ USE L{i - 1} USE L{i - 1} ] }}" for i in range(1, levels)]
    return "\n".join(lines) + "\n"


def test_vrml_def_use_chain_is_read_once_per_node(tmp_path):
    from frontex_sfm.mesh.wrl import read_wrl

    path = tmp_path / "bomb.wrl"
    path.write_text(_instancing_bomb())
    assert path.stat().st_size < 5000
    code = ("import logging, sys\nfrom frontex_sfm.mesh.wrl import read_wrl\nfrom frontex_sfm.progress import "
            f"setup_logging\nsetup_logging()\nm = read_wrl({str(path)!r})\nprint(len(m.faces))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=TIMEOUT_S,
                       preexec_fn=_limits)
    assert r.returncode == 0 and r.stdout.strip() == "1", r.stderr[-2000:]
    warnings = r.stderr.strip().splitlines()
    assert len(warnings) == 1 and "58 reused (USE) node(s) read once" in warnings[0], warnings[:5]
    assert len(read_wrl(path).faces) == 1  # one face set, used 2^29 times: its triangle once


def test_deeply_nested_vrml(tmp_path):
    path = tmp_path / "deep.wrl"
    path.write_text("#VRML V2.0 utf8\n" + "Group { children [ " * 20000 + "] }" * 20000 + "\n")
    user_error(texture(path, tmp_path / "out"), "texture", path, "deeper than 100 levels")
    assert not (tmp_path / "out").exists()


def test_vrml_gzip_bomb(tmp_path, monkeypatch):
    import frontex_sfm.mesh.wrl as wrl
    from frontex_sfm.errors import InputFileError

    monkeypatch.setattr(wrl, "MAX_WRL_BYTES", 1 << 20)  # the real limit is 2 GB: shown on 1 MB
    path = tmp_path / "bomb.wrl"
    path.write_bytes(gzip.compress(b"#VRML V2.0 utf8\n" + b" " * (3 << 20)))
    with pytest.raises(InputFileError, match="unpacks to more than the 1 MB"):
        wrl.read_wrl(path)


def test_many_skipped_elements_give_one_warning_line(tmp_path):
    shapes = "".join("Shape { geometry Box { } }\n" for _ in range(2000))
    path = tmp_path / "boxes.wrl"
    path.write_text("#VRML V2.0 utf8\n" + shapes + _instancing_bomb(1).split("\n", 1)[1])
    code = ("from frontex_sfm.mesh.wrl import read_wrl\nfrom frontex_sfm.progress import setup_logging\n"
            f"setup_logging()\nread_wrl({str(path)!r})\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=TIMEOUT_S)
    assert r.returncode == 0, r.stderr[-2000:]
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "2000 Box geometry skipped" in lines[0] and "line 2" in lines[0], lines[:3]


# ----------------------------------------------------------------------------------------------
# 5, 12. COLMAP model files: checked before pycolmap, the file and the record named


def _model_copy(tmp_path: Path) -> Path:
    return Path(shutil.copytree(SAMPLE_WS / "sparse" / "0", tmp_path / "model"))


@pytest.mark.parametrize("damage, file, needle", [
    ("empty", "points3D.bin", "0 bytes long"),
    ("empty", "images.bin", "0 bytes long"),
    ("empty", "frames.bin", "0 bytes long"),
    ("half", "points3D.bin", "more than its"),
    ("half", "images.bin", "ends early"),
    ("camera_id", "images.bin", "names camera 7, which cameras.bin does not hold"),
    ("track", "points3D.bin", "which images.bin does not hold"),
    ("backref", "images.bin", "gives that keypoint another 3D point"),
])
def test_broken_colmap_binary_files(tmp_path, damage, file, needle):
    model = _model_copy(tmp_path)
    path = model / file
    data = bytearray(path.read_bytes())
    if damage == "empty":
        data = b""
    elif damage == "half":
        data = data[: len(data) // 2]
    elif damage == "camera_id":  # first image: id (4) + pose (56), then its camera id
        data[8 + 4 + 56:8 + 4 + 56 + 4] = struct.pack("<I", 7)
    elif damage == "track":  # first point: id, xyz, rgb, error (43), track length (8), then an image id
        data[8 + 43 + 8:8 + 43 + 8 + 4] = struct.pack("<I", 999)
    elif damage == "backref":  # the first image's first keypoint with a 3D point loses it
        start = 8 + 4 + 56 + 4
        start = data.index(b"\0", start) + 1
        (n,) = struct.unpack_from("<Q", data, start)
        keypoints = np.frombuffer(bytes(data[start + 8:start + 8 + 24 * n]), dtype=[("xy", "<f8", 2), ("id", "<u8")])
        k = int(np.flatnonzero(keypoints["id"] != np.iinfo(np.uint64).max)[0])
        data[start + 8 + 24 * k + 16:start + 8 + 24 * k + 24] = struct.pack("<Q", np.iinfo(np.uint64).max)
        path = model / "points3D.bin"  # where the contradiction shows: a track names that keypoint
    if damage != "backref":
        path.write_bytes(bytes(data))
    else:
        (model / file).write_bytes(bytes(data))
    r = frontex("texture", "--colmap", model, "--images", SAMPLE_WS / "images", "--mesh",
                SAMPLE_WS / "meshed-poisson.ply", "-o", tmp_path / "out", "-q")
    line = user_error(r, "texture", path, needle, "colmap model_converter")
    assert "unordered_map" not in line and "Check failed" not in line
    assert not (tmp_path / "out").exists()


def test_broken_colmap_text_files(tmp_path):
    import pycolmap

    model = tmp_path / "text"
    model.mkdir()
    pycolmap.Reconstruction(str(SAMPLE_WS / "sparse" / "0")).write_text(str(model))
    cameras = (model / "cameras.txt").read_text().splitlines()
    numbered = [i for i, line in enumerate(cameras) if line and not line.startswith("#")]
    cameras[numbered[0]] = cameras[numbered[0]].replace("PINHOLE", "PINHOLE_X", 1)
    (model / "cameras.txt").write_text("\n".join(cameras) + "\n")
    r = frontex("check", "--colmap", model, "--control", REPO / "configs" / "check_sample" / "control.yaml")
    user_error(r, "check", model / "cameras.txt", f"line {numbered[0] + 1}", "unknown camera model 'PINHOLE_X'")


# ----------------------------------------------------------------------------------------------
# 12. meshes whose problem was named wrongly


def test_mesh_messages(tmp_path, pinhole_ws):
    scene, ws = pinhole_ws
    obj = tmp_path / "zero_based.obj"
    obj.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n")
    stl = tmp_path / "garbage.stl"
    stl.write_bytes(np.random.default_rng(0).integers(0, 256, 2000, dtype=np.uint8).tobytes())
    flat = tmp_path / "flat.ply"  # every face of zero area: all vertices on one line
    v = scene.vertices.copy()
    v[:, 1:] = 0.0
    trimesh.Trimesh(v, scene.faces, process=False, validate=False).export(flat)
    ws_args = ("--colmap", ws / "sparse" / "0", "--images", ws / "images", "-o", tmp_path / "out", "-q")
    for mesh, needles in ((obj, ("line 4", "vertex index 0", "start at 1")),
                          (stl, ("neither a binary STL", "nor an ASCII STL")),
                          (flat, (f"none of its {len(scene.faces)} faces can be textured",
                                  f"{len(scene.faces)} of zero area"))):
        line = user_error(frontex("texture", "--mesh", mesh, *ws_args), "texture", mesh, *needles)
        assert "charset_normalizer" not in line and "different frames" not in line
    assert not (tmp_path / "out").exists()
