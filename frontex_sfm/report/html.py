"""report.html of a texturing run: one self-contained page (inline images, a little CSS, no
script, no network), written from report.json's figures and the report's renders.

The bytes depend only on the run's results and options: times and memory appear only when the
run records them (``--timings``), as in report.json.
"""

from __future__ import annotations

import base64
import html
import json
from typing import Any, Sequence

import cv2
import numpy as np

from .renders import FACE_UNSEEN_RGB, TEXEL_UNSEEN_RGB, PhotoComparison, Render

JPEG_QUALITY = 85
THUMBNAIL_SIDE = 512

CSS = """body{font-family:sans-serif;margin:1.5em auto;max-width:1400px;padding:0 1em;color:#222;line-height:1.4}
h1{font-size:1.5em}h2{font-size:1.2em;margin-top:2em;border-bottom:1px solid #ccc}
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:3px 7px;text-align:left;vertical-align:top}
th{background:#f3f3f3}td.n{text-align:right;font-variant-numeric:tabular-nums}
figure{display:inline-block;margin:0 .5em .8em 0;vertical-align:top}figcaption{font-size:.85em;color:#444}
img{max-width:100%;height:auto;border:1px solid #ccc}.row{display:flex;gap:.5em;flex-wrap:wrap;align-items:flex-start}
.row figure{flex:1 1 30%;min-width:220px}.sw{display:inline-block;width:1em;height:1em;vertical-align:middle;border:1px solid #888}
code,pre{background:#f3f3f3;padding:1px 3px}pre{padding:.5em;overflow-x:auto;font-size:.85em}.muted{color:#666}"""


def data_uri(image: np.ndarray, fmt: str = "jpeg") -> str:
    """An (H, W, 3) uint8 RGB image as a data: URI (JPEG of JPEG_QUALITY, or PNG)."""
    bgr = np.ascontiguousarray(np.asarray(image)[:, :, ::-1])
    if fmt == "png":
        ok, buf = cv2.imencode(".png", bgr, [cv2.IMWRITE_PNG_COMPRESSION, 6])
        mime = "image/png"
    else:
        ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY, cv2.IMWRITE_JPEG_OPTIMIZE, 0,
                                             cv2.IMWRITE_JPEG_PROGRESSIVE, 0])
        mime = "image/jpeg"
    if not ok:  # pragma: no cover - OpenCV encodes every uint8 RGB image
        raise RuntimeError("image could not be encoded")
    return f"data:{mime};base64," + base64.b64encode(buf.tobytes()).decode("ascii")


def atlas_thumbnail(page: np.ndarray, unseen_triangles: np.ndarray | None) -> np.ndarray:
    """A page reduced to THUMBNAIL_SIDE on its long side, the triangles of unseen faces
    ((N, 3, 2) texel coordinates) tinted magenta."""
    h, w = page.shape[:2]
    scale = min(1.0, THUMBNAIL_SIDE / max(h, w))
    small = cv2.resize(page, (max(1, round(w * scale)), max(1, round(h * scale))), interpolation=cv2.INTER_AREA) \
        if scale < 1.0 else page.copy()
    if unseen_triangles is not None and len(unseen_triangles):
        mask = np.zeros(small.shape[:2], dtype=np.uint8)
        pts = np.rint(np.asarray(unseen_triangles) * scale * 4).astype(np.int32)  # 2 fractional bits
        cv2.fillPoly(mask, list(pts), 255, lineType=cv2.LINE_8, shift=2)
        sel = mask > 0
        small = small.copy()
        small[sel] = np.rint(0.4 * small[sel] + 0.6 * FACE_UNSEEN_RGB).astype(np.uint8)
    return small


def _e(x: Any) -> str:
    return html.escape(str(x), quote=True)


def _num(x: Any, spec: str = ",") -> str:
    if x is None:
        return "-"
    if isinstance(x, float) and not np.isfinite(x):
        return "-"
    return format(x, spec)


def _table(header: Sequence[str] | None, rows: Sequence[Sequence[Any]], numeric: Sequence[bool] | None = None) -> str:
    """A table of already escaped cells; no header row for ``header`` None (key-value tables)."""
    numeric = numeric or [False] * (len(header) if header else len(rows[0]) if rows else 0)
    head = "<tr>" + "".join(f"<th>{_e(h)}</th>" for h in header) + "</tr>" if header else ""
    body = "".join("<tr>" + "".join(f'<td class="n">{c}</td>' if n else f"<td>{c}</td>"
                                    for c, n in zip(row, numeric)) + "</tr>" for row in rows)
    return f"<table>{head}{body}</table>"


def _value(v: Any) -> str:
    return "on" if v is True else "off" if v is False else _e(v)


def _figure(image: np.ndarray, caption: str, alt: str) -> str:
    h, w = image.shape[:2]
    return (f'<figure><img src="{data_uri(image)}" width="{w}" height="{h}" alt="{_e(alt)}">'
            f"<figcaption>{caption}</figcaption></figure>")


def _legend() -> str:
    def sw(rgb):
        return f'<span class="sw" style="background:rgb({int(rgb[0])},{int(rgb[1])},{int(rgb[2])})"></span>'
    return (f"<p>{sw(FACE_UNSEEN_RGB)} faces no photo sees (their charts carry one flat colour) &nbsp; "
            f"{sw(TEXEL_UNSEEN_RGB)} points of seen faces that none of the face's photos sees (hidden "
            "behind something; filled from painted neighbours)</p>")


def render_html(report: dict, comparisons: Sequence[PhotoComparison], overviews: Sequence[tuple[str, Render]],
                thumbnails: Sequence[np.ndarray], files: Sequence[str], timings: dict | None) -> str:
    """The whole page as text.

    Args:
        report: report.json's content (with provenance and up).
        comparisons: renders from photo viewpoints beside their photos.
        overviews: (caption, Render) from viewpoints that frame the whole model.
        thumbnails: one image per atlas page.
        files: names of the model files written beside it.
        timings: {"seconds": {...}, "peak_bytes": {...}} or None (not recorded).
    """
    parts = [f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>frontex texturing report</title>'
             f"<style>{CSS}</style></head><body>",
             "<h1>frontex texturing report</h1>", _summary(report, files)]
    parts.append("<h2>Areas no photo saw</h2>")
    f_unseen, f_all = report.get("faces_unseen", 0), report.get("faces_textured", 0)
    t_unseen = report.get("texels_unseen", 0)
    t_all = t_unseen + report.get("texels_painted", 0)
    parts.append(f"<p>{f_unseen:,} of {f_all:,} faces are seen by no photo; {t_unseen:,} of {t_all:,} chart texels "
                 f"({100 * t_unseen / max(t_all, 1):.1f}%) are seen by no photo and filled. The whole model, "
                 "from above the photos, on both sides:</p>")
    parts.append(_legend())
    parts.append('<div class="row">' + "".join(_figure(r.marked(), _e(cap), cap) for cap, r in overviews) + "</div>")
    parts.append("<h2>Renders of the textured model from the photos' viewpoints</h2>")
    if comparisons:
        parts.append("<p>Each row: the photo, the textured model rendered (ray cast) from the same camera, and the "
                     "same render with the areas no photo saw marked. PSNR compares render and photo over the "
                     "pixels the mesh covers (higher is closer; 30 dB and more is a close match). A low figure "
                     "means a misplaced camera, a mesh that does not fit the photo, or things in front of the "
                     "mesh that the mesh does not have (people, cars, trees); colour levelling between photos "
                     "also lowers it a little.</p>")
        parts.append(_legend())
        for c in comparisons:
            psnr = "-" if c.psnr is None else f"{c.psnr:.1f} dB"
            head = f"<b>{_e(c.name)}</b>: PSNR {psnr} over the mesh ({100 * c.mask_share:.0f}% of the frame)"
            row = []
            if c.photo is not None:
                row.append(_figure(c.photo, f"photo {_e(c.name)}", f"photo {c.name}"))
            else:
                row.append("<figure><figcaption>photo could not be read</figcaption></figure>")
            row.append(_figure(c.render.image, "textured model, same camera", f"render from {c.name}"))
            row.append(_figure(c.render.marked(), "areas no photo saw marked", f"unseen areas from {c.name}"))
            parts.append(f"<p>{head}</p><div class=\"row\">{''.join(row)}</div>")
    else:
        parts.append("<p class=\"muted\">No photo painted any texel.</p>")
    parts.append(_atlas(report, thumbnails))
    parts.append(_photos(report, comparisons))
    parts.append(_seams(report))
    parts.append(_timings(timings))
    parts.append(_provenance(report))
    parts.append("</body></html>\n")
    return "\n".join(parts)


def _summary(report: dict, files: Sequence[str]) -> str:
    up = report.get("up") or {}
    rows = [("model files", _e(", ".join(dict.fromkeys(files)))),
            ("faces", f"{report.get('faces', 0):,} in the mesh: "
                      f"{report.get('faces_textured', 0) - report.get('faces_unseen', 0):,} painted from photos, "
                      f"{report.get('faces_unseen', 0):,} seen by no photo"
                      + (f", {report['faces'] - report['faces_textured']:,} not textured (NaN, zero area or duplicate)"
                         if report.get("faces", 0) != report.get("faces_textured", 0) else "")),
            ("photos", f"{len(report.get('photos', []))} used" + (
                f", {len(report.get('photos_skipped') or [])} skipped" if report.get("photos_skipped") else "")),
            ("atlas", f"{report.get('charts', 0):,} charts ({_e(report.get('chart_strategy', ''))}), "
                      f"{report.get('pages', 0)} page(s) of {'x'.join(map(str, report.get('page_size', [])))}, "
                      f"texel size {report.get('texel_size', 0):.4g} scene units"),
            ("up", _e(up.get("described", "-")))]
    return _table(None, [(f"<b>{k}</b>", v) for k, v in rows])


def _atlas(report: dict, thumbnails: Sequence[np.ndarray]) -> str:
    out = ["<h2>Atlas</h2>",
           f"<p>{report.get('pages', 0)} page(s); texel size {report.get('texel_size', 0):.4g} scene units. "
           "Charts of faces no photo sees are tinted magenta.</p>", '<div class="row">']
    for k, thumb in enumerate(thumbnails):
        out.append(_figure(thumb, f"page {k}", f"atlas page {k}"))
    out.append("</div>")
    return "".join(out)


def _photos(report: dict, comparisons: Sequence[PhotoComparison]) -> str:
    psnr = {c.name: c.psnr for c in comparisons}
    texels = report.get("texels_per_photo", {})
    total = max(sum(texels.values()), 1)
    correction = (report.get("seams") or {}).get("colour_correction") or {}
    rows = []
    for name in report.get("photos", []):
        n = texels.get(name, 0)
        corr = correction.get(name)
        corr_text = "-" if not corr else (f"gain {' '.join(f'{g:.3f}' for g in corr['gain'])}, "
                                          f"offset {' '.join(f'{o:+.1f}' for o in corr['offset'])}")
        status = "painted" if n else "painted nothing (other photos see its faces better)"
        if name in (report.get("photos_skipped") or []):
            status = "skipped: could not be read while baking"
        rows.append((_e(name), _e(status), _num(n), f"{100 * n / total:.1f}%", _e(corr_text),
                     "-" if psnr.get(name) is None else f"{psnr[name]:.1f} dB"))
    notes = report.get("photo_notes") or {}
    for name in sorted(set(report.get("photos_skipped") or []) - set(report.get("photos", []))):
        rows.append((_e(name), _e("left out: " + notes.get(name, "not usable")), "-", "-", "-", "-"))
    check = report.get("check") or {}
    for name in check.get("failed", []):
        if name not in report.get("photos", []) and name not in notes:
            rows.append((_e(name), "left out: failed the control-point check", "-", "-", "-", "-"))
    return ("<h2>Photos</h2><p>Texels each photo painted, the colour correction levelling gave it (per channel "
            "R G B; photos are levelled towards each other), and the PSNR of its viewpoint's render above.</p>"
            + _table(["photo", "status", "texels", "share", "colour correction", "PSNR"], rows,
                     [False, False, True, True, False, True]))


def _seams(report: dict) -> str:
    seams = report.get("seams") or {}
    labels = {"view_selection": "photo choice per face", "levelling": "colour levelling",
              "outlier_rejection": "photometric outlier rejection", "seam_blending": "seam blending",
              "faces_changed_photo": "faces the graph cut moved to another photo (fewer seams)",
              "faces_outlier": "faces whose best photo was an outlier there",
              "outlier_candidates_rejected": "candidate photos of faces rejected as outliers",
              "faces_changed_photo_total": "faces painted by another photo than the best-scoring one",
              "seam_vertices_blended": "seam vertices blended", "seam_offset_mean": "mean seam offset, levels"}
    rows = [(_e(labels.get(k, k)), _value(v)) for k, v in seams.items() if k != "colour_correction"]
    return "<h2>Seams</h2>" + _table(None, rows)


def _timings(timings: dict | None) -> str:
    if not timings:
        return ("<h2>Time and memory per stage</h2><p class=\"muted\">Not recorded: run with <code>--timings</code>. "
                "They differ from run to run, so they are left out by default and the same input gives the same "
                "bytes in every file; the summary printed at the end of the run has the times.</p>")
    seconds, peaks = timings.get("seconds", {}), timings.get("peak_bytes", {})
    rows = [(_e(k), f"{v:.2f}", "-" if k not in peaks else f"{peaks[k] / 2**20:,.0f}")
            for k, v in seconds.items()]
    return "<h2>Time and memory per stage</h2>" + _table(
        ["stage", "seconds", "peak resident memory, MiB"], rows, [False, True, True])


def _provenance(report: dict) -> str:
    prov = report.get("provenance") or {}
    out = ["<h2>Inputs and options</h2>"]
    if "command_line" in prov:
        out.append("<p>Command line:</p><pre>" + _e(" ".join(_shell_quote(a) for a in prov["command_line"]))
                   + "</pre>")
    elif "python_api" in prov:
        out.append(f"<p>Python API: <code>{_e(prov['python_api'])}</code></p>")
    inputs = prov.get("inputs") or {}
    rows = []
    mesh = inputs.get("mesh")
    if mesh:
        rows.append(("mesh", _e(mesh["path"]), _num(mesh.get("bytes"))))
    for key in ("colmap", "cameras"):
        if inputs.get(key):
            files = inputs[key]["files"]
            rows.append((key, _e(inputs[key]["path"]), _num(sum(files.values())) + f" ({len(files)} files)"))
    if inputs.get("images"):
        rows.append(("photos folder", _e(inputs["images"]), "-"))
    if inputs.get("control"):
        rows.append(("control points", _e(inputs["control"]["path"]), _num(inputs["control"].get("bytes"))))
    photos = inputs.get("photos") or []
    rows.append((f"{len(photos)} photos", _e(", ".join(p["name"] for p in photos[:8]) + (" ..." if len(photos) > 8 else "")),
                 _num(sum(p.get("bytes") or 0 for p in photos))))
    out.append(_table(["input", "path", "bytes"], rows, [False, False, True]))
    versions = prov.get("versions") or {}
    out.append("<p>Versions: " + _e(", ".join(f"{k} {v}" for k, v in versions.items() if v)) + "</p>")
    options = prov.get("options") or {}
    out.append("<p>Options (all, after defaults), as in report.json:</p><pre>"
               + _e(json.dumps(options, indent=1, sort_keys=True)) + "</pre>")
    return "".join(out)


def _shell_quote(arg: str) -> str:
    import shlex

    return shlex.quote(arg)
