"""``frontex demo``: texture the built-in sample scene and say where to look.

The sample is generated, not shipped: a low-poly building with a known procedural facade
texture, photographed by 10 cameras of 1280 x 960 (some facades at 60-75 degrees), written as a
COLMAP workspace (``OUT/workspace``), then textured exactly as ``frontex colmap`` would.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path

from ..progress import log
from ._texturing import add_texturing_flags, run_texturing

MARKER = ".frontex-demo-v1"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("-o", "--output", metavar="OUT", default="frontex_demo",
                        help="folder for the sample workspace and the results (default: ./frontex_demo)")
    parser.add_argument("--regenerate", action="store_true", help="render the sample photos again")
    add_texturing_flags(parser)


def ensure_demo_workspace(folder: Path, regenerate: bool = False) -> Path:
    """Write the sample COLMAP workspace into ``folder`` unless it is already there."""
    from ..synthetic import demo_scene, write_colmap_workspace

    if (folder / MARKER).is_file() and not regenerate:
        log.info("sample workspace: %s (already there)", folder)
        return folder
    log.info("rendering the sample scene's photos into %s ...", folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}."))
    try:
        write_colmap_workspace(demo_scene(), tmp)
        (tmp / MARKER).write_text("frontex demo sample workspace\n")
        if folder.exists():
            shutil.rmtree(folder)
        tmp.rename(folder)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return folder


def main(args: argparse.Namespace) -> int:
    from ..pipeline import check_output_dir, load_scene

    out = check_output_dir(Path(args.output))
    ws = ensure_demo_workspace(out / "workspace", args.regenerate)
    scene = load_scene(mesh=ws / "meshed-poisson.ply", colmap=ws / "sparse" / "0", images=ws / "images")
    result_dir = out / "textured"
    code = run_texturing(scene, args, result_dir)
    log.info("")
    log.info("Look at %s/%s.glb in any glTF viewer (Blender, MeshLab, a web glTF viewer), "
             "%s/%s.obj in MeshLab or Blender, %s/%s.wrl in a VRML viewer; the atlas pages are the "
             "PNG files beside them and report.json has the figures.",
             result_dir, args.name, result_dir, args.name, result_dir, args.name)
    return code
