"""Atomic, deterministic file writing shared by the exporters."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Iterable

from ..errors import FrontexError


def write_atomic(path: Path, chunks: bytes | Iterable[bytes]) -> Path:
    """Write ``chunks`` to ``path`` through a temporary file in the same folder, then rename.

    A reader never sees a half-written file, and a failure leaves any previous file intact.
    Returns ``path``.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise FrontexError(f"{path}: the output folder {folder} does not exist. Create it first.")
    if isinstance(chunks, (bytes, bytearray, memoryview)):
        chunks = (chunks,)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "wb") as fh:
            for chunk in chunks:
                fh.write(chunk)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def page_image_path(model_path: Path, page: int, extension: str) -> Path:
    """``<stem>_page<k>.<ext>`` beside the model: the texture file of atlas page ``page``."""
    return model_path.with_name(f"{model_path.stem}_page{page}.{extension}")
