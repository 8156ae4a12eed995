"""Atlas and baking benchmark: seconds (wall and CPU), peak memory and rates of each part of the
two stages, in-process, on the workspaces of bench_texture.py.

The stages before the atlas (mesh check, visibility, view selection, seams) run once per scene
and their results are kept in --state (a pickle per scene and option set), so the atlas and the
baking can be run again and again on the same input. Parts of the baking (BakeResult.seconds):
rasterise (chart texels of every page), choose (photo per texel: depth and silhouette tests),
paint (decode + pyramid + sampling, per photo on the threads), seam offsets, fill (unseen texels
within charts), gutter (outward fill of the rest of the page). Rates are in M texels per second
of wall time; the floors printed next to them: decoding the photos (read_photo on one thread,
summed) and one numpy pass over the texels (a float32 multiply-add over N elements).

    python benchmarks/bench_baking.py --scene building relief object
    python benchmarks/bench_baking.py --scene million --repeat 1
    python benchmarks/bench_baking.py --scene relief --threads 1 2    # same digest for both

The digest (sha1 of the pages' bytes) must be the same for every thread count and every run.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_common import cached, cpu_seconds as _cpu, front_state  # noqa: E402


def prepare(ws: Path, state_dir: Path, threads: int | None):
    """Everything texture() computes before the atlas, cached."""
    from frontex_sfm.config.options import TextureOptions
    from frontex_sfm.texturing.seams import seam_steps

    def make() -> dict:
        state = front_state(ws, threads)
        state["candidates"], state["correction"], _ = seam_steps(
            state["views"], state["depth_maps"], state["vertices"], state["faces"], state["areas"],
            state["candidates"], TextureOptions())
        return state

    return cached(state_dir / f"{ws.name}.reach.pkl", make)  # states cached before DepthMap.reach lack it


def run_once(state: dict, threads: int | None) -> dict:
    from frontex_sfm.config.options import TextureOptions
    from frontex_sfm.progress import _MemorySampler, rss_bytes
    from frontex_sfm.texturing.atlas import build_atlas
    from frontex_sfm.texturing.baking import bake
    from frontex_sfm.texturing.density import plan_density

    o = TextureOptions()
    s = state
    out = {}
    base_rss = rss_bytes()
    sampler = _MemorySampler(0.01)
    w0, c0 = time.perf_counter(), _cpu()
    density = plan_density(s["views"], s["vertices"], s["faces"], s["normals"], s["areas"], s["candidates"].best,
                           texel_size=o.texel_size, max_page_size=o.max_page_size, max_pages=o.max_pages)
    atlas = build_atlas(s["vertices"], s["faces"], s["normals"], s["areas"], s["candidates"].best,
                        texels_per_unit=density.texels_per_unit, texel_size=density.texel_size,
                        max_page_size=o.max_page_size, gutter=o.gutter, strategy=o.chart_strategy,
                        xatlas_max_faces=o.xatlas_max_faces, charts=density.charts)
    w1, c1 = time.perf_counter(), _cpu()
    result = bake(s["vertices"], s["faces"], atlas, s["candidates"], s["views"], s["depth_maps"],
                  depth_tolerance=o.depth_tolerance, correction=s["correction"], min_angle_cos=o.min_angle_cos,
                  threads=threads, unseen_fill=o.unseen_fill)
    w2, c2 = time.perf_counter(), _cpu()
    peak = sampler.stop()
    digest = hashlib.sha1()
    for page in result.pages:
        digest.update(np.ascontiguousarray(page).tobytes())
    out.update(atlas_wall=w1 - w0, atlas_cpu=c1 - c0, bake_wall=w2 - w1, bake_cpu=c2 - c1,
               peak_extra_gb=(peak - base_rss) / 1024 ** 3, peak_gb=peak / 1024 ** 3,
               parts=dict(getattr(result, "seconds", {}) or {}),
               cpu_parts=dict(getattr(result, "cpu_seconds", {}) or {}), digest=digest.hexdigest()[:12],
               texels=sum(int(p.size // 3) for p in result.pages), painted=result.texels_painted,
               chart_texels=result.texels_painted + result.texels_unseen + result.texels_silhouette,
               pages=len(result.pages), page_size=atlas.page_sizes[0], charts=atlas.num_charts)
    return out


def floors(state: dict, chart_texels: int) -> dict:
    """Decode of the photos (one thread, summed) and one numpy pass over the chart texels."""
    from frontex_sfm import photos

    t = time.perf_counter()
    for view in state["views"]:
        photos.read_photo(view)
    decode = time.perf_counter() - t
    a = np.ones(chart_texels, dtype=np.float32)
    b = np.ones(chart_texels, dtype=np.float32)
    t = time.perf_counter()
    for _ in range(5):
        np.multiply(a, b, out=a)
    numpy_pass = (time.perf_counter() - t) / 5
    return {"decode": decode, "numpy_pass": numpy_pass}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", nargs="+", default=["building", "relief", "object"])
    parser.add_argument("--cache", default=os.path.join(tempfile.gettempdir(), "frontex_bench_v2"))
    parser.add_argument("--state", default=os.path.join(tempfile.gettempdir(), "frontex_bake_state"))
    parser.add_argument("--threads", type=int, nargs="+", default=[0], help="0: all cores")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from bench_texture import DEFAULT_VIEWS, make_workspace

    print(f"# load {os.getloadavg()[0]:.2f}", flush=True)
    for name in args.scene:
        ws = make_workspace(name, Path(args.cache), DEFAULT_VIEWS[name])
        state = prepare(ws, Path(args.state), None)
        for threads in args.threads:
            runs = [run_once(state, threads or None) for _ in range(args.repeat)]
            r = min(runs, key=lambda x: x["bake_wall"])
            n = r["chart_texels"] / 1e6
            parts = ", ".join(f"{k} {v:.3f} s" + (f" / {r['cpu_parts'][k]:.3f} CPU" if k in r["cpu_parts"] else "")
                              + (f" ({n / v:.1f} M/s)" if v > 0 else "") for k, v in r["parts"].items())
            print(f"{name} threads={threads or 'all'}: {r['charts']} charts, {r['pages']} page(s) of "
                  f"{r['page_size'][0]}x{r['page_size'][1]}, {n:.2f} M chart texels ({r['painted'] / 1e6:.2f} M painted); "
                  f"atlas {r['atlas_wall']:.3f} s wall / {r['atlas_cpu']:.3f} CPU; baking {r['bake_wall']:.3f} s "
                  f"wall / {r['bake_cpu']:.3f} CPU ({n / r['bake_wall']:.2f} M texels/s); peak {r['peak_gb']:.2f} GB "
                  f"(+{r['peak_extra_gb']:.2f}); digest {r['digest']} (runs: {sorted({x['digest'] for x in runs})})",
                  flush=True)
            print(f"  parts: {parts}" + (f"; load {os.getloadavg()[0]:.2f}"), flush=True)
        f = floors(state, r["chart_texels"])
        print(f"  floors: decode {f['decode']:.3f} s (one thread), numpy pass {f['numpy_pass'] * 1e3:.1f} ms", flush=True)


if __name__ == "__main__":
    main()
