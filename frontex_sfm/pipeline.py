"""The one texturing pipeline that the CLI, the batch runner and the Python API all call.

cameras -> (check against control points) -> visibility -> view selection -> seams -> atlas
-> baking -> export. The steps live in :mod:`frontex_sfm.texturing`; loading the scene in
:mod:`frontex_sfm.scene`, writing the files in :mod:`frontex_sfm.outputs`.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .cameras.up import estimate_up
from .config.options import TextureOptions
from .errors import FrontexError
from .mesh.clean import check_mesh, require_faces
from .outputs import check_output_dir, write_json_atomic, write_outputs
from .photos import keeping_decodes
from .progress import StageTimer, log
from .report.evidence import TexturingEvidence
from .report.provenance import provenance
from .scene import Scene, load_scene
from .texturing import xatlas_process
from .texturing.atlas import build_atlas, uses_xatlas
from .texturing.baking import bake
from .texturing.density import plan_density
from .texturing.seams import seam_steps
from .texturing.view_selection import select_views
from .texturing.visibility import DepthRenderer, caster_for, render_depth_maps, start_caster_build
from .textured_mesh import TexturedMesh

__all__ = ["Scene", "load_scene", "texture", "summary_lines", "check_output_dir", "write_outputs",
           "write_json_atomic"]

MIN_SEEN_FRACTION = 0.05  # below this share of faces seen, the mesh is probably in another frame
MIN_COVERAGE = 0.005  # ... or when it covers less than this share of every photo


@keeping_decodes  # the seam steps' full-size decodes go on to baking (photos.DecodeKeeper)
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
        # The depth maps' Embree tree builds on a thread during the check (used if it keeps every face).
        caster_build = start_caster_build(vertices, scene.faces, views, options.visibility_resolution,
                                          threads=options.threads)
        mesh_check = check_mesh(vertices, scene.faces, str(scene.mesh_path or "mesh"))
        require_faces(mesh_check, str(scene.mesh_path or "the mesh"))
        finite = np.isfinite(vertices).all(axis=1)
        if not finite.all() and finite.any():
            # Only faces without them are textured, but whole-array steps (the ray caster's
            # centring, bounds) would turn NaN: park them on the mean of the others.
            vertices = np.where(finite[:, None], vertices, vertices[finite].mean(axis=0))
        kept = np.flatnonzero(mesh_check.keep)
        faces = np.asarray(scene.faces, dtype=np.int64)[kept]
        # The check computed them for all faces (the kept ones have finite vertices).
        areas, normals = mesh_check.areas[kept], mesh_check.normals[kept]
        summary = mesh_check.summary()
        dropped = summary["nan_faces"] + summary["degenerate_faces"] + summary["duplicate_faces"]
        if dropped:
            log.warning("mesh: %d faces not textured (%d with NaN vertices, %d of zero area, %d duplicates)",
                        dropped, summary["nan_faces"], summary["degenerate_faces"], summary["duplicate_faces"])
        if summary["non_manifold_edges"]:
            log.warning("mesh: %d non-manifold edges (textured anyway)", summary["non_manifold_edges"])
    # xatlas runs in a child process: its interpreter starts while the stages before the atlas run.
    xatlas_child = (xatlas_process.start() if uses_xatlas(len(faces), options.chart_strategy, options.xatlas_max_faces)
                    else None)
    with timer.stage("visibility"):
        depth_renderer = DepthRenderer(vertices, faces, caster=caster_for(caster_build, faces))
        depth_maps = render_depth_maps(vertices, faces, views, options.visibility_resolution,
                                       threads=options.threads, renderer=depth_renderer)
    with timer.stage("view selection"):
        candidates = select_views(views, depth_maps, vertices, faces, normals, areas,
                                  score=options.score, min_angle_cos=options.min_angle_cos,
                                  depth_tolerance=options.depth_tolerance, threads=options.threads)
        seen = candidates.best >= 0
        _check_frame(seen, depth_maps, scene.mesh_path)
    with timer.stage("seams"):
        candidates, correction, seams_report = seam_steps(views, depth_maps, vertices, faces, areas, candidates,
                                                          options)
    with timer.stage("atlas"):
        density = plan_density(views, vertices, faces, normals, areas, candidates.best,
                               texel_size=options.texel_size, max_page_size=options.max_page_size,
                               max_pages=options.max_pages, threads=options.threads)
        texel_size = density.texel_size
        atlas = build_atlas(vertices, faces, normals, areas, candidates.best,
                            texels_per_unit=density.texels_per_unit, texel_size=texel_size,
                            max_page_size=options.max_page_size, gutter=options.gutter,
                            strategy=options.chart_strategy, xatlas_max_faces=options.xatlas_max_faces,
                            charts=density.charts, xatlas_child=xatlas_child)
        log.info("atlas: %d charts on %d page(s) of %dx%d, %.4g-%.4g units per texel (%s)", atlas.num_charts,
                 len(atlas.page_sizes), *atlas.page_sizes[0], *density.texel_size_range, atlas.strategy)
    with timer.stage("baking"):
        blend = None
        if options.seam_blending:
            from .texturing.seam_blending import SeamBlend

            blend = SeamBlend(vertices, faces, candidates.best, len(views), texel_size,
                              rings=options.seam_blend_rings, depth_tolerance=options.depth_tolerance)
        baked = bake(vertices, faces, atlas, candidates, views, depth_maps,
                     depth_tolerance=options.depth_tolerance, strict=options.strict,
                     correction=correction, blend=blend, min_angle_cos=options.min_angle_cos,
                     threads=options.threads, unseen_fill=options.unseen_fill,
                     unseen_colour=tuple(options.unseen_colour))
        if blend is not None:
            seams_report["seam_vertices_blended"] = blend.vertices_blended
            seams_report["seam_offset_mean"] = round(blend.mean_offset, 3)
    total = time.perf_counter() - start
    names = [v.name for v in views]
    left_out = dict(scene.notes.get("photos_skipped", {}))
    if "check" in scene.notes:
        left_out |= {name: "failed the control-point check" for name in scene.notes["check"].failed
                     if name not in names}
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
        "texels_silhouette": baked.texels_silhouette,
        "texel_density": density.report(),
        "unseen_area": round(baked.unseen_area, 6),
        "unseen_share": round(baked.unseen_area / max(float(areas.sum()), 1e-300), 6),
        "texels_per_photo": {v.name: int(n) for v, n in zip(views, baked.texels_per_view)},
        "seconds": {k: round(s, 3) for k, s in timer.seconds.items()} | {"total": round(total, 3)},
        "view_per_face": _view_per_face(len(scene.faces), kept, candidates.best),
        "photo_per_face": _photo_per_face(len(scene.faces), kept, candidates.best, names),
        "photos_left_out": left_out,
        "seams": seams_report,
        "provenance": provenance(scene.mesh_path, views, options, scene.notes.get("inputs")),
    }
    if "check" in scene.notes:
        result = scene.notes["check"]
        report["check"] = {"failed": list(result.failed), "outliers": list(result.outliers),
                           "scale": float(result.sim3.scale)}
    if report["faces_unseen"]:
        log.warning("%d face(s) are seen by no photo; their texels are filled from their neighbours",
                    report["faces_unseen"])
    full_face_page = atlas.face_page
    evidence = TexturingEvidence(views=list(views), depth_maps=depth_maps, candidates=candidates.view,
                                 caster=depth_renderer.built_ray_caster, depth_tolerance=options.depth_tolerance, threads=options.threads,
                                 peak_bytes=dict(timer.peak_bytes), photo_notes=left_out)
    return TexturedMesh(
        vertices=vertices[atlas.vertex_source],
        faces=atlas.atlas_faces,
        uvs=atlas.vertex_uvs(),
        face_page=full_face_page,
        pages=baked.pages,
        source_vertex=atlas.vertex_source,
        report=report,
        up_estimate=estimate_up(views),
        evidence=evidence,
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


def _photo_per_face(n_faces: int, kept: np.ndarray, best: np.ndarray, names: list[str]) -> list[str | None]:
    """Chosen photo name per input face, None (JSON null) for faces no photo sees or not textured."""
    lookup = np.array(names + [None], dtype=object)
    index = np.full(n_faces, -1, dtype=np.int64)
    index[kept] = best
    return lookup[index].tolist()  # -1 picks the trailing None


def _names(names: list[str], most: int = 5) -> str:
    return ", ".join(names[:most]) + (" ..." if len(names) > most else "")


def summary_lines(report: dict) -> list[str]:
    """The end-of-run summary as lines of text."""
    s = report["seconds"]
    stages = ", ".join(f"{k} {v:.2f} s" for k, v in s.items() if k != "total")
    skipped = report.get("photos_skipped") or []
    # skipped before the run (not in report["photos"]) or while baking (in it)
    used = len(report["photos"]) - len(set(skipped) & set(report["photos"]))
    photos = f"photos: {used} used"
    if skipped:
        photos += f", {len(skipped)} skipped ({_names(skipped)})"
    texels = report.get("texels_per_photo", {})
    idle = [n for n in report["photos"] if not texels.get(n) and n not in skipped]
    if idle:
        photos += (f"; {used - len(idle)} painted texels, {len(idle)} painted nothing ({_names(idle)}: "
                   "other photos see their faces better)")
    painted = report["faces_textured"] - report["faces_unseen"]
    faces = (f"faces: {report['faces']:,} in the mesh: {painted:,} painted from photos, "
             f"{report['faces_unseen']:,} seen by no photo (one flat colour each)")
    if report["faces"] != report["faces_textured"]:
        faces += f", {report['faces'] - report['faces_textured']:,} not textured (NaN, zero area or duplicate)"
    lines = [photos, faces,
             f"atlas: {report['charts']} charts ({report['chart_strategy']}), {report['pages']} page(s) of "
             f"{report['page_size'][0]}x{report['page_size'][1]}, {_density_line(report)}",
             f"texels: {report['texels_painted']} painted from photos, {report['texels_unseen']} seen by no photo "
             f"(filled from neighbours); {report['texels_fallback']} of the painted ones from a second-best photo "
             "where the best does not see them"
             + (f", {report['texels_silhouette']} seen only at silhouettes (filled)" if report.get("texels_silhouette") else ""),
             f"unseen surface: {report['unseen_area']:.4g} units^2 ({100 * report['unseen_share']:.1f}% of the mesh)"]
    if report.get("up"):
        lines.append(f"up: {report['up']['described']}")
    lines.append(f"time: {s['total']:.2f} s ({stages})")
    return lines


def _density_line(report: dict) -> str:
    """The texel density part of the summary (per chart from the photos, or one fixed size)."""
    d = report.get("texel_density")
    if not d:
        return f"texel size {report['texel_size']:.4g} units"
    lo, hi = d["texel_size_range"]
    line = f"texel size {report['texel_size']:.4g} units"
    if d["mode"] == "fixed":
        line += " (fixed)"
    else:
        line += f" (median; {lo:.4g}-{hi:.4g} per chart, from each chart's photo)"
    line += f", {100 * d['faces_at_full_resolution']:.0f}% of the seen faces at their photo's full resolution"
    if d["capped"]:
        line += f"; capped: all charts scaled by {d['cap_scale']:.3g} to fit the page limit"
    return line
