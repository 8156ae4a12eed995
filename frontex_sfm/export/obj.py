"""Wavefront OBJ + MTL writer with one texture image per atlas page, the photogrammetry tools' usual output.

Files: ``<stem>.obj``, ``<stem>.mtl`` and ``<stem>_page<k>.<png|jpg>`` side by side, named by relative
path. Vertices are written with Python's shortest round-trip repr, so reading them back gives
the input float64 values bit for bit, in the input order and frame; only an explicit up axis
(``up`` an axis, e.g. ``--up z``) rotates them so that axis is +Y, the up most OBJ readers
assume (a signed permutation, still exact). Texture coordinates follow OBJ's lower-left origin: ``vt u (1 - v)``. There is one
``vt`` per vertex (vertices are already split at seams), so every corner is ``i/i``. Faces are
grouped by page, one ``usemtl page<k>`` each; within a page they keep their input order.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..progress import log
from ..textured_mesh import TexturedMesh
from ._common import check_mesh, written_vertices
from ._files import page_image_path, write_atomic
from .images import EncodedImage, image_extension, write_page_image
from .text import g9_rows, int_pair_rows, prefixed, repr_rows, shared_rows


def write_obj(mesh: TexturedMesh, path: Path, *, image_format: str = "png", jpeg_quality: int = 90,
              up=None, encoded: list[EncodedImage] | None = None) -> list[Path]:
    """Write ``mesh`` as OBJ + MTL + page images; returns the files written (model first).

    Args:
        mesh: the textured model; vertices in the scene frame and units.
        path: the .obj file; the .mtl and the page images go beside it.
        image_format: "png" or "jpeg" for the page images; jpeg_quality 1-100.
        up: optional :class:`~frontex_sfm.cameras.up.UpChoice`; an explicit axis rotates the
            vertices so it is +Y (see :func:`~frontex_sfm.export._common.written_vertices`).
        encoded: the pages already encoded in ``image_format`` (one per page), to reuse.
    """
    path = Path(path)
    m = check_mesh(mesh)
    ext = image_extension(image_format)
    mtl_path = path.with_suffix(".mtl")
    page_faces = m.page_faces()

    written: list[Path] = []
    mtl_lines = ["# frontex_sfm\n"]
    image_paths = []
    for page, face_ids in enumerate(page_faces):
        if len(face_ids) == 0:
            continue
        img_path = page_image_path(path, page, ext)
        image_paths.append((page, img_path))
        mtl_lines.append(f"\nnewmtl page{page}\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\nillum 1\nmap_Kd {img_path.name}\n")

    tex = np.column_stack([m.uvs[:, 0], 1.0 - m.uvs[:, 1]])  # OBJ: origin at the lower left
    chunks = [f"# frontex_sfm\nmtllib {mtl_path.name}\no {path.stem}\n".encode("utf-8"),
              prefixed(shared_rows(repr_rows, written_vertices(m.vertices, up)), b"v "),
              prefixed(shared_rows(g9_rows, tex), b"vt ")]
    for page, face_ids in enumerate(page_faces):
        if len(face_ids) == 0:
            continue
        chunks.append(f"usemtl page{page}\n".encode("ascii"))
        chunks.append(int_pair_rows(m.faces[face_ids] + 1, b"/", prefix=b"f "))  # f a/a b/b c/c
    # the text first (the pages may still be encoding: EncodedPages), then the images and the
    # material file, then the model: it never names a file that is not there yet
    for page, img_path in image_paths:
        written.append(write_page_image(img_path, page, m.pages, encoded, image_format, jpeg_quality))
    write_atomic(mtl_path, "".join(mtl_lines).encode("utf-8"))
    written.append(mtl_path)
    write_atomic(path, chunks)
    written.insert(0, path)
    log.debug("wrote %s with %d page images", path, len(image_paths))
    return written
