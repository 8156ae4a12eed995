"""Export of a :class:`~frontex_sfm.textured_mesh.TexturedMesh`: glTF binary, VRML97 and OBJ.

``save_textured_mesh`` picks the writer from the file suffix. Every file is written through a
temporary file and renamed, and the bytes depend only on the mesh and the options.
"""

from __future__ import annotations

from pathlib import Path

from ..cameras.up import UpChoice, choose_up
from ..errors import FrontexError
from ..textured_mesh import TexturedMesh
from .glb import write_glb
from .obj import write_obj
from .wrl import write_wrl

SUFFIXES = (".glb", ".wrl", ".obj")


def save_textured_mesh(mesh: TexturedMesh, path: Path, *, image_format: str = "png", jpeg_quality: int = 90,
                       y_up: bool = False, unlit: bool = True, up: str | UpChoice = "auto",
                       encoded=None) -> list[Path]:
    """Write ``mesh`` to ``path`` in the format of its suffix; returns the files written, model first.

    Args:
        mesh: the textured model (vertices in the scene frame and units, glTF-convention uvs).
        path: ``*.glb`` (textures embedded), ``*.wrl`` or ``*.obj`` (textures as
            ``<stem>_page<k>.png|jpg`` beside the model; OBJ also writes ``<stem>.mtl``).
        image_format: "png" (lossless) or "jpeg".
        jpeg_quality: 1-100, used with JPEG.
        y_up: GLB only: the older spelling of ``up="z"`` (+Z up, (x, y, z) -> (x, z, -y) by
            the node); WRL and OBJ keep the scene's frame. Used when ``up`` is "auto".
        unlit: GLB only: KHR_materials_unlit material (photo textures carry their own lighting).
        up: the scene's up: "auto" (from the cameras, ``mesh.up_estimate``; without one the
            scene frame is kept), an axis "x", "y", "z", "-x", "-y", "-z", "none", or an
            :class:`~frontex_sfm.cameras.up.UpChoice`. GLB: a node rotation taking it to +Y
            (vertices untouched). OBJ and WRL: vertices rotated to +Y up only for an axis.
        encoded: optional list of the pages already encoded (``export.images.encode_page``) in
            ``image_format``, reused instead of encoding again.

    Raises:
        FrontexError: unknown suffix, bad option, missing output folder or an unexportable mesh.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    choice = up if isinstance(up, UpChoice) else resolve_up(mesh, up, y_up=y_up and suffix == ".glb")
    common = {"image_format": image_format, "jpeg_quality": jpeg_quality, "up": choice, "encoded": encoded}
    if suffix == ".glb":
        return write_glb(mesh, path, unlit=unlit, **common)
    if suffix == ".wrl":
        return write_wrl(mesh, path, **common)
    if suffix == ".obj":
        return write_obj(mesh, path, **common)
    if suffix == ".gltf":
        raise FrontexError(f"{path}: .gltf (JSON with separate files) is not written. "
                           "Use .glb, the binary glTF with the textures inside.")
    raise FrontexError(f"{path}: cannot tell the output format from the suffix {path.suffix!r}. "
                       f"Use one of {', '.join(SUFFIXES)}.")


def resolve_up(mesh: TexturedMesh, up: str = "auto", y_up: bool = False) -> UpChoice:
    """The UpChoice of an ``up`` option for ``mesh`` ("auto": its cameras' ``up_estimate``);
    ``y_up`` (the older flag) stands for "z" when ``up`` is "auto"."""
    try:
        return choose_up("z" if (y_up and up == "auto") else up, getattr(mesh, "up_estimate", None))
    except ValueError:
        raise FrontexError(f"up {up!r} is not known. Use auto, x, y, z, -x, -y, -z or none.") from None


__all__ = ["save_textured_mesh", "resolve_up", "write_glb", "write_obj", "write_wrl", "SUFFIXES"]
