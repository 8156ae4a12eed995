"""Stress xatlas the way a loaded machine does, in-process and through frontex's child process.

Each mode runs ``--processes`` processes at once, each making atlases of a small two-density mesh
in a loop for ``--seconds`` seconds, and prints per process: atlases made, and how it ended
(ok, crashed with a signal, or stalled: no atlas for ``--stall`` seconds, then killed).

* ``several-meshes``: xatlas in-process, one ``add_mesh`` per density (frontex before the mend);
* ``one-mesh``: xatlas in-process, one mesh, the atlas destroyed after each use;
* ``child``: ``frontex_sfm.texturing.atlas.xatlas_charts`` (one mesh, in a child process).

    python benchmarks/stress_xatlas.py --seconds 60 --processes 3

Measured on the 2-core machine (3 processes x 30 s, load 7.7): several-meshes: one of three
crashed (SIGSEGV) after 3,019 atlases; one-mesh: two of three hung (in xatlas's destructor,
seen in gdb) after 6,462 and 46,208 atlases; child: 88 atlases (a child start each), no failure.
Also 959 whole ``texture()`` runs of configs/samples/street/house_a in 3 processes x 300 s after
the mend, no failure (before it: a crash within 1-4 minutes).
"""

from __future__ import annotations

import argparse
import os
import selectors
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

WORKER = r"""
import sys, time
import numpy as np
mode, seconds = sys.argv[1], float(sys.argv[2])
n = 6
x, y = np.meshgrid(np.arange(n + 1, dtype=float), np.arange(n + 1, dtype=float))
v = np.stack([x.ravel(), y.ravel(), np.sin(0.3 * x.ravel())], 1)
i = (np.arange(n)[:, None] * (n + 1) + np.arange(n)[None, :]).ravel()
f = np.concatenate([np.stack([i, i + 1, i + n + 2], 1), np.stack([i, i + n + 2, i + n + 1], 1)])
tpu = np.where(np.arange(len(f)) < len(f) // 2, 8.0, 4.0)
if mode == "child":
    from frontex_sfm.texturing.atlas import xatlas_charts
    make = lambda: xatlas_charts(v, f, tpu, 4096, 2, 0.25)
else:
    import xatlas
    halves = [(v.astype(np.float32) * s + 100.0 * k, f[k::2].astype(np.uint32)) for k, s in enumerate((2.0, 1.0))]
    if mode == "one-mesh":
        halves = halves[:1]
    def make():
        atlas = xatlas.Atlas()
        for p, q in halves:
            atlas.add_mesh(p, q)
        options = xatlas.PackOptions()
        options.padding = 2
        options.texels_per_unit = 4.0
        options.create_image = False
        atlas.generate(xatlas.ChartOptions(), options)
start, count = time.time(), 0
while time.time() - start < seconds:
    make()
    count += 1
    print(count, flush=True)
"""


def run_mode(mode: str, processes: int, seconds: float, stall: float) -> list[str]:
    procs = [subprocess.Popen([sys.executable, "-c", WORKER, mode, str(seconds)], stdout=subprocess.PIPE,
                              stderr=subprocess.DEVNULL, text=True, env={**os.environ, "PYTHONPATH": os.path.dirname(HERE)})
             for _ in range(processes)]
    sel = selectors.DefaultSelector()
    state = {p: {"count": 0, "last": time.time(), "end": None} for p in procs}
    for p in procs:
        sel.register(p.stdout, selectors.EVENT_READ, p)
    while any(s["end"] is None for s in state.values()):
        for key, _ in sel.select(timeout=0.5):
            p = key.data
            line = p.stdout.readline()
            if line:
                state[p]["count"], state[p]["last"] = int(line), time.time()
            else:
                sel.unregister(p.stdout)
                code = p.wait()
                state[p]["end"] = "ok" if code == 0 else f"died (signal {-code})" if code < 0 else f"exit {code}"
        now = time.time()
        for p, s in state.items():
            if s["end"] is None and now - s["last"] > stall:
                p.kill()
                p.wait()
                sel.unregister(p.stdout)
                s["end"] = f"stalled (no atlas for {stall:.0f} s, killed)"
    return [f"{s['count']} atlases, {s['end']}" for s in state.values()]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--processes", type=int, default=3)
    parser.add_argument("--stall", type=float, default=20.0, help="seconds without an atlas that count as a hang")
    parser.add_argument("--modes", nargs="+", default=["several-meshes", "one-mesh", "child"],
                        choices=["several-meshes", "one-mesh", "child"])
    args = parser.parse_args()
    print(f"# {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}; {args.processes} processes x {args.seconds:.0f} s")
    for mode in args.modes:
        t0 = time.time()
        results = run_mode(mode, args.processes, args.seconds, args.stall)
        print(f"{mode}: " + "; ".join(results) + f" ({time.time() - t0:.0f} s)")


if __name__ == "__main__":
    main()
