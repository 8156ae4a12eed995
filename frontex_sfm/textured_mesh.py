"""The product's output: a mesh with one atlas texture coordinate per vertex and atlas pages.

Conventions:

* ``vertices`` are the input mesh's vertices in the input frame and units, duplicated only where
  a UV seam passes (``source_vertex`` maps each back to the input vertex index).
* ``uvs`` follow glTF: (0, 0) is the top-left corner of a page image, u to the right, v down,
  both in [0, 1] over the whole page (texel centres at (i + 0.5) / size). Exporters for formats
  with a lower-left origin (OBJ, VRML97) write ``1 - v``.
* Each face lies on one page, ``face_page[f]``; page images are (H, W, 3) uint8 RGB.
* ``up_estimate`` is the scene's up as the cameras give it (scene frame); the exporters turn it
  into glTF's +Y up (``up="auto"``), see :mod:`frontex_sfm.cameras.up`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from .cameras.up import UpEstimate


@dataclass
class TexturedMesh:
    """A textured triangle mesh.

    Attributes:
        vertices: (V, 3) float64, input frame.
        faces: (F, 3) int64 indices into vertices, counter-clockwise seen from outside.
        uvs: (V, 2) float64 glTF-convention texture coordinates (see module docstring).
        face_page: (F,) int64 atlas page of every face.
        pages: list of (H, W, 3) uint8 RGB atlas images.
        source_vertex: (V,) int64 index of each vertex in the input mesh.
        report: figures of the run that made it (view per face, texel size, timings, ...).
        up_estimate: the scene's up from the cameras (None: unknown, the scene frame is kept).
        evidence: what the texturing run computed that its report reuses
            (:class:`frontex_sfm.report.TexturingEvidence`: views, depth maps, candidates,
            caster); None for a mesh built by hand. Not written to any file.
    """

    vertices: np.ndarray
    faces: np.ndarray
    uvs: np.ndarray
    face_page: np.ndarray
    pages: list[np.ndarray]
    source_vertex: np.ndarray | None = None
    report: dict = field(default_factory=dict)
    up_estimate: "UpEstimate | None" = field(default=None, compare=False)
    evidence: Any = field(default=None, repr=False, compare=False)

    @property
    def num_pages(self) -> int:
        return len(self.pages)

    def save(self, path: str | Path, **options) -> list[Path]:
        """Write the model; the format follows the suffix (.glb, .gltf is not supported, .wrl, .obj).

        Options: those of :func:`frontex_sfm.export.save_textured_mesh` (``up="auto"``: glTF
        upright by the cameras' up; ``image_format``, ``jpeg_quality``, ``unlit``).
        Returns the list of files written (the model and its texture images).
        """
        from .export import save_textured_mesh

        return save_textured_mesh(self, Path(path), **options)
