"""Reading the input triangle mesh: PLY, OBJ, OFF, STL, GLB/glTF and VRML97.

Geometry is kept exactly: the vertices returned are the file's vertices, in the file's order,
frame and units (float64). What each format does:

* PLY, OFF: trimesh with ``process=False`` (no merging, no reordering). Polygons are triangulated
  by trimesh; the faces may come back grouped by polygon size. The common binary triangle PLY
  (a vertex and a face element only) is read directly (mesh/ply.py), with the same result.
* OBJ: a small vectorised reader of the ``v`` and ``f`` lines (trimesh's OBJ loader splits
  vertices at texture seams and by material, which would reorder them). Negative (relative)
  indices are resolved; polygons are triangulated as fans; ``vt``/``vn``/materials are ignored.
* STL: STL stores each triangle's corners separately; corners at bit-identical positions are
  merged (first-occurrence order), which changes no coordinate but restores the connectivity.
* GLB/glTF: trimesh; the primitives of all nodes are concatenated with their node transforms
  applied (float64), i.e. in the glTF scene's frame. Positions are float32 in the file.
* WRL: :func:`frontex_sfm.mesh.wrl.read_wrl` (IndexedFaceSets; Transform nodes are ignored).
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np

from ..errors import InputFileError
from ..limits import MAX_MESH_FACES
from .ply import read_binary_ply

TRIMESH_SUFFIXES = (".ply", ".off", ".stl", ".glb", ".gltf")
SUFFIXES = (".ply", ".obj", ".off", ".stl", ".glb", ".gltf", ".wrl")

_OBJ_V = re.compile(rb"^v[ \t]+([^\n#]*)", re.M)
_OBJ_F = re.compile(rb"^f[ \t]+([^\n#]*)", re.M)
_OBJ_SLASH = re.compile(rb"/[^\s]*")


def load_mesh(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a triangle mesh.

    Args:
        path: a .ply, .obj, .off, .stl, .glb, .gltf or .wrl file.

    Returns:
        vertices (V, 3) float64 in the file's frame and units, faces (F, 3) int64 (polygons
        triangulated). See the module docstring for each format's rules.

    Raises:
        InputFileError: missing, unreadable or unsupported file, a mesh without faces, indices
            out of range or non-finite coordinates.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise InputFileError(path, f"the mesh format {path.suffix or '(no suffix)'!r} is not supported.",
                             f"Convert the mesh to one of {', '.join(SUFFIXES)}.")
    if not path.is_file():
        raise InputFileError(path, "does not exist." if not path.exists() else "is not a file.",
                             "Check the mesh path.")
    _check_header(path, suffix)
    if suffix == ".wrl":
        from .wrl import read_wrl  # its tokenizer's regular expressions: compiled only for a .wrl

        wrl = read_wrl(path)
        vertices, faces = wrl.vertices, wrl.faces
    elif suffix == ".obj":
        vertices, faces = _read_obj(path)
    else:
        fast = _read_ply_fast(path) if suffix == ".ply" else None
        vertices, faces = fast if fast is not None else _read_trimesh(path, suffix)
    return _checked(path, vertices, faces)


#: What the first bytes of a file of each format are (after leading whitespace for text formats).
_MAGIC = {".ply": (b"ply",), ".off": (b"OFF", b"COFF", b"NOFF", b"STOFF", b"4OFF", b"nOFF"), ".glb": (b"glTF",)}


def _check_header(path: Path, suffix: str) -> None:
    """Refuse a file that is not of the format its suffix says, before a reader guesses at it."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(84)
        size = path.stat().st_size
    except OSError as exc:
        raise InputFileError(path, f"cannot be read ({exc.strerror}).") from None
    if size == 0:
        raise InputFileError(path, "is empty.", "Give a triangle mesh file.")
    if suffix in _MAGIC and not head.lstrip().startswith(_MAGIC[suffix]):
        raise InputFileError(path, f"is not a {suffix[1:].upper()} file (it does not start with "
                             f"{_MAGIC[suffix][0].decode()!r}).", "Check the file and its suffix.")
    if suffix == ".stl":
        binary = size >= 84 and size == 84 + 50 * int.from_bytes(head[80:84], "little")
        if not binary and not head.lstrip().lower().startswith(b"solid"):
            count = int.from_bytes(head[80:84], "little") if size >= 84 else 0
            raise InputFileError(path, f"is neither a binary STL (its {size} bytes are not 84 + 50 x the "
                                 f"{count} triangles its header gives) nor an ASCII STL (which starts "
                                 "with 'solid').", "Check that the file is complete and is an STL file.")


def _checked(path: Path, vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    vertices = np.ascontiguousarray(vertices, dtype=np.float64)
    faces = np.ascontiguousarray(faces, dtype=np.int64)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) == 0:
        raise InputFileError(path, "holds no vertices.", "Give a triangle mesh, not an empty file.")
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        raise InputFileError(path, "holds no faces (a point cloud?).",
                             "Give a triangle mesh (mesh the point cloud first).")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise InputFileError(path, f"has face indices outside 0..{len(vertices) - 1}.", "Repair the mesh.")
    if not np.isfinite(vertices).all():
        raise InputFileError(path, "has NaN or infinite vertex coordinates.", "Repair the mesh.")
    return vertices, faces


def _read_ply_fast(path: Path) -> tuple[np.ndarray, np.ndarray] | None:
    """The common binary triangle PLY without trimesh (mesh/ply.py); None: read it with trimesh."""
    try:
        return read_binary_ply(path)
    except (OSError, ValueError):
        return None


def _read_trimesh(path: Path, suffix: str) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if suffix in (".glb", ".gltf"):
                loaded = trimesh.load(path, process=False, force="scene")
                geometry = loaded.to_geometry() if hasattr(loaded, "to_geometry") else loaded.dump(concatenate=True)
            else:
                geometry = trimesh.load(path, process=False, force="mesh")
    except Exception as exc:  # trimesh raises many kinds for a malformed file
        # an ImportError is trimesh trying an optional module on bytes it does not understand
        why = "its content was not understood" if isinstance(exc, ImportError) else f"{type(exc).__name__}: {exc}"
        raise InputFileError(path, f"could not be read as a mesh ({why}).",
                             "Check that the file is complete and of the format its suffix says.") from None
    if isinstance(geometry, list):
        geometry = trimesh.util.concatenate(geometry) if geometry else None
    vertices = getattr(geometry, "vertices", None)
    faces = getattr(geometry, "faces", None)
    if vertices is None or faces is None or len(faces) == 0:
        raise InputFileError(path, "holds no faces (a point cloud or an empty scene?).",
                             "Give a triangle mesh.")
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if suffix == ".stl":
        vertices, faces = _merge_identical(vertices, faces)
    return vertices, faces


def _merge_identical(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Merge bit-identical vertices, keeping first occurrences in order."""
    keys = np.ascontiguousarray(vertices).view(np.dtype((np.void, vertices.dtype.itemsize * 3))).ravel()
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")  # unique rows in first-occurrence order
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return vertices[first[order]], rank[inverse.ravel()][faces]


def _read_obj(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """The ``v`` and ``f`` records of an OBJ file, vertices in file order, polygons as fans."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputFileError(path, f"cannot be read ({exc.strerror}).") from None
    data = data.replace(b"\\\r\n", b" ").replace(b"\\\n", b" ")  # line continuations
    v_rows = _OBJ_V.findall(data)
    if not v_rows:
        raise InputFileError(path, "holds no vertices ('v' lines).", "Give a triangle mesh.")
    text = b"\n".join(v_rows)
    if b"\t" in text or b"\r" in text or b"  " in text:  # writers rarely need this slow pass
        text = re.sub(rb"[ \t\r]+", b" ", text)
    if b" \n" in text or text.endswith(b" "):
        text = re.sub(rb" +\n", b"\n", text).rstrip(b" ")
    # numbers per 'v' line, vectorised: spaces before each line end, differenced, plus one
    chars = np.frombuffer(text, dtype=np.uint8)
    line_ends = np.append(np.flatnonzero(chars == 10), len(chars))
    spaces_before = np.searchsorted(np.flatnonzero(chars == 32), line_ends)
    counts = np.diff(spaces_before, prepend=0) + 1
    try:
        width = int(counts[0])
        if width < 3 or not (counts == width).all():
            raise ValueError("the 'v' lines do not all have the same number (>= 3) of values")
        # x y z, or x y z w / x y z r g b on every line: keep x y z
        vertices = np.fromstring(text.decode("ascii"), dtype=np.float64, sep=" ").reshape(-1, width)[:, :3]
    except (ValueError, UnicodeDecodeError) as exc:
        line = _first_bad_obj_line(data, b"v", 3)
        raise InputFileError(path, f"has a vertex that is not three numbers ({exc}).",
                             "Fix that 'v' line.", line=line) from None

    f_rows = _OBJ_F.findall(data)
    if not f_rows:
        raise InputFileError(path, "holds no faces ('f' lines).", "Give a triangle mesh, not a point cloud.")
    index = _corner_indices(f_rows)
    if index is None:
        raise InputFileError(path, "has a face with a non-integer vertex index.", "Fix that 'f' line.",
                             line=_first_bad_obj_line(data, b"f", 3))
    if (index < 0).any():
        index = _resolve_relative(data, index, len(f_rows))
    ends = np.flatnonzero(index == 0)
    starts = np.concatenate([[0], ends[:-1] + 1])
    lengths = ends - starts
    if len(ends) > len(f_rows):  # more 0s than the one ending each face: a corner index 0
        raise InputFileError(path, "has a face with the vertex index 0; OBJ vertex indices start at 1 "
                             "(or are negative, counting back from the last vertex).",
                             "Add 1 to the indices of that 'f' line (of every line, if the file counts from 0).",
                             line=_first_bad_obj_line(data, b"f", 3))
    if (lengths < 3).any():
        raise InputFileError(path, "has a face with fewer than 3 corners.", "Remove or fix that 'f' line.",
                             line=_first_bad_obj_line(data, b"f", 3))
    if int((lengths - 2).sum()) > MAX_MESH_FACES:
        raise InputFileError(path, f"holds more than {MAX_MESH_FACES} triangles (the limit).",
                             "Simplify the mesh or split it into parts.")
    ntri = lengths - 2
    poly = np.repeat(np.arange(len(starts)), ntri)
    k = np.arange(int(ntri.sum())) - np.repeat(np.cumsum(ntri) - ntri, ntri)
    s = starts[poly]
    faces = np.stack([index[s], index[s + k + 1], index[s + k + 2]], axis=1) - 1
    if faces.max() >= len(vertices) or faces.min() < 0:
        raise InputFileError(path, f"has a face index outside 1..{len(vertices)}.", "Repair the mesh.")
    return vertices, faces


def _corner_indices(f_rows: list[bytes]) -> np.ndarray | None:
    """Vertex index of every face corner, each face ended by a 0 (never a valid OBJ index).

    Fast path: when every corner has the form of the first one (``i``, ``i/t``, ``i/t/n`` or
    ``i//n``, checked per corner), the slashes become spaces and every k-th number is kept;
    otherwise the ``/...`` tails are cut with a regular expression. None if a value is not an integer.
    """
    first = f_rows[0].split()[0] if f_rows[0].split() else b"0"
    sentinel = b" " + re.sub(rb"[^/]+", b"0", first) + b" "
    text = sentinel.join(f_rows) + sentinel
    chars = np.frombuffer(text, dtype=np.uint8)
    space = (chars == 32) | (chars == 9) | (chars == 13) | (chars == 10)
    starts = np.flatnonzero(~space & np.concatenate([[True], space[:-1]]))
    slashes = np.flatnonzero(chars == 47)
    per_corner = np.bincount(np.searchsorted(starts, slashes, side="right") - 1, minlength=len(starts))
    double = text.count(b"//")
    k = int(per_corner[0]) + 1 - (1 if double else 0)
    try:
        if (per_corner == per_corner[0]).all() and double in (0, len(starts)):
            values = np.fromstring(text.replace(b"//", b" ").replace(b"/", b" ").decode("ascii"),
                                   dtype=np.int64, sep=" ")
            if values.size == len(starts) * k:
                return values[::k]
        flat = _OBJ_SLASH.sub(b"", text)
        return np.fromstring(flat.decode("ascii"), dtype=np.int64, sep=" ")
    except (ValueError, UnicodeDecodeError):
        return None


def _resolve_relative(data: bytes, index: np.ndarray, n_faces: int) -> np.ndarray:
    """Turn negative OBJ indices (-1 = the last vertex defined so far) into absolute ones."""
    v_pos = np.array([m.start() for m in _OBJ_V.finditer(data)], dtype=np.int64)
    f_pos = np.array([m.start() for m in _OBJ_F.finditer(data)], dtype=np.int64)
    defined = np.searchsorted(v_pos, f_pos)  # vertices defined before each face line
    face_of = np.cumsum(np.concatenate([[0], index[:-1] == 0]))  # face line of every entry
    out = index.copy()
    neg = index < 0
    out[neg] = defined[face_of[neg]] + index[neg] + 1
    out[neg & (out <= 0)] = -(2**62)  # out of range, caught by the range check
    return out


def _first_bad_obj_line(data: bytes, record: bytes, minimum: int) -> int | None:
    """Line number of the first ``record`` line that is not ``minimum`` or more numbers (error path only)."""
    for number, line in enumerate(data.split(b"\n"), start=1):
        parts = line.split(b"#", 1)[0].split()
        if not parts or parts[0] != record:
            continue
        fields = [p.split(b"/", 1)[0] for p in parts[1:]] if record == b"f" else parts[1:]
        try:
            values = [int(p) for p in fields] if record == b"f" else [float(p) for p in fields]
        except ValueError:
            return number
        if len(values) < minimum or (record == b"f" and 0 in values):
            return number
    return None
