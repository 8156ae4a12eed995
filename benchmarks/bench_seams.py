"""Seam steps benchmark: wall and CPU seconds of seam_steps and its sub-steps (colour samples,
levelling, outliers, labelling), in process, on the workspaces of bench_texture.py, with a
digest of the result (labels, candidate order, colour correction) that must not change with the
thread count.

The stages before the seams (mesh check, visibility, view selection) run once per scene and
their results are kept in --state (a pickle per scene), so seam_steps can be timed again and again.

    python benchmarks/bench_seams.py --scene relief object building
    python benchmarks/bench_seams.py --scene relief --threads 1 2 --repeat 3
    python benchmarks/bench_seams.py --scene relief --threads 1 --profile 25

Budgets (wall, the 2-core machine, from the speed issue): relief 0.6-0.7 s, object 0.3 s,
building 0.05 s.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the CLI sets it (frontex_sfm/cli.py)

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_common import cached, cpu_seconds, front_state  # noqa: E402

BUDGETS = {"relief": 0.7, "object": 0.3, "building": 0.05, "million": None}
STEPS = {"sample_face_colours": "colours", "estimate_levelling": "levelling",
         "photo_outliers": "outliers", "graphcut_labels": "labelling"}


def prepare(ws: Path, state_dir: Path):
    """The inputs of seam_steps (as texture() computes them), cached."""
    return cached(state_dir / f"{ws.name}.seams.pkl", lambda: front_state(ws, threads=None))


def digest(candidates, correction) -> str:
    h = hashlib.sha1()
    for a in (candidates.view, candidates.score, candidates.pixels_per_unit):
        h.update(np.ascontiguousarray(a).tobytes())
    if correction is not None:
        h.update(np.ascontiguousarray(correction.values).tobytes())
    return h.hexdigest()[:12]


def run_once(state: dict, threads: int | None):
    from frontex_sfm.config.options import TextureOptions
    from frontex_sfm.texturing import seams as seams_mod

    from frontex_sfm.texturing import adjacency

    adjacency._last.clear()  # as in a fresh process: the seams are the first to ask for the adjacency
    options = TextureOptions(threads=threads)
    wall: dict[str, float] = {}
    cpu: dict[str, float] = {}
    originals = {attr: getattr(seams_mod, attr) for attr in STEPS}

    def wrap(attr):
        fn = originals[attr]

        def timed(*a, **k):
            w, c = time.perf_counter(), cpu_seconds()
            try:
                return fn(*a, **k)
            finally:
                wall[STEPS[attr]] = wall.get(STEPS[attr], 0.0) + time.perf_counter() - w
                cpu[STEPS[attr]] = cpu.get(STEPS[attr], 0.0) + cpu_seconds() - c
        return timed

    for attr in STEPS:
        setattr(seams_mod, attr, wrap(attr))
    try:
        w, c = time.perf_counter(), cpu_seconds()
        candidates, correction, report = seams_mod.seam_steps(
            state["views"], state["depth_maps"], state["vertices"], state["faces"], state["areas"],
            state["candidates"], options)
        wall["seams"], cpu["seams"] = time.perf_counter() - w, cpu_seconds() - c
    finally:
        for attr, fn in originals.items():
            setattr(seams_mod, attr, fn)
    return wall, cpu, digest(candidates, correction), report


def main() -> None:
    from bench_texture import DEFAULT_VIEWS, make_workspace

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", nargs="+", default=["relief", "object", "building"],
                        choices=["relief", "object", "building", "million"])
    parser.add_argument("--cache", default=os.path.join(tempfile.gettempdir(), "frontex_bench_v2"))
    parser.add_argument("--state", default=os.path.join(tempfile.gettempdir(), "frontex_bench_seams"))
    parser.add_argument("--threads", type=int, nargs="+", default=[0], help="0: all cores")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--profile", type=int, default=0, help="cProfile one run, print this many lines")
    args = parser.parse_args()
    root = Path(args.cache)
    print(f"# {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}", flush=True)
    for name in args.scene:
        ws = make_workspace(name, root, DEFAULT_VIEWS[name])
        state = prepare(ws, Path(args.state))
        for t in args.threads:
            threads = None if t == 0 else t
            if args.profile:
                import cProfile
                import pstats
                prof = cProfile.Profile()
                prof.enable()
                run_once(state, threads)
                prof.disable()
                pstats.Stats(prof).sort_stats("cumulative").print_stats(args.profile)
                continue
            runs = [run_once(state, threads) for _ in range(args.repeat)]
            best = min(range(len(runs)), key=lambda i: runs[i][0]["seams"])
            wall, cpu, dig, report = runs[best]
            digests = sorted({r[2] for r in runs})
            stages = " ".join(f"{k}={wall[k]:.3f}/{cpu[k]:.3f}" for k in wall)
            budget = BUDGETS[name]
            verdict = "" if budget is None else f" budget {budget:g}: {'ok' if wall['seams'] <= budget else 'NOT'}"
            print(f"{name} threads={t or 'all'}: wall/CPU s (best of {len(runs)}) {stages}; "
                  f"digest {' '.join(digests)}; changed {report.get('faces_changed_photo')}{verdict}", flush=True)
    print(f"# load {os.getloadavg()[0]:.2f} at the end", flush=True)


if __name__ == "__main__":
    main()
