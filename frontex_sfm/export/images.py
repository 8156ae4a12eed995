"""Atlas page encoding (PNG or JPEG) with OpenCV; same pixels and options give the same bytes."""

from __future__ import annotations

import hashlib
import os
import threading
from collections import OrderedDict
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..errors import FrontexError
from ._files import write_atomic

# zlib level 3: on noisy photo atlases higher levels barely shrink the file but cost time
# (an 8192 x 8192 page is ~200 MB of pixels). With the RLE strategy the level hardly matters.
PNG_COMPRESSION = 3
#: libpng's row filter: Paeth on every row instead of libpng's default, which tries all five
#: filters on each row and keeps the one with the smallest sum (five passes over the pixels).
#: On the atlas pages of the benchmark scenes Paeth is what that choice mostly lands on anyway:
#: relief 3072^2: 0.28 -> 0.21 s, 5.92 -> 6.14 MB; building 2090x2217: 0.19 -> 0.15 s, 3.40 ->
#: 3.40 MB; object 1984^2: 0.14 -> 0.10 s, 3.07 -> 3.08 MB (Up alone would be faster still but
#: 19-66 % larger). Lossless either way: the same pixels decode.
PNG_FILTER = cv2.IMWRITE_PNG_FILTER_PAETH
#: OpenCV's imencode parameters of a PNG page (also preview.png).
PNG_PARAMS = (cv2.IMWRITE_PNG_COMPRESSION, PNG_COMPRESSION, cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_RLE,
              cv2.IMWRITE_PNG_FILTER, PNG_FILTER)

# Writing GLB, WRL and OBJ of one model encodes the same pages three times; an 8192^2 PNG takes
# ~10 s. Encoded pages are kept, keyed by a digest of the pixels and the options, up to this
# many bytes (least recently used dropped first).
_CACHE_BYTES = 1 << 30
_cache: "OrderedDict[tuple, EncodedImage]" = OrderedDict()
_cache_lock = threading.Lock()  # pages are encoded on worker threads (EncodedPages)


@dataclass(frozen=True)
class EncodedImage:
    """An encoded page: ``data`` bytes, ``mime_type`` (image/png or image/jpeg), file ``extension``."""

    data: bytes
    mime_type: str
    extension: str


def image_extension(image_format: str) -> str:
    """File extension (no dot) of ``image_format`` ("png" or "jpeg"/"jpg")."""
    return _format(image_format)[1]


def _format(image_format: str) -> tuple[str, str]:
    fmt = str(image_format).lower()
    if fmt == "png":
        return "image/png", "png"
    if fmt in ("jpeg", "jpg"):
        return "image/jpeg", "jpg"
    raise FrontexError(f"image_format {image_format!r} is not supported. Use 'png' or 'jpeg'.")


def encode_page(rgb: np.ndarray, image_format: str = "png", jpeg_quality: int = 90, *,
                keep: bool = True) -> EncodedImage:
    """Encode an (H, W, 3) uint8 RGB page as PNG (lossless) or baseline JPEG of ``jpeg_quality`` (1-100).

    The bytes carry no timestamp or other metadata, so they depend only on the pixels and options.
    With ``keep`` the result is kept (and looked up) by a digest of the pixels, for the next
    writer of the same page; :class:`EncodedPages`, which holds its pages itself, skips that
    digest (a pass over the page: 0.03 s for 3072 x 3072).
    """
    mime, ext = _format(image_format)
    page = np.asarray(rgb)
    if page.dtype != np.uint8 or page.ndim != 3 or page.shape[2] != 3 or page.shape[0] < 1 or page.shape[1] < 1:
        raise ValueError(f"an atlas page must be (H, W, 3) uint8 RGB, got {page.shape} {page.dtype}")
    page = np.ascontiguousarray(page)
    if not keep:
        return _encode(page, mime, ext, jpeg_quality)
    key = (hashlib.blake2b(page.data, digest_size=20).hexdigest(), page.shape, mime,
           int(jpeg_quality) if mime == "image/jpeg" else None)
    with _cache_lock:
        if key in _cache:
            _cache.move_to_end(key)
            return _cache[key]
    encoded = _encode(page, mime, ext, jpeg_quality)
    with _cache_lock:
        _cache[key] = encoded
        while sum(len(e.data) for e in _cache.values()) > _CACHE_BYTES and len(_cache) > 1:
            _cache.popitem(last=False)
    return encoded


def _encode(page: np.ndarray, mime: str, ext: str, jpeg_quality: int) -> EncodedImage:
    bgr = cv2.cvtColor(page, cv2.COLOR_RGB2BGR)  # OpenCV encodes BGR (the same bytes as a [..., ::-1] copy, 10x faster)
    if mime == "image/png":
        # Run-length matches after PNG's row filters: on atlas pages (and photos) both faster
        # and smaller than zlib's default strategy (2752^2 relief page: 0.22 s, 4.5 MB against
        # 0.29 s, 4.8 MB at level 3).
        ok, buf = cv2.imencode(".png", bgr, list(PNG_PARAMS))
    else:
        quality = int(jpeg_quality)
        if not 1 <= quality <= 100:
            raise FrontexError(f"jpeg_quality {jpeg_quality} is out of range. Use 1 to 100.")
        params = [cv2.IMWRITE_JPEG_QUALITY, quality, cv2.IMWRITE_JPEG_OPTIMIZE, 0,
                  cv2.IMWRITE_JPEG_PROGRESSIVE, 0]
        ok, buf = cv2.imencode(".jpg", bgr, params)
    if not ok:
        raise RuntimeError(f"OpenCV could not encode a {page.shape[1]}x{page.shape[0]} page as {ext}")
    return EncodedImage(data=buf.tobytes(), mime_type=mime, extension=ext)


class EncodedPages(Sequence):
    """The pages of a model being encoded on worker threads (OpenCV releases the GIL): item ``k``
    waits for page ``k``. Writers ask for a page only when they write it, so the text of the
    OBJ and VRML97 files is made meanwhile. Use as a context manager (the workers are joined)."""

    def __init__(self, pages: Sequence[np.ndarray], image_format: str = "png", jpeg_quality: int = 90,
                 threads: int = 1) -> None:
        _format(image_format)  # a bad format is refused here, not on a worker
        self._pool = None
        self._written: dict[str, tuple[int, int]] = {}  # real path -> (page, bytes) this object wrote
        if threads <= 1 or not pages:
            self._items = [encode_page(p, image_format, jpeg_quality, keep=False) for p in pages]
            return
        self._pool = ThreadPoolExecutor(max_workers=min(threads, len(pages)), thread_name_prefix="frontex-png")
        self._items = [self._pool.submit(encode_page, p, image_format, jpeg_quality, keep=False) for p in pages]

    def __getitem__(self, k):
        item = self._items[k]
        return item.result() if isinstance(item, Future) else item

    def __len__(self) -> int:
        return len(self._items)

    def write(self, k: int, path: Path) -> Path:
        """Write page ``k``'s file at ``path`` (atomically), unless these pages already wrote it
        there: VRML97 and OBJ of one model name the same ``<stem>_page<k>`` file, whose bytes
        are then written once."""
        data = self[k].data
        key = os.path.realpath(path)
        try:
            if self._written.get(key) == (k, len(data)) and os.path.getsize(key) == len(data):
                return Path(path)
        except OSError:
            pass
        write_atomic(path, data)
        self._written[key] = (k, len(data))
        return Path(path)

    def __enter__(self) -> "EncodedPages":
        return self

    def __exit__(self, *exc) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)


def write_page_image(path: Path, k: int, pages: Sequence[np.ndarray], encoded, image_format: str,
                     jpeg_quality: int) -> Path:
    """Write atlas page ``k`` (of ``pages``) as an image file at ``path``: from ``encoded`` when
    given (an :class:`EncodedPages` writes each file once, see :meth:`EncodedPages.write`; a
    plain list of EncodedImage is written as it is), else encoded here."""
    if isinstance(encoded, EncodedPages):
        return encoded.write(k, path)
    image = encoded[k] if encoded is not None else encode_page(pages[k], image_format, jpeg_quality)
    return write_atomic(path, image.data)
