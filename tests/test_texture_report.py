"""The texturing report (report.html, preview.png) and the provenance of report.json.

Ground truth: the synthetic building (conftest's pinhole workspace: 5 photos of 320 x 240 with a
known texture). The report's PSNR figures are checked against renders the test makes itself
(the textured model through each photo's camera, against the photo on disk), and must fall far
below for a camera moved by a few degrees or a blank texture: a figure that did not compare
the render with the photo could not tell them apart.
"""

from __future__ import annotations

import base64
import json
import re
from html.parser import HTMLParser
from pathlib import Path

import cv2
import numpy as np
import pytest

from frontex_sfm.cameras.view import make_view
from frontex_sfm.config.options import ExportOptions, TextureOptions
from frontex_sfm.outputs import MARKER_NAME
from frontex_sfm.pipeline import load_scene, texture, write_outputs
from frontex_sfm.report.renders import ModelRenderer
from frontex_sfm.synthetic import psnr, render_textured
from frontex_sfm.textured_mesh import TexturedMesh

# dB. At 320 x 240 (the brick texture near the pixel size) the correct model scores 17.5-23 against
# its own photos, 23 for the photo that painted most; that photo's camera turned by 2 degrees
# scores 13.8, a blank texture 13.6.
MIN_PSNR = 16.5
BEST_PSNR = 21.0
DROP_DB = 6.0


class _Page(HTMLParser):
    """Collects the images, links and scripts of a page, and checks that tags close."""

    def __init__(self) -> None:
        super().__init__()
        self.images: list[dict] = []
        self.external: list[str] = []
        self.scripts = 0
        self.stack: list[str] = []
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "img":
            self.images.append(attrs)
        if tag == "script":
            self.scripts += 1
        for key in ("src", "href"):
            if key in attrs and not attrs[key].startswith("data:"):
                self.external.append(attrs[key])
        if tag not in ("img", "meta", "br", "link", "input", "hr"):
            self.stack.append(tag)

    def handle_endtag(self, tag):
        assert self.stack and self.stack[-1] == tag, f"</{tag}> closes <{self.stack[-1] if self.stack else None}>"
        self.stack.pop()

    def handle_data(self, data):
        self.text.append(data)


def parse_page(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text(encoding="utf-8"))
    page.close()
    assert page.stack == [], page.stack
    return page


def decode(uri: str) -> np.ndarray:
    head, data = uri.split(",", 1)
    assert head in ("data:image/jpeg;base64", "data:image/png;base64"), head
    image = cv2.imdecode(np.frombuffer(base64.b64decode(data), np.uint8), cv2.IMREAD_COLOR)
    assert image is not None
    return image


@pytest.fixture(scope="module")
def textured(pinhole_ws):
    scene, ws = pinhole_ws
    loaded = load_scene(mesh=ws / "meshed-poisson.ply", colmap=ws / "sparse" / "0", images=ws / "images")
    return scene, ws, texture(loaded, TextureOptions(threads=1))


def test_report_html_is_self_contained_and_every_image_decodes(textured, tmp_path):
    scene, ws, mesh = textured
    write_outputs(mesh, tmp_path, ExportOptions(formats=["glb"], preview=True))
    page = parse_page(tmp_path / "report.html")
    assert page.external == [] and page.scripts == 0  # no network, no script
    images = [decode(img["src"]) for img in page.images]
    # 4 photos x (photo, render, marked) + 2 overviews + 1 atlas page
    assert len(images) == 4 * 3 + 2 + 1
    for img, attrs in zip(images, page.images):
        assert (img.shape[1], img.shape[0]) == (int(attrs["width"]), int(attrs["height"]))
        assert img.std() > 5  # a picture, not a blank
    text = " ".join(page.text)
    for photo in mesh.report["photos"]:
        assert photo in text  # every photo listed, including those that painted nothing
    for heading in ("Areas no photo saw", "Atlas", "Photos", "Seams", "Time and memory per stage",
                    "Inputs and options"):
        assert heading in text
    preview = cv2.imread(str(tmp_path / "preview.png"))
    assert preview.shape == (720, 960, 3)
    background = np.all(np.abs(preview.astype(int) - 237) <= 1, axis=2)
    assert 0.1 < 1 - background.mean() < 0.95  # the model fills a good part of the frame


def report_psnr(path: Path) -> dict[str, float]:
    return {m.group(1): float(m.group(2)) for m in
            re.finditer(r"<b>([^<]+)</b>: PSNR ([0-9.]+) dB over the mesh", path.read_text())}


def test_psnr_figures_are_renders_against_the_photos(textured, tmp_path):
    scene, ws, mesh = textured
    write_outputs(mesh, tmp_path, ExportOptions(formats=["glb"]))
    figures = report_psnr(tmp_path / "report.html")
    assert len(figures) == 4
    for name, figure in figures.items():
        k = mesh.report["photos"].index(name)
        view = mesh.evidence.views[k]
        photo = cv2.cvtColor(cv2.imread(str(ws / "images" / name)), cv2.COLOR_BGR2RGB)
        image, mask = render_textured(mesh.vertices, mesh.faces, mesh.uvs[mesh.faces], mesh.face_page, mesh.pages,
                                      view, 1, background=(0.9, 0.9, 0.9))
        mine = psnr(image, photo, mask)
        assert figure == pytest.approx(mine, abs=0.051)  # the page shows one decimal
        assert figure > MIN_PSNR


def rotated(view, degrees: float):
    """The same camera turned by ``degrees`` about its own vertical axis."""
    a = np.radians(degrees)
    turn = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    R = turn @ view.R
    return make_view(view.name, "PINHOLE", view.width, view.height, np.asarray(view.camera.params), R,
                     -R @ view.center, image_path=view.image_path)


def test_wrong_pose_or_blank_texture_scores_far_lower(textured):
    _, _, mesh = textured
    renderer = ModelRenderer(mesh, mesh.evidence)
    counts = [mesh.report["texels_per_photo"][v.name] for v in mesh.evidence.views]
    k = int(np.argmax(counts))
    good = renderer.compare(k).psnr
    assert good > BEST_PSNR
    # a camera 2 degrees off: the render no longer lines up with the photo
    evidence = mesh.evidence
    moved = type(evidence)(**{**evidence.__dict__, "views": [rotated(v, 2.0) if i == k else v
                                                            for i, v in enumerate(evidence.views)]})
    assert ModelRenderer(mesh, moved).compare(k).psnr < good - DROP_DB
    # a blank texture
    blank = TexturedMesh(mesh.vertices, mesh.faces, mesh.uvs, mesh.face_page,
                         [np.full_like(p, 128) for p in mesh.pages], report=mesh.report, evidence=evidence)
    assert ModelRenderer(blank, evidence).compare(k).psnr < good - DROP_DB


def test_unseen_marks_are_the_faces_no_photo_sees(textured):
    """From above, the marks cover exactly the faces without a candidate photo (the building's
    flat annex roof, which street-level photos cannot see) and nothing that a photo painted."""
    _, _, mesh = textured
    from frontex_sfm.report.renders import overview_view
    from frontex_sfm.synthetic import empty_pixel_hits

    renderer = ModelRenderer(mesh, mesh.evidence)
    view = overview_view(mesh.vertices, np.array([0.0, 0.0, 1.0]), np.array([0.0, -30.0, 0.0]), (320, 240),
                         elevation_deg=60.0)
    render = renderer.render(view, 1)
    hits = empty_pixel_hits(view)
    render_textured(mesh.vertices, mesh.faces, mesh.uvs[mesh.faces], mesh.face_page, mesh.pages, view, 1, hits=hits)
    unseen_face = mesh.evidence.candidates[:, 0] < 0
    on_mesh = hits.face >= 0
    expected = on_mesh & unseen_face[np.maximum(hits.face, 0)]
    assert expected.sum() > 500  # the annex roof is in the picture
    np.testing.assert_array_equal(render.face_unseen, expected)
    marked = render.marked()
    assert np.all(marked[expected] != render.image[expected])


def test_no_report_flag_and_no_evidence(textured, tmp_path):
    _, _, mesh = textured
    write_outputs(mesh, tmp_path / "a", ExportOptions(formats=["glb"], report=False))
    assert not (tmp_path / "a" / "report.html").exists() and (tmp_path / "a" / "report.json").is_file()
    by_hand = TexturedMesh(mesh.vertices, mesh.faces, mesh.uvs, mesh.face_page, mesh.pages)
    written = write_outputs(by_hand, tmp_path / "b", ExportOptions(formats=["obj"]))
    # no report.html without the run's evidence; frontex's own marker beside the files
    assert {p.name for p in written} == {"model.obj", "model.mtl", "model_page0.png", "report.json", MARKER_NAME}


# ----------------------------------------------------------------------------------------------
# report.json: provenance, names, bytes


def test_report_json_provenance_and_names(pinhole_ws, tmp_path, cli):
    scene, ws = pinhole_ws
    args = ["texture", "--colmap", ws / "sparse" / "0", "--images", ws / "images", "--mesh",
            ws / "meshed-poisson.ply", "-o", tmp_path / "out", "-q", "--formats", "glb", "--gutter", "3"]
    code, err = cli(*args)
    assert code == 0, err
    first = (tmp_path / "out" / "report.json").read_bytes()
    first_html = (tmp_path / "out" / "report.html").read_bytes()
    code, err = cli(*args)  # the same command again: the same bytes
    assert code == 0, err
    assert (tmp_path / "out" / "report.json").read_bytes() == first
    assert (tmp_path / "out" / "report.html").read_bytes() == first_html
    report = json.loads(first)
    prov = report["provenance"]
    assert prov["command_line"] == ["frontex", *map(str, args)]
    assert prov["versions"]["frontex_sfm"] and prov["versions"]["pycolmap"]
    mesh_file = ws / "meshed-poisson.ply"
    assert prov["inputs"]["mesh"] == {"path": str(mesh_file), "bytes": mesh_file.stat().st_size}
    assert set(prov["inputs"]["colmap"]["files"]) == {"cameras.bin", "images.bin", "points3D.bin"} or \
        "images.bin" in prov["inputs"]["colmap"]["files"]
    photos = {p["name"]: p for p in prov["inputs"]["photos"]}
    assert set(photos) == set(report["photos"])
    for name, entry in photos.items():
        assert entry["bytes"] == (ws / "images" / name).stat().st_size
    # every option after defaults, but the speed-only threads (the bytes do not depend on it)
    assert set(prov["options"]["texture"]) == set(TextureOptions.model_fields) - {"threads"}
    assert prov["options"]["texture"]["gutter"] == 3
    assert prov["options"]["export"] == ExportOptions(formats=["glb"]).model_dump(mode="json")
    # the photo of every face by name; null where no photo sees it
    index, names = report["view_per_face"], report["photo_per_face"]
    assert len(names) == len(index) == report["faces"]
    assert [None if i < 0 else report["photos"][i] for i in index] == names
    assert None in names and any(names)
    assert report["up"]["vector"] == [0.0, 0.0, 1.0] and report["up"]["option"] == "auto"
    assert "seconds" not in report


def test_api_call_is_recorded(textured, tmp_path):
    _, _, mesh = textured
    write_outputs(mesh, tmp_path, ExportOptions(formats=["glb"], report=False))
    prov = json.loads((tmp_path / "report.json").read_text())["provenance"]
    assert "python_api" in prov and "command_line" not in prov


def test_report_pictures_do_not_depend_on_the_thread_count(pinhole_ws, tmp_path):
    _, ws = pinhole_ws
    pages = []
    for threads in (1, 2):
        loaded = load_scene(mesh=ws / "meshed-poisson.ply", colmap=ws / "sparse" / "0", images=ws / "images")
        mesh = texture(loaded, TextureOptions(threads=threads))
        write_outputs(mesh, tmp_path / str(threads), ExportOptions(formats=["glb"], preview=True))
        pages.append(tmp_path / str(threads))
    one, two = (parse_page(p / "report.html") for p in pages)
    assert [img["src"] for img in one.images] == [img["src"] for img in two.images]
    assert (pages[0] / "preview.png").read_bytes() == (pages[1] / "preview.png").read_bytes()
    assert report_psnr(pages[0] / "report.html") == report_psnr(pages[1] / "report.html")
