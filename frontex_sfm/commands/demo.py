"""``frontex demo``: texture the built-in sample scene and say where to look.

The sample is generated, not shipped: a low-poly building with a known procedural facade
texture, photographed by 10 cameras of 1280 x 960 (some facades at 60-75 degrees), written as a
COLMAP workspace (``OUT/workspace``), then textured exactly as ``frontex colmap`` would.
"""

from __future__ import annotations

import argparse
import shutil
import time
from pathlib import Path

from ..progress import StageTimer, log
from ._texturing import add_texturing_flags, preflight, run_texturing, validate_flags

MARKER = ".frontex-demo-v1"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("-o", "--output", metavar="OUT", default="frontex_demo",
                        help="folder for the sample workspace and the results (default: ./frontex_demo)")
    parser.add_argument("--regenerate", action="store_true", help="render the sample photos again")
    add_texturing_flags(parser)


def ensure_demo_workspace(folder: Path, regenerate: bool = False) -> Path:
    """Write the sample COLMAP workspace into ``folder`` unless it is already there."""
    from ..files import make_temp_dir
    from ..outputs import write_marker
    from ..synthetic import demo_scene, write_colmap_workspace

    if (folder / MARKER).is_file() and not regenerate:
        log.info("sample workspace: %s (already there)", folder)
        return folder
    log.info("rendering the sample scene's 10 photos (1280 x 960, ray cast from the true texture) into %s",
             folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = make_temp_dir(folder.parent, f".{folder.name}.")  # the umask's mode, not mkdtemp's 0700
    try:
        with StageTimer().stage("sample photos"):
            write_colmap_workspace(demo_scene(), tmp)
        (tmp / MARKER).write_text("frontex demo sample workspace\n")
        write_marker(tmp)
        if folder.exists():
            shutil.rmtree(folder)
        tmp.rename(folder)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return folder


def main(args: argparse.Namespace) -> int:
    from ..outputs import MARKER_NAME, prepare_output
    from ..pipeline import load_scene

    start = time.perf_counter()
    validate_flags(args)
    out = Path(args.output)
    # the sample workspace is replaced as a whole when (re)rendered: only one frontex wrote
    prepare_output(out / "workspace", overwrite=args.overwrite, marker_names=(MARKER, MARKER_NAME))
    # a demo folder of an older frontex (no markers yet) is still the demo's own
    preflight(args, out / "textured", {"workspace": out / "workspace"},
              overwrite=args.overwrite or (out / "workspace" / MARKER).is_file())
    rendered = args.regenerate or not (out / "workspace" / MARKER).is_file()
    ws = ensure_demo_workspace(out / "workspace", args.regenerate)
    rendering = time.perf_counter() - start
    scene = load_scene(mesh=ws / "meshed-poisson.ply", colmap=ws / "sparse" / "0", images=ws / "images")
    result_dir = out / "textured"
    if getattr(args, "ExportOptions.preview", None) is None:
        setattr(args, "ExportOptions.preview", True)  # the demo writes preview.png unless --no-preview
    code = run_texturing(scene, args, result_dir)
    total = time.perf_counter() - start
    if rendered:
        log.info("demo: %.1f s in all (%.1f s rendering the sample photos, %.1f s texturing and writing)",
                 total, rendering, total - rendering)
    else:
        log.info("demo: %.1f s in all (the sample photos were already there)", total)
    log.info("")
    formats = getattr(args, "ExportOptions.formats", None) or ["glb", "wrl", "obj"]
    model = lambda ext: f"{result_dir}/{args.name}.{ext}"  # noqa: E731
    log.info("Open %s in a web browser: renders of the textured model beside the photos, the areas no photo saw, "
             "the atlas and the figures (report.json has them too).", result_dir / "report.html")
    if (result_dir / "preview.png").is_file():
        log.info("%s is a picture of the textured model.", result_dir / "preview.png")
    if "glb" in formats:
        log.info("Open %s in any glTF viewer (Blender, three.js, a web glTF viewer): it stands upright.", model("glb"))
    others = [f"{model(ext)}" for ext in ("obj", "wrl") if ext in formats]
    if others:
        log.info("%s keep the scene's frame, +Z up: readers that take +Y as up (Blender's OBJ importer, "
                 "VRML viewers) show them lying down unless you add --up z, which rotates their vertices. "
                 "The atlas pages are the PNG files beside them.", " and ".join(others))
    return code
