"""glTF 2.0 binary (.glb) writer: one primitive, material, texture and embedded image per atlas page.

Layout: a single node carries the mesh; every page is a primitive with its own POSITION,
TEXCOORD_0 and indices accessors over only the vertices its faces use (in input order), so each
primitive stands alone. All data live in one buffer (the GLB BIN chunk), every bufferView starts
on a 4-byte boundary. Images are embedded as bufferViews with a mimeType.

Precision: glTF positions are float32. To keep georeferenced coordinates (say 5e6 m) usable the
node's ``translation`` holds the bounding-box centre of the model in float64 and the POSITION
accessor stores float32 offsets from it, so the error is about 6e-8 x the model's extent instead
of 6e-8 x its distance from the origin. Readers that apply node transforms (all viewers, trimesh)
get the input coordinates back.

Frames: the POSITION data are always the scene's vertices (offsets from their bounding-box
centre, in the scene frame and units), whatever the up direction. glTF is +Y up; the up of an
:class:`~frontex_sfm.cameras.up.UpChoice` goes into the node as a ``rotation`` (quaternion
taking the scene's up to +Y), with ``translation`` = rotation x centre, so viewers show the
model upright while the stored coordinates keep their precision (world = rotation x vertex).
``y_up`` is the older spelling of an up of +Z: (x, y, z) -> (x, z, -y).
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np

from ..errors import FrontexError
from ..cameras.up import UpChoice, choose_up, rotation_quaternion
from ..mesh.bounds import bounds
from ..progress import log
from ..textured_mesh import TexturedMesh
from ._common import check_mesh
from ._files import write_atomic
from .images import EncodedImage, encode_page

_ARRAY_BUFFER = 34962
_ELEMENT_ARRAY_BUFFER = 34963
_FLOAT = 5126
_UNSIGNED_SHORT = 5123
_UNSIGNED_INT = 5125
_LINEAR = 9729
_LINEAR_MIPMAP_LINEAR = 9987
_CLAMP_TO_EDGE = 33071
_TRIANGLES = 4
_JSON_CHUNK = 0x4E4F534A
_BIN_CHUNK = 0x004E4942
UNLIT = "KHR_materials_unlit"


def z_up_to_y_up(vertices: np.ndarray) -> np.ndarray:
    """Rotate (V, 3) points -90 degrees about X: (x, y, z) -> (x, z, -y); scene +Z becomes +Y."""
    v = np.asarray(vertices, dtype=np.float64)
    return np.stack([v[:, 0], v[:, 2], -v[:, 1]], axis=1)


class _Buffer:
    """The BIN chunk under construction: a list of 4-byte aligned byte strings."""

    def __init__(self) -> None:
        self.parts: list[bytes] = []
        self.length = 0
        self.views: list[dict] = []

    def add_view(self, data: bytes, target: int | None = None) -> int:
        view = {"buffer": 0, "byteOffset": self.length, "byteLength": len(data)}
        if target is not None:
            view["target"] = target
        self.parts.append(data)
        self.length += len(data)
        pad = (-len(data)) % 4
        if pad:
            self.parts.append(b"\x00" * pad)
            self.length += pad
        self.views.append(view)
        return len(self.views) - 1


def _compact_indices(faces: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """The vertices ``faces`` (F, 3) uses, ascending, and the faces renumbered into them: what
    ``np.unique(faces, return_inverse=True)`` gives, by counting instead of sorting (O(F + V))."""
    flat = faces.reshape(-1)
    present = np.zeros(n_vertices, dtype=bool)
    present[flat] = True
    used = np.flatnonzero(present)
    new_index = np.cumsum(present, dtype=np.int64) - 1
    return used, new_index[flat].reshape(-1, 3)


def write_glb(mesh: TexturedMesh, path: Path, *, image_format: str = "png", jpeg_quality: int = 90,
              y_up: bool = False, unlit: bool = True, up: UpChoice | None = None,
              encoded: list[EncodedImage] | None = None) -> list[Path]:
    """Write ``mesh`` as a .glb at ``path`` (textures embedded); returns ``[path]``.

    Args:
        mesh: the textured model; vertices in the scene frame and units.
        path: output file, conventionally ``*.glb``.
        image_format: "png" (lossless) or "jpeg" for the embedded page images.
        jpeg_quality: 1-100, with JPEG.
        y_up: the older spelling of ``up=choose_up("z", None)`` (used when ``up`` is None).
        unlit: material KHR_materials_unlit (photo textures already contain the lighting).
        up: the up direction, written as the node's rotation (see module docstring); None and
            no ``y_up``: no rotation.
        encoded: the pages already encoded in ``image_format`` (one per page), to reuse.
    """
    path = Path(path)
    m = check_mesh(mesh)
    if up is None and y_up:
        up = choose_up("z", None)
    centre = 0.5 * np.add(*bounds(m.vertices))  # float64
    offsets = (m.vertices - centre).astype(np.float32)
    uvs = m.uvs.astype(np.float32)

    buf = _Buffer()
    accessors: list[dict] = []
    primitives, materials, textures, images = [], [], [], []
    for page, face_ids in enumerate(m.page_faces()):
        if len(face_ids) == 0:
            continue  # an empty page would only be an unused image
        page_faces = m.faces[face_ids]
        used, local = _compact_indices(page_faces, len(m.vertices))
        pos = np.ascontiguousarray(offsets[used])
        # 65535 is the primitive-restart value, not allowed as an index in glTF
        index_dtype, index_type = ((np.uint16, _UNSIGNED_SHORT) if len(used) <= 65535
                                   else (np.uint32, _UNSIGNED_INT))
        pos_view = buf.add_view(pos.tobytes(), _ARRAY_BUFFER)
        lo, hi = bounds(pos)
        accessors.append({"bufferView": pos_view, "componentType": _FLOAT, "count": len(used),
                          "type": "VEC3", "min": [float(x) for x in lo], "max": [float(x) for x in hi]})
        uv_view = buf.add_view(np.ascontiguousarray(uvs[used]).tobytes(), _ARRAY_BUFFER)
        accessors.append({"bufferView": uv_view, "componentType": _FLOAT, "count": len(used),
                          "type": "VEC2"})
        idx_view = buf.add_view(local.astype(index_dtype).tobytes(), _ELEMENT_ARRAY_BUFFER)
        accessors.append({"bufferView": idx_view, "componentType": index_type,
                          "count": int(local.size), "type": "SCALAR"})
        image = encoded[page] if encoded is not None else encode_page(m.pages[page], image_format, jpeg_quality)
        img_view = buf.add_view(image.data)
        images.append({"name": f"page{page}", "bufferView": img_view, "mimeType": image.mime_type})
        textures.append({"sampler": 0, "source": len(images) - 1})
        material = {"name": f"page{page}",
                    "pbrMetallicRoughness": {"baseColorTexture": {"index": len(textures) - 1},
                                             "metallicFactor": 0.0, "roughnessFactor": 1.0},
                    # open photogrammetry surfaces (facades) must show from behind too
                    "doubleSided": True}
        if unlit:
            material["extensions"] = {UNLIT: {}}
        materials.append(material)
        primitives.append({"attributes": {"POSITION": len(accessors) - 3, "TEXCOORD_0": len(accessors) - 2},
                           "indices": len(accessors) - 1, "material": len(materials) - 1,
                           "mode": _TRIANGLES})

    node: dict = {"name": path.stem, "mesh": 0}
    rotation = np.eye(3) if up is None else up.rotation
    if not np.array_equal(rotation, np.eye(3)):
        node["rotation"] = [float(x) for x in rotation_quaternion(rotation)]
    translation = rotation @ centre
    if np.any(translation != 0.0):
        node["translation"] = [float(x) for x in translation]
    gltf: dict = {"asset": {"version": "2.0", "generator": "frontex_sfm"}}
    if unlit:
        gltf["extensionsUsed"] = [UNLIT]
    gltf.update({
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [node],
        "meshes": [{"name": path.stem, "primitives": primitives}],
        "materials": materials,
        "textures": textures,
        "images": images,
        "samplers": [{"magFilter": _LINEAR, "minFilter": _LINEAR_MIPMAP_LINEAR,
                      "wrapS": _CLAMP_TO_EDGE, "wrapT": _CLAMP_TO_EDGE}],
        "accessors": accessors,
        "bufferViews": buf.views,
        "buffers": [{"byteLength": buf.length}],
    })
    json_bytes = json.dumps(gltf, separators=(",", ":"), allow_nan=False).encode("utf-8")
    json_bytes += b" " * ((-len(json_bytes)) % 4)  # JSON chunk is padded with spaces
    total = 12 + 8 + len(json_bytes) + 8 + buf.length
    if total >= 2**32:
        raise FrontexError(f"{path}: the model needs {total} bytes but GLB files are limited to "
                           "4 GiB. Use JPEG pages, smaller pages, or the OBJ/WRL formats.")
    head = struct.pack("<4sII", b"glTF", 2, total)
    head += struct.pack("<II", len(json_bytes), _JSON_CHUNK) + json_bytes
    head += struct.pack("<II", buf.length, _BIN_CHUNK)
    write_atomic(path, [head, *buf.parts])
    log.debug("wrote %s (%d bytes, %d primitives)", path, total, len(primitives))
    return [path]
