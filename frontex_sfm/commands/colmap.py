"""``frontex colmap WORKSPACE``: texture a COLMAP workspace, finding its layout itself.

Layouts understood (each part overridable by a flag):

* distorted: ``WORKSPACE/sparse/N`` (or ``WORKSPACE/sparse``) with the original photos in
  ``WORKSPACE/images``; every COLMAP camera model, lens distortion handled exactly.
* undistorted: ``WORKSPACE/dense/0`` (or ``WORKSPACE/dense``, or WORKSPACE itself) with
  ``images/`` and ``sparse/``, as written by ``colmap image_undistorter``.

With ``--layout auto`` (default) the original photos are used when they are there (no
resampling by the undistorter, every pixel kept), else the undistorted ones. The mesh is the first
of ``meshed-poisson.ply``, ``meshed-delaunay.ply`` found in the dense folder, then in WORKSPACE.
Output goes to ``WORKSPACE/frontex`` unless ``-o`` says otherwise; nothing else in the workspace is touched.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

from ..errors import FrontexError
from ..progress import log
from ._texturing import add_texturing_flags, preflight, run_texturing, scene_arguments, validate_flags

MESH_NAMES = ("meshed-poisson.ply", "meshed-delaunay.ply", "mesh.ply", "meshed-poisson.obj", "mesh.obj")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("workspace", metavar="WORKSPACE", help="COLMAP workspace folder")
    parser.add_argument("-o", "--output", metavar="OUT", help="output folder (default: WORKSPACE/frontex)")
    parser.add_argument("--layout", choices=["auto", "distorted", "undistorted"], default="auto",
                        help="which photos to use (default: auto, the originals when present)")
    parser.add_argument("--sparse", metavar="DIR", help="sparse model folder (overrides the search)")
    parser.add_argument("--images", metavar="DIR", help="photos folder (overrides the search)")
    parser.add_argument("--mesh", metavar="MESH", help="mesh file (overrides the search)")
    add_texturing_flags(parser)


@dataclass
class WorkspaceLayout:
    """What was found in a COLMAP workspace."""

    sparse: Path
    images: Path
    mesh: Path
    layout: str


def _is_model(folder: Path) -> bool:
    return any((folder / f"cameras{ext}").is_file() and (folder / f"images{ext}").is_file() for ext in (".bin", ".txt"))


def _sparse_models(folder: Path) -> list[Path]:
    """Model folders in ``folder`` (itself, or its numbered sub-folders), largest first."""
    if _is_model(folder):
        return [folder]
    subs = sorted((p for p in folder.iterdir() if p.is_dir() and _is_model(p)), key=lambda p: p.name) if folder.is_dir() else []
    if len(subs) > 1:
        from ..cameras.colmap_source import read_reconstruction

        sizes = {p: read_reconstruction(p).num_reg_images() for p in subs}
        subs.sort(key=lambda p: -sizes[p])
        log.info("several sparse models: %s; using %s (most registered photos)",
                 ", ".join(f"{p.name} ({sizes[p]})" for p in subs), subs[0].name)
    return subs


def _dense_folders(ws: Path) -> list[Path]:
    cands = [ws / "dense" / "0", ws / "dense", ws]
    return [d for d in cands if (d / "images").is_dir() and (d / "sparse").is_dir() and _sparse_models(d / "sparse")]


def find_layout(ws: Path, layout: str = "auto", sparse: str | None = None, images: str | None = None,
                mesh: str | None = None) -> WorkspaceLayout:
    """Find the sparse model, photos and mesh of a COLMAP workspace (see module docstring)."""
    if not ws.is_dir():
        raise FrontexError(f"{ws}: not a folder. Give the COLMAP workspace (the folder with sparse/ and images/).")
    dense = _dense_folders(ws)
    distorted_models = _sparse_models(ws / "sparse") if (ws / "sparse").is_dir() else []
    # The original photos often live outside the workspace (colmap --image_path): --images
    # (or --sparse) then completes the distorted layout.
    has_distorted = (bool(distorted_models) or bool(sparse)) and (Path(images) if images else ws / "images").is_dir()
    chosen = layout
    if layout == "auto":
        chosen = "distorted" if has_distorted else ("undistorted" if dense else "none")
    if chosen == "distorted":
        if not has_distorted and not (sparse and images):
            raise FrontexError(f"{ws}: no sparse model in sparse/ or sparse/N with photos in images/. "
                               "Give --sparse and --images, or use --layout undistorted.")
        found_sparse = distorted_models[0] if distorted_models else None
        found_images = ws / "images"
    elif chosen == "undistorted":
        if not dense and not (sparse and images):
            raise FrontexError(f"{ws}: no undistorted workspace (dense/0 with images/ and sparse/). "
                               "Run colmap image_undistorter, or use --layout distorted.")
        found_sparse = _sparse_models(dense[0] / "sparse")[0] if dense else None
        found_images = dense[0] / "images" if dense else None
    else:
        raise FrontexError(f"{ws}: found neither sparse/ + images/ nor dense/0 with images/ and sparse/. "
                           "Is this a COLMAP workspace? Name the parts with --sparse, --images and --mesh.")
    mesh_path = Path(mesh) if mesh else None
    if mesh_path is None:
        for folder in dense + [ws]:
            for name in MESH_NAMES:
                if (folder / name).is_file():
                    mesh_path = folder / name
                    break
            if mesh_path:
                break
    if mesh_path is None:
        raise FrontexError(f"{ws}: no mesh found ({', '.join(MESH_NAMES)} in dense/0 or the workspace). "
                           "Mesh the reconstruction (colmap poisson_mesher / delaunay_mesher) or give --mesh.")
    return WorkspaceLayout(sparse=Path(sparse) if sparse else found_sparse,
                           images=Path(images) if images else found_images, mesh=mesh_path, layout=chosen)


def main(args: argparse.Namespace) -> int:
    from ..pipeline import load_scene

    ws = Path(args.workspace)
    validate_flags(args)
    found = find_layout(ws, args.layout, args.sparse, args.images, args.mesh)
    log.info("COLMAP workspace %s (%s layout): model %s, photos %s, mesh %s",
             ws, found.layout, found.sparse, found.images, found.mesh)
    output = Path(args.output) if args.output else ws / "frontex"
    preflight(args, output, {"workspace": ws, "COLMAP model": found.sparse, "photos folder": found.images,
                             "mesh": found.mesh})
    scene = load_scene(mesh=found.mesh, colmap=found.sparse, images=found.images,
                       **scene_arguments(args))
    return run_texturing(scene, args, output)
