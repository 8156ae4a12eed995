"""Hand-entered 2D-3D control points: readers for the YAML and CSV formats.

YAML (see docs/correspondences.md)::

    points:                      # control points: id -> [X, Y, Z] (world units)
      A: [0.0, 0.0, 0.0]
      B: {X: 8.0, Y: 0.0, Z: 0.0}
    photos:
      - image: photos/IMG_0001.jpg   # relative to this file's folder; the COLMAP image name
        width: 6000                  # optional when the image file can be read
        height: 4000
        camera: canon_24mm           # optional: photos with the same camera share intrinsics
        points: {A: [1021.5, 2950.25], B: [4870.0, 3012.5]}   # id -> [u, v] pixels

CSV: header ``photo,point_id,X,Y,Z,u,v``, optionally followed by ``width,height`` and/or
``camera`` (in any order after the seven), one row per observation. Pixels follow COLMAP's convention (the top-left pixel's centre is (0.5, 0.5)).
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from ..config.yaml_lines import DuplicateKeyError, LineMap, LineSeq, load_with_lines
from ..errors import InputFileError
from ..limits import MAX_CORRESPONDENCES_CSV_BYTES, MAX_CORRESPONDENCES_YAML_BYTES, read_text_file

CSV_HEADER = ("photo", "point_id", "X", "Y", "Z", "u", "v")
CSV_SIZE_COLUMNS = ("width", "height")
CSV_OPTIONAL_COLUMNS = ("width", "height", "camera")


@dataclass
class PhotoObservations:
    """The control points clicked in one photo.

    Attributes:
        name: the image path as written in the file; the image's name in the COLMAP model.
        image_path: the photo on disk (relative paths resolved against the file's folder).
        width, height: photo size in pixels when the file gives it, else None (read from the image).
        observations: point id -> (2,) pixel position (u right, v down; COLMAP convention).
        line: line of the file where the photo is defined (for messages), or None.
        camera: name of the physical camera (camera + lens) that took the photo, or None; photos
            with the same name share their intrinsics in ``frontex calibrate``.
    """

    name: str
    image_path: Path | None
    width: int | None
    height: int | None
    observations: dict[str, np.ndarray]
    line: int | None = None
    camera: str | None = None


@dataclass
class Correspondences:
    """Control points (id -> (3,) world coordinates) and the photos that observe them."""

    points: dict[str, np.ndarray]
    photos: list[PhotoObservations]
    source: Path
    extra: dict = field(default_factory=dict)

    def photo(self, name: str) -> PhotoObservations:
        """The photo with this name (KeyError if absent)."""
        for photo in self.photos:
            if photo.name == name:
                return photo
        raise KeyError(name)

    def arrays(self, photo: PhotoObservations) -> tuple[list[str], np.ndarray, np.ndarray]:
        """(ids, (N, 3) world points, (N, 2) pixels) of one photo, in the file's order."""
        ids = list(photo.observations)
        X = np.array([self.points[i] for i in ids], dtype=np.float64).reshape(-1, 3)
        uv = np.array([photo.observations[i] for i in ids], dtype=np.float64).reshape(-1, 2)
        return ids, X, uv


def load_correspondences(path: str | Path) -> Correspondences:
    """Read a correspondences file, YAML (.yaml/.yml) or CSV (.csv), and check it.

    Raises:
        InputFileError: missing or malformed file (with the line), duplicate or unknown point ids,
            duplicate photos; the message says how to fix it.
    """
    path = Path(path)
    if not path.is_file():
        raise InputFileError(path, "does not exist or is not a file.",
                             "Give a correspondences file (.yaml or .csv), see docs/correspondences.md.")
    suffix = path.suffix.lower()
    if suffix in (".yaml", ".yml"):
        return _load_yaml(path)
    if suffix == ".csv":
        return _load_csv(path)
    raise InputFileError(path, f"unknown correspondences format {suffix!r}.",
                         "Use a .yaml/.yml or .csv file, see docs/correspondences.md.")


def photo_size(photo: PhotoObservations) -> tuple[int, int]:
    """(width, height) of a photo in pixels: from the file if given, else from the image header.

    Raises:
        InputFileError: the image is missing or unreadable and no width/height were given.
    """
    if photo.width is not None and photo.height is not None:
        return int(photo.width), int(photo.height)
    fix = (f"Give 'width' and 'height' for photo {photo.name!r} in the correspondences file, "
           "or put the image there.")
    if photo.image_path is None or not Path(photo.image_path).is_file():
        raise InputFileError(photo.image_path or photo.name,
                             f"image of photo {photo.name!r} not found; its size is needed.", fix)
    try:
        from PIL import Image

        with Image.open(photo.image_path) as image:  # reads the header only
            width, height = image.size
    except Exception as exc:
        raise InputFileError(photo.image_path, f"image of photo {photo.name!r} could not be read "
                             f"({type(exc).__name__}: {exc}).", fix) from None
    return int(width), int(height)


# --------------------------------------------------------------------------------------- YAML

def _load_yaml(path: Path) -> Correspondences:
    text = read_text_file(path, MAX_CORRESPONDENCES_YAML_BYTES, "correspondences YAML file")
    try:
        doc = load_with_lines(text, source=path)
    except DuplicateKeyError as dup:
        raise InputFileError(path, f"key {dup.key!r} appears twice (first on line {dup.first_line}).",
                             "Each point id may be defined once, and once per photo.",
                             line=dup.line) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        problem = getattr(exc, "problem", None) or str(exc)
        raise InputFileError(path, f"is not valid YAML: {problem}.",
                             "Check the indentation and the brackets there.", line=line) from None
    if not isinstance(doc, LineMap):
        raise InputFileError(path, "must be a YAML mapping with keys 'points' and 'photos'.",
                             "See docs/correspondences.md for an example.", line=getattr(doc, "line", None))
    unknown = [k for k in doc if k not in ("points", "photos")]
    if unknown:
        raise InputFileError(path, f"unknown top-level key {unknown[0]!r}.",
                             "Only 'points' and 'photos' are allowed.", line=doc.lines[unknown[0]])
    for key in ("points", "photos"):
        if key not in doc:
            raise InputFileError(path, f"has no '{key}' section.", "See docs/correspondences.md.")
    points = _yaml_points(path, doc["points"], doc.lines["points"])
    photos_node = doc["photos"]
    if not isinstance(photos_node, LineSeq):
        raise InputFileError(path, "'photos' must be a list (one '- image: ...' entry per photo).",
                             line=doc.lines["photos"])
    folder = path.parent
    photos = [_yaml_photo(path, folder, node, line, points)
              for node, line in zip(photos_node, photos_node.lines)]
    _check_unique_photos(path, photos)
    return Correspondences(points=points, photos=photos, source=path)


def _numbers(value, count: int) -> np.ndarray | None:
    """value as a (count,) float array, or None if it is not a list of that many finite numbers."""
    if not isinstance(value, list) or len(value) != count:
        return None
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        return None
    arr = np.array(value, dtype=np.float64)
    return arr if np.all(np.isfinite(arr)) else None


def _shown(value) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _text_number_hint(value) -> str:
    """Why a number-looking value is text: YAML 1.1 (PyYAML) reads 8e0 or 1e-3 as strings."""
    items = value if isinstance(value, list) else [value]
    for item in items:
        if isinstance(item, str):
            try:
                float(item)
            except ValueError:
                continue
            return (f" YAML reads {item!r} as text, not a number (YAML 1.1 takes an exponent only "
                    f"after a decimal point and with a sign: 8.0e+0); write {float(item)!r} instead.")
    return ""


def _yaml_points(path: Path, node, line: int) -> dict[str, np.ndarray]:
    if not isinstance(node, LineMap) or not node:
        raise InputFileError(path, "'points' must map each control point id to [X, Y, Z].",
                             "e.g. 'A: [0.0, 0.0, 0.0]'.", line=line)
    points = {}
    for pid, value in node.items():
        if isinstance(value, LineMap) and set(value) == {"X", "Y", "Z"}:
            value = [value["X"], value["Y"], value["Z"]]
        xyz = _numbers(value, 3)
        if xyz is None:
            raise InputFileError(path, f"control point {pid!r} must have three numbers [X, Y, Z], "
                                 f"got {_shown(value)}.{_text_number_hint(value)}", line=node.lines[pid])
        points[pid] = xyz
    return points


def _yaml_photo(path: Path, folder: Path, node, line: int, points: dict) -> PhotoObservations:
    if not isinstance(node, LineMap):
        raise InputFileError(path, "each entry of 'photos' must be a mapping with 'image' and "
                             "'points'.", line=line)
    allowed = ("image", "width", "height", "camera", "points")
    for key in node:
        if key not in allowed:
            raise InputFileError(path, f"unknown key {key!r} in a photo entry.",
                                 f"Allowed: {', '.join(allowed)}.", line=node.lines[key])
    image = node.get("image")
    if not isinstance(image, str) or not image.strip():
        raise InputFileError(path, "a photo entry needs 'image: PATH' (the photo file).", line=node.line)
    name = image.strip()
    width = _yaml_size(path, node, "width", name)
    height = _yaml_size(path, node, "height", name)
    if (width is None) != (height is None):
        raise InputFileError(path, f"photo {name!r} gives only one of width and height.",
                             "Give both, or neither (then the image is read).", line=node.line)
    camera = _yaml_camera(path, node, name)
    obs_node = node.get("points")
    if not isinstance(obs_node, LineMap):
        raise InputFileError(path, f"photo {name!r} needs 'points: {{id: [u, v], ...}}'.",
                             line=node.lines.get("points", node.line))
    observations = {}
    for pid, value in obs_node.items():
        uv = _numbers(value, 2)
        if uv is None:
            raise InputFileError(path, f"point {pid!r} of photo {name!r} must be [u, v] pixels, "
                                 f"got {_shown(value)}.{_text_number_hint(value)}", line=obs_node.lines[pid])
        observations[pid] = uv
    unknown = [pid for pid in observations if pid not in points]
    if unknown:
        raise InputFileError(path, f"photo {name!r} uses unknown point id(s) {', '.join(unknown)}.",
                             "Define them under 'points' or fix the spelling.",
                             line=obs_node.lines[unknown[0]])
    return PhotoObservations(name=name, image_path=_resolve(folder, name), width=width,
                             height=height, observations=observations, line=node.line, camera=camera)


def _yaml_camera(path: Path, node: LineMap, name: str) -> str | None:
    if "camera" not in node:
        return None
    value = node["camera"]
    if isinstance(value, bool) or not isinstance(value, (str, int)) or not str(value).strip():
        raise InputFileError(path, f"camera of photo {name!r} must be a name (e.g. 'camera: "
                             f"nikon_d800_24mm'), got {value!r}.",
                             "Photos with the same camera name share their intrinsics.",
                             line=node.lines["camera"])
    return str(value).strip()


def _yaml_size(path: Path, node: LineMap, key: str, name: str) -> int | None:
    if key not in node:
        return None
    value = node[key]
    if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
        raise InputFileError(path, f"{key} of photo {name!r} must be a positive whole number of "
                             f"pixels, got {value!r}.", line=node.lines[key])
    return int(value)


def _resolve(folder: Path, name: str) -> Path:
    p = Path(name).expanduser()
    return p if p.is_absolute() else folder / p


def _check_unique_photos(path: Path, photos: list[PhotoObservations]) -> None:
    seen: dict[str, int | None] = {}
    for photo in photos:
        if photo.name in seen:
            raise InputFileError(path, f"photo {photo.name!r} appears twice (first on line "
                                 f"{seen[photo.name]}).", "Merge its points into one entry.",
                                 line=photo.line)
        seen[photo.name] = photo.line


# ---------------------------------------------------------------------------------------- CSV

def _load_csv(path: Path) -> Correspondences:
    text = read_text_file(path, MAX_CORRESPONDENCES_CSV_BYTES, "correspondences CSV file")
    try:
        rows = list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error as exc:
        raise InputFileError(path, f"could not be read as CSV ({exc}).") from None
    expected = ",".join(CSV_HEADER)
    if not rows:
        raise InputFileError(path, "is empty.", f"The first line must be the header {expected}.", line=1)
    header = tuple(cell.strip() for cell in rows[0])
    extra = header[len(CSV_HEADER):]
    if (header[:len(CSV_HEADER)] != CSV_HEADER or any(c not in CSV_OPTIONAL_COLUMNS for c in extra)
            or len(set(extra)) != len(extra) or (("width" in extra) != ("height" in extra))):
        raise InputFileError(path, f"header is {','.join(header)!r}.",
                             f"It must start exactly {expected}, optionally followed by width,height and/or "
                             "camera (see docs/correspondences.md).", line=1)
    with_size = "width" in extra
    col = {c: len(CSV_HEADER) + extra.index(c) for c in extra}
    ncol = len(header)
    points: dict[str, np.ndarray] = {}
    point_line: dict[str, int] = {}
    photos: dict[str, PhotoObservations] = {}
    obs_line: dict[tuple[str, str], int] = {}
    folder = path.parent
    for index, row in enumerate(rows[1:], start=2):
        cells = [cell.strip() for cell in row]
        if not any(cells):
            continue  # blank line
        if len(cells) != ncol:
            raise InputFileError(path, f"has {len(cells)} fields, expected {ncol} ({','.join(header)}).",
                                 "Check for a missing value or an extra comma.", line=index)
        name, pid = cells[0], cells[1]
        if not name or not pid:
            raise InputFileError(path, "photo and point_id must not be empty.", line=index)
        try:
            values = np.array([float(c) for c in cells[2:7]], dtype=np.float64)
        except ValueError:
            raise InputFileError(path, f"X, Y, Z, u, v must be numbers, got {','.join(cells[2:7])!r}.",
                                 "Use '.' as the decimal point.", line=index) from None
        if not np.all(np.isfinite(values)):
            raise InputFileError(path, "X, Y, Z, u, v must be finite numbers.", line=index)
        xyz, uv = values[:3], values[3:]
        if pid in points:
            if not np.allclose(points[pid], xyz, rtol=1e-9, atol=1e-9):
                raise InputFileError(path, f"point {pid!r} has X, Y, Z {xyz.tolist()} here but "
                                     f"{points[pid].tolist()} on line {point_line[pid]}.",
                                     "A control point has one position; fix the coordinates "
                                     "or give the points different ids.", line=index)
        else:
            points[pid] = xyz
            point_line[pid] = index
        width = height = None
        if with_size:
            width, height = _csv_size(path, cells[col["width"]], cells[col["height"]], index)
        camera = (cells[col["camera"]] or None) if "camera" in col else None
        photo = photos.get(name)
        if photo is None:
            photo = PhotoObservations(name=name, image_path=_resolve(folder, name), width=width,
                                      height=height, observations={}, line=index, camera=camera)
            photos[name] = photo
        elif camera is not None and camera != photo.camera:
            if photo.camera is None:
                photo.camera = camera
            else:
                raise InputFileError(path, f"photo {name!r} has camera {camera!r} here but "
                                     f"{photo.camera!r} on line {photo.line}.",
                                     "A photo is taken with one camera; give its rows one camera "
                                     "name (or leave the others empty).", line=index)
        elif (width, height) != (photo.width, photo.height) and width is not None:
            if photo.width is None:
                photo.width, photo.height = width, height
            else:
                raise InputFileError(path, f"photo {name!r} has size {width}x{height} here but "
                                     f"{photo.width}x{photo.height} on line {photo.line}.", line=index)
        if (name, pid) in obs_line:
            raise InputFileError(path, f"point {pid!r} is given twice for photo {name!r} (first on "
                                 f"line {obs_line[name, pid]}).", "Keep one of the two rows.", line=index)
        obs_line[name, pid] = index
        photo.observations[pid] = uv
    if not photos:
        raise InputFileError(path, "has a header but no observations.", line=2)
    return Correspondences(points=points, photos=list(photos.values()), source=path)


def _csv_size(path: Path, w: str, h: str, line: int) -> tuple[int | None, int | None]:
    if not w and not h:
        return None, None
    try:
        width, height = int(w), int(h)
    except ValueError:
        width = height = 0
    if width <= 0 or height <= 0:
        raise InputFileError(path, f"width and height must be positive whole numbers of pixels, "
                             f"got {w!r}, {h!r}.", "Leave both empty to read the image's size.", line=line)
    return width, height
