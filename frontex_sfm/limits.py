"""Limits on the work a small hostile input file can cause, and reading text files safely.

Each limit is far above what a real file reaches (the figures say why) and is named in the
message of the error it raises, so a user with a real file that big knows what was hit. The
readers check them while reading (file sizes before reading), so no file makes frontex run for
minutes, take gigabytes or crash with a RecursionError.
"""

from __future__ import annotations

from pathlib import Path

from .errors import InputFileError

MIB = 1 << 20

#: A hand-entered correspondences file is well under 1 MB (1000 photos x 50 marks is ~2 MB);
#: PyYAML reads about 0.3 MB/s and holds ~40 bytes per byte, so 8 MB is ~30 s and ~300 MB.
MAX_CORRESPONDENCES_YAML_BYTES = 8 * MIB
#: CSV is the format for bulk exports: 64 MB is ~2 million marks, read in ~10 s.
MAX_CORRESPONDENCES_CSV_BYTES = 64 * MIB
#: A ``frontex run`` job file of hundreds of jobs is a few 100 KB.
MAX_JOB_FILE_BYTES = 4 * MIB
#: Nesting of YAML mappings and lists; the formats need at most 5 levels.
MAX_YAML_DEPTH = 64
#: Nodes that YAML aliases (``*name``) add when expanded; the formats need none (a job file may
#: share option blocks with anchors: a few hundred nodes).
MAX_YAML_ALIAS_NODES = 100_000
#: Nesting of VRML nodes; exporters write fewer than 20 levels.
MAX_WRL_DEPTH = 100
#: Text of a VRML97 file (after gunzip): 2 GB is ~40 million faces.
MAX_WRL_BYTES = 2048 * MIB
#: Triangles of an input mesh after triangulation; 50 million textured faces need ~100 GB.
MAX_MESH_FACES = 50_000_000


def mib(n: int) -> str:
    return f"{n / MIB:.0f} MB" if n >= MIB else f"{n} bytes"


def check_file_size(path: Path, limit: int, what: str) -> None:
    """Refuse ``path`` when it is larger than ``limit`` bytes (before reading it)."""
    try:
        size = Path(path).stat().st_size
    except OSError as exc:
        raise InputFileError(path, f"cannot be read ({exc.strerror}).") from None
    if size > limit:
        raise InputFileError(path, f"is {mib(size)}, more than the {mib(limit)} a {what} may have "
                             f"(limit {limit} bytes).",
                             "Is it the right file? Split it into several files if it really is one.")


def read_text_file(path: str | Path, limit: int, what: str) -> str:
    """The text of a UTF-8 file (a BOM is dropped), checked for size and encoding first.

    Raises:
        InputFileError: missing or unreadable; larger than ``limit``; UTF-16 or binary; bytes
            that are not UTF-8 (the line is named). The fix is in the message.
    """
    path = Path(path)
    check_file_size(path, limit, what)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputFileError(path, f"cannot be read ({exc.strerror}).") from None
    if raw[:2] in (b"\xff\xfe", b"\xfe\xff"):
        raise InputFileError(path, f"is UTF-16 text; a {what} must be UTF-8.",
                             "Save it as UTF-8 (in a spreadsheet or editor: 'CSV UTF-8' / 'UTF-8').")
    if b"\x00" in raw[:65536]:
        raise InputFileError(path, f"is a binary file, not text; a {what} is UTF-8 text.",
                             "Give the right file.")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise InputFileError(path, f"is not UTF-8 text (byte 0x{raw[exc.start]:02x} cannot be decoded).",
                             "Save the file as UTF-8.", line=line) from None
