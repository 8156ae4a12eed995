"""Colour samples by patches (the dense-mesh path of face_colours.sample_face_colours, which
seams.py takes from COARSE_MIN_FACES faces on): against the true texture of a known building,
the textured result with the seam steps on that path, the same bytes for every thread count,
and the levelling of the patch entries, which must equal levelling every face's samples."""

from __future__ import annotations

import numpy as np
import pytest

from frontex_sfm.pipeline import load_scene, texture
from frontex_sfm.synthetic import render_photo, write_colmap_workspace
from frontex_sfm.texturing import seams
from frontex_sfm.texturing.face_colours import FaceColours, PatchEntries, lattice_barycentrics, sample_face_colours
from frontex_sfm.texturing.labelling import shared_edges
from frontex_sfm.texturing.levelling import ColourCorrection
from frontex_sfm.texturing.superfaces import patch_faces
from frontex_sfm.texturing.view_selection import select_views
from frontex_sfm.texturing.visibility import render_depth_maps
from frontex_sfm.config.options import TextureOptions

from test_seams import OFF, _photometric, _quality, _subdivided_building, seam_step


def _front(loaded):
    """Depth maps and candidates of a loaded scene, with default options (as texture() has them
    before the seam steps)."""
    from frontex_sfm.mesh.clean import check_mesh

    options = TextureOptions()
    vertices = np.asarray(loaded.vertices, dtype=np.float64)
    check = check_mesh(vertices, loaded.faces, "mesh")
    assert check.keep.all()
    faces = np.asarray(loaded.faces, dtype=np.int64)
    maps = render_depth_maps(vertices, faces, loaded.views, options.visibility_resolution, threads=1)
    cand = select_views(loaded.views, maps, vertices, faces, check.normals, check.areas, score=options.score,
                        min_angle_cos=options.min_angle_cos, depth_tolerance=options.depth_tolerance, threads=1)
    return vertices, faces, check.areas, maps, cand


@pytest.fixture(scope="module")
def plain_building(tmp_path_factory):
    scene = _subdivided_building()
    photos = [render_photo(scene, v, 2)[0] for v in scene.views]
    root = tmp_path_factory.mktemp("patch_plain")
    write_colmap_workspace(scene, root, photos=photos)
    loaded = load_scene(mesh=root / "meshed-poisson.ply", colmap=root / "sparse" / "0", images=root / "images")
    return scene, loaded


def test_patch_colours_are_the_patches_true_colours(plain_building):
    """Each face's colour in each candidate photo that sees it is its patch's true mean colour
    (the truth averaged over the patch's faces by area, at 36 points per face) within a few
    levels, closer than the face samples are to their faces' truth; colours put on the wrong
    patches fail."""
    scene, loaded = plain_building
    vertices, faces, areas, maps, cand = _front(loaded)
    pairs, _ = shared_edges(vertices, faces)
    patch = patch_faces(vertices, faces, pairs, 16)
    n_patch = int(patch.max()) + 1
    assert 40 < n_patch < len(faces) // 6
    by_patch = sample_face_colours(loaded.views, maps, vertices, faces, areas, cand, patches=lambda: patch)
    by_face = sample_face_colours(loaded.views, maps, vertices, faces, areas, cand)
    assert np.array_equal(by_patch.face, np.flatnonzero(cand.view[:, 0] >= 0))
    # The truth: the area-weighted mean over each patch of the faces' mean true colour.
    bary = lattice_barycentrics(6)
    face_truth = np.zeros((len(faces), 3))
    for b in bary:
        points = np.einsum("k,fkd->fd", b, vertices[faces])
        face_truth += 255.0 * scene.texture(np.arange(len(faces)), points) / len(bary)
    weight = np.bincount(patch, weights=areas, minlength=n_patch)
    patch_truth = np.stack([np.bincount(patch, weights=areas * face_truth[:, c], minlength=n_patch)
                            for c in range(3)], axis=1) / weight[:, None]

    def error(colours: FaceColours, truth: np.ndarray) -> np.ndarray:
        c = colours.colour  # (S, K, 3)
        seen = np.isfinite(c[:, :, 0])
        return np.abs(c - truth[colours.face][:, None, :]).max(axis=2)[seen]

    err = error(by_patch, patch_truth[patch])
    control = error(by_face, face_truth)
    rng = np.random.default_rng(0)
    wrong = error(by_patch, patch_truth[rng.permutation(n_patch)][patch])
    print(f"patch colours vs patch truth: median {np.median(err):.2f}, 90 % {np.percentile(err, 90):.2f} levels; "
          f"face samples vs face truth: median {np.median(control):.2f}; shuffled patches: "
          f"median {np.median(wrong):.2f}; seen entries {len(err)} of {cand.view.size}")
    assert len(err) > 0.5 * (cand.view >= 0).sum()
    # The building's facades carry sharp detail (windows, bricks), which a patch's footprint
    # averages differently from its area (measured: median 11.6 levels, face samples against
    # their faces' truth 17.7, colours of shuffled patches 31.5).
    assert np.median(err) < 15.0 and np.median(err) < np.median(control)
    assert np.median(wrong) > 2.5 * np.median(err)


def test_levelling_patch_entries_is_levelling_every_face():
    """FaceColours.level on patch entries gives, byte for byte, what levelling every face's
    gathered samples gives (each entry's photo and value are those of its faces)."""
    rng = np.random.default_rng(1)
    F, K, n_views, n_entries = 500, 4, 7, 300
    photo = rng.integers(0, n_views, n_entries)
    table = np.concatenate([rng.uniform(0, 255, (n_entries, 3)), np.full((1, 3), np.nan)]).astype(np.float32)
    table[:-1][rng.random(n_entries) < 0.1] = np.nan  # entries not seen
    inverse = rng.integers(0, n_entries + 1, F * K)  # n_entries: no photo
    view = np.where(inverse < n_entries, photo[np.minimum(inverse, n_entries - 1)], -1).reshape(F, K)
    correction = ColourCorrection.identity(n_views, 5)
    correction.values = correction.values + rng.normal(0, 8, correction.values.shape)
    face = np.flatnonzero(view[:, 0] >= 0)
    colours = FaceColours(face=face, colour=table[inverse].reshape(F, K, 3)[face], n_faces=F,
                          entries=PatchEntries(owner=np.arange(n_entries), photo=photo, table=table, inverse=inverse))
    want = correction.apply_candidates(colours.colour, view[face])
    got = colours.level(correction, view[face], threads=2)
    assert got.dtype == want.dtype and got.tobytes() == want.tobytes()
    assert np.isfinite(got).sum() > 0.5 * got.size


@pytest.fixture(scope="module")
def photometric_building(tmp_path_factory):
    scene = _subdivided_building(4)  # 6,656 faces, closer to the dense meshes the path is for
    photos = [render_photo(scene, v, 2, photometric=p)[0] for v, p in zip(scene.views, _photometric(len(scene.views)))]
    root = tmp_path_factory.mktemp("patch_pm")
    write_colmap_workspace(scene, root, photos=photos)
    loaded = load_scene(mesh=root / "meshed-poisson.ply", colmap=root / "sparse" / "0", images=root / "images")
    return scene, loaded


def test_seam_steps_on_patch_colours_against_the_truth(photometric_building, monkeypatch):
    """The seam steps with colours read by patches (forced on this 6,656-face building, whose
    faces are larger in the photos than the path's dense meshes) level photos of different gain,
    offset and gamma and hide the seams (test_seams.py's thresholds against no seam steps),
    within a few tenths of a dB of the face samples (measured: 23.99 against 24.32 dB, seam
    step 5.4 against 4.4 levels), and give the same bytes on 1 and 2 threads."""
    scene, loaded = photometric_building
    off = texture(loaded, **OFF)
    by_face = texture(loaded)
    vertices, faces, areas, maps, cand = _front(loaded)
    assert not seams.dense_faces(areas, cand)  # faces of 10-20 photo pixels: face samples by default
    monkeypatch.setattr(seams, "COARSE_MIN_FACES", 500)
    monkeypatch.setattr(seams, "dense_faces", lambda *a, **k: True)
    by_patch = texture(loaded, threads=1)
    by_patch_2 = texture(loaded, threads=2)
    assert np.array_equal(by_patch.report["view_per_face"], by_patch_2.report["view_per_face"])
    assert len(by_patch.pages) == len(by_patch_2.pages)
    assert all(a.tobytes() == b.tobytes() for a, b in zip(by_patch.pages, by_patch_2.pages))
    assert by_patch.report["seams"] == by_patch_2.report["seams"]
    figures = {}
    for name, mesh in (("all off", off), ("face samples", by_face), ("patch samples", by_patch)):
        raw, fitted, _, _ = _quality(scene, mesh)
        step, n_seams = seam_step(scene, mesh)
        figures[name] = (fitted, step)
        print(f"{name}: PSNR raw {raw:.2f} dB, after global affine {fitted:.2f} dB, seam step {step:.2f} levels "
              f"over {n_seams} seam edges")
    assert figures["patch samples"][0] >= figures["all off"][0] + 3.0
    assert figures["patch samples"][0] >= figures["face samples"][0] - 0.6
    assert figures["patch samples"][1] <= 0.5 * figures["all off"][1]
    assert figures["patch samples"][1] <= 1.5 * figures["face samples"][1] + 0.5
