"""Cost of the texturing report (report.html) and the preview on top of writing the model.

Scenes (generated once into --cache, reused on later runs):

* ``demo``: the sample scene of ``frontex demo`` (26 faces, 10 photos of 1280 x 960).
* ``dense``: ``curved_scene(n_faces=100000)``, 10 photos of 1600 x 1200 (rendered at half size
  and resized, as the texturing benchmark does).

For each scene the model is textured once, then written three times: without report, with
report.html, with report.html and preview.png. Prints wall and CPU seconds (user + sys of this
process) of each write, and the report's share. Timings are noisy on a shared machine: the CPU
seconds and the load average are printed with them.

    python benchmarks/bench_report.py
    python benchmarks/bench_report.py --scene dense --threads 2
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time
from pathlib import Path


def cpu_seconds() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def make_workspace(name: str, root: Path) -> Path:
    from frontex_sfm.synthetic import curved_scene, demo_scene, render_photos, write_colmap_workspace

    ws = root / name
    if (ws / "sparse" / "0" / "images.bin").is_file():
        return ws
    t0 = time.perf_counter()
    if name == "demo":
        write_colmap_workspace(demo_scene(), ws)
    else:
        scene = curved_scene(n_faces=100_000, n_views=10, width=1600, height=1200)
        photos = [img for img, _ in render_photos(scene, supersample=1, scale=0.5)]
        write_colmap_workspace(scene, ws, photos=photos, image_ext=".jpg")
    print(f"# generated {ws} in {time.perf_counter() - t0:.1f} s", flush=True)
    return ws


def run(name: str, cache: Path, threads: int | None) -> None:
    from frontex_sfm.config.options import ExportOptions, TextureOptions
    from frontex_sfm.pipeline import load_scene, texture, write_outputs

    ws = make_workspace(name, cache)
    scene = load_scene(mesh=ws / "meshed-poisson.ply", colmap=ws / "sparse" / "0", images=ws / "images")
    t0, c0 = time.perf_counter(), cpu_seconds()
    mesh = texture(scene, TextureOptions(threads=threads))
    tex_wall, tex_cpu = time.perf_counter() - t0, cpu_seconds() - c0
    rows = []
    for label, options in (("model only", ExportOptions(report=False)),
                           ("+ report.html", ExportOptions(report=True)),
                           ("+ report.html + preview.png", ExportOptions(report=True, preview=True))):
        out = Path(tempfile.mkdtemp(prefix="frontex_bench_report_"))
        t0, c0 = time.perf_counter(), cpu_seconds()
        write_outputs(mesh, out, options)
        rows.append((label, time.perf_counter() - t0, cpu_seconds() - c0,
                     (out / "report.html").stat().st_size if (out / "report.html").exists() else 0))
    base_wall, base_cpu = rows[0][1], rows[0][2]
    print(f"{name}: {len(mesh.faces)} faces, {len(scene.views)} photos, pages {mesh.report['pages']} x "
          f"{mesh.report['page_size']}; texturing {tex_wall:.2f} s wall / {tex_cpu:.2f} s CPU; "
          f"load {os.getloadavg()[0]:.1f}", flush=True)
    for label, wall, cpu, size in rows:
        extra = "" if label == "model only" else f"  (report: +{wall - base_wall:.2f} s wall, +{cpu - base_cpu:.2f} s CPU)"
        print(f"  write {label:30s} {wall:6.2f} s wall {cpu:6.2f} s CPU  report.html {size / 1e6:.2f} MB{extra}",
              flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", choices=["demo", "dense", "both"], default="both")
    parser.add_argument("--threads", type=int, default=None, help="TextureOptions.threads (default: all cores)")
    parser.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "frontex_bench_report")
    args = parser.parse_args()
    for name in (["demo", "dense"] if args.scene == "both" else [args.scene]):
        run(name, args.cache, args.threads)


if __name__ == "__main__":
    main()
