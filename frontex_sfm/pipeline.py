"""The one texturing pipeline that the CLI, the batch runner and the Python API all call.

cameras -> (check against control points) -> visibility -> view selection -> atlas -> baking -> export
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .texturing.atlas import auto_texel_size, build_atlas
from .texturing.baking import bake
from .cameras.view import View
from .config.options import CheckOptions, ExportOptions, TextureOptions
from .errors import FrontexError, InputFileError
from .mesh.clean import check_mesh, face_areas_normals
from .progress import StageTimer, log
from .texturing.seams import seam_steps
from .textured_mesh import TexturedMesh
from .texturing.view_selection import select_views
from .texturing.visibility import RayCaster, render_depth

MIN_SEEN_FRACTION = 0.05  # below this share of faces seen, the mesh is probably in another frame
MIN_COVERAGE = 0.005  # ... or when it covers less than this share of every photo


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


def photo_problem(view: View) -> str | None:
    """Why a view's photo cannot be used (missing, unreadable, wrong size), or None.

    Reads the image header only (Pillow), so checking every photo before the run is cheap;
    formats Pillow does not know are decoded with OpenCV instead. The size is the stored one
    (EXIF orientation ignored, as COLMAP and :func:`frontex_sfm.texturing.baking.read_photo` do).
    """
    path = view.image_path
    if path is None:
        return "no photo file is known for it"
    path = Path(path)
    if not path.is_file():
        return f"{path} not found" if not path.exists() else f"{path} is not a file"
    try:
        from PIL import Image, UnidentifiedImageError

        with Image.open(path) as image:
            width, height = image.size
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError):
        import cv2

        image = cv2.imread(str(path), cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION)
        if image is None:
            return f"{path} could not be read as an image"
        height, width = image.shape[:2]
    if (width, height) != (view.width, view.height):
        return (f"{path} is {width}x{height} pixels but its camera says {view.width}x{view.height} "
                "(use the photos the cameras were computed from; for COLMAP's undistorted "
                "workspace: dense/0/images)")
    return None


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
    problems = {v.name: photo_problem(v) for v in views}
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
               check_options: CheckOptions | None = None) -> Scene:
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
        views = _check_photos(views, Path(images) if images else None, strict, str(source), notes)
    if control is not None:
        model_dir = colmap if colmap is not None else cameras
        views, notes["check"] = _check_against_control(views, model_dir, control, check_options or CheckOptions())
    vertices, faces = load_mesh(mesh)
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
        for photo in data.get("photos", []):
            if photo.get("image_path"):
                paths[photo.get("name")] = _recorded_path(Path(photo["image_path"]), folder)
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


def texture(scene: Scene, options: TextureOptions | None = None, **overrides) -> TexturedMesh:
    """Texture the scene's mesh from its photos.

    Args:
        scene: from :func:`load_scene` (or built by hand).
        options: TextureOptions; keyword overrides update it (``texel_size=0.01``).

    Returns:
        TexturedMesh whose ``report`` holds the figures of the run (faces, charts, pages, texel
        size, unseen faces and texels, seconds per stage, chosen photo per face).
    """
    options = (options or TextureOptions()).model_copy(update=overrides)
    options = TextureOptions.model_validate(options.model_dump())
    timer = StageTimer()
    start = time.perf_counter()
    views = scene.views
    if not views:
        raise FrontexError("no photos to texture from.")
    vertices = np.asarray(scene.vertices, dtype=np.float64)
    with timer.stage("mesh check"):
        mesh_check = check_mesh(vertices, scene.faces, str(scene.mesh_path or "mesh"))
        finite = np.isfinite(vertices).all(axis=1)
        if not finite.all() and finite.any():
            # Only faces without them are textured, but whole-array steps (the ray caster's
            # centring, bounds) would turn NaN: park them on the mean of the others.
            vertices = np.where(finite[:, None], vertices, vertices[finite].mean(axis=0))
        kept = np.flatnonzero(mesh_check.keep)
        faces = np.asarray(scene.faces, dtype=np.int64)[kept]
        areas, normals = face_areas_normals(vertices, faces)
        summary = mesh_check.summary()
        dropped = summary["nan_faces"] + summary["degenerate_faces"] + summary["duplicate_faces"]
        if dropped:
            log.warning("mesh: %d faces not textured (%d with NaN vertices, %d of zero area, %d duplicates)",
                        dropped, summary["nan_faces"], summary["degenerate_faces"], summary["duplicate_faces"])
        if summary["non_manifold_edges"]:
            log.warning("mesh: %d non-manifold edges (textured anyway)", summary["non_manifold_edges"])
    with timer.stage("visibility"):
        caster = RayCaster(vertices, faces)
        depth_maps = []
        for i, view in enumerate(views):
            depth_maps.append(render_depth(caster, view, options.visibility_resolution))
            log.info("  depth map %d/%d: %s", i + 1, len(views), view.name)
    with timer.stage("view selection"):
        candidates = select_views(views, depth_maps, vertices, faces, normals, areas,
                                  score=options.score, min_angle_cos=options.min_angle_cos,
                                  depth_tolerance=options.depth_tolerance)
        seen = candidates.best >= 0
        _check_frame(seen, depth_maps, scene.mesh_path)
    with timer.stage("seams"):
        candidates, correction, seams_report = seam_steps(views, depth_maps, vertices, faces, areas, candidates,
                                                          options)
    with timer.stage("atlas"):
        if options.texel_size == "auto":
            texel_size = auto_texel_size(areas, candidates.pixels_per_unit[:, 0],
                                         options.max_page_size, options.max_pages)
        else:
            texel_size = float(options.texel_size)
        atlas = build_atlas(vertices, faces, normals, areas, candidates.best, texel_size=texel_size,
                            max_page_size=options.max_page_size, gutter=options.gutter,
                            strategy=options.chart_strategy, xatlas_max_faces=options.xatlas_max_faces)
        log.info("atlas: %d charts on %d page(s) of %dx%d, %.4g units per texel (%s)", atlas.num_charts,
                 len(atlas.page_sizes), *atlas.page_sizes[0], texel_size, atlas.strategy)
    with timer.stage("baking"):
        blend = None
        if options.seam_blending:
            from .texturing.seam_blending import SeamBlend

            blend = SeamBlend(vertices, faces, candidates.best, len(views), texel_size,
                              rings=options.seam_blend_rings, depth_tolerance=options.depth_tolerance)
        baked = bake(vertices, faces, atlas, candidates, views, depth_maps,
                     depth_tolerance=options.depth_tolerance, strict=options.strict,
                     correction=correction, blend=blend)
        if blend is not None:
            seams_report["seam_vertices_blended"] = blend.vertices_blended
            seams_report["seam_offset_mean"] = round(blend.mean_offset, 3)
    total = time.perf_counter() - start
    report = {
        "faces": int(len(scene.faces)),
        "faces_textured": int(len(faces)),
        "mesh": summary,
        "photos": [v.name for v in views],
        "photos_skipped": sorted(scene.notes.get("photos_skipped", {})) + baked.skipped_photos,
        "charts": atlas.num_charts,
        "chart_strategy": atlas.strategy,
        "pages": len(atlas.page_sizes),
        "page_size": list(atlas.page_sizes[0]),
        "texel_size": texel_size,
        "faces_unseen": int((~seen).sum()),
        "texels_painted": baked.texels_painted,
        "texels_unseen": baked.texels_unseen,
        "texels_fallback": baked.texels_fallback,
        "texels_per_photo": {v.name: int(n) for v, n in zip(views, baked.texels_per_view)},
        "seconds": {k: round(s, 3) for k, s in timer.seconds.items()} | {"total": round(total, 3)},
        "view_per_face": _view_per_face(len(scene.faces), kept, candidates.best),
        "seams": seams_report,
    }
    if "check" in scene.notes:
        result = scene.notes["check"]
        report["check"] = {"failed": list(result.failed), "outliers": list(result.outliers),
                           "scale": float(result.sim3.scale)}
    if report["faces_unseen"]:
        log.warning("%d face(s) are seen by no photo; their texels are filled from their neighbours",
                    report["faces_unseen"])
    full_face_page = atlas.face_page
    return TexturedMesh(
        vertices=vertices[atlas.vertex_source],
        faces=atlas.atlas_faces,
        uvs=atlas.vertex_uvs(),
        face_page=full_face_page,
        pages=baked.pages,
        source_vertex=atlas.vertex_source,
        report=report,
    )


def _check_frame(seen: np.ndarray, depth_maps: list, mesh_path: Path | None) -> None:
    """Stop when no photo sees the mesh; warn when the mesh is probably in another frame.

    Two signs of a mesh in another frame or unit than the cameras: almost no face is seen, or
    the mesh covers almost nothing of every photo (a mesh in millimetres for cameras in metres
    is seen whole, as a speck). Coverage is the share of depth-map pixels that hit the mesh.
    """
    coverage = max(float(np.isfinite(d.depth).mean()) for d in depth_maps)
    name = mesh_path or "the mesh"
    fix = ("Check that the mesh was made from these cameras' reconstruction, or bring the cameras "
           "into the mesh's frame with control points (frontex texture ... --control FILE "
           "--align-to-control, or frontex check --colmap SPARSE --control FILE --write-aligned OUT).")
    if not seen.any():
        raise FrontexError(f"{name}: no photo sees any of its {len(seen)} faces: the mesh and the cameras "
                           f"are probably in different frames. {fix}")
    if seen.mean() < MIN_SEEN_FRACTION or coverage < MIN_COVERAGE:
        log.warning("%s: only %d of %d faces are seen by any photo and the mesh covers at most %.2g%% of a "
                    "photo: the mesh and the cameras are probably in different frames or units. %s",
                    name, int(seen.sum()), len(seen), 100 * coverage, fix)


def _view_per_face(n_faces: int, kept: np.ndarray, best: np.ndarray) -> list[int]:
    """Chosen photo index per input face, -1 for faces no photo sees or not textured."""
    out = np.full(n_faces, -1, dtype=np.int64)
    out[kept] = best
    return out.tolist()


def summary_lines(report: dict) -> list[str]:
    """The end-of-run summary as lines of text."""
    s = report["seconds"]
    stages = ", ".join(f"{k} {v:.2f} s" for k, v in s.items() if k != "total")
    skipped = report.get("photos_skipped") or []
    photos = []
    if skipped:  # skipped before the run (not in report["photos"]) or while baking (in it)
        used = len(report["photos"]) - len(set(skipped) & set(report["photos"]))
        names = ", ".join(skipped[:5]) + (" ..." if len(skipped) > 5 else "")
        photos = [f"photos: {used} used, {len(skipped)} skipped ({names})"]
    return photos + [
        f"faces: {report['faces']} ({report['faces_textured']} textured, {report['faces_unseen']} seen by no photo)",
        f"atlas: {report['charts']} charts ({report['chart_strategy']}), {report['pages']} page(s) of "
        f"{report['page_size'][0]}x{report['page_size'][1]}, texel size {report['texel_size']:.4g} units",
        f"texels: {report['texels_painted']} painted, {report['texels_unseen']} seen by no photo (filled), "
        f"{report['texels_fallback']} from a second-best photo where the best was hidden",
        f"time: {s['total']:.2f} s ({stages})",
    ]


def check_output_dir(output_dir: str | Path) -> Path:
    """Refuse, before any work, an output folder that cannot be made or written.

    Nothing is created here: the nearest existing folder on the way must be a writable folder.
    """
    output_dir = Path(output_dir)
    probe = output_dir
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        what = "is a file" if probe == output_dir else f"cannot be made: {probe} is a file"
        raise FrontexError(f"output folder {output_dir} {what}. Choose another -o/--output.")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise FrontexError(f"output folder {output_dir} cannot be written: no write permission on {probe}. "
                           "Choose another -o/--output.")
    return output_dir


def write_outputs(mesh: TexturedMesh, output_dir: str | Path, export: ExportOptions | None = None,
                  basename: str = "model", timings: bool = False) -> list[Path]:
    """Write the model in every requested format plus report.json into output_dir.

    All files are first written into a temporary folder inside output_dir and moved into place
    only when every one of them is complete, so a failure leaves no partial model (files of an
    earlier run of the same names stay as they were until then). report.json holds the figures
    of the run but not the seconds per stage unless ``timings``: the same input and options then
    give the same bytes in every file.
    """
    export = export or ExportOptions()
    output_dir = check_output_dir(output_dir)
    created = not output_dir.exists()
    try:
        output_dir.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(dir=output_dir, prefix=".frontex-partial-"))
    except OSError as exc:
        raise FrontexError(f"output folder {output_dir} cannot be written ({exc.strerror}). "
                           "Choose another -o/--output.") from None
    done = False
    try:
        listed: list[Path] = []
        for fmt in export.formats:
            listed += mesh.save(staging / f"{basename}.{fmt}", image_format=export.image_format,
                                jpeg_quality=export.jpeg_quality, y_up=export.y_up, unlit=export.unlit)
        report = mesh.report if timings else {k: v for k, v in mesh.report.items() if k != "seconds"}
        write_json_atomic(staging / "report.json", report)
        listed.append(staging / "report.json")
        # The temporary files are 0600 (mkstemp); give them what a plain new file would get.
        probe = staging / ".mode"
        probe.touch()
        mode = probe.stat().st_mode & 0o777
        probe.unlink()
        names = list(dict.fromkeys([p.name for p in listed] + sorted(os.listdir(staging))))
        for name in names:
            os.chmod(staging / name, mode)
        for name in names:
            os.replace(staging / name, output_dir / name)
        done = True
    except OSError as exc:
        raise FrontexError(f"output folder {output_dir}: writing the model failed ({exc}); no model "
                           "file was written. Free some space or choose another -o/--output.") from None
    finally:
        shutil.rmtree(staging, ignore_errors=True)
        if not done and created:
            try:
                output_dir.rmdir()
            except OSError:
                pass
    return [output_dir / name for name in names]


def write_json_atomic(path: Path, data) -> None:
    """Write JSON through a temporary file in the same folder, then rename (no half-written file)."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(data, fh, indent=1, sort_keys=False)
            fh.write("\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
