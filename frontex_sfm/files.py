"""Writing files and folders atomically with the permissions the umask gives.

Every output of frontex goes through a temporary name and is renamed into place when complete
(no half-written file). ``tempfile.mkstemp`` and ``mkdtemp`` create their files 0600 and folders
0700 whatever the umask, which the rename would carry into the output: other users and web
servers could not read it. The functions here give every output the mode a plain ``open()`` or
``mkdir()`` would have given it (0644 / 0755 under umask 022). This module imports nothing of
frontex, so every writer (exporters, reports, batch, calibrate, demo) can use it.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any, Iterable


def current_umask() -> int:
    """The process's umask, read without changing it where the system allows (Linux)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    # Elsewhere: set and restore (a short window in which another thread would see 0o077).
    mask = os.umask(0o077)
    os.umask(mask)
    return mask


def file_mode() -> int:
    """The mode a new plain file gets: 0o666 minus the umask."""
    return 0o666 & ~current_umask()


def folder_mode() -> int:
    """The mode a new folder gets: 0o777 minus the umask."""
    return 0o777 & ~current_umask()


def make_temp_dir(parent: str | Path, prefix: str) -> Path:
    """A new, empty hidden folder in ``parent`` with the umask's folder mode (not mkdtemp's 0700),
    to be filled and renamed into place."""
    tmp = Path(tempfile.mkdtemp(dir=parent, prefix=prefix))
    os.chmod(tmp, folder_mode())
    return tmp


def fix_modes(root: str | Path) -> None:
    """Give ``root`` and everything below it the umask's modes (for a staged folder whose files
    were written by code that used mkstemp, before it is renamed into place)."""
    fmode, dmode = file_mode(), folder_mode()
    root = Path(root)
    os.chmod(root, dmode)
    for folder, dirs, files in os.walk(root):
        for name in dirs:
            os.chmod(Path(folder) / name, dmode)
        for name in files:
            p = Path(folder) / name
            if not p.is_symlink():
                os.chmod(p, fmode)


def write_atomic(path: str | Path, chunks: bytes | str | Iterable[bytes]) -> Path:
    """Write ``chunks`` (bytes, text as UTF-8, or an iterable of bytes) to ``path`` through a
    temporary file in the same folder, then rename; the file gets the umask's mode.

    A reader never sees a half-written file and a failure leaves any previous file as it was.
    Raises OSError (the caller turns it into a message naming its output). Returns ``path``.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if isinstance(chunks, str):
        chunks = chunks.encode("utf-8")
    if isinstance(chunks, (bytes, bytearray, memoryview)):
        chunks = (chunks,)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "wb") as fh:
            for chunk in chunks:
                fh.write(chunk)
        os.chmod(tmp, file_mode())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def write_json_atomic(path: str | Path, data: Any, indent: int | None = 1) -> Path:
    """``data`` as JSON (plus a newline) through :func:`write_atomic`: the text of
    :func:`json_text`, which is ``json.dumps(data, indent=indent)``'s."""
    return write_atomic(path, json_text(data, indent) + "\n")


#: Lists at least this long are written by :func:`json_text`'s fast path.
LONG_LIST = 4096


def json_text(data: Any, indent: int | None = 1) -> str:
    """``json.dumps(data, indent=indent)``, character for character, with long lists of plain
    integers, or of strings and None (report.json's per-face lists: 400,000 items for a 400k-face
    mesh, 0.3-0.4 s through the json module's Python encoder with an indent) joined at C speed.

    Each such list is swapped for a placeholder string, the rest is dumped by the json module,
    and the placeholder is replaced by the list's items (ints by orjson, strings by the json
    module's own escaping, once per distinct string), laid out as json lays out a list there.
    """
    lists: list[list] = []

    def swap(value: Any) -> Any:
        if isinstance(value, dict):
            return {k: swap(v) for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            if len(value) >= LONG_LIST and _flat(value):
                lists.append(value)
                return f"\x00frontex-json-list-{len(lists) - 1}\x00"
            return [swap(v) for v in value]
        return value

    if not (indent is None or type(indent) is int):  # a string indent: json's own way
        return json.dumps(data, indent=indent, sort_keys=False)
    swapped = swap(data)
    text = json.dumps(swapped, indent=indent, sort_keys=False)
    if not lists:
        return text
    if indent is None:
        item_sep, ends = ", ", ("[", "]")
    else:
        pad = " " * indent
    pieces, start = [], 0
    for k, items in enumerate(lists):
        marker = json.dumps(f"\x00frontex-json-list-{k}\x00")
        at = text.index(marker, start)
        if indent is not None:
            lead = text[text.rfind("\n", 0, at) + 1:at]
            lead = lead[:len(lead) - len(lead.lstrip(" "))]
            item_sep, ends = ",\n" + lead + pad, ("[\n" + lead + pad, "\n" + lead + "]")
        pieces += [text[start:at], ends[0], _items_text(items, item_sep), ends[1]]
        start = at + len(marker)
    pieces.append(text[start:])
    return "".join(pieces)


def _flat(items: list | tuple) -> bool:
    """All plain ints (not bools), or all strings and None."""
    kinds = set(map(type, items))
    return kinds == {int} or kinds <= {str, type(None)}


def _items_text(items: list | tuple, sep: str) -> str:
    if type(items[0]) is int:
        try:
            import orjson

            return orjson.dumps(list(items)).decode("ascii")[1:-1].replace(",", sep)
        except (ImportError, TypeError):  # an integer beyond 64 bits
            return sep.join(map(str, items))
    tokens = {x: json.dumps(x) for x in set(items)}
    return sep.join(map(tokens.__getitem__, items))
