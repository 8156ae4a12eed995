"""VRML97 (.wrl) writer: one textured IndexedFaceSet Shape per atlas page.

Files: ``<stem>.wrl`` and ``<stem>_page<k>.<png|jpg>`` beside it, named by relative URL in each
Shape's ``ImageTexture``. The vertex list is written once (``DEF frontex_coords Coordinate``) and
shared by the Shapes with ``USE``, so the file holds exactly the input vertices, in order, at
Python's shortest round-trip repr (bit-exact read-back); only an explicit up axis (``--up z``)
rotates them so that axis is VRML's +Y (a signed permutation, still exact). Likewise one ``TextureCoordinate`` per
vertex is shared; ``texCoordIndex`` repeats ``coordIndex`` (written out, since some readers ignore
the rule that an empty texCoordIndex means "use coordIndex").

Conventions: VRML's texture origin is the lower-left pixel, so ``v`` is written as ``1 - v``.
Faces are counter-clockwise seen from outside (``ccw TRUE``). ``solid FALSE``: photogrammetry
surfaces are often open (a facade), and a viewer must not cull their back faces.
Textures do not repeat (``repeatS/repeatT FALSE``), matching the glTF clamp-to-edge sampler.
"""

from __future__ import annotations

from pathlib import Path
from urllib.parse import quote

import numpy as np

from ..progress import log
from ..textured_mesh import TexturedMesh
from ._common import check_mesh, written_vertices
from ._files import page_image_path, write_atomic
from .images import EncodedImage, image_extension, write_page_image
from .text import g9_rows, int_rows, repr_rows, shared_rows

COORD_DEF = "frontex_coords"
TEXCOORD_DEF = "frontex_uvs"


def _vrml_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def write_wrl(mesh: TexturedMesh, path: Path, *, image_format: str = "png", jpeg_quality: int = 90,
              up=None, encoded: list[EncodedImage] | None = None) -> list[Path]:
    """Write ``mesh`` as VRML97 + page images; returns the files written (model first).

    Args:
        mesh: the textured model; vertices in the scene frame and units (kept as they are
            unless ``up`` is an explicit axis).
        path: the .wrl file; the page images go beside it.
        image_format: "png" or "jpeg"; jpeg_quality 1-100.
        up: optional :class:`~frontex_sfm.cameras.up.UpChoice`; an explicit axis rotates the
            vertices so it is +Y (see :func:`~frontex_sfm.export._common.written_vertices`).
        encoded: the pages already encoded in ``image_format`` (one per page), to reuse.
    """
    path = Path(path)
    m = check_mesh(mesh)
    ext = image_extension(image_format)
    written: list[Path] = []
    image_paths: list[tuple[int, Path]] = []
    pieces: list[bytes] = [b"#VRML V2.0 utf8\n# frontex_sfm\n"]
    first = True
    for page, face_ids in enumerate(m.page_faces()):
        if len(face_ids) == 0:
            continue
        img_path = page_image_path(path, page, ext)
        image_paths.append((page, img_path))
        index_text = int_rows(m.faces[face_ids], b", ", end=b", -1,\n")
        pieces.append(
            ("Shape {\n"
             "  appearance Appearance {\n"
             f"    texture ImageTexture {{ url {_vrml_string(quote(img_path.name))} repeatS FALSE repeatT FALSE }}\n"
             "  }\n"
             "  geometry IndexedFaceSet {\n"
             "    solid FALSE\n    ccw TRUE\n    convex TRUE\n").encode("utf-8"))
        if first:
            tex = np.column_stack([m.uvs[:, 0], 1.0 - m.uvs[:, 1]])  # VRML: origin at the lower left
            pieces += [f"    coord DEF {COORD_DEF} Coordinate {{ point [\n".encode("ascii"),
                       shared_rows(repr_rows, written_vertices(m.vertices, up)).replace(b"\n", b",\n"),
                       b"    ] }\n",
                       f"    texCoord DEF {TEXCOORD_DEF} TextureCoordinate {{ point [\n".encode("ascii"),
                       shared_rows(g9_rows, tex).replace(b"\n", b",\n"),
                       b"    ] }\n"]
            first = False
        else:
            pieces.append(f"    coord USE {COORD_DEF}\n    texCoord USE {TEXCOORD_DEF}\n".encode("ascii"))
        pieces += [b"    coordIndex [\n", index_text, b"    ]\n",
                   b"    texCoordIndex [\n", index_text, b"    ]\n",
                   b"  }\n}\n"]
    # the text first (the pages may still be encoding: EncodedPages), then the images, then the
    # model: it never names a file that is not there yet
    for page, img_path in image_paths:
        written.append(write_page_image(img_path, page, m.pages, encoded, image_format, jpeg_quality))
    write_atomic(path, pieces)
    written.insert(0, path)
    log.debug("wrote %s with %d page images", path, len(written) - 1)
    return written
