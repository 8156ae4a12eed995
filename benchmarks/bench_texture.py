"""Texturing benchmark: time per stage and peak memory of ``frontex colmap``.

Scenes (generated once into --cache, reused on later runs):

* ``building``: the sample building (26 faces), 10 photos of 1600 x 1200 (2 MP).
  Target: under 5 s on a 2-core machine.
* ``million``: a curved object of about 1,000,000 faces, 30 photos of 4000 x 3000 (12 MP,
  JPEG; rendered at a quarter of the size and resized, see synthetic.benchmark_scene).
  Targets: under 90 s, under 6 GB peak memory, memory not growing with the number of photos.

Texturing runs in a child process (the CLI, as a user would run it), so its peak resident
memory (ru_maxrss of the child) is measured alone. Prints one line of figures per run.

    python benchmarks/bench_texture.py                 # both scenes
    python benchmarks/bench_texture.py --scene building
    python benchmarks/bench_texture.py --scene million --views 10 30   # memory vs photos
    python benchmarks/bench_texture.py --scene million --flags "--view-selection best --levelling off --no-outlier-rejection"
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def make_workspace(name: str, root: Path, n_views: int) -> Path:
    from frontex_sfm.synthetic import benchmark_scene, building_scene, render_photos, write_colmap_workspace

    ws = root / f"{name}_{n_views}"
    if (ws / "sparse" / "0" / "images.bin").is_file():
        return ws
    t0 = time.perf_counter()
    if name == "building":
        scene = building_scene(seed=0, n_views=n_views, width=1600, height=1200)
        write_colmap_workspace(scene, ws, supersample=2, image_ext=".jpg")
    else:
        scene = benchmark_scene(n_faces=1_000_000, n_views=n_views, width=4000, height=3000)
        photos = [img for img, _ in render_photos(scene, supersample=1, scale=0.25)]
        write_colmap_workspace(scene, ws, photos=photos, image_ext=".jpg")
    print(f"# generated {ws} in {time.perf_counter() - t0:.1f} s", flush=True)
    return ws


def run_texturing(ws: Path, extra: list[str]) -> dict:
    out = Path(tempfile.mkdtemp(prefix="frontex_bench_"))
    cmd = [sys.executable, "-m", "frontex_sfm", "colmap", str(ws), "-o", str(out), "-q", "--timings", *extra]
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True)
    wall = time.perf_counter() - t0
    peak_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    report = json.loads((out / "report.json").read_text())
    return {"wall_s": wall, "peak_gb": peak_kb / 1024 ** 2, "peak_is_max_so_far": peak_kb <= before,
            "report": report, "out": out}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", choices=["building", "million", "all"], default="all")
    parser.add_argument("--views", type=int, nargs="+", help="photo counts to run (default 10 / 30)")
    parser.add_argument("--cache", default=os.path.join(tempfile.gettempdir(), "frontex_bench"))
    parser.add_argument("--formats", nargs="+", default=["glb"], help="export formats timed (default glb)")
    parser.add_argument("--flags", default="", help='extra texturing flags, e.g. "--view-selection best --levelling off"')
    args = parser.parse_args()
    root = Path(args.cache)
    root.mkdir(parents=True, exist_ok=True)
    scenes = ["building", "million"] if args.scene == "all" else [args.scene]
    for name in scenes:
        for n_views in args.views or ([10] if name == "building" else [30]):
            ws = make_workspace(name, root, n_views)
            r = run_texturing(ws, ["--formats", *args.formats, *shlex.split(args.flags)])
            rep = r["report"]
            stages = " ".join(f"{k}={v:.2f}s" for k, v in rep["seconds"].items())
            print(f"{name}{' ' + args.flags if args.flags else ''}: {rep['faces']} faces, {n_views} photos, {rep['pages']} page(s) of "
                  f"{rep['page_size'][0]}x{rep['page_size'][1]}, {rep['charts']} charts ({rep['chart_strategy']}), "
                  f"texel {rep['texel_size']:.4g}; wall {r['wall_s']:.1f} s (incl. start-up and export), "
                  f"peak {r['peak_gb']:.2f} GB{' (not above an earlier run)' if r['peak_is_max_so_far'] else ''}; "
                  f"{stages}", flush=True)


if __name__ == "__main__":
    main()
