"""Front stages of texturing, in process: visibility (depth maps), view selection and the seam
steps (colour samples, levelling, outliers, labelling), each with wall and CPU seconds (user +
sys of the whole process, all threads) and its rate against what it must do, on the workspaces
of bench_texture.py (generated there first, cached in /tmp/frontex_bench_v2).

    python benchmarks/bench_front.py --scene relief object building
    python benchmarks/bench_front.py --scene million --threads 1 --repeat 2

Budgets (wall, the 2-core machine, from the speed issue's targets): relief visibility 0.3, view
selection 0.3, seams 0.6 s; object 0.3 / 0.15 / 0.3 s; building all three under 0.2 s.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the CLI sets it (frontex_sfm/cli.py)

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_common import checked_mesh, cpu_seconds  # noqa: E402

BUDGETS = {  # scene: (visibility, view selection, seams) wall seconds
    "relief": (0.3, 0.3, 0.6),
    "object": (0.3, 0.15, 0.3),
    "building": (0.2, 0.2, 0.2),  # the three together under 0.2 s
    "million": (None, None, None),
}


class Clock:
    """Wall and CPU seconds per named stage."""

    def __init__(self) -> None:
        self.wall: dict[str, float] = {}
        self.cpu: dict[str, float] = {}

    @contextmanager
    def stage(self, name: str):
        w, c = time.perf_counter(), cpu_seconds()
        yield
        self.wall[name] = self.wall.get(name, 0.0) + time.perf_counter() - w
        self.cpu[name] = self.cpu.get(name, 0.0) + cpu_seconds() - c


def run(ws: Path, threads: int | None) -> tuple[Clock, dict]:
    from frontex_sfm.config.options import TextureOptions
    from frontex_sfm.texturing import seams as seams_mod
    from frontex_sfm.texturing.view_selection import select_views
    from frontex_sfm.texturing.visibility import DepthRenderer, buffer_shape, render_depth_maps

    import threading

    from frontex_sfm.texturing.visibility import RayCaster

    scene, vertices, faces, areas, normals = checked_mesh(ws)
    options = TextureOptions(threads=threads)
    views = scene.views
    clock = Clock()
    # Rays Embree really casts (the footprint and the checkerboard leave many pixels out).
    cast, lock, depth_along = [0], threading.Lock(), RayCaster.depth_along

    def counted(self, origin, directions):
        with lock:
            cast[0] += len(np.asarray(directions).reshape(-1, 3))
        return depth_along(self, origin, directions)

    RayCaster.depth_along = counted
    try:
        with clock.stage("visibility"):
            renderer = DepthRenderer(vertices, faces)
            maps = render_depth_maps(vertices, faces, views, options.visibility_resolution,
                                     threads=options.threads, renderer=renderer)
    finally:
        RayCaster.depth_along = depth_along
    with clock.stage("view selection"):
        candidates = select_views(views, maps, vertices, faces, normals, areas, score=options.score,
                                  min_angle_cos=options.min_angle_cos, depth_tolerance=options.depth_tolerance,
                                  threads=options.threads)
    # The seam sub-stages, timed by wrapping the module's step functions.
    originals = {}
    names = {"sample_face_colours": "colour samples", "estimate_levelling": "levelling",
             "photo_outliers": "outliers", "graphcut_labels": "labelling"}
    for attr, label in names.items():
        fn = getattr(seams_mod, attr)
        originals[attr] = fn

        def timed(*a, __fn=fn, __label=label, **k):
            with clock.stage(__label):
                return __fn(*a, **k)

        setattr(seams_mod, attr, timed)
    try:
        with clock.stage("seams"):
            seams_mod.seam_steps(views, maps, vertices, faces, areas, candidates, options)
    finally:
        for attr, fn in originals.items():
            setattr(seams_mod, attr, fn)
    pixels = sum(int(np.prod(buffer_shape(v, options.visibility_resolution))) for v in views)
    raster = sum(renderer.rasterises(v, options.visibility_resolution) for v in views)
    facts = {"faces": len(faces), "photos": len(views), "rays": pixels, "cast": cast[0], "rasterised": raster,
             "photo_pixels": sum(v.width * v.height for v in views)}
    return clock, facts


def main() -> None:
    from bench_texture import DEFAULT_VIEWS, make_workspace

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", nargs="+", default=["relief", "object", "building"],
                        choices=["relief", "object", "building", "million"])
    parser.add_argument("--cache", default=os.path.join(tempfile.gettempdir(), "frontex_bench_v2"))
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--repeat", type=int, default=1)
    args = parser.parse_args()
    root = Path(args.cache)
    root.mkdir(parents=True, exist_ok=True)
    print(f"# {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}, threads {args.threads or 'all'}", flush=True)
    for name in args.scene:
        ws = make_workspace(name, root, DEFAULT_VIEWS[name])
        for _ in range(args.repeat):
            clock, facts = run(ws, args.threads)
            w, c = clock.wall, clock.cpu
            stages = " ".join(f"{k}={w[k]:.2f}/{c[k]:.2f}" for k in w)
            print(f"{name}: {facts['faces']} faces, {facts['photos']} photos "
                  f"({facts['rasterised']} depth maps rasterised); wall/CPU s: {stages}", flush=True)
            fp = facts["faces"] * facts["photos"]
            print(f"{name}: {facts['cast'] / 1e6:.2f} M rays cast for {facts['rays'] / 1e6:.2f} M depth-map pixels",
                  flush=True)
            print(f"{name} rates (per CPU s): visibility {facts['rays'] / c['visibility'] / 1e6:.1f} M pixels, "
                  f"view selection {fp / c['view selection'] / 1e6:.1f} M face-photos, "
                  f"seams {fp / c['seams'] / 1e6:.2f} M face-photos", flush=True)
            budget = BUDGETS[name]
            if budget[0] is not None:
                got = (w["visibility"], w["view selection"], w["seams"])
                verdict = " ".join(f"{g:.2f}<{b:g}:{'ok' if g < b else 'NOT'}" for g, b in zip(got, budget))
                print(f"{name} budgets (wall): {verdict}", flush=True)
    print(f"# load {os.getloadavg()[0]:.2f} at the end", flush=True)


if __name__ == "__main__":
    main()
