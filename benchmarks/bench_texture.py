"""Texturing benchmark: wall and CPU seconds, per stage, peak memory and held-out PSNR of
``frontex colmap`` on synthetic scenes, against the targets of the speed issue.

Scenes (generated once into --cache, reused on later runs; photos ray cast from the truth):

* ``relief``: a sculpted relief wall of ~400,000 faces, 10 photos of 1536 x 1024, PINHOLE
  (shaped like a dense-stereo mesh of a real photo set). Target: under 3 s wall.
* ``object``: a dense curved object (the vase of ``curved_scene``, with a finer solid texture) of
  ~112,000 faces, 24 photos of 1200 x 900 (1.1 MP). Target: under 2 s.
* ``building``: ``frontex demo``'s scene (the sample building, 26 faces, 10 photos of
  1280 x 960), texturing only. Target: under 1.5 s.
* ``million``: the vase at ~1,000,000 faces, 30 photos of 4000 x 3000 (12 MP, JPEG; rendered at a
  quarter of the size and resized, see synthetic.benchmark_scene). Target: under 25 s and 4 GB.

Each run is the whole command as a user runs it (``python -m frontex_sfm colmap WS -o OUT
--timings``, default options, GLB + WRL + OBJ), in a child process, so its wall time includes
interpreter start-up, imports and every file written, and its CPU seconds (user + sys) and peak
resident memory (ru_maxrss) are its own. Then the OBJ it wrote is rendered from two viewpoints no
photo used and compared with the true texture (PSNR inside the mesh mask, 3 x 3 samples per
pixel); the figure must not drop when the code gets faster.

    python benchmarks/bench_texture.py                         # relief, object, building
    python benchmarks/bench_texture.py --scene million          # the 1M-face / 30 x 12 MP run
    python benchmarks/bench_texture.py --scene million --views 10 30   # memory vs photos
    python benchmarks/bench_texture.py --scene million --views 10 --faces 250000 500000 1000000  # vs faces
    python benchmarks/bench_texture.py --scene relief --flags "--threads 1" --repeat 3
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
import types
from pathlib import Path

import numpy as np

TARGETS = {  # scene: (wall seconds, peak GB or None)
    "relief": (3.0, None),
    "object": (2.0, None),
    "building": (1.5, None),
    "million": (25.0, 4.0),
}
EVAL_SUPERSAMPLE = 3
DEFAULT_VIEWS = {"relief": 10, "object": 24, "building": 10, "million": 30}


def build_scene(name: str, n_views: int, n_faces: int | None = None):
    """The synthetic scene (deterministic: rebuilt for the truth renders, never stored);
    ``n_faces`` sets the million scene's face count (default 1,000,000)."""
    from frontex_sfm import synthetic as syn

    if name == "relief":
        return syn.relief_scene(n_views=n_views)
    if name == "object":
        scene = syn.curved_scene(n_faces=112_000, n_views=n_views, width=1200, height=900)
        # Detail down to ~3 photo pixels, so the held-out PSNR tells resampling quality apart.
        scene.texture = syn.SolidTexture(seed=0, scale=0.15)
        return scene
    if name == "building":
        scene = syn.demo_scene()
        scene.views = scene.views[:n_views]
        return scene
    return syn.benchmark_scene(n_faces=n_faces or 1_000_000, n_views=n_views, width=4000, height=3000)


def eval_views(name: str):
    """Two viewpoints no photo used, per scene (PINHOLE, 768 x 576)."""
    from frontex_sfm.cameras.view import make_view
    from frontex_sfm.synthetic import look_at

    w, h = 768, 576
    if name == "relief":
        poses = [([4.0, -11.5, 2.5], [4.0, 0.0, 2.5]), ([-1.5, -9.0, 3.5], [4.2, 0.0, 2.4])]
        f = 1.0 * w
    elif name == "building":
        poses = [([-15.0, -18.0, 8.0], [0.0, -1.0, 3.5]), ([16.0, 14.0, 6.0], [0.0, -1.0, 3.5])]
        f = 0.9 * w
    else:  # the vase
        poses = [([3.4 * np.cos(0.7), 3.4 * np.sin(0.7), 1.0], [0.0, 0.0, 0.6]),
                 ([3.6 * np.cos(3.9), 3.6 * np.sin(3.9), 0.4], [0.0, 0.0, 0.6])]
        f = 1.5 * w
    views = []
    for k, (c, t) in enumerate(poses):
        R, tt = look_at(np.asarray(c, float), np.asarray(t, float))
        views.append(make_view(f"eval_{k}", "PINHOLE", w, h, [f, f, w / 2, h / 2], R, tt))
    return views


def make_workspace(name: str, root: Path, n_views: int, n_faces: int | None = None) -> Path:
    from frontex_sfm.synthetic import render_photos, write_colmap_workspace

    ws = root / (f"{name}_{n_views}" if not n_faces else f"{name}_{n_views}_{n_faces}")
    if (ws / "sparse" / "0" / "images.bin").is_file():
        return ws
    t0 = time.perf_counter()
    scene = build_scene(name, n_views, n_faces)
    tmp = Path(tempfile.mkdtemp(dir=root, prefix=f".{ws.name}."))
    if name == "million":
        photos = [img for img, _ in render_photos(scene, supersample=1, scale=0.25)]
        write_colmap_workspace(scene, tmp, photos=photos, image_ext=".jpg")
    elif name == "relief":
        write_colmap_workspace(scene, tmp, supersample=2, image_ext=".jpg")
    else:
        write_colmap_workspace(scene, tmp, supersample=2, image_ext=".png" if name == "building" else ".jpg")
    tmp.rename(ws)
    print(f"# generated {ws} in {time.perf_counter() - t0:.1f} s", flush=True)
    return ws


def run_texturing(ws: Path, extra: list[str]) -> dict:
    """One CLI run in a child process: wall, CPU and peak memory of the child alone."""
    out = Path(tempfile.mkdtemp(prefix="frontex_bench_")) / "out"
    cmd = [sys.executable, "-m", "frontex_sfm", "colmap", str(ws), "-o", str(out), "-q", "--timings", *extra]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"texturing failed: {shlex.join(cmd)}")
    report = json.loads((out / "report.json").read_text())
    return {"wall_s": wall, "cpu_s": usage.ru_utime + usage.ru_stime, "peak_gb": usage.ru_maxrss / 1024 ** 2,
            "report": report, "out": out}


def stage_rates(ws: Path, report: dict, visibility_resolution: int = 1024) -> str:
    """What each stage did per second of it: depth-map pixels (rays) in visibility, faces x
    photos scored in view selection and in the seam steps, texels painted in baking, faces
    charted in the atlas (the stage seconds are the run's own, so the load shows in them)."""
    import pycolmap

    from frontex_sfm.texturing.visibility import buffer_shape

    sec = report["seconds"]
    model = pycolmap.Reconstruction(str(ws / "sparse" / "0"))
    used = set(report["photos"])
    pixels = 0
    for image in model.images.values():
        if image.name in used:
            camera = model.cameras[image.camera_id]
            h, w = buffer_shape(types.SimpleNamespace(width=camera.width, height=camera.height),
                                visibility_resolution)
            pixels += h * w
    faces, photos = report["faces_textured"], len(report["photos"])

    def rate(amount: float, stage: str, unit: str) -> str:
        s = sec.get(stage, 0.0)
        return f"{stage} {amount / s / 1e6:.2f} M {unit}/s" if s > 0 else f"{stage} -"

    return ", ".join([rate(pixels, "visibility", "rays"), rate(faces * photos, "view selection", "face-photos"),
                      rate(faces * photos, "seams", "face-photos"), rate(faces, "atlas", "faces"),
                      rate(report["texels_painted"], "baking", "texels")])


def held_out_psnr(name: str, n_views: int, out: Path, n_faces: int | None = None) -> list[float]:
    """PSNR (dB) of the written OBJ rendered from :func:`eval_views` against the true texture,
    inside the mask where both renders hit the mesh."""
    import trimesh

    from frontex_sfm.synthetic import psnr, render_textured, render_truth

    scene = build_scene(name, n_views, n_faces)
    loaded = trimesh.load(out / "model.obj", process=False, maintain_order=True, group_material=True)
    meshes = [loaded] if isinstance(loaded, trimesh.Trimesh) else list(loaded.geometry.values())
    vertices, faces, corner_uvs, face_page, pages = [], [], [], [], []
    base = 0
    for page, m in enumerate(meshes):
        vertices.append(np.asarray(m.vertices))
        faces.append(np.asarray(m.faces) + base)
        uv = np.asarray(m.visual.uv, dtype=np.float64)
        uv = np.column_stack([uv[:, 0], 1.0 - uv[:, 1]])  # OBJ's v up -> glTF convention (v down)
        corner_uvs.append(uv[np.asarray(m.faces)])
        face_page.append(np.full(len(m.faces), page))
        pages.append(np.asarray(m.visual.material.image.convert("RGB")))
        base += len(m.vertices)
    figures = []
    for view in eval_views(name):
        # 3 x 3 samples per pixel for both: a texture finer than the screen is seen filtered, as a
        # viewer with mipmaps shows it (one sample per pixel would score aliasing, not texture).
        truth, t_mask = render_truth(scene, view, supersample=EVAL_SUPERSAMPLE)
        ours, o_mask = render_textured(np.vstack(vertices), np.vstack(faces), np.vstack(corner_uvs),
                                       np.concatenate(face_page), pages, view, supersample=EVAL_SUPERSAMPLE)
        figures.append(psnr(ours, truth, t_mask & o_mask))
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", choices=["relief", "object", "building", "million", "all"], nargs="+",
                        default=["relief", "object", "building"])
    parser.add_argument("--views", type=int, nargs="+", help="photo counts to run (default: the scene's)")
    parser.add_argument("--faces", type=int, nargs="+",
                        help="face counts of the million scene to run (default 1,000,000): memory vs faces")
    parser.add_argument("--cache", default=os.path.join(tempfile.gettempdir(), "frontex_bench_v2"))
    parser.add_argument("--flags", default="", help='extra texturing flags, e.g. "--threads 1 --formats glb"')
    parser.add_argument("--repeat", type=int, default=1, help="runs per scene (figures of each, then the median)")
    parser.add_argument("--no-psnr", action="store_true", help="skip the held-out renders")
    args = parser.parse_args()
    # An installed package comes with its bytecode compiled (pip does it); a checkout run with
    # PYTHONDONTWRITEBYTECODE has none, and every timed run would compile it (~0.08 CPU s).
    import compileall
    import importlib.util

    compileall.compile_dir(os.path.dirname(importlib.util.find_spec("frontex_sfm").origin), quiet=1)
    root = Path(args.cache)
    root.mkdir(parents=True, exist_ok=True)
    scenes = list(TARGETS) if "all" in args.scene else args.scene
    print(f"# {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}; flags: {args.flags or '(defaults)'}", flush=True)
    start_load = os.getloadavg()[0]
    scaling: dict[str, list[tuple[int, int, float, float]]] = {}
    for name in scenes:
        cases = [(v, f) for v in args.views or [DEFAULT_VIEWS[name]]
                 for f in (args.faces if name == "million" and args.faces else [None])]
        for n_views, n_faces in cases:
            ws = make_workspace(name, root, n_views, None if n_faces == 1_000_000 else n_faces)
            runs = []
            for _ in range(args.repeat):
                runs.append(run_texturing(ws, shlex.split(args.flags)))
                r, rep = runs[-1], runs[-1]["report"]
                stages = " ".join(f"{k}={v:.2f}" for k, v in rep["seconds"].items())
                print(f"{name}: {rep['faces']} faces, {n_views} photos, {rep['pages']} page(s) of "
                      f"{rep['page_size'][0]}x{rep['page_size'][1]}, texel {rep['texel_size']:.4g}, "
                      f"{rep['texels_painted']} texels painted; wall {r['wall_s']:.2f} s, CPU {r['cpu_s']:.2f} s, "
                      f"peak {r['peak_gb']:.2f} GB; in-process seconds: {stages}", flush=True)
                print(f"{name} rates: {stage_rates(ws, rep)}", flush=True)
            wall = float(np.median([r["wall_s"] for r in runs]))
            peak = max(r["peak_gb"] for r in runs)
            target_s, target_gb = TARGETS[name]
            verdict = "met" if wall < target_s and (target_gb is None or peak < target_gb) else "NOT met"
            default_case = n_views == DEFAULT_VIEWS[name] and n_faces in (None, 1_000_000)
            target = (f"target < {target_s:g} s{f', < {target_gb:g} GB' if target_gb else ''}: {verdict}"
                      if default_case else "not the target's case")
            scaling.setdefault(name, []).append((n_views, rep["faces"], wall, peak))
            line = (f"{name} summary: median wall {wall:.2f} s ({target}), "
                    f"median CPU {float(np.median([r['cpu_s'] for r in runs])):.2f} s, peak {peak:.2f} GB")
            if not args.no_psnr:
                figures = held_out_psnr(name, n_views, runs[-1]["out"], n_faces)
                line += ", held-out PSNR " + " / ".join(f"{p:.2f}" for p in figures) + " dB"
            print(line, flush=True)
            for r in runs:
                shutil.rmtree(r["out"].parent, ignore_errors=True)
    for name, rows in scaling.items():
        if len(rows) > 1:  # memory against photos and faces: flat in photos, linear in faces
            print(f"{name} scaling: " + "; ".join(f"{v} photos, {f} faces: {w:.1f} s, {g:.2f} GB"
                                                  for v, f, w, g in rows), flush=True)
    print(f"# load {start_load:.2f} at the start, {os.getloadavg()[0]:.2f} at the end (1-minute averages; "
          "wall times above about 2 mean other processes shared the cores: compare CPU seconds)", flush=True)


if __name__ == "__main__":
    main()
