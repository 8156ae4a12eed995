"""Export round trips against a hand-built textured cube with two known checker pages."""

from __future__ import annotations

import json
import os
import struct
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import trimesh

sys.path.insert(0, str(Path(__file__).parent))
import gltf_validator  # noqa: E402

from frontex_sfm.errors import FrontexError  # noqa: E402
from frontex_sfm.export import save_textured_mesh  # noqa: E402
from frontex_sfm.mesh.load import load_mesh  # noqa: E402
from frontex_sfm.mesh.wrl import read_wrl  # noqa: E402
from frontex_sfm.textured_mesh import TexturedMesh  # noqa: E402

CELL = 8  # checker cell size, texels


def checker(rows: int, cols: int, seed: int) -> np.ndarray:
    """A page of CELL x CELL cells, each a distinct random colour."""
    colours = np.random.default_rng(seed).integers(0, 256, size=(rows, cols, 3), dtype=np.uint8)
    return np.repeat(np.repeat(colours, CELL, axis=0), CELL, axis=1)


def cube_mesh(offset=(0.0, 0.0, 0.0), scale: float = 1.0 / 3.0) -> TexturedMesh:
    """A cube split per side (24 vertices, 12 faces, CCW from outside); sides 0-2 on page 0, 3-5 on page 1.

    Every vertex's uv is the centre of its own checker cell, so the colour at a vertex's uv is known.
    """
    sides = []
    for axis in range(3):
        for sign in (1.0, -1.0):
            n = np.zeros(3)
            n[axis] = sign
            a, b = np.roll(np.eye(3), 1, axis=0)[axis], np.roll(np.eye(3), 2, axis=0)[axis]
            if sign < 0:
                a, b = b, a
            corners = [n + s * a + t * b for s, t in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
            sides.append(np.array(corners))
    order = [0, 2, 4, 1, 3, 5]  # +x +y +z on page 0, -x -y -z on page 1
    vertices = np.concatenate([sides[i] for i in order]) * scale + np.asarray(offset)
    faces = np.concatenate([[[4 * s, 4 * s + 1, 4 * s + 2], [4 * s, 4 * s + 2, 4 * s + 3]] for s in range(6)])
    pages = [checker(8, 8, 1), checker(4, 6, 2)]  # 64 x 64 and 32 x 48 texels
    uvs = np.zeros((24, 2))
    for vid in range(24):
        page = 0 if vid < 12 else 1
        h, w = pages[page].shape[:2]
        k = vid % 12
        col, row = k % (w // CELL), k // (w // CELL)
        uvs[vid] = ((col + 0.5) * CELL / w, (row + 0.5) * CELL / h)  # glTF: v down from the top
    face_page = np.repeat([0, 1], 6)
    return TexturedMesh(vertices, faces, uvs, face_page, pages)


def sample(image: np.ndarray, u: np.ndarray, v_down: np.ndarray) -> np.ndarray:
    """Nearest texel of (u, v) in glTF convention (origin top-left)."""
    h, w = image.shape[:2]
    return image[np.clip((v_down * h).astype(int), 0, h - 1), np.clip((u * w).astype(int), 0, w - 1)]


def expected_colours(mesh: TexturedMesh) -> np.ndarray:
    page_of_vertex = np.zeros(len(mesh.vertices), int)
    page_of_vertex[mesh.faces.ravel()] = np.repeat(mesh.face_page, 3)
    return np.array([sample(mesh.pages[p], mesh.uvs[i:i + 1, 0], mesh.uvs[i:i + 1, 1])[0]
                     for i, p in enumerate(page_of_vertex)])


def material_image(geometry) -> np.ndarray:
    material = geometry.visual.material
    image = getattr(material, "baseColorTexture", None) or getattr(material, "image", None)
    return np.asarray(image.convert("RGB"))


def read_glb_json(path: Path) -> tuple[dict, bytes]:
    data = path.read_bytes()
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    assert (magic, version, length) == (b"glTF", 2, len(data))
    json_len, json_type = struct.unpack_from("<II", data, 12)
    assert json_type == 0x4E4F534A and json_len % 4 == 0
    gltf = json.loads(data[20:20 + json_len])
    bin_len, bin_type = struct.unpack_from("<II", data, 20 + json_len)
    assert bin_type == 0x004E4942
    return gltf, data[28 + json_len:28 + json_len + bin_len]


def reload_glb_pages(path: Path) -> list:
    """trimesh geometries of a GLB, world transforms applied, ordered by page (material name)."""
    scene = trimesh.load(path, process=False)
    geoms = []
    for node in scene.graph.nodes_geometry:
        transform, name = scene.graph[node]
        g = scene.geometry[name].copy()
        g.apply_transform(transform)
        geoms.append(g)
    return sorted(geoms, key=lambda g: g.visual.material.name)


@pytest.fixture
def cube() -> TexturedMesh:
    return cube_mesh()


def test_glb_round_trip(tmp_path, cube):
    out = save_textured_mesh(cube, tmp_path / "cube.glb")
    assert out == [tmp_path / "cube.glb"]
    geoms = reload_glb_pages(out[0])
    assert [g.visual.material.name for g in geoms] == ["page0", "page1"]
    colours = expected_colours(cube)
    for page, g in enumerate(geoms):
        ids = np.arange(12) + 12 * page  # the page's vertices, in input order
        np.testing.assert_allclose(g.vertices, cube.vertices[ids], atol=1e-6)
        np.testing.assert_array_equal(g.faces, cube.faces[6 * page:6 * page + 6] - 12 * page)
        # trimesh turns glTF's v-down into OBJ's v-up
        np.testing.assert_allclose(g.visual.uv[:, 0], cube.uvs[ids, 0], atol=1e-7)
        np.testing.assert_allclose(1.0 - g.visual.uv[:, 1], cube.uvs[ids, 1], atol=1e-7)
        image = material_image(g)
        np.testing.assert_array_equal(image, cube.pages[page])
        got = sample(image, g.visual.uv[:, 0], 1.0 - g.visual.uv[:, 1])
        np.testing.assert_array_equal(got, colours[ids])


def test_glb_structure(tmp_path, cube):
    path = save_textured_mesh(cube, tmp_path / "cube.glb")[0]
    gltf, binary = read_glb_json(path)
    assert gltf["asset"] == {"version": "2.0", "generator": "frontex_sfm"}
    assert gltf["extensionsUsed"] == ["KHR_materials_unlit"]
    assert len(gltf["meshes"][0]["primitives"]) == 2 and len(gltf["images"]) == 2
    assert gltf["buffers"][0]["byteLength"] == len(binary)
    for view in gltf["bufferViews"]:
        assert view["byteOffset"] % 4 == 0
        assert view["byteOffset"] + view["byteLength"] <= len(binary)
    translation = np.array(gltf["nodes"][0].get("translation", [0, 0, 0]))
    for prim in gltf["meshes"][0]["primitives"]:
        acc = gltf["accessors"][prim["attributes"]["POSITION"]]
        view = gltf["bufferViews"][acc["bufferView"]]
        pos = np.frombuffer(binary, np.float32, acc["count"] * 3, view["byteOffset"]).reshape(-1, 3)
        assert acc["min"] == pos.min(0).tolist() and acc["max"] == pos.max(0).tolist()
        assert gltf["accessors"][prim["indices"]]["componentType"] == 5123  # uint16 for 12 vertices
        material = gltf["materials"][prim["material"]]
        assert "KHR_materials_unlit" in material["extensions"]
        image = gltf["images"][gltf["textures"][material["pbrMetallicRoughness"]["baseColorTexture"]["index"]]["source"]]
        assert image["mimeType"] == "image/png"
    # reloaded positions include the node translation
    assert translation.shape == (3,)
    lit = save_textured_mesh(cube, tmp_path / "lit.glb", unlit=False)[0]
    gltf_lit, _ = read_glb_json(lit)
    assert "extensionsUsed" not in gltf_lit and "extensions" not in gltf_lit["materials"][0]


def test_glb_y_up(tmp_path, cube):
    path = save_textured_mesh(cube, tmp_path / "yup.glb", y_up=True)[0]
    got = np.concatenate([g.vertices for g in reload_glb_pages(path)])
    x, y, z = cube.vertices.T
    np.testing.assert_allclose(got, np.column_stack([x, z, -y]), atol=1e-6)
    # the scene's up (+Z, the +z side at index 8..11) is glTF +Y
    assert np.allclose(got[8:12, 1], 1.0 / 3.0)


def test_glb_large_coordinates(tmp_path):
    mesh = cube_mesh(offset=(5.0e6 + 0.123456, 4.2e6 + 0.654321, 312.5), scale=7.0)
    path = save_textured_mesh(mesh, tmp_path / "geo.glb")[0]
    got = np.concatenate([g.vertices for g in reload_glb_pages(path)])
    err = np.abs(got - mesh.vertices).max()
    assert err < 1e-3, err
    # what plain float32 positions would lose, so the test can tell the two apart
    assert np.abs(mesh.vertices.astype(np.float32).astype(np.float64) - mesh.vertices).max() > 1e-2
    # load_mesh applies the node translation too
    vertices, _ = load_mesh(path)
    assert np.abs(vertices - mesh.vertices).max() < 1e-3


def test_obj_round_trip(tmp_path, cube):
    files = save_textured_mesh(cube, tmp_path / "cube.obj")
    names = sorted(p.name for p in files)
    assert names == ["cube.mtl", "cube.obj", "cube_page0.png", "cube_page1.png"]
    assert all(p.is_file() for p in files)
    mtl = (tmp_path / "cube.mtl").read_text()
    assert "map_Kd cube_page0.png" in mtl and "map_Kd cube_page1.png" in mtl
    # our reader: bit-exact vertices in input order
    vertices, faces = load_mesh(tmp_path / "cube.obj")
    np.testing.assert_array_equal(vertices, cube.vertices)
    np.testing.assert_array_equal(faces, cube.faces)
    # trimesh: per material, v flipped back; colours at the uvs
    scene = trimesh.load(tmp_path / "cube.obj", process=False)
    colours = expected_colours(cube)
    assert sorted(scene.geometry) == ["page0", "page1"]
    for page in (0, 1):
        g = scene.geometry[f"page{page}"]
        ids = np.arange(12) + 12 * page
        # trimesh may reorder per material: every reloaded (position, uv) is exactly one input vertex
        flipped = np.column_stack([g.visual.uv[:, 0], 1.0 - g.visual.uv[:, 1]])
        hits = [(cube.vertices[ids] == p).all(1) & (np.abs(cube.uvs[ids] - t) < 1e-9).all(1)
                for p, t in zip(g.vertices, flipped)]
        assert all(h.sum() == 1 for h in hits)
        match = [int(np.flatnonzero(h)[0]) for h in hits]
        assert sorted(match) == list(range(12))
        image = material_image(g)
        np.testing.assert_array_equal(image, cube.pages[page])
        got = sample(image, g.visual.uv[:, 0], 1.0 - g.visual.uv[:, 1])
        np.testing.assert_array_equal(got, colours[ids][match])


def test_wrl_round_trip(tmp_path, cube):
    files = save_textured_mesh(cube, tmp_path / "cube.wrl")
    assert files[0] == tmp_path / "cube.wrl"
    wrl = read_wrl(files[0])
    np.testing.assert_array_equal(wrl.vertices, cube.vertices)  # bit-exact, shared DEF/USE
    np.testing.assert_array_equal(wrl.faces, cube.faces)
    np.testing.assert_array_equal(wrl.face_shape, cube.face_page)
    np.testing.assert_array_equal(wrl.tex_faces, cube.faces)
    # VRML's t is up from the lower left: t = 1 - v
    np.testing.assert_allclose(wrl.texcoords[:, 0], cube.uvs[:, 0], atol=1e-9)
    np.testing.assert_allclose(1.0 - wrl.texcoords[:, 1], cube.uvs[:, 1], atol=1e-9)
    assert wrl.texture_urls == ["cube_page0.png", "cube_page1.png"]
    colours = expected_colours(cube)
    for shape, url in enumerate(wrl.texture_urls):
        image = cv2.imread(str(tmp_path / url), cv2.IMREAD_COLOR)[:, :, ::-1]
        ids = np.unique(wrl.faces[wrl.face_shape == shape])
        got = sample(image, wrl.texcoords[ids, 0], 1.0 - wrl.texcoords[ids, 1])
        np.testing.assert_array_equal(got, colours[ids])


def test_jpeg_pages(tmp_path, cube):
    files = save_textured_mesh(cube, tmp_path / "cube.obj", image_format="jpeg", jpeg_quality=95)
    assert tmp_path / "cube_page0.jpg" in files
    assert "map_Kd cube_page1.jpg" in (tmp_path / "cube.mtl").read_text()
    page = cv2.imread(str(tmp_path / "cube_page0.jpg"))[:, :, ::-1]
    # lossy, but cell centres stay close to the colour
    colours = expected_colours(cube)
    got = sample(page, cube.uvs[:12, 0], cube.uvs[:12, 1]).astype(int)
    assert np.abs(got - colours[:12]).max() <= 24
    glb = save_textured_mesh(cube, tmp_path / "cube.glb", image_format="jpeg")[0]
    gltf, binary = read_glb_json(glb)
    assert {im["mimeType"] for im in gltf["images"]} == {"image/jpeg"}
    view = gltf["bufferViews"][gltf["images"][0]["bufferView"]]
    assert binary[view["byteOffset"]:view["byteOffset"] + 2] == b"\xff\xd8"


def test_deterministic_bytes(tmp_path, cube):
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        for suffix in (".glb", ".obj", ".wrl"):
            save_textured_mesh(cube, tmp_path / name / f"m{suffix}")
    files_a = sorted(p.name for p in (tmp_path / "a").iterdir())
    assert files_a == sorted(p.name for p in (tmp_path / "b").iterdir())
    assert not [n for n in files_a if n.startswith(".")]  # no temp files left behind
    for name in files_a:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name


def test_save_method_and_errors(tmp_path, cube):
    assert cube.save(tmp_path / "m.glb") == [tmp_path / "m.glb"]
    for bad in ("m.ply", "m.gltf", "m"):
        with pytest.raises(FrontexError, match="m"):
            save_textured_mesh(cube, tmp_path / bad)
    with pytest.raises(FrontexError, match="does not exist"):
        save_textured_mesh(cube, tmp_path / "missing" / "m.obj")
    assert not (tmp_path / "missing").exists()
    with pytest.raises(FrontexError, match="image_format"):
        save_textured_mesh(cube, tmp_path / "x.glb", image_format="tiff")
    assert not (tmp_path / "x.glb").exists()
    broken = TexturedMesh(cube.vertices, cube.faces + 100, cube.uvs, cube.face_page, cube.pages)
    with pytest.raises(FrontexError, match="face indices"):
        save_textured_mesh(broken, tmp_path / "y.obj")
    assert not list(tmp_path.glob("y*"))


def big_single_page_mesh(n_faces: int = 22000) -> TexturedMesh:
    """A triangle soup with more than 65535 vertices on one page (uint32 indices)."""
    rng = np.random.default_rng(5)
    centres = rng.uniform(-10, 10, size=(n_faces, 1, 3))
    vertices = (centres + rng.normal(scale=0.05, size=(n_faces, 3, 3))).reshape(-1, 3)
    faces = np.arange(3 * n_faces).reshape(-1, 3)
    uvs = rng.uniform(0.01, 0.99, size=(len(vertices), 2))
    return TexturedMesh(vertices, faces, uvs, np.zeros(n_faces, np.int64), [checker(4, 4, 3)])


def test_glb_uint32_indices(tmp_path):
    mesh = big_single_page_mesh()
    path = save_textured_mesh(mesh, tmp_path / "big.glb")[0]
    gltf, _ = read_glb_json(path)
    assert gltf["accessors"][gltf["meshes"][0]["primitives"][0]["indices"]]["componentType"] == 5125
    (g,) = reload_glb_pages(path)
    np.testing.assert_allclose(g.vertices, mesh.vertices, atol=1e-5)
    np.testing.assert_array_equal(g.faces, mesh.faces)


VALIDATOR_CASES = {
    "single_page": lambda: TexturedMesh(*(lambda m: (m.vertices[:12], m.faces[:6], m.uvs[:12],
                                                     m.face_page[:6], m.pages[:1]))(cube_mesh())),
    "multi_page": lambda: cube_mesh(),
    "jpeg": lambda: cube_mesh(),
    "y_up": lambda: cube_mesh(),
    "large_coordinates": lambda: cube_mesh(offset=(5e6, 4e6, 300.0), scale=7.0),
    "uint32_indices": lambda: big_single_page_mesh(),
}


@pytest.mark.parametrize("case", sorted(VALIDATOR_CASES))
def test_khronos_validator(tmp_path, case):
    missing = gltf_validator.validator_missing()
    if missing:
        if os.environ.get("CI"):
            pytest.fail(f"CI must run the Khronos glTF-Validator: {missing}")
        pytest.skip(missing)
    options = {"jpeg": {"image_format": "jpeg"}, "y_up": {"y_up": True}}.get(case, {})
    path = save_textured_mesh(VALIDATOR_CASES[case](), tmp_path / f"{case}.glb", **options)[0]
    report = gltf_validator.validate(path)
    assert report["issues"]["numErrors"] == 0, gltf_validator.error_messages(report)
    assert report["issues"]["numWarnings"] == 0, report["issues"]["messages"]
    assert report["info"]["generator"] == "frontex_sfm"


@pytest.mark.parametrize("seed", range(4))
def test_glb_vertex_compaction_is_numpys_unique(seed):
    """The GLB's per-page vertices and renumbered indices, made by counting, are exactly
    np.unique(faces, return_inverse=True): pages that use few, many, all or no vertices."""
    from frontex_sfm.export.glb import _compact_indices

    rng = np.random.default_rng(seed)
    n_vertices = int(rng.integers(1, 5000))
    for n_faces in (0, 1, 7, 3000):
        faces = rng.integers(0, n_vertices, (n_faces, 3))
        used, local = _compact_indices(faces, n_vertices)
        want_used, want_local = np.unique(faces, return_inverse=True)
        assert np.array_equal(used, want_used) and np.array_equal(local, want_local.reshape(-1, 3))
        assert np.array_equal(used[local], faces)
