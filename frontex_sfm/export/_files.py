"""Atomic, deterministic file writing shared by the exporters."""

from __future__ import annotations

from pathlib import Path
from typing import Iterable

from .. import files as _files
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
    # the umask's mode, not mkstemp's 0600: outputs are readable as plain new files are
    return _files.write_atomic(path, chunks)


def page_image_path(model_path: Path, page: int, extension: str) -> Path:
    """``<stem>_page<k>.<ext>`` beside the model: the texture file of atlas page ``page``."""
    return model_path.with_name(f"{model_path.stem}_page{page}.{extension}")
