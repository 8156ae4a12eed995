"""xatlas in a child process of its own, so that its thread races cannot take the run down.

xatlas 0.0.11 (the newest on PyPI) starts a task scheduler with worker threads for every
``xatlas.Atlas``; two races in it were measured here, three processes looping on small meshes
on this 2-core machine:

* several ``add_mesh`` calls on one atlas: a worker jumps to a garbage address (segfault within
  seconds; atlas.py therefore gives xatlas one mesh);
* destroying an atlas: the scheduler joins a worker that never wakes (a hang, in about one of
  10^4 atlases under load).

So the atlas is computed in a child (spawned, not forked: the parent has threads) that
imports only numpy and xatlas, is started early (:func:`start`) so that its start-up overlaps the
stages before the atlas, sends the result back through a pipe and leaves with ``os._exit``
before xatlas's destructor runs. A child that dies or does not answer in time is replaced, up
to ``ATTEMPTS`` times; xatlas is deterministic, so a retry gives the same bytes.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import weakref
from dataclasses import dataclass

import numpy as np

from ..progress import log

ATTEMPTS = 3
TIMEOUT_S = 60.0  # per attempt, plus TIMEOUT_S_PER_FACE per face
TIMEOUT_S_PER_FACE = 2e-3  # xatlas takes about 0.1 ms per face here: 20x slack for a loaded machine

_PACKAGE_PARENT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
# sys.path[0] is the working directory under -c: drop it, so a user's file named like a module
# cannot shadow numpy or xatlas in the child.
CHILD_CODE = ("import sys; sys.path[0] = {parent!r}; "
              "from frontex_sfm.texturing.xatlas_process import serve; serve()")


class XatlasFailed(RuntimeError):
    """xatlas's child died or did not answer on every attempt."""


@dataclass
class XatlasResult:
    """What atlas.py needs from xatlas for its one mesh (shapes over the F faces, V' atlas vertices).

    vmapping: (V',) input vertex of each atlas vertex; indices: (F, 3) faces over atlas vertices;
    uvs: (V', 2) in [0, 1]; page_of_vertex, chart_of_vertex: (V',) (charts numbered per page);
    width, height: page size in texels; pages: number of pages.
    """

    vmapping: np.ndarray
    indices: np.ndarray
    uvs: np.ndarray
    page_of_vertex: np.ndarray
    chart_of_vertex: np.ndarray
    width: int
    height: int
    pages: int


def serve() -> None:
    """Child side: read one request from stdin, answer on stdout, exit without destroying xatlas."""
    request = sys.stdin.buffer.read()
    if not request:  # the parent went on without an atlas from us
        os._exit(0)
    import xatlas

    job = pickle.loads(request)
    for resolution in job["resolutions"]:
        atlas = xatlas.Atlas()
        atlas.add_mesh(job["positions"], job["faces"])
        pack_options = xatlas.PackOptions()
        for key, value in job["pack_options"].items():
            setattr(pack_options, key, value)
        pack_options.resolution = int(resolution)
        atlas.generate(xatlas.ChartOptions(), pack_options)
        if atlas.width <= job["max_page_size"] and atlas.height <= job["max_page_size"]:
            break
    vmapping, indices, uvs = atlas[0]
    page_of_vertex, chart_of_vertex = atlas.get_mesh_vertex_assignment(0)
    answer = XatlasResult(np.asarray(vmapping), np.asarray(indices), np.asarray(uvs), np.asarray(page_of_vertex),
                          np.asarray(chart_of_vertex), int(atlas.width), int(atlas.height), int(atlas.atlas_count))
    sys.stdout.buffer.write(pickle.dumps(answer, protocol=pickle.HIGHEST_PROTOCOL))
    sys.stdout.buffer.flush()
    os._exit(0)  # before xatlas's destructor: its join can hang (module docstring)


def _spawn() -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", CHILD_CODE.format(parent=_PACKAGE_PARENT)],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _close(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        try:
            proc.stdin.close()  # the child reads EOF and leaves
            proc.wait(timeout=5)
        except (OSError, subprocess.TimeoutExpired):
            proc.kill()
            proc.wait()
    for stream in (proc.stdout, proc.stderr):
        stream.close()


class XatlasChild:
    """A started child waiting for its one atlas (see :func:`start`); closed when dropped."""

    def __init__(self) -> None:
        self._proc: subprocess.Popen | None = None
        try:
            self._proc = _spawn()
        except OSError as exc:  # no interpreter to start: charts() starts again and reports
            log.debug("xatlas child did not start: %s", exc)
        else:
            self._finalizer = weakref.finalize(self, _close, self._proc)

    def take(self) -> subprocess.Popen | None:
        """The waiting child, once (later calls give None)."""
        proc, self._proc = self._proc, None
        if proc is not None:
            self._finalizer.detach()
        return proc


def start() -> XatlasChild:
    """Start a child now, so that its interpreter and imports are ready when the atlas is due."""
    return XatlasChild()


def charts(positions: np.ndarray, faces: np.ndarray, *, pack_options: dict, resolutions: list[int],
           max_page_size: int, child: XatlasChild | None = None) -> XatlasResult:
    """xatlas's charts and packing of one mesh, computed in a child process.

    Args:
        positions: (V, 3) float32; faces: (F, 3) uint32.
        pack_options: attributes of ``xatlas.PackOptions`` (not ``resolution``).
        resolutions: page resolutions to try in turn, the first whose page fits
            ``max_page_size`` (or the last) is kept.
        child: a child from :func:`start`, used for the first attempt.
    Raises:
        XatlasFailed: every attempt died or timed out.
    """
    request = pickle.dumps({"positions": np.ascontiguousarray(positions, dtype=np.float32),
                            "faces": np.ascontiguousarray(faces, dtype=np.uint32),
                            "pack_options": dict(pack_options), "resolutions": [int(r) for r in resolutions],
                            "max_page_size": int(max_page_size)}, protocol=pickle.HIGHEST_PROTOCOL)
    timeout = TIMEOUT_S + TIMEOUT_S_PER_FACE * len(faces)
    failures = []
    for attempt in range(ATTEMPTS):
        proc = child.take() if (child is not None and attempt == 0) else None
        try:
            proc = proc or _spawn()
        except OSError as exc:
            failures.append(f"could not start ({exc})")
            continue
        try:
            out, err = proc.communicate(request, timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            failures.append(f"no answer in {timeout:.0f} s")
        else:
            if proc.returncode == 0 and out:
                return pickle.loads(out)
            tail = err.decode(errors="replace").strip().splitlines()[-1:] or [""]
            failures.append(f"exit status {proc.returncode} {tail[0]}".strip())
        finally:
            # communicate() closed the pipes; a call interrupted (Ctrl-C) leaves no child behind
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        log.warning("atlas: xatlas attempt %d of %d failed (%s)%s", attempt + 1, ATTEMPTS, failures[-1],
                    "; trying again" if attempt + 1 < ATTEMPTS else "")
    raise XatlasFailed(f"{ATTEMPTS} attempts, the last: {failures[-1]}")
