"""Checking the files of a COLMAP sparse model before pycolmap reads them.

pycolmap's reader trusts the files: an empty ``points3D.bin`` makes it loop for ever, a
truncated or inconsistent file ends in C++ text (``unordered_map::at``, ``Check failed: ...``)
without the file or the record. Here every file is walked once, record by record, without
building anything: counts against the file size, camera models and their parameter counts, and
the references between the files (an image's camera and frame, a rig's cameras, a frame's rig,
a track's image and keypoint index). A problem is an :class:`InputFileError` naming the file,
the record (binary) or the line (text), and the fix.

Binary layouts (little-endian) are COLMAP's ``reconstruction_io_binary``; the text ones are
COLMAP's documented ``cameras.txt`` / ``images.txt`` / ``points3D.txt``.
"""

from __future__ import annotations

import struct
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..errors import InputFileError

FIX = ("Write the model again with COLMAP (e.g. colmap model_converter --input_path IN --output_path "
       "OUT --output_type BIN), or give the model folder it came from.")


@lru_cache(maxsize=None)
def _num_params(model_id: int) -> int | None:
    """Parameters of COLMAP camera model ``model_id``, or None for an unknown model."""
    import pycolmap

    try:
        return len(pycolmap.Camera.create_from_model_id(1, pycolmap.CameraModelId(model_id), 1.0, 1, 1).params)
    except (ValueError, TypeError, RuntimeError):
        return None


@lru_cache(maxsize=None)
def _model_id(name: str) -> int | None:
    import pycolmap

    member = pycolmap.CameraModelId.__members__.get(name)
    return None if member is None or name == "INVALID" else int(member)


class _Bin:
    """A cursor over a binary file's bytes; every read is checked against the end."""

    def __init__(self, path: Path, what: str):
        self.path, self.what = path, what
        self.data = path.read_bytes()
        self.pos = 0
        self.record = ""
        self.start = 0

    def begin(self, record: str) -> None:
        """The next bytes are ``record`` (for messages: its name and first byte)."""
        self.record, self.start = record, self.pos

    def fail(self, problem: str):
        where = f" ({self.record}, from byte {self.start})" if self.record else ""
        raise InputFileError(self.path, f"is not a valid COLMAP {self.what} file: {problem}{where}.", FIX)

    def take(self, fmt: str) -> tuple:
        size = struct.calcsize(fmt)
        if self.pos + size > len(self.data):
            self.fail(f"it ends early ({len(self.data)} bytes)")
        values = struct.unpack_from(fmt, self.data, self.pos)
        self.pos += size
        return values

    def skip(self, size: int) -> int:
        start = self.pos
        if size < 0 or self.pos + size > len(self.data):
            self.fail(f"it ends early ({len(self.data)} bytes)")
        self.pos += size
        return start

    def count(self, min_record: int) -> int:
        """The leading uint64 record count, refused when the rest cannot hold that many records."""
        if len(self.data) < 8:
            self.fail(f"it is {len(self.data)} bytes long; it starts with an 8-byte count of its records")
        (n,) = self.take("<Q")
        if n * min_record > len(self.data) - 8:
            self.fail(f"it says it holds {n} records, more than its {len(self.data)} bytes can")
        return n

    def done(self) -> None:
        self.record = ""
        if self.pos != len(self.data):
            self.fail(f"{len(self.data) - self.pos} bytes are left after the last record")


def check_binary_model(folder: Path) -> None:
    """Walk cameras/images/points3D.bin (and rigs/frames.bin when present); raise on a problem."""
    cameras: set[int] = set()
    f = _Bin(folder / "cameras.bin", "cameras")
    for k in range(f.count(24)):
        f.begin(f"camera {k + 1}")
        camera_id, model_id, _, _ = f.take("<IiQQ")
        n = _num_params(model_id)
        if n is None:
            f.fail(f"unknown camera model id {model_id}")
        f.skip(8 * n)
        if camera_id in cameras:
            f.fail(f"camera id {camera_id} appears twice")
        cameras.add(camera_id)
    f.done()

    rigs: set[int] = set()
    frame_images: set[int] | None = None
    if (folder / "rigs.bin").exists() or (folder / "frames.bin").exists():
        f = _Bin(folder / "rigs.bin", "rigs")
        for k in range(f.count(8)):
            f.begin(f"rig {k + 1}")
            rig_id, num_sensors = f.take("<II")
            for j in range(num_sensors):
                sensor_type, sensor_id = f.take("<iI")
                if j > 0 and f.take("<B")[0]:
                    f.skip(56)
                if sensor_type == 0 and sensor_id not in cameras:
                    f.fail(f"rig {rig_id} names camera {sensor_id}, which cameras.bin does not hold")
            rigs.add(rig_id)
        f.done()
        frame_images = set()
        f = _Bin(folder / "frames.bin", "frames")
        for k in range(f.count(68)):
            f.begin(f"frame {k + 1}")
            _, rig_id = f.take("<II")
            f.skip(56)
            (num_data,) = f.take("<I")
            if rig_id not in rigs:
                f.fail(f"it names rig {rig_id}, which rigs.bin does not hold")
            for _ in range(num_data):
                sensor_type, _, data_id = f.take("<iIQ")
                if sensor_type == 0:
                    frame_images.add(data_id)
        f.done()

    points_per_image: dict[int, int] = {}
    keypoints_at: dict[int, int] = {}  # image id -> offset of its keypoints (x, y, point3D id)
    images = f = _Bin(folder / "images.bin", "images")
    for k in range(f.count(73)):
        f.begin(f"image {k + 1}")
        image_id = f.take("<I")[0]
        f.skip(56)
        (camera_id,) = f.take("<I")
        end = f.data.find(b"\0", f.pos)
        if end < 0:
            f.fail("an image name is not ended by a 0 byte")
        f.pos = end + 1
        (num_points,) = f.take("<Q")
        keypoints_at[image_id] = f.skip(24 * num_points)
        if camera_id not in cameras:
            f.fail(f"image {image_id} names camera {camera_id}, which cameras.bin does not hold")
        if frame_images is not None and image_id not in frame_images:
            f.fail(f"image {image_id} is in no frame of frames.bin")
        if image_id in points_per_image:
            f.fail(f"image id {image_id} appears twice")
        points_per_image[image_id] = num_points
    f.done()

    if (folder / "points3D.bin").exists():
        f = _Bin(folder / "points3D.bin", "points3D")
        starts, lengths = [], []
        for k in range(f.count(51)):
            f.begin(f"point {k + 1}")
            f.skip(43)
            (track_length,) = f.take("<Q")
            starts.append(f.skip(8 * track_length))
            lengths.append(track_length)
        f.done()
        _check_tracks(f, np.asarray(starts, np.int64), np.asarray(lengths, np.int64), points_per_image,
                      images, keypoints_at)


def _check_tracks(f: _Bin, starts: np.ndarray, lengths: np.ndarray, points_per_image: dict[int, int],
                  images: _Bin, keypoints_at: dict[int, int]) -> None:
    """Every track element's image exists, its keypoint index is in range, and that keypoint
    names the point back (as pycolmap checks), all vectorised over the elements."""
    total = int(lengths.sum())
    if total == 0:
        return
    point = np.repeat(np.arange(len(starts)), lengths)
    offset = np.repeat(starts, lengths) + 8 * (np.arange(total) - np.repeat(np.cumsum(lengths) - lengths, lengths))
    raw = np.frombuffer(f.data, dtype=np.uint8)
    pairs = raw[offset[:, None] + np.arange(8)].copy().view("<u4").reshape(-1, 2).astype(np.int64)
    ids = np.array(sorted(points_per_image), dtype=np.int64)
    counts = np.array([points_per_image[i] for i in ids], dtype=np.int64)
    where = np.minimum(np.searchsorted(ids, pairs[:, 0]), max(len(ids) - 1, 0))
    known = (ids[where] == pairs[:, 0]) if len(ids) else np.zeros(total, bool)
    in_range = known & (pairs[:, 1] < counts[where])
    back = np.zeros(total, bool)
    if in_range.any():
        at = np.array([keypoints_at[i] for i in ids], dtype=np.int64)[where] + 24 * pairs[:, 1] + 16
        at = np.where(in_range, at, 0)
        named = np.frombuffer(images.data, dtype=np.uint8)[at[:, None] + np.arange(8)].copy().view("<u8").ravel()
        point_ids = raw[(starts - 51)[:, None] + np.arange(8)].copy().view("<u8").ravel()
        back = in_range & (named == point_ids[point])
    if not back.all():
        bad = int(np.flatnonzero(~back)[0])
        f.record, f.start = f"point {int(point[bad]) + 1}", int(starts[point[bad]]) - 51  # its id, xyz, ..., length
        image_id, index = int(pairs[bad, 0]), int(pairs[bad, 1])
        if not known[bad]:
            f.fail(f"its track names image {image_id}, which images.bin does not hold")
        if not in_range[bad]:
            f.fail(f"its track names keypoint {index} of image {image_id}, which has "
                   f"{points_per_image[image_id]} keypoints")
        f.fail(f"its track names keypoint {index} of image {image_id}, but images.bin gives that keypoint "
               "another 3D point")


# ----------------------------------------------------------------------------------------------
# Text


def _raw_lines(path: Path) -> list[str]:
    from ..limits import read_text_file

    return read_text_file(path, 4 << 30, "COLMAP text file").splitlines()


def _lines(path: Path):
    """(line number, fields) of the non-comment lines of a COLMAP text file."""
    for number, line in enumerate(_raw_lines(path), start=1):
        stripped = line.strip()
        if stripped and not stripped.startswith("#"):
            yield number, stripped.split()


def _text_fail(path: Path, line: int, problem: str):
    raise InputFileError(path, f"is not a valid COLMAP text file: {problem}.", FIX, line=line)


def _numbers(path: Path, line: int, fields: list[str], kind=float) -> list:
    try:
        return [kind(v) for v in fields]
    except ValueError:
        _text_fail(path, line, f"expected numbers, got {' '.join(fields)[:60]!r}")


def check_text_model(folder: Path) -> None:
    """Check cameras/images/points3D.txt line by line; raise on a problem (with the line)."""
    path = folder / "cameras.txt"
    cameras: set[int] = set()
    for line, fields in _lines(path):
        if len(fields) < 4:
            _text_fail(path, line, "a camera line is CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]")
        camera_id, model, width, height = fields[:4]
        model_id = _model_id(model)
        if model_id is None:
            _text_fail(path, line, f"unknown camera model {model!r}")
        _numbers(path, line, [camera_id, width, height], int)
        params = _numbers(path, line, fields[4:])
        if len(params) != _num_params(model_id):
            _text_fail(path, line, f"{model} has {_num_params(model_id)} parameters, the line gives {len(params)}")
        cameras.add(int(camera_id))

    path = folder / "images.txt"
    points_per_image: dict[int, int] = {}
    point_of_keypoint: dict[int, list[int]] = {}
    lines = _raw_lines(path)
    k = 0
    while k < len(lines):  # as COLMAP reads it: a pose line, then the next line (maybe empty)
        line, text = k + 1, lines[k].strip()
        k += 1
        if not text or text.startswith("#"):
            continue
        fields = text.split()
        if len(fields) < 10:
            _text_fail(path, line, "an image line is IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME")
        _numbers(path, line, fields[1:8])
        image_id, camera_id = _numbers(path, line, [fields[0], fields[8]], int)
        if camera_id not in cameras:
            _text_fail(path, line, f"image {image_id} names camera {camera_id}, which cameras.txt does not hold")
        points = lines[k].split() if k < len(lines) else []
        k += 1
        if len(points) % 3:
            _text_fail(path, k, "a keypoint line holds X Y POINT3D_ID triples")
        _numbers(path, k, points)
        points_per_image[image_id] = len(points) // 3
        point_of_keypoint[image_id] = _numbers(path, k, points[2::3], int)

    path = folder / "points3D.txt"
    if not path.exists():
        return
    for line, fields in _lines(path):
        if len(fields) < 8 or (len(fields) - 8) % 2:
            _text_fail(path, line, "a point line is POINT3D_ID X Y Z R G B ERROR followed by IMAGE_ID POINT2D_IDX pairs")
        _numbers(path, line, fields[1:8])
        track = _numbers(path, line, fields[8:], int)
        point_id = _numbers(path, line, fields[:1], int)[0]
        for image_id, index in zip(track[::2], track[1::2]):
            if image_id not in points_per_image:
                _text_fail(path, line, f"its track names image {image_id}, which images.txt does not hold")
            if not 0 <= index < points_per_image[image_id]:
                _text_fail(path, line, f"its track names keypoint {index} of image {image_id}, which has "
                                       f"{points_per_image[image_id]} keypoints")
            if point_of_keypoint[image_id][index] != point_id:
                _text_fail(path, line, f"its track names keypoint {index} of image {image_id}, but images.txt "
                                       "gives that keypoint another 3D point")
