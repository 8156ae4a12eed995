"""``frontex demo``: texture the built-in sample scene and say where to look.

The sample is generated, not shipped: a low-poly building with a known procedural facade
texture, photographed by 10 cameras of 1280 x 960 (some facades at 60-75 degrees), written as a
COLMAP workspace (``OUT/workspace``), then textured exactly as ``frontex colmap`` would.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from ..progress import log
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
    log.info("rendering the sample scene's photos into %s ...", folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = make_temp_dir(folder.parent, f".{folder.name}.")  # the umask's mode, not mkdtemp's 0700
    try:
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

    validate_flags(args)
    out = Path(args.output)
    # the sample workspace is replaced as a whole when (re)rendered: only one frontex wrote
    prepare_output(out / "workspace", overwrite=args.overwrite, marker_names=(MARKER, MARKER_NAME))
    # a demo folder of an older frontex (no markers yet) is still the demo's own
    preflight(args, out / "textured", {"workspace": out / "workspace"},
              overwrite=args.overwrite or (out / "workspace" / MARKER).is_file())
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
