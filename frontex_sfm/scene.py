"""The scene to texture: photos with their cameras and a mesh, in one frame.

Camera sources (COLMAP model, ``frontex calibrate`` output, or views built in Python), the photo
checks done before any work, and the optional control-point check all meet here.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .cameras.view import View
from .config.options import CheckOptions
from .errors import FrontexError, InputFileError
from .photos import check_photo_paths, photo_problem  # noqa: F401  (photo_problem: re-exported)
from .texturing.parallel import thread_map
from .progress import log


@dataclass
class Scene:
    """What texturing needs: photos with cameras and a mesh in the same frame.

    Attributes:
        views: photos with their cameras (cam_from_world maps the mesh's frame to each camera).
        vertices: (V, 3) float64 mesh vertices, scene frame and units.
        faces: (F, 3) int64 triangles.
        mesh_path: where the mesh came from (for messages and reports).
        notes: what the loaders found or decided, for the report.
    """

    views: list[View]
    vertices: np.ndarray
    faces: np.ndarray
    mesh_path: Path | None = None
    notes: dict = field(default_factory=dict)


def _check_photos(views: list[View], images_dir: Path | None, strict: bool, source: str,
                  notes: dict | None = None) -> list[View]:
    """Keep the views whose photo exists, is readable and has its camera's size; warn about
    (or, strict, refuse) the others. Done before the run, so view selection never chooses a
    photo that baking then cannot read. Skipped photos go to ``notes["photos_skipped"]``."""
    where = images_dir if images_dir is not None else "the paths recorded by frontex calibrate"
    exists = [v.image_path is not None and Path(v.image_path).is_file() for v in views]
    if not any(exists):
        example = views[0].name if views else "?"
        raise FrontexError(
            f"{source}: none of the {len(views)} photo names of the camera model (e.g. '{example}') "
            f"matches a file in {where}. Give the folder the photos were reconstructed from "
            "with --images (COLMAP image names are relative to it and may contain sub-folders).")
    # libjpeg and zlib release the GIL: the photos are checked on all cores (order kept)
    problems = dict(zip([v.name for v in views], thread_map(photo_problem, views)))
    bad = [name for name, problem in problems.items() if problem is not None]
    if bad:
        lines = "; ".join(f"{name}: {problems[name]}" for name in bad[:5]) + (" ..." if len(bad) > 5 else "")
        if strict:
            raise FrontexError(f"{len(bad)} of the {len(views)} photo(s) of {source} cannot be used "
                               f"({lines}). Fix or add them, or drop --strict to skip them.")
        log.warning("skipping %d of %d photo(s) of %s: %s", len(bad), len(views), source, lines)
        if notes is not None:
            notes["photos_skipped"] = {name: problems[name] for name in bad}
    present = [v for v in views if problems[v.name] is None]
    if not present:
        raise FrontexError(f"{source}: none of the {len(views)} photos can be used ({lines}).")
    return present


def load_scene(*, mesh: str | Path, colmap: str | Path | None = None, images: str | Path | None = None,
               cameras: str | Path | None = None, views: list[View] | None = None,
               strict: bool = False, control: str | Path | None = None,
               check_options: CheckOptions | None = None, allow_photos_outside: bool = False) -> Scene:
    """Load cameras and mesh.

    Args:
        mesh: PLY, OBJ, OFF, STL, GLB/glTF or VRML97 .wrl file.
        colmap: a COLMAP sparse model folder (binary or text).
        images: the photos folder (COLMAP image names are relative to it). For ``cameras``
            it defaults to the image paths that ``frontex calibrate`` recorded.
        cameras: the output folder of ``frontex calibrate`` (a COLMAP model + calibration.json).
        views: already built views (Python API), instead of colmap/cameras.
        strict: fail on a missing photo instead of skipping it.
        control: control points (YAML/CSV as for ``frontex calibrate``). The COLMAP cameras are
            checked against them first (``frontex_sfm.check``); photos that fail are left out
            (or the run stops: ``check_options.on_failed``), and with
            ``check_options.align_to_control`` the cameras are brought into the control points'
            frame, for a mesh that lives in that frame (CAD or survey model). The check's result
            is in ``scene.notes["check"]``.
        check_options: thresholds and the two choices above.
        allow_photos_outside: read photos whose COLMAP image name, or a symlink in the photos
            folder, leads outside ``images`` (refused otherwise: :func:`frontex_sfm.photos.check_photo_paths`).
    """
    from .cameras.colmap_source import load_colmap_views
    from .mesh.load import load_mesh

    notes: dict = {}
    if views is None:
        if (colmap is None) == (cameras is None):
            raise FrontexError("give exactly one camera source: --colmap SPARSE_MODEL or "
                               "--cameras CALIBRATE_OUTPUT.")
        source = Path(colmap if colmap is not None else cameras)
        if cameras is not None and images is None:
            views = _calibrate_output_views(source)
        else:
            if images is None:
                raise FrontexError(f"{source}: give the photos folder with --images.")
            if not Path(images).is_dir():
                raise InputFileError(images, "is not a folder.", "Give the folder that holds the photos.")
            views = load_colmap_views(source, images)
            check_photo_paths(views, Path(images), allow_photos_outside, f"the COLMAP model {source}")
        views = _check_photos(views, Path(images) if images else None, strict, str(source), notes)
    if control is not None:
        model_dir = colmap if colmap is not None else cameras
        views, notes["check"] = _check_against_control(views, model_dir, control, check_options or CheckOptions())
    vertices, faces = load_mesh(mesh)
    notes["inputs"] = {"colmap": colmap, "cameras": cameras, "images": images, "control": control}  # provenance
    return Scene(views=list(views), vertices=vertices, faces=faces, mesh_path=Path(mesh), notes=notes)


def _check_against_control(views: list[View], model_dir, control, options: CheckOptions):
    """Run the control-point check on the model, then drop failed photos and align if asked."""
    from .check import apply_to_views, check

    if model_dir is None:
        raise FrontexError("control points need a COLMAP model (--colmap or --cameras) to check.")
    result = check(model_dir, control, options)
    kept = apply_to_views(views, result, align=options.align_to_control, on_failed=options.on_failed)
    log.info("control-point check: %d photo(s) ok or suspicious, %d failed%s", len(kept),
             len(views) - len(kept), "; cameras brought into the control frame" if options.align_to_control else "")
    return kept, result


def _calibrate_output_views(folder: Path) -> list[View]:
    """Views of a ``frontex calibrate`` output folder, with the photo paths it recorded."""
    from .cameras.colmap_source import load_colmap_views

    views = load_colmap_views(folder, None)
    report = folder / "calibration.json"
    paths = {}
    if report.is_file():
        data = json.loads(report.read_text())
        # The images folder the COLMAP names are relative to (recorded since issue 10).
        root = Path(data["images"]) if data.get("images") else None
        for photo in data.get("photos", []):
            name = photo.get("name")
            if root is not None and name and (root / name).is_file():
                paths[name] = root / name
            elif photo.get("image_path"):
                paths[name] = _recorded_path(Path(photo["image_path"]), folder)
    for v in views:
        v.image_path = paths.get(v.name)
    if not any(p is not None for p in paths.values()):
        raise FrontexError(f"{folder}: calibrate output records no photo files; give the photos folder with --images.")
    return views


def _recorded_path(path: Path, folder: Path) -> Path:
    """A photo path recorded by ``frontex calibrate``. A relative one was relative to the
    working folder of that run, which may not be this one: it is tried as given, then
    relative to the calibrate output folder and its parent (where it usually sits)."""
    if path.is_absolute() or path.is_file():
        return path
    for base in (folder, folder.parent):
        if (base / path).is_file():
            return base / path
    return path
