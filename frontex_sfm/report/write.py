"""Writing report.html and preview.png beside a texturing run's model (called by write_outputs)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ..export._files import write_atomic
from ..progress import StageTimer, log, progress
from ..texturing.parallel import thread_map
from .html import atlas_thumbnail, render_html
from .renders import (PREVIEW_SIZE, PREVIEW_SUPERSAMPLE, REPORT_LONG_SIDE, REPORT_SUPERSAMPLE, ModelRenderer,
                      best_azimuth, overview_view, pick_photos)

#: Photos shown beside their renders (the issue's "three to six"; each costs one render).
REPORT_PHOTOS = 4
REPORT_NAME = "report.html"
PREVIEW_NAME = "preview.png"


def report_up(mesh, choice) -> np.ndarray:
    """The up the pictures are drawn with: the written up, else the cameras', else +Z."""
    if choice is not None and choice.vector is not None:
        return np.asarray(choice.vector, dtype=np.float64)
    est = getattr(mesh, "up_estimate", None)
    if est is not None and est.raw is not None:
        return np.asarray(est.raw, dtype=np.float64)
    return np.array([0.0, 0.0, 1.0])


def _best_photo_centre(mesh, evidence) -> np.ndarray:
    texels = mesh.report.get("texels_per_photo", {})
    counts = [texels.get(v.name, 0) for v in evidence.views]
    return evidence.views[int(np.argmax(counts))].center if counts else mesh.vertices.mean(axis=0) + 1.0


def write_report_files(mesh, folder: Path, *, report: bool, preview: bool, up_choice=None,
                       files: list[str] | None = None, report_data: dict | None = None,
                       timings: bool = False, peak_bytes: dict | None = None) -> tuple[list[Path], float]:
    """Write report.html and/or preview.png into ``folder`` (the staging folder).

    Args:
        mesh: the TexturedMesh; without ``mesh.evidence`` (a mesh not made by texture()) only
            the preview can be drawn, and no report is written.
        report / preview: which files to write.
        up_choice: the UpChoice the model files were written with (pictures drawn upright).
        files: names of the model files, for the report's summary.
        report_data: report.json's content as it will be written (provenance, up, ...).
        timings: show the seconds and memory per stage.
        peak_bytes: peak memory of stages after texturing (export), for the timings table.

    Returns:
        the files written, and the seconds it took.
    """
    evidence = getattr(mesh, "evidence", None)
    written: list[Path] = []
    if evidence is None:
        if report or preview:
            log.info("report.html / preview.png: not written (the mesh carries no texturing run to report)")
        return written, 0.0
    timer = StageTimer()
    with timer.stage("report"):
        renderer = ModelRenderer(mesh, evidence)
        up = report_up(mesh, up_choice)
        toward = _best_photo_centre(mesh, evidence)
        seen = np.asarray(evidence.candidates)[:, 0] >= 0
        azimuth = best_azimuth(mesh.vertices, mesh.faces, seen, up, toward)
        if preview:
            view = overview_view(mesh.vertices, up, toward, PREVIEW_SIZE, azimuth_deg=azimuth, name="preview")
            image = renderer.render(view, PREVIEW_SUPERSAMPLE).image
            ok, buf = cv2.imencode(".png", np.ascontiguousarray(image[:, :, ::-1]), [cv2.IMWRITE_PNG_COMPRESSION, 6])
            written.append(write_atomic(folder / PREVIEW_NAME, buf.tobytes()))
        if report:
            data = report_data if report_data is not None else mesh.report
            comparisons, rendered = _renders(mesh, evidence, renderer, data, up, toward, azimuth)
            thumbs = _thumbnails(mesh, evidence)
    if report:
        timing = None
        if timings:
            seconds = {k: v for k, v in data.get("seconds", {}).items() if k != "total"}
            seconds["report"] = round(timer.seconds["report"], 3)
            timing = {"seconds": seconds,
                      "peak_bytes": {**evidence.peak_bytes, **(peak_bytes or {}), **timer.peak_bytes}}
        text = render_html(data, comparisons, rendered, thumbs, files or [], timing)
        written.append(write_atomic(folder / REPORT_NAME, text.encode("utf-8")))
        for c in comparisons:
            log.info("  report: %s rendered, PSNR %s dB against the photo", c.name,
                     "-" if c.psnr is None else f"{c.psnr:.1f}")
    return written, timer.seconds["report"]


def _renders(mesh, evidence, renderer: ModelRenderer, data: dict, up: np.ndarray, toward: np.ndarray,
             azimuth: float):
    """The photo comparisons and the two marked overviews, spread over the run's threads."""
    texels = [data.get("texels_per_photo", {}).get(v.name, 0) for v in evidence.views]
    chosen = pick_photos(texels, evidence.views, REPORT_PHOTOS)
    size = (REPORT_LONG_SIDE, round(REPORT_LONG_SIDE * 3 / 4))
    overviews = [("overview (as preview.png)", overview_view(mesh.vertices, up, toward, size, azimuth_deg=azimuth)),
                 ("overview from the other side, higher",
                  overview_view(mesh.vertices, up, toward, size, elevation_deg=45.0, azimuth_deg=azimuth + 180.0))]
    jobs = [("photo", i) for i in chosen] + [("overview", k) for k in range(len(overviews))]

    def work(job):
        kind, i = job
        if kind == "photo":
            return renderer.compare(i, REPORT_LONG_SIDE, REPORT_SUPERSAMPLE)
        return renderer.render(overviews[i][1], REPORT_SUPERSAMPLE)

    results = list(progress(thread_map(work, jobs, evidence.threads), len(jobs), "report renders", unit="render"))
    rendered = [(overviews[k][0], r) for k, r in enumerate(results[len(chosen):])]
    return results[:len(chosen)], rendered


def _thumbnails(mesh, evidence) -> list[np.ndarray]:
    """Every atlas page reduced, unseen faces' triangles tinted."""
    faces = np.asarray(mesh.faces)
    unseen = np.asarray(evidence.candidates)[:, 0] < 0
    out = []
    for k, page in enumerate(mesh.pages):
        h, w = page.shape[:2]
        sel = np.flatnonzero(unseen & (np.asarray(mesh.face_page) == k))
        tri = np.asarray(mesh.uvs)[faces[sel]] * np.array([w, h]) if len(sel) else None
        out.append(atlas_thumbnail(page, tri))
    return out
