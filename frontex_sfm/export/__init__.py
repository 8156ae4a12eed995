"""Export of a :class:`~frontex_sfm.textured_mesh.TexturedMesh`: glTF binary, VRML97 and OBJ.

``save_textured_mesh`` picks the writer from the file suffix. Every file is written through a
temporary file and renamed, and the bytes depend only on the mesh and the options.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import FrontexError
from ..textured_mesh import TexturedMesh
from .glb import write_glb
from .obj import write_obj
from .wrl import write_wrl

SUFFIXES = (".glb", ".wrl", ".obj")


def save_textured_mesh(mesh: TexturedMesh, path: Path, *, image_format: str = "png", jpeg_quality: int = 90,
                       y_up: bool = False, unlit: bool = True) -> list[Path]:
    """Write ``mesh`` to ``path`` in the format of its suffix; returns the files written, model first.

    Args:
        mesh: the textured model (vertices in the scene frame and units, glTF-convention uvs).
        path: ``*.glb`` (textures embedded), ``*.wrl`` or ``*.obj`` (textures as
            ``<stem>_page<k>.png|jpg`` beside the model; OBJ also writes ``<stem>.mtl``).
        image_format: "png" (lossless) or "jpeg".
        jpeg_quality: 1-100, used with JPEG.
        y_up: GLB only: rotate so the scene's +Z is glTF's +Y, (x, y, z) -> (x, z, -y).
            WRL and OBJ always keep the scene's frame.
        unlit: GLB only: KHR_materials_unlit material (photo textures carry their own lighting).

    Raises:
        FrontexError: unknown suffix, bad option, missing output folder or an unexportable mesh.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".glb":
        return write_glb(mesh, path, image_format=image_format, jpeg_quality=jpeg_quality, y_up=y_up, unlit=unlit)
    if suffix == ".wrl":
        return write_wrl(mesh, path, image_format=image_format, jpeg_quality=jpeg_quality)
    if suffix == ".obj":
        return write_obj(mesh, path, image_format=image_format, jpeg_quality=jpeg_quality)
    if suffix == ".gltf":
        raise FrontexError(f"{path}: .gltf (JSON with separate files) is not written. "
                           "Use .glb, the binary glTF with the textures inside.")
    raise FrontexError(f"{path}: cannot tell the output format from the suffix {path.suffix!r}. "
                       f"Use one of {', '.join(SUFFIXES)}.")


__all__ = ["save_textured_mesh", "write_glb", "write_obj", "write_wrl", "SUFFIXES"]
