"""The seam steps between view selection and the atlas: colour samples of every face in its
candidate photos, colour levelling between photos, photometric outliers, seam-aware labelling.

Each step is its own module (face_colours, levelling, consistency, labelling); this one runs them
in order with the options of TextureOptions and collects their report entries.
"""

from __future__ import annotations

import functools

import numpy as np

from ..config.options import TextureOptions
from .consistency import drop_candidates, photo_outliers
from .face_colours import dense_faces, sample_face_colours
from .labelling import COARSE_MIN_FACES, graphcut_labels, labelling_geometry, put_first
from .levelling import estimate_levelling
from .parallel import in_background
from ..progress import StageTimer, log


def seam_steps(views, depth_maps, vertices, faces, areas, candidates, options: TextureOptions):
    """Colour levelling, photometric outliers and seam-aware labelling (between view selection
    and the atlas). Returns the candidates (chosen photo first), the colour correction (or None)
    and the report entries."""
    report: dict = {"view_selection": options.view_selection, "levelling": options.levelling,
                    "outlier_rejection": options.outlier_rejection, "seam_blending": options.seam_blending}
    correction = entry_colour = None
    need_colours = options.levelling != "off" or options.outlier_rejection or options.view_selection == "graphcut"
    if not need_colours:
        return candidates, None, report
    timer = StageTimer()  # sub-stages, logged (report.json stays byte-identical between runs)
    geometry = patches = None
    if options.view_selection == "graphcut":
        # The labelling's mesh-only work (shared edges, patches) runs on a thread of its own
        # while the photos are decoded, sampled and levelled (the same result on any thread).
        # Dense meshes of small faces are sampled by the labelling's patches (face_colours.py):
        # the patches are then made wherever the mesh is large enough for the patch pass.
        by_patches = len(faces) >= COARSE_MIN_FACES and dense_faces(areas, candidates)
        geometry = functools.cache(in_background(labelling_geometry, vertices, faces,
                                                 None if by_patches else candidates.best, COARSE_MIN_FACES,
                                                 options.threads, threads=options.threads))
        if by_patches:
            patches = lambda: geometry()[2]  # noqa: E731
    with timer.stage("colour samples"):
        colours = sample_face_colours(views, depth_maps, vertices, faces, areas, candidates,
                                      depth_tolerance=options.depth_tolerance, threads=options.threads,
                                      patches=patches)
    with timer.stage("levelling"):
        if options.levelling != "off":
            correction = estimate_levelling(colours, candidates, len(views),
                                            n_knots=2 if options.levelling == "gain_offset" else 5,
                                            threads=options.threads)
            if colours.entries is not None:  # each patch entry levelled once
                entry_colour = colours.entries.level(correction, threads=options.threads)
                levelled = colours.gather(entry_colour)
            else:
                levelled = colours.level(correction, candidates.view[colours.face], threads=options.threads)
            report["colour_correction"] = correction.summary([v.name for v in views])
            gain, offset = correction.gain_offset()
            log.info("levelling: gains %.3f-%.3f, offsets %.1f-%.1f levels over %d photos",
                     gain.min(), gain.max(), offset.min(), offset.max(), len(views))
        else:
            levelled = colours.colour
            if colours.entries is not None:
                entry_colour = colours.entries.table
    best_before = candidates.best.copy()
    with timer.stage("outliers"):
        if options.outlier_rejection:
            rejected = photo_outliers(colours, levelled, candidates, threshold=options.outlier_threshold,
                                      min_fraction=options.outlier_min_fraction, threads=options.threads)
            if rejected.any():
                entry_colour = None  # the faces' candidates change: the patch entries no longer apply
                # The samples follow their candidates to their new columns.
                candidates, order = drop_candidates(candidates, rejected)
                levelled = np.take_along_axis(np.where(rejected[colours.face][:, :, None], np.nan, levelled),
                                              order[colours.face][:, :, None], axis=1)
            report["outlier_candidates_rejected"] = int(rejected.sum())
            report["faces_outlier"] = int(rejected[:, 0].sum())
            log.info("outliers: %d face(s) changed photo, %d candidate photo(s) of faces rejected",
                     report["faces_outlier"], report["outlier_candidates_rejected"])
    with timer.stage("labelling"):
        if options.view_selection == "graphcut":
            face_colour = colours.face_means(levelled, threads=options.threads)
            pairs, edge_length, patch = geometry()
            # The patch problem's entries and colours from the samples' (the same values as from
            # the faces', without passes over every face's candidates).
            entries = None if entry_colour is None else (colours.entries.owner, colours.entries.photo,
                                                         colours.entries.inverse, entry_colour)
            label = graphcut_labels(vertices, faces, candidates, seam_cost=options.seam_cost,
                                    colour_scale=options.seam_colour_scale, face_colour=face_colour,
                                    pairs=pairs, edge_length=edge_length, patch=patch, patch_entries=entries,
                                    threads=options.threads)
            report["faces_changed_photo"] = int((label != candidates.best).sum())
            candidates = put_first(candidates, label)
    report["faces_changed_photo_total"] = int((candidates.best != best_before).sum())
    return candidates, correction, report
