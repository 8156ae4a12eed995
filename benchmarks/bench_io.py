"""What lies around the texturing core: start-up (interpreter, imports, parser, scene loading and
photo checks) and writing the results (export of GLB + WRL + OBJ, report.html).

* ``start-up``: a child process runs ``python -m frontex_sfm colmap WS -o OUT -q --timings`` up
  to the call of the texturing (``run_texturing`` is replaced by an exit), so its wall and CPU
  seconds are the interpreter's start, every import, the parser and ``load_scene`` (COLMAP
  model, photo checks, mesh). Median of ``--repeat`` children.
* ``write``: the scene is textured once in this process (default options), then
  ``write_outputs`` (default export: GLB + WRL + OBJ + report.html) is timed ``--repeat`` times
  with its caches emptied, wall and CPU seconds (user + sys of this process, all threads); the
  median. The first write also pays the lazy imports of the writers and the report.

Workspaces are those of ``bench_texture.py`` (``--cache``, generated there when missing).

    python benchmarks/bench_io.py --scene building relief object
    python benchmarks/bench_io.py --scene relief --part write --threads 1
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_CHILD = """
import sys, time
import frontex_sfm.commands.colmap as c
def stop(scene, args, out):
    raise SystemExit(0)
c.run_texturing = stop
from frontex_sfm.cli import main
sys.exit(main(sys.argv[1:]))
"""


def start_up(ws: Path, repeat: int) -> tuple[float, float]:
    """Median wall and CPU seconds of a child up to the texturing (see module docstring)."""
    walls, cpus = [], []
    for _ in range(repeat):
        out = Path(tempfile.mkdtemp(prefix="frontex_bench_io_")) / "out"
        cmd = [sys.executable, "-c", _CHILD, "colmap", str(ws), "-o", str(out), "-q", "--timings"]
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd)
        _, status, usage = os.wait4(proc.pid, 0)
        walls.append(time.perf_counter() - t0)
        cpus.append(usage.ru_utime + usage.ru_stime)
        if os.waitstatus_to_exitcode(status) != 0:
            raise SystemExit(f"start-up child failed on {ws}")
        shutil.rmtree(out.parent, ignore_errors=True)
    return statistics.median(walls), statistics.median(cpus)


def cpu_seconds() -> float:
    u = resource.getrusage(resource.RUSAGE_SELF)
    return u.ru_utime + u.ru_stime


def write(ws: Path, repeat: int, threads: int | None) -> list[tuple[float, float, dict]]:
    """(wall, CPU, seconds per stage) of each ``write_outputs`` of the textured scene."""
    from frontex_sfm.config.options import ExportOptions, TextureOptions
    from frontex_sfm.export import images, text
    from frontex_sfm.pipeline import load_scene, texture, write_outputs

    scene = load_scene(mesh=ws / "meshed-poisson.ply", colmap=ws / "sparse" / "0", images=ws / "images")
    mesh = texture(scene, TextureOptions(threads=threads))
    runs = []
    for _ in range(repeat):
        images._cache.clear()
        text._shared.clear()
        out = Path(tempfile.mkdtemp(prefix="frontex_bench_io_")) / "out"
        t0, c0 = time.perf_counter(), cpu_seconds()
        write_outputs(mesh, out, ExportOptions(), timings=True)
        runs.append((time.perf_counter() - t0, cpu_seconds() - c0,
                     {k: mesh.report["seconds"].get(k) for k in ("export", "report")}))
        shutil.rmtree(out.parent, ignore_errors=True)
    return runs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", nargs="+", default=["building", "relief", "object"],
                        choices=["building", "relief", "object"])
    parser.add_argument("--part", nargs="+", default=["start-up", "write"], choices=["start-up", "write"])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--cache", default=os.path.join(tempfile.gettempdir(), "frontex_bench_v2"))
    args = parser.parse_args()
    sys.path.insert(0, str(Path(__file__).parent))
    from bench_texture import DEFAULT_VIEWS, make_workspace

    print(f"# {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}; threads {args.threads or 'default'}", flush=True)
    for name in args.scene:
        ws = make_workspace(name, Path(args.cache), DEFAULT_VIEWS[name])
        if "start-up" in args.part:
            wall, cpu = start_up(ws, args.repeat)
            print(f"{name} start-up (imports, parser, load_scene): wall {wall:.3f} s, CPU {cpu:.3f} s", flush=True)
        if "write" in args.part:
            runs = write(ws, args.repeat, args.threads)
            for k, (wall, cpu, stages) in enumerate(runs):
                print(f"{name} write {k}: wall {wall:.3f} s, CPU {cpu:.3f} s; stages {stages}", flush=True)
            later = runs[1:] or runs
            print(f"{name} write (median of the later runs): wall {statistics.median(r[0] for r in later):.3f} s, "
                  f"CPU {statistics.median(r[1] for r in later):.3f} s", flush=True)
    print(f"# load {os.getloadavg()[0]:.2f} at the end", flush=True)


if __name__ == "__main__":
    main()
