"""Writing report.html and preview.png beside a texturing run's model (called by write_outputs)."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np

from ..export._files import write_atomic
from ..export.images import PNG_PARAMS
from ..progress import StageTimer, log, progress
from ..texturing.parallel import resolve_threads, thread_map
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
    """Centre of the photo that painted most texels (sets the overviews' azimuth)."""
    texels = mesh.report.get("texels_per_photo", {})
    return evidence.views[int(np.argmax([texels.get(v.name, 0) for v in evidence.views]))].center


def write_report_files(mesh, folder: Path, *, report: bool, preview: bool, up_choice=None,
                       files: list[str] | None = None, report_data: dict | None = None,
                       timings: bool = False, peak_bytes: dict | None = None) -> tuple[list[Path], float]:
    """Write report.html and/or preview.png into ``folder`` (the staging folder).

    Args:
        mesh: the TexturedMesh; without ``mesh.evidence`` (a mesh not made by texture()) neither
            file is written (the marks and the photo comparisons need the run's data).
        report / preview: which files to write.
        up_choice: the UpChoice the model files were written with (pictures drawn upright).
        files: names of the model files, for the report's summary.
        report_data: report.json's content as it will be written (provenance, up, ...).
        timings: show the seconds and memory per stage.
        peak_bytes: peak memory of stages after texturing (export), for the timings table.

    Returns:
        the files written, and the seconds it took.
    """
    pending = ReportRenders(mesh, report=report, preview=preview, up_choice=up_choice, report_data=report_data)
    return pending.write(folder, files=files, report_data=report_data, timings=timings, peak_bytes=peak_bytes)


class ReportRenders:
    """The renders of report.html / preview.png, started on worker threads when made (Embree
    and numpy release the GIL), so that they run while the model files are written;
    :meth:`write` waits for them and writes the files. The pictures are the same whenever
    they are made: they depend only on the mesh, its run's evidence and ``up_choice``.
    """

    def __init__(self, mesh, *, report: bool, preview: bool, up_choice=None, report_data: dict | None = None):
        self.mesh, self.report, self.preview = mesh, report, preview
        self.evidence = getattr(mesh, "evidence", None)
        self._timer = StageTimer()
        self._pool = self._future = None
        if not (report or preview) or self.evidence is None:
            return
        data = report_data if report_data is not None else mesh.report
        args = (up_choice, dict(data.get("texels_per_photo", {})))
        if resolve_threads(self.evidence.threads) <= 1:  # --threads 1: one thread, made when written
            self._future = _Later(self._render, *args)
            return
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="frontex-report")
        self._future = self._pool.submit(self._render, *args)

    def _render(self, up_choice, texels: dict):
        mesh, evidence = self.mesh, self.evidence
        renderer = ModelRenderer(mesh, evidence)
        up = report_up(mesh, up_choice)
        toward = _best_photo_centre(mesh, evidence)
        seen = np.asarray(evidence.candidates)[:, 0] >= 0
        azimuth = best_azimuth(mesh.vertices, mesh.faces, seen, up, toward)
        preview_view = overview_view(mesh.vertices, up, toward, PREVIEW_SIZE, azimuth_deg=azimuth,
                                     name="preview") if self.preview else None
        rendered = _renders(mesh, evidence, renderer, texels, up, toward, azimuth, self.report, preview_view)
        thumbs = _thumbnails(mesh, evidence) if self.report else []
        return rendered, thumbs

    def close(self) -> None:
        """Stop waiting for the renders (a failed export): the worker ends with its current one."""
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None

    def write(self, folder: Path, *, files: list[str] | None = None, report_data: dict | None = None,
              timings: bool = False, peak_bytes: dict | None = None) -> tuple[list[Path], float]:
        """Wait for the renders, write report.html and/or preview.png into ``folder``; returns
        the files written and the seconds the report took beyond what ran alongside other work."""
        written: list[Path] = []
        mesh, evidence = self.mesh, self.evidence
        if not (self.report or self.preview):
            return written, 0.0
        if evidence is None:
            log.info("report.html / preview.png: not written (the mesh carries no texturing run to report)")
            return written, 0.0
        timer = self._timer
        with timer.stage("report"):
            try:
                (comparisons, rendered, preview_render), thumbs = self._future.result()
            finally:
                self.close()
            data = report_data if report_data is not None else mesh.report
            if preview_render is not None:
                ok, buf = cv2.imencode(".png", np.ascontiguousarray(preview_render.image[:, :, ::-1]),
                                       list(PNG_PARAMS))
                written.append(write_atomic(folder / PREVIEW_NAME, buf.tobytes()))
        if self.report:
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


class _Later:
    """A call made when its result is asked for (the single-thread stand-in for a Future)."""

    def __init__(self, fn, *args) -> None:
        self._call = (fn, args)

    def result(self):
        fn, args = self._call
        return fn(*args)


def _renders(mesh, evidence, renderer: ModelRenderer, texels_per_photo: dict, up: np.ndarray, toward: np.ndarray,
             azimuth: float, report: bool, preview_view):
    """The photo comparisons, the two marked overviews (with ``report``) and the preview (with a
    ``preview_view``), spread over the run's threads."""
    jobs: list[tuple[str, object]] = []
    overviews: list[tuple[str, object]] = []
    if report:
        texels = [texels_per_photo.get(v.name, 0) for v in evidence.views]
        size = (REPORT_LONG_SIDE, round(REPORT_LONG_SIDE * 3 / 4))
        overviews = [("overview (as preview.png)", overview_view(mesh.vertices, up, toward, size, azimuth_deg=azimuth)),
                     ("overview from the other side, higher",
                      overview_view(mesh.vertices, up, toward, size, elevation_deg=45.0, azimuth_deg=azimuth + 180.0))]
        jobs += [("photo", i) for i in pick_photos(texels, evidence.views, REPORT_PHOTOS)]
        jobs += [("view", view) for _, view in overviews]
    if preview_view is not None:
        jobs.append(("view", preview_view))

    def work(job):
        kind, what = job
        if kind == "photo":
            return renderer.compare(what, REPORT_LONG_SIDE, REPORT_SUPERSAMPLE)
        return renderer.render(what, PREVIEW_SUPERSAMPLE if what is preview_view else REPORT_SUPERSAMPLE)

    results = list(progress(thread_map(work, jobs, evidence.threads), len(jobs), "report renders", unit="render"))
    comparisons = [r for (kind, _), r in zip(jobs, results) if kind == "photo"]
    views = [r for (kind, _), r in zip(jobs, results) if kind == "view"]
    rendered = [(caption, r) for (caption, _), r in zip(overviews, views)]
    return comparisons, rendered, (views[-1] if preview_view is not None else None)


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
