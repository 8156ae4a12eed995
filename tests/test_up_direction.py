"""The up direction from the cameras and how each format holds it.

Ground truth: synthetic scenes built Z-up (the building photographed from the street, the vase
from a ring at two heights, photos on an arc looking up or down), then moved by a random
rotation into a tilted "COLMAP" frame, where the true up is that rotation times +Z. The chosen
up must lie within a few degrees of the true up, and the GLB's node rotation must map it to +Y
while its vertex data stay those of the scene.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from frontex_sfm.cameras.up import (AXES, Z_SNAP_DEG, angle_deg, choose_up, estimate_up, rotation_quaternion,
                                    rotation_to_y_up)
from frontex_sfm.cameras.view import View, make_view
from frontex_sfm.config.options import ExportOptions
from frontex_sfm.export import save_textured_mesh
from frontex_sfm.synthetic import building_scene, curved_scene, look_at
from frontex_sfm.textured_mesh import TexturedMesh

# Pitch and roll-free synthetic cameras give estimates within 0.1 deg; arcs of photos all taken
# from one side with 2 deg of roll noise within ~2 deg (see arc_views).
TOLERANCE_DEG = 3.0


def arc_views(n: int, span_deg: float, pitch_deg: float, roll_deg: float, seed: int) -> list[View]:
    """``n`` photos on an arc of ``span_deg`` at 20 m around the origin, 1.7 m high, looking up
    (pitch > 0) or down by ``pitch_deg``, each rolled by N(0, roll_deg); world +Z up."""
    rng = np.random.default_rng(seed)
    views = []
    for k in range(n):
        az = np.radians(-span_deg / 2 + span_deg * k / max(n - 1, 1)) - np.pi / 2
        centre = np.array([20 * np.cos(az), 20 * np.sin(az), 1.7])
        target = np.array([0.0, 0.0, 1.7 + 20 * np.tan(np.radians(pitch_deg))]) + rng.normal(0, 0.5, 3)
        R, _ = look_at(centre, target)
        R = Rotation.from_euler("z", rng.normal(0, roll_deg), degrees=True).as_matrix() @ R
        views.append(make_view(f"p{k}.jpg", "PINHOLE", 400, 300, [400, 400, 200, 150], R, -R @ centre))
    return views


def rotate_world(views: list[View], Q: np.ndarray) -> list[View]:
    """The same photos in a frame rotated by Q (X' = Q X): R' = R Q^T, same t."""
    return [make_view(v.name, "PINHOLE", v.width, v.height, np.asarray(v.camera.params), v.R @ Q.T, v.t)
            for v in views]


SCENES = {
    "building": lambda: building_scene(seed=0, n_views=10, width=160, height=120).views,
    "vase": lambda: curved_scene(seed=0, n_faces=500, n_views=12, width=160, height=120).views,
    "arc, looking up 20 deg, 90 deg of arc": lambda: arc_views(8, 90, 20, 2, 0),
    "arc, looking down 30 deg, 180 deg of arc": lambda: arc_views(8, 180, -30, 2, 1),
}


@pytest.mark.parametrize("name", sorted(SCENES))
def test_z_up_scenes_give_plus_z(name):
    est = estimate_up(SCENES[name]())
    assert angle_deg(est.raw, AXES["z"]) < TOLERANCE_DEG
    assert est.snapped and np.array_equal(est.vector, [0.0, 0.0, 1.0])  # a Z-up frame stays exactly Z-up
    choice = choose_up("auto", est)
    assert np.array_equal(choice.rotation, [[1, 0, 0], [0, 0, 1], [0, -1, 0]])  # (x, y, z) -> (x, z, -y)
    assert "+Z" in choice.describe()


def test_mean_of_image_ups_alone_would_fail_here():
    """Photos from one side all looking up: their image-up vectors lean 20 deg away from up, so
    the plain mean is far off; the level-rows constraint of the fit brings it back."""
    views = arc_views(8, 90, 20, 2, 0)
    mean = np.mean([-v.R[1] for v in views], axis=0)
    assert angle_deg(mean, AXES["z"]) > 15.0
    assert angle_deg(estimate_up(views).raw, AXES["z"]) < TOLERANCE_DEG


def test_portrait_photos_do_not_tip_the_estimate():
    views = arc_views(10, 120, 15, 2, 3)
    for k in (2, 7):  # two photos taken with the camera on its side
        v = views[k]
        R = Rotation.from_euler("z", 90, degrees=True).as_matrix() @ v.R
        views[k] = make_view(v.name, "PINHOLE", 300, 400, [400, 400, 150, 200], R, -R @ v.center)
    est = estimate_up(views)
    assert est.n_views == 8 and angle_deg(est.raw, AXES["z"]) < TOLERANCE_DEG


def test_photos_that_disagree_give_no_up():
    views = arc_views(6, 60, 0, 0, 4)
    flipped = [make_view(v.name, "PINHOLE", 400, 300, [400, 400, 200, 150], np.diag([-1.0, -1.0, 1.0]) @ v.R,
                         -np.diag([-1.0, -1.0, 1.0]) @ v.R @ v.center) for v in views]  # upside down
    est = estimate_up(views + flipped)
    assert est.vector is None
    choice = choose_up("auto", est)
    assert choice.vector is None and np.array_equal(choice.rotation, np.eye(3))
    assert "disagree" in choice.describe()


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), scene=st.sampled_from(sorted(SCENES)))
def test_tilted_colmap_frames(seed, scene):
    Q = Rotation.random(random_state=seed).as_matrix()
    true_up = Q @ AXES["z"]
    est = estimate_up(rotate_world(SCENES[scene](), Q))
    assert angle_deg(est.raw, true_up) < TOLERANCE_DEG
    if est.snapped:  # only a frame whose up is within the snap angle of +Z is taken as +Z
        assert angle_deg(true_up, AXES["z"]) < Z_SNAP_DEG + TOLERANCE_DEG
    else:
        assert angle_deg(est.vector, true_up) < TOLERANCE_DEG
    # the glTF node rotation takes the chosen up to +Y
    q = rotation_quaternion(choose_up("auto", est).rotation)
    assert angle_deg(Rotation.from_quat(q).apply(true_up), AXES["y"]) < TOLERANCE_DEG + (Z_SNAP_DEG if est.snapped else 0)


@pytest.mark.parametrize("axis", sorted(AXES))
def test_axis_rotations_are_exact_signed_permutations(axis):
    R = rotation_to_y_up(np.array(AXES[axis]))
    assert set(np.unique(R)) <= {-1.0, 0.0, 1.0}
    assert np.array_equal(R @ np.array(AXES[axis]), [0.0, 1.0, 0.0])
    assert np.array_equal(R @ R.T, np.eye(3)) and np.linalg.det(R) == 1.0


def _quat_by_scipy(R: np.ndarray) -> np.ndarray:
    q = Rotation.from_matrix(R).as_quat()
    return (-q if q[3] < 0 else q) + 0.0


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_node_quaternion_has_the_bits_of_scipys(seed):
    # the GLB node rotation is written without scipy.spatial; its bits must stay scipy's
    R = Rotation.random(random_state=seed).as_matrix()
    up = np.random.default_rng(seed).normal(size=3)
    for M in (R, rotation_to_y_up(up), rotation_to_y_up(R[2])):
        assert np.array_equal(rotation_quaternion(M), _quat_by_scipy(M))


def test_node_quaternion_of_every_axis_rotation_has_scipys_bits():
    import itertools

    for perm in itertools.permutations(range(3)):
        for signs in itertools.product([1.0, -1.0], repeat=3):
            M = np.zeros((3, 3))
            M[range(3), perm] = signs
            if np.linalg.det(M) > 0:
                assert np.array_equal(rotation_quaternion(M), _quat_by_scipy(M))
    for axis in AXES.values():
        M = rotation_to_y_up(np.array(axis, dtype=np.float64))
        assert np.array_equal(rotation_quaternion(M), _quat_by_scipy(M))
    # not orthonormal to 1e-12: scipy's own orthogonalisation, as before
    M = rotation_to_y_up(np.array([0.3, 0.2, 0.9])) * (1 + 1e-9)
    assert np.array_equal(rotation_quaternion(M), _quat_by_scipy(M))


# ----------------------------------------------------------------------------------------------
# Files


def tilted_building(seed: int = 7) -> tuple[TexturedMesh, np.ndarray]:
    """The building's box mesh in a tilted frame, with the estimate of its tilted cameras, and
    the true up in that frame. The texture is a plain page (the geometry is what counts here)."""
    scene = building_scene(seed=0, n_views=10, width=160, height=120)
    Q = Rotation.random(random_state=seed).as_matrix()
    vertices = scene.vertices @ Q.T + np.array([512000.25, 5400000.5, 310.0])  # survey-size coordinates
    faces = scene.faces
    v = vertices[faces].reshape(-1, 3)
    uvs = np.tile([[0.1, 0.1], [0.9, 0.1], [0.5, 0.9]], (len(faces), 1))
    mesh = TexturedMesh(v, np.arange(len(v)).reshape(-1, 3), uvs, np.zeros(len(faces), np.int64),
                        [np.full((8, 8, 3), 128, np.uint8)])
    views = rotate_world(scene.views, Q)
    mesh.up_estimate = estimate_up(views)
    return mesh, Q @ AXES["z"]


def glb_parts(path: Path) -> tuple[dict, bytes]:
    data = path.read_bytes()
    json_len = struct.unpack_from("<I", data, 12)[0]
    gltf = json.loads(data[20:20 + json_len])
    return gltf, data[28 + json_len:]


def positions(path: Path) -> bytes:
    gltf, binary = glb_parts(path)
    view = gltf["bufferViews"][gltf["accessors"][gltf["meshes"][0]["primitives"][0]["attributes"]["POSITION"]]["bufferView"]]
    return binary[view["byteOffset"]:view["byteOffset"] + view["byteLength"]]


def test_glb_is_upright_by_its_node_and_keeps_the_vertices(tmp_path):
    mesh, true_up = tilted_building()
    auto = save_textured_mesh(mesh, tmp_path / "auto.glb")[0]  # up="auto" is the default
    none = save_textured_mesh(mesh, tmp_path / "none.glb", up="none")[0]
    assert positions(auto) == positions(none)  # vertex data byte for byte the same
    node = glb_parts(auto)[0]["nodes"][0]
    assert "rotation" in node and "rotation" not in glb_parts(none)[0]["nodes"][0]
    assert angle_deg(Rotation.from_quat(node["rotation"]).apply(true_up), AXES["y"]) < TOLERANCE_DEG
    # a viewer's world coordinates: node transform applied; the model's highest points (the
    # roof ridge, 9 m above the ground) come out on top, +Y
    scene = trimesh.load(auto, process=False)
    world = np.concatenate([g.vertices for g in scene.dump()])
    height = mesh.vertices @ true_up
    height -= height.min()
    assert np.ptp(world[:, 1]) == pytest.approx(np.ptp(height), abs=0.3)
    top = np.argsort(world[:, 1])[-4:]
    assert np.all(height[top] > np.ptp(height) - 0.3)
    # the world coordinates are the rotated scene ones, to float32 precision of the offsets
    R = Rotation.from_quat(node["rotation"]).as_matrix()
    np.testing.assert_allclose(world, mesh.vertices @ R.T, atol=1e-3)


def test_obj_and_wrl_rotate_only_for_an_explicit_axis(tmp_path):
    mesh, _ = tilted_building()
    for suffix in (".obj", ".wrl"):
        plain = save_textured_mesh(mesh, tmp_path / "auto" / f"m{suffix}")[0] if (tmp_path / "auto").mkdir(
            exist_ok=True) is None else None
        none = save_textured_mesh(mesh, tmp_path / "none" / f"m{suffix}", up="none")[0] if (tmp_path / "none").mkdir(
            exist_ok=True) is None else None
        assert plain.read_bytes() == none.read_bytes()
    z = save_textured_mesh(mesh, tmp_path / "z.obj", up="z")[0]
    got = np.array([[float(x) for x in line.split()[1:]] for line in z.read_text().splitlines()
                    if line.startswith("v ")])
    x, y, zz = mesh.vertices.T
    assert np.array_equal(got, np.column_stack([x, zz, -y]) + 0.0)  # exact: a signed permutation


def test_y_up_is_an_alias_of_up_z_for_the_glb(tmp_path):
    mesh, _ = tilted_building()
    old = save_textured_mesh(mesh, tmp_path / "old.glb", y_up=True)[0]
    new = save_textured_mesh(mesh, tmp_path / "new.glb", up="z")[0]
    assert [n | {"name": ""} for n in glb_parts(old)[0]["nodes"]] == [n | {"name": ""} for n in glb_parts(new)[0]["nodes"]]
    assert ExportOptions(y_up=True).up == "auto"
    with pytest.raises(ValueError, match="y_up"):
        ExportOptions(y_up=True, up="x")


def test_tilted_glb_passes_the_khronos_validator(tmp_path):
    import os
    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    import gltf_validator

    missing = gltf_validator.validator_missing()
    if missing:
        if os.environ.get("CI"):
            pytest.fail(f"CI must run the Khronos glTF-Validator: {missing}")
        pytest.skip(missing)
    mesh, _ = tilted_building()
    path = save_textured_mesh(mesh, tmp_path / "tilted.glb")[0]
    assert "rotation" in glb_parts(path)[0]["nodes"][0]
    report = gltf_validator.validate(path)
    assert report["issues"]["numErrors"] == 0, gltf_validator.error_messages(report)
    assert report["issues"]["numWarnings"] == 0, report["issues"]["messages"]
