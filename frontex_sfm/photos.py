"""Reading photos: where they may come from, the check before the run, the decode.

* **Where.** A COLMAP image name is a path relative to the photos folder (``--images``). Names
  such as ``../../elsewhere/x.jpg``, absolute names, and symlinks inside the folder that point
  out of it would read files the user did not name; they are refused
  (:func:`check_photo_paths`) unless ``allow_outside`` (``--allow-photos-outside``).
* **Before the run** (:func:`photo_problem`): the header (size against the camera's), and for
  JPEG and PNG that the file is complete: a JPEG is decoded at 1/8 scale by libjpeg's DCT
  scaling (every entropy-coded byte is still read, so a truncated file shows, at a few percent
  of a full decode's cost); a PNG's chunks and CRCs are verified without inflating them. A
  truncated photo is thus skipped like a missing one, before view selection can choose it.
* **The decode** (:func:`read_photo`, :func:`read_reduced`): a JPEG that ends in its
  end-of-image marker (so is not truncated) is decoded by OpenCV straight into RGB from the
  bytes read once (libjpeg-turbo; its fatal errors give no image); any other JPEG (truncated,
  bytes after the marker) through Pillow's strict load, which raises on a truncated or damaged
  file instead of filling it with grey, as OpenCV does (saying so only on stderr). Both are
  libjpeg's pixels, bit-identical to OpenCV's ``imread`` (reduced reads: to
  ``IMREAD_REDUCED_COLOR_k``); OpenCV's direct RGB output spares Pillow's copy out of its own
  image memory (12 MP: ~40 ms instead of ~105 ms). Other formats through OpenCV. EXIF
  orientation is ignored everywhere, as COLMAP does.
* **Decoded once** (:func:`keeping_decodes`): within a texturing run, a photo the seam steps
  decoded at full size (:func:`read_reduced` with factor 1) is kept, up to a byte budget, and
  handed to baking's :func:`read_photo` of the same file instead of a second decode.
"""

from __future__ import annotations

import functools
import os
import threading
from functools import lru_cache
from pathlib import Path

import numpy as np

from .cameras.view import View
from .errors import FrontexError

JPEG_SUFFIXES = (".jpg", ".jpeg", ".jpe", ".jfif")

def _pil_errors() -> tuple:
    from PIL import Image

    # DecompressionBombError: a header claiming more pixels than Pillow's limit (a hostile file)
    return (OSError, ValueError, SyntaxError, EOFError, Image.DecompressionBombError)


class PhotoError(FrontexError):
    """A photo that cannot be used (missing, unreadable, truncated, wrong size)."""


# ----------------------------------------------------------------------------------------------
# Where photos may come from


def photo_path_problem(view: View, folder: Path) -> str | None:
    """Why the view's photo lies outside ``folder`` (after '..' and symlinks), or None."""
    if view.image_path is None:
        return None
    root = Path(os.path.realpath(folder))
    real = Path(os.path.realpath(view.image_path))
    if real == root or root not in real.parents:
        how = "a symlink in it leads to" if _inside_lexically(Path(view.image_path), folder) else "it names"
        return f"{how} {real}"
    return None


def _inside_lexically(path: Path, folder: Path) -> bool:
    a, b = os.path.normpath(os.path.abspath(path)), os.path.normpath(os.path.abspath(folder))
    return a.startswith(b.rstrip(os.sep) + os.sep)


def check_photo_paths(views: list[View], folder: str | Path, allow_outside: bool = False,
                      source: str = "the COLMAP model") -> None:
    """Refuse views whose photo leaves ``folder`` (see the module docstring).

    Raises:
        PhotoError: naming the image names, where they lead and the folder, unless allow_outside.
    """
    if allow_outside:
        return
    folder = Path(folder)
    bad = [(v.name, p) for v in views if (p := photo_path_problem(v, folder)) is not None]
    if bad:
        shown = "; ".join(f"'{name}': {where}" for name, where in bad[:3]) + (" ..." if len(bad) > 3 else "")
        raise PhotoError(
            f"{len(bad)} photo name(s) of {source} lead outside the photos folder {folder} ({shown}). "
            "frontex reads photos only inside the folder you name. Fix the image names, move the "
            "photos into the folder, or give --allow-photos-outside (YAML: texture.allow_photos_outside: "
            "true) if reading them there is intended.")


# ----------------------------------------------------------------------------------------------
# The check before the run


def _is_jpeg(path: Path, head: bytes) -> bool:
    return head[:3] == b"\xff\xd8\xff" or (not head and path.suffix.lower() in JPEG_SUFFIXES)


def _completeness(path: Path, image) -> str | None:
    """A truncated or damaged JPEG or PNG, found cheaply (module docstring), else None."""
    fmt = image.format
    try:
        if fmt == "JPEG":
            image.draft(image.mode, (max(1, image.size[0] // 8), max(1, image.size[1] // 8)))
            image.load()
        elif fmt == "PNG":
            image.verify()
    except _pil_errors() as exc:
        return f"{path} is truncated or damaged ({exc})"
    return None


def photo_problem(view: View) -> str | None:
    """Why a view's photo cannot be used (missing, unreadable, truncated, wrong size), or None.

    Reads the header, and for JPEG and PNG checks that the file is complete (module
    docstring); formats Pillow does not know are decoded with OpenCV instead. The size is the
    stored one (EXIF orientation ignored, as COLMAP and :func:`read_photo` do).
    """
    path = view.image_path
    if path is None:
        return "no photo file is known for it"
    path = Path(path)
    if not path.is_file():
        return f"{path} not found" if not path.exists() else f"{path} is not a file"
    try:
        from PIL import Image, UnidentifiedImageError

        with Image.open(path) as image:
            width, height = image.size
            incomplete = _completeness(path, image)
    except (UnidentifiedImageError, *_pil_errors()):
        import cv2

        image = cv2.imread(str(path), cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION)
        if image is None:
            return f"{path} could not be read as an image"
        height, width = image.shape[:2]
        incomplete = None
    if (width, height) != (view.width, view.height):
        return (f"{path} is {width}x{height} pixels but its camera says {view.width}x{view.height} "
                "(use the photos the cameras were computed from; for COLMAP's undistorted "
                "workspace: dense/0/images)")
    return incomplete


# ----------------------------------------------------------------------------------------------
# The decode


def decode(path: str | Path, factor: int = 1) -> np.ndarray:
    """The image at ``path`` as (H, W, 3) uint8 RGB, at 1/``factor`` (1, 2, 4 or 8) of its size
    (``ceil(size / factor)``), raw pixel order.

    Raises:
        PhotoError: missing, unreadable, truncated or damaged.
    """
    path = Path(path)
    if not path.is_file():
        raise PhotoError(f"{path} not found.")
    try:
        with open(path, "rb") as fh:
            head = fh.read(3)
    except OSError as exc:
        raise PhotoError(f"{path} could not be read ({exc.strerror}).") from None
    if _is_jpeg(path, head):
        return _decode_jpeg(path, factor)
    return _decode_opencv(path, factor)


def _decode_jpeg(path: Path, factor: int) -> np.ndarray:
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise PhotoError(f"{path} could not be read ({exc.strerror}).") from None
    if data.endswith(_EOI):  # complete: OpenCV (module docstring)
        import cv2

        image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), _cv_flags(factor))
        if image is not None:
            return _as_rgb(image)
    return _decode_jpeg_strict(path, factor)


def _decode_jpeg_strict(path: Path, factor: int) -> np.ndarray:
    from PIL import Image

    try:
        image = Image.open(path)
    except Image.DecompressionBombError:
        # more pixels than Pillow opens by default; its size matched its camera's in the check
        # before the run, so it is not a hostile header: OpenCV (limit 2^30 pixels) decodes it
        return _decode_opencv(path, factor)
    except _pil_errors() as exc:
        raise PhotoError(f"{path} is truncated or damaged ({exc}).") from None
    try:
        with image:
            if image.mode not in ("RGB", "L"):  # CMYK, ...: OpenCV's conversion, as before
                image.load()  # strict: raises on a truncated file
                return _decode_opencv(path, factor)
            if factor > 1:  # libjpeg's DCT scaling, as OpenCV's IMREAD_REDUCED_COLOR_k
                image.draft(image.mode, (image.size[0] // factor, image.size[1] // factor))
            image.load()
            rgb = np.array(image if image.mode == "RGB" else image.convert("RGB"))  # writable, like imread's
    except _pil_errors() as exc:
        raise PhotoError(f"{path} is truncated or damaged ({exc}).") from None
    return np.ascontiguousarray(rgb)


_EOI = b"\xff\xd9"  # a JPEG's end-of-image marker


@lru_cache(maxsize=None)
def _rgb_flag() -> int:
    """OpenCV's IMREAD_COLOR_RGB (4.11 on: libjpeg writes RGB itself, no BGR-to-RGB pass), or 0."""
    import cv2

    return int(getattr(cv2, "IMREAD_COLOR_RGB", 0))


def _cv_flags(factor: int) -> int:
    """imread/imdecode flags: colour (RGB where this OpenCV has it) at 1/factor, EXIF ignored."""
    import cv2

    reduced = {1: 0, 2: cv2.IMREAD_REDUCED_GRAYSCALE_2, 4: cv2.IMREAD_REDUCED_GRAYSCALE_4,
               8: cv2.IMREAD_REDUCED_GRAYSCALE_8}[factor]  # the scale bits alone
    return reduced | (_rgb_flag() or cv2.IMREAD_COLOR) | cv2.IMREAD_IGNORE_ORIENTATION


def _as_rgb(image: np.ndarray) -> np.ndarray:
    import cv2

    return image if _rgb_flag() else cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def _decode_opencv(path: Path, factor: int) -> np.ndarray:
    import cv2

    image = cv2.imread(str(path), _cv_flags(factor))
    if image is None:
        raise PhotoError(f"{path} could not be read as an image.")
    return _as_rgb(image)


def read_photo(view: View) -> np.ndarray:
    """The view's photo as (H, W, 3) uint8 RGB, checked against the camera's size; the decode
    kept by an earlier :func:`read_reduced` of the run when there is one (:func:`keeping_decodes`).

    Raises:
        PhotoError: naming the photo: missing, unreadable, truncated or damaged, wrong size.
    """
    path = view.image_path
    if path is None or not Path(path).is_file():
        raise PhotoError(f"photo {view.name}: file {path} not found.")
    try:
        image = _kept.take(path)
        if image is None:
            image = decode(path)
    except PhotoError as exc:
        raise PhotoError(f"photo {view.name}: {exc}") from None
    if image.shape[1] != view.width or image.shape[0] != view.height:
        raise PhotoError(f"photo {view.name}: {path} is {image.shape[1]}x{image.shape[0]} pixels but its camera "
                         f"says {view.width}x{view.height}. Use the photos the cameras were computed from "
                         "(for COLMAP's undistorted workspace: dense/0/images).")
    return image


def read_reduced(view: View, factor: int) -> np.ndarray | None:
    """The photo at 1/factor of its size, (h, w, 3) uint8 RGB, or None if it cannot be read
    (or has the wrong size): the caller skips it, and baking then reports it."""
    if view.image_path is None:
        return None
    try:
        image = decode(view.image_path, factor)
    except PhotoError:
        return None
    expect = (-(-view.height // factor), -(-view.width // factor))
    if image.shape[:2] != expect:
        if factor == 1 or abs(image.shape[0] * factor - view.height) > factor \
                or abs(image.shape[1] * factor - view.width) > factor:
            return None
    if factor == 1 and _kept.keep(view.image_path, image):
        # the kept array goes to read_photo; this caller gets a read-only view of it, so
        # nothing it does can change what baking reads
        image = image.view()
        image.flags.writeable = False
    return image


# ----------------------------------------------------------------------------------------------
# Decoded once

#: Bytes of decoded photos a run keeps for their second read: the benchmark scenes' full-size
#: photos fit (object: 24 x 1.1 MP = 78 MB; 12 MP photos, 36 MB each, would fit 7, but the seam
#: steps read those at 1/4, and reduced decodes are not kept). The peak memory it adds is at
#: most this.
KEEP_BYTES = 256 << 20


class DecodeKeeper:
    """Decoded photos kept from one read of a file for the next (thread-safe).

    An image is kept only while the bytes kept stay within ``budget``; one that does not fit is
    not kept (the earlier ones stay: the photos are read in the same order by both steps, so
    keeping the first ones serves as many second reads as the budget allows, where dropping
    the oldest would serve none). :meth:`take` hands the image over and forgets it. Files are
    told apart by real path, device, inode, size and modification time, so a file changed in
    between is decoded again. Only while a :func:`keeping_decodes` scope is open does it keep
    anything; when the last scope closes everything kept is dropped.
    """

    def __init__(self, budget: int = KEEP_BYTES) -> None:
        self.budget = int(budget)
        self._images: dict[tuple, np.ndarray] = {}
        self._bytes = 0
        self._scopes = 0
        self._lock = threading.Lock()

    @property
    def bytes_kept(self) -> int:
        return self._bytes

    def __len__(self) -> int:
        return len(self._images)

    @staticmethod
    def _key(path: str | Path) -> tuple | None:
        try:
            real = os.path.realpath(path)
            st = os.stat(real)
        except OSError:
            return None
        return real, st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns

    def keep(self, path: str | Path, image: np.ndarray) -> bool:
        """Keep ``image`` (the decode of ``path``) if a scope is open and it fits; whether kept."""
        if not self._scopes or image.nbytes > self.budget:
            return False
        key = self._key(path)
        if key is None:
            return False
        with self._lock:
            if not self._scopes:
                return False
            old = self._images.pop(key, None)
            if old is not None:
                self._bytes -= old.nbytes
            if self._bytes + image.nbytes > self.budget:
                return False
            self._images[key] = image
            self._bytes += image.nbytes
            return True

    def take(self, path: str | Path) -> np.ndarray | None:
        """The image kept for ``path`` (then forgotten here), or None."""
        if not self._images:
            return None
        key = self._key(path)
        with self._lock:
            image = self._images.pop(key, None) if key is not None else None
            if image is not None:
                self._bytes -= image.nbytes
            return image

    def open(self) -> None:
        with self._lock:
            self._scopes += 1

    def close(self) -> None:
        with self._lock:
            self._scopes -= 1
            if self._scopes == 0:
                self._images.clear()
                self._bytes = 0


_kept = DecodeKeeper()


def keeping_decodes(fn):
    """Decorator: while ``fn`` runs, full-size decodes of :func:`read_reduced` are kept for
    :func:`read_photo` (:class:`DecodeKeeper`, at most :data:`KEEP_BYTES`); dropped after.

    The pixels are those of a fresh decode, so results do not change, whatever the threads.
    """

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        _kept.open()
        try:
            return fn(*args, **kwargs)
        finally:
            _kept.close()

    return wrapper
