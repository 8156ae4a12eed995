"""The one texturing pipeline that the CLI, the batch runner and the Python API all call.

cameras -> (check against control points) -> visibility -> view selection -> seams -> atlas
-> baking -> export. The steps live in :mod:`frontex_sfm.texturing`; loading the scene in
:mod:`frontex_sfm.scene`, writing the files in :mod:`frontex_sfm.outputs`.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .config.options import TextureOptions
from .errors import FrontexError
from .mesh.clean import check_mesh, face_areas_normals, require_faces
from .outputs import check_output_dir, write_json_atomic, write_outputs
from .progress import StageTimer, log
from .scene import Scene, load_scene
from .texturing.atlas import auto_texel_size, build_atlas
from .texturing.baking import bake
from .texturing.seams import seam_steps
from .texturing.view_selection import select_views
from .texturing.visibility import RayCaster, render_depth
from .textured_mesh import TexturedMesh

__all__ = ["Scene", "load_scene", "texture", "summary_lines", "check_output_dir", "write_outputs",
           "write_json_atomic"]

MIN_SEEN_FRACTION = 0.05  # below this share of faces seen, the mesh is probably in another frame
MIN_COVERAGE = 0.005  # ... or when it covers less than this share of every photo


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
        require_faces(mesh_check, str(scene.mesh_path or "the mesh"))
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
