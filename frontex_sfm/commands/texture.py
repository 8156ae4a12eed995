"""``frontex texture``: texture a mesh from calibrated photos."""

from __future__ import annotations

import argparse
from pathlib import Path

from ._texturing import add_texturing_flags, preflight, run_texturing, scene_arguments


def add_arguments(parser: argparse.ArgumentParser) -> None:
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--colmap", metavar="SPARSE", help="COLMAP sparse model folder (e.g. WORKSPACE/sparse/0)")
    src.add_argument("--cameras", metavar="CALIB_DIR", help="output folder of frontex calibrate")
    parser.add_argument("--images", metavar="DIR", help="photos folder (COLMAP image names are relative to it)")
    parser.add_argument("--mesh", metavar="MESH", required=True,
                        help="triangle mesh in the cameras' frame: PLY, OBJ, OFF, STL, GLB/glTF or VRML97 .wrl")
    parser.add_argument("-o", "--output", metavar="OUT", required=True, help="output folder")
    add_texturing_flags(parser)


def main(args: argparse.Namespace) -> int:
    from ..pipeline import load_scene

    preflight(args, Path(args.output), {"mesh": args.mesh, "photos folder": args.images,
                                        "COLMAP model": args.colmap, "calibrate output": args.cameras})
    scene = load_scene(mesh=args.mesh, colmap=args.colmap, cameras=args.cameras, images=args.images,
                       **scene_arguments(args))
    return run_texturing(scene, args, Path(args.output))
