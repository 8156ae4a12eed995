"""Fuzzing the readers of user files: correspondences (YAML, CSV), VRML97 meshes, batch job files.

Inputs are the repository's own sample files mutated (tokens of the format inserted, spans
deleted, duplicated or replaced) and generated hostile shapes (deep nesting, alias and
DEF/USE chains). Whatever the input, a reader returns or raises :class:`FrontexError` (the
paragraph the CLI prints): no other exception (a traceback), no hang and bounded memory. Each
example runs under a timer (:data:`MAX_SECONDS`; SIGALRM interrupts the reader, real examples
take milliseconds) and an address-space limit of the process's current size plus
:data:`MAX_EXTRA_MEMORY` (a MemoryError fails the example instead of swapping the machine), and
the peak that ``tracemalloc`` sees, numpy's arrays included, must stay under :data:`MAX_PEAK`.
"""

from __future__ import annotations

import resource
import signal
import tracemalloc
from contextlib import contextmanager
from datetime import timedelta
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from frontex_sfm.errors import FrontexError

REPO = Path(__file__).resolve().parents[1]
MAX_PEAK = 256 << 20
MAX_SECONDS = 20
MAX_EXTRA_MEMORY = 1 << 30
SETTINGS = settings(max_examples=120, deadline=timedelta(seconds=20),
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

YAML_TOKENS = ["&a ", "*a", "&b [*a, *a, *a]", "<<: *a", "[", "]", "{", "}", ": ", "- ", "\n", "\n  ", "\t",
               "'", '"', "!!python/object:os.system", "!!binary", "8e0", "1e999", "-1", "0x1F", "~", "null",
               "...", "---", "? ", "%YAML 1.1\n", "\x00", "\ufeff", "é", "A: [1, 2, 3]", "width: -5", "points: {}",
               "photos: [", "image: ../../x.jpg", "jobs: [", "defaults:", "texture: {texel_size: auto}"]
CSV_TOKENS = [",", "\n", "\r\n", '"', '""', "nan", "inf", "-0", "1e308", "photo,point_id,X,Y,Z,u,v", ",width,height",
              "\x00", "é", " ", "A", "1.5", "-1", "999999999999999999999"]
WRL_TOKENS = ["DEF A ", "USE A ", "Group { children [ ", "] }", "}", "{", "[", "]", "Shape { geometry ",
              "IndexedFaceSet { ", "coord Coordinate { point [ ", "coordIndex [ ", "texCoordIndex [ ",
              "texCoord TextureCoordinate { point [ ", "-1 ", "0 1 2 ", "1e308 ", "nan ", "# comment\n", '"',
              "PROTO P [ ] { } ", "EXTERNPROTO E [ ] \"u\" ", "ROUTE a.b TO c.d ", "Transform { scale 2 2 2 ",
              "Switch { whichChoice 0 choice [ ", "LOD { level [ ", "Inline { url \"x.wrl\" } ", "ccw FALSE ",
              "convex FALSE ", "NULL ", "\x00", "0x10 "]


def _text(path: Path) -> str:
    return path.read_text(encoding="utf-8")


@st.composite
def mutated(draw, base: str, tokens: list[str]) -> str:
    text = base
    for _ in range(draw(st.integers(1, 6))):
        kind = draw(st.sampled_from(["insert", "delete", "duplicate", "replace"]))
        pos = draw(st.integers(0, len(text)))
        end = draw(st.integers(pos, min(len(text), pos + 40)))
        if kind == "insert":
            token = draw(st.sampled_from(tokens) | st.text(max_size=6))
            text = text[:pos] + token * draw(st.integers(1, 4)) + text[pos:]
        elif kind == "delete":
            text = text[:pos] + text[end:]
        elif kind == "duplicate":
            text = text[:end] + text[pos:end] * draw(st.integers(1, 50)) + text[end:]
        else:
            text = text[:pos] + draw(st.sampled_from(tokens)) + text[end:]
    return text


@st.composite
def hostile_yaml(draw, key: str) -> str:
    kind = draw(st.sampled_from(["flow", "block", "aliases", "loop"]))
    depth = draw(st.integers(10, 2000))
    if kind == "flow":
        return f"{key}: " + "[" * depth + "]" * depth + "\n"
    if kind == "block":
        depth = min(depth, 400)
        return f"{key}:\n" + "".join("  " * (i + 1) + "-\n" for i in range(depth))
    if kind == "loop":
        return f"{key}: &a {{x: *a}}\n"
    levels, fan = draw(st.integers(2, 12)), draw(st.integers(2, 12))
    lines = ["  l0: &l0 [1.0, 2.0]"] + [f"  l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * fan)}]" for i in range(1, levels)]
    return f"{key}:\n" + "\n".join(lines) + "\n"


@st.composite
def hostile_wrl(draw) -> str:
    kind = draw(st.sampled_from(["deep", "chain", "wide"]))
    n = draw(st.integers(2, 5000))
    head = "#VRML V2.0 utf8\n"
    if kind == "deep":
        return head + "Group { children [ " * n + "] }" * n
    if kind == "chain":
        n = min(n, 200)
        lines = ["DEF L0 Group { children [ Shape { geometry IndexedFaceSet { coord Coordinate { point [ 0 0 0, "
                 "1 0 0, 0 1 0 ] } coordIndex [ 0 1 2 -1 ] } } ] }"]
        lines += [f"DEF L{i} Group {{ children [ USE L{i - 1} USE L{i - 1} USE L{i - 1} ] }}" for i in range(1, n)]
        return head + "\n".join(lines)
    return head + "Shape { geometry Box { } }\n" * n


class ExampleTimeout(Exception):
    """An example ran longer than MAX_SECONDS (a reader that does not stop)."""


@contextmanager
def _time_and_memory_bound():
    def expire(signum, frame):
        raise ExampleTimeout(f"the reader ran longer than {MAX_SECONDS} s")

    with open("/proc/self/statm") as fh:
        size = int(fh.read().split()[0]) * resource.getpagesize()
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    limit = size + MAX_EXTRA_MEMORY
    if hard != resource.RLIM_INFINITY:
        limit = min(limit, hard)
    previous = signal.signal(signal.SIGALRM, expire)
    resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    signal.setitimer(signal.ITIMER_REAL, MAX_SECONDS)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def bounded(read, path: Path) -> None:
    """``read(path)`` returns or raises FrontexError, in bounded time and memory (module docstring)."""
    tracemalloc.start()
    try:
        with _time_and_memory_bound():
            read(path)
    except FrontexError as exc:
        assert str(exc).strip(), "an error without a message"
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    assert peak < MAX_PEAK, f"{peak / 2**20:.0f} MB"


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    return path


CORR_YAML = _text(REPO / "configs" / "calibrate_sample" / "house.yaml")
CORR_CSV = _text(REPO / "configs" / "calibrate_sample" / "house.csv")
BATCH_YAML = _text(REPO / "configs" / "batch.yaml")
WRL = ("#VRML V2.0 utf8\nDEF T Transform { children [ Shape { appearance Appearance { texture ImageTexture "
       "{ url \"t.png\" } } geometry IndexedFaceSet { coord DEF C Coordinate { point [ 0 0 0, 1 0 0, 1 1 0, 0 1 0 ] } "
       "coordIndex [ 0 1 2 -1 0 2 3 -1 ] texCoord TextureCoordinate { point [ 0 0, 1 0, 1 1, 0 1 ] } "
       "texCoordIndex [ 0 1 2 -1 0 2 3 -1 ] } } Shape { geometry IndexedFaceSet { coord USE C coordIndex [ 0 1 3 ] } } ] }\n")


@SETTINGS
@given(text=mutated(CORR_YAML, YAML_TOKENS) | hostile_yaml("points"))
def test_correspondences_yaml_reader(tmp_path, text):
    from frontex_sfm.cameras.correspondences import load_correspondences

    bounded(load_correspondences, _write(tmp_path, "points.yaml", text))


@SETTINGS
@given(text=mutated(CORR_CSV, CSV_TOKENS))
def test_correspondences_csv_reader(tmp_path, text):
    from frontex_sfm.cameras.correspondences import load_correspondences

    bounded(load_correspondences, _write(tmp_path, "points.csv", text))


@SETTINGS
@given(text=mutated(WRL, WRL_TOKENS) | hostile_wrl())
def test_vrml_reader(tmp_path, text):
    from frontex_sfm.mesh.wrl import read_wrl

    bounded(read_wrl, _write(tmp_path, "mesh.wrl", text))


@SETTINGS
@given(text=mutated(BATCH_YAML, YAML_TOKENS) | hostile_yaml("jobs"))
def test_batch_job_file_reader(tmp_path, text):
    from frontex_sfm.batch.loader import load_file

    bounded(lambda p: load_file(p, check_files=False), _write(tmp_path, "jobs.yaml", text))
