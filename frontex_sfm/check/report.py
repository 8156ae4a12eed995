"""The check's outputs: ``check.json`` (machine-readable), ``report.html`` (for people, with inline
SVG bar charts of the residuals), and the terminal table.

Files are written to a temporary file in the same folder, then moved into place (os.replace).
"""

from __future__ import annotations

import html
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from .api import CheckResult

JSON_FORMAT_VERSION = 1
COLOURS = {"ok": "#2e7d32", "suspicious": "#ef8f00", "failed": "#c62828"}


def _num(x: Any, digits: int = 7) -> Any:
    """JSON-safe number: finite floats to `digits` significant digits, NaN/inf to None."""
    if x is None:
        return None
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    x = float(x)
    if not math.isfinite(x):
        return None
    return float(f"{x:.{digits}g}")


def _vec(v) -> list | None:
    return None if v is None else [_num(c) for c in np.asarray(v, dtype=np.float64).ravel()]


def result_to_json(result: "CheckResult") -> dict[str, Any]:
    """The check as a JSON-ready dict (layout in docs/check.md)."""
    sim = result.sim3
    a = result.alignment
    counts = {v: sum(p.verdict == v for p in result.photos) for v in ("ok", "suspicious", "failed")}
    return {
        "format": "frontex-check",
        "version": JSON_FORMAT_VERSION,
        "sources": dict(result.sources),
        "summary": {
            "photos_checked": len(result.photos), **counts,
            "unchecked": len(result.unchecked), "unmatched": len(result.unmatched),
            "any_failed": result.any_failed, "failed_photos": result.failed,
            "control_points": len(result.points),
            "aligned_points": sum(p.residual is not None for p in result.points),
            "outliers": result.outliers,
        },
        "alignment": {
            "control_from_colmap": {
                "scale": _num(sim.scale, 12),
                "rotation": [[_num(c, 12) for c in row] for row in np.asarray(sim.rotation.matrix())],
                "quaternion_xyzw": [_num(c, 12) for c in np.asarray(sim.rotation.quat)],
                "translation": [_num(c, 12) for c in np.asarray(sim.translation)],
                "matrix": [[_num(c, 12) for c in row] for row in np.asarray(sim.matrix())],
            },
            "residual_rms": _num(a.rms), "residual_median": _num(a.median),
            "outlier_threshold": _num(a.threshold), "extent": _num(a.extent),
            "photos_left_out": list(result.excluded_photos),
        },
        "points": [{
            "id": p.id, "status": p.status, "n_marked": p.n_marked, "n_views": p.n_views,
            "known": _vec(p.known), "triangulated_colmap": _vec(p.triangulated), "aligned": _vec(p.aligned),
            "residual": _num(p.residual), "outlier": p.outlier, "reprojection_px": _num(p.reprojection_px),
        } for p in result.points],
        "photos": [{
            "name": p.name, "verdict": p.verdict, "reasons": list(p.reasons), "notes": list(p.notes),
            "figures": {k: (_num(v) if not isinstance(v, str) else v) for k, v in p.figures.items()},
            "point_errors_px": {k: _num(v) for k, v in p.point_errors_px.items()},
            "excluded": dict(p.excluded),
        } for p in result.photos],
        "unchecked": list(result.unchecked),
        "unmatched": list(result.unmatched),
        "rejected_rays": [{"point": pt, "photo": ph, "error_px": _num(e)} for pt, ph, e in result.rejected_rays],
        "options": result.options.model_dump(mode="json"),
    }


def _atomic_write_text(path: Path, text: str) -> None:
    from ..files import write_atomic  # temporary file, rename; the umask's mode, not 0600

    write_atomic(path, text)


def write_report(result: "CheckResult", output_dir: str | Path) -> dict[str, Path]:
    """Write check.json and report.html into output_dir; returns {"json": path, "html": path}."""
    output_dir = Path(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    data = result_to_json(result)
    paths = {"json": output_dir / "check.json", "html": output_dir / "report.html"}
    _atomic_write_text(paths["json"], json.dumps(data, indent=2) + "\n")
    _atomic_write_text(paths["html"], render_html(result, data))
    from ..outputs import write_marker

    write_marker(output_dir)  # frontex's own folder: a rerun may replace these files
    return paths


def _fmt(x, spec: str, empty: str = "-") -> str:
    return empty if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


def format_table(result: "CheckResult") -> str:
    """The per-photo table for the terminal (plain text)."""
    rows = [("photo", "verdict", "marks", "rms px", "max px", "focal %", "pp px", "rot deg", "centre %", "reason")]
    for p in result.photos:
        f = p.figures
        rel = f.get("centre_distance_rel")
        rows.append((p.name, p.verdict, f"{f.get('n_used', 0)}/{f.get('n_marks', 0)}",
                     _fmt(f.get("rms_px"), ".2f"), _fmt(f.get("max_px"), ".2f"),
                     _fmt(f.get("focal_diff_pct"), "+.2f"), _fmt(f.get("pp_diff_px"), ".1f"),
                     _fmt(f.get("rotation_diff_deg"), ".2f"), _fmt(None if rel is None else 100 * rel, ".1f"),
                     (p.reasons[0] + (f" (+{len(p.reasons) - 1} more)" if len(p.reasons) > 1 else ""))
                     if p.verdict != "ok" else ""))
    widths = [max(len(r[c]) for r in rows) for c in range(len(rows[0]) - 1)]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(r[:-1], widths)) + "  " + r[-1] for r in rows]
    lines.insert(1, "-" * min(120, len(lines[0])))
    a = result.alignment
    counts = {v: sum(p.verdict == v for p in result.photos) for v in ("ok", "suspicious", "failed")}
    head = (f"alignment: scale {result.sim3.scale:.6g}, {sum(p.residual is not None for p in result.points)} "
            f"control points, residual RMS {a.rms:.4g} (control units), outliers: "
            f"{', '.join(result.outliers) or 'none'}")
    foot = (f"{counts['ok']} ok, {counts['suspicious']} suspicious, {counts['failed']} failed"
            + (f", {len(result.unchecked)} registered photo(s) without marks" if result.unchecked else "")
            + (f", {len(result.unmatched)} marked photo(s) not in the model" if result.unmatched else ""))
    return "\n".join([head, ""] + [line.rstrip() for line in lines] + ["", foot])


def _bar_chart(title: str, labels: list[str], values: list[float | None], colours: list[str],
               lines: list[tuple[float, str, str]], unit: str) -> str:
    """An inline SVG bar chart: one bar per label, horizontal threshold lines (value, colour, name).
    Bars above the axis top are clipped and marked with their value."""
    finite = [v for v in values if v is not None and math.isfinite(v)]
    # Axis up to the largest bar, but at most 3x the highest threshold: one wild photo must not
    # flatten the others to nothing (clipped bars carry their value).
    top = 1.1 * max([t for t, _, _ in lines] + finite + [1e-12])
    if lines:
        top = min(top, 3.0 * max(t for t, _, _ in lines))
    bar_w, gap, left, height, bottom = 22, 6, 60, 220, 110
    width = left + len(labels) * (bar_w + gap) + 20
    y = lambda v: 20 + height * (1 - min(v, top) / top)  # noqa: E731
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height + bottom + 20}" '
             f'font-family="sans-serif" font-size="11">',
             f'<text x="{left}" y="13" font-weight="bold">{html.escape(title)}</text>']
    for k in range(5):
        v = top * k / 4
        parts.append(f'<line x1="{left - 4}" x2="{width - 10}" y1="{y(v):.1f}" y2="{y(v):.1f}" stroke="#ddd"/>'
                     f'<text x="{left - 6}" y="{y(v) + 4:.1f}" text-anchor="end">{v:.3g}</text>')
    for i, (label, v, c) in enumerate(zip(labels, values, colours)):
        x = left + i * (bar_w + gap)
        if v is not None and math.isfinite(v):
            parts.append(f'<rect x="{x}" y="{y(v):.1f}" width="{bar_w}" height="{20 + height - y(v):.1f}" '
                         f'fill="{c}"><title>{html.escape(label)}: {v:.4g} {unit}</title></rect>')
            if v > top:
                parts.append(f'<text x="{x + bar_w / 2}" y="{y(v) - 3:.1f}" text-anchor="middle">{v:.3g}</text>')
        tx, ty = x + bar_w / 2, 20 + height + 8
        parts.append(f'<text x="{tx}" y="{ty}" transform="rotate(60 {tx} {ty})">{html.escape(label[:24])}</text>')
    for t, c, name in lines:
        parts.append(f'<line x1="{left}" x2="{width - 10}" y1="{y(t):.1f}" y2="{y(t):.1f}" stroke="{c}" '
                     f'stroke-dasharray="5,3"/><text x="{width - 12}" y="{y(t) - 3:.1f}" text-anchor="end" '
                     f'fill="{c}">{html.escape(name)} {t:.3g}</text>')
    parts.append(f'<text x="12" y="{20 + height / 2}" transform="rotate(-90 12 {20 + height / 2})" '
                 f'text-anchor="middle">{html.escape(unit)}</text></svg>')
    return "\n".join(parts)


def render_html(result: "CheckResult", data: dict[str, Any]) -> str:
    """A self-contained HTML report (no scripts, no external files)."""
    o = result.options
    e = html.escape
    photos = result.photos
    chart_photos = _bar_chart(
        "Reprojection RMS of the control points through each aligned COLMAP camera",
        [p.name for p in photos], [p.figures.get("rms_px") for p in photos],
        [COLOURS[p.verdict] for p in photos],
        [(o.reprojection_suspicious_px, COLOURS["suspicious"], "suspicious"),
         (o.reprojection_failed_px, COLOURS["failed"], "failed")], "px")
    pts = [p for p in result.points if p.residual is not None]
    chart_points = _bar_chart(
        "Alignment residual per control point (control units)", [p.id for p in pts],
        [p.residual for p in pts], [COLOURS["failed"] if p.outlier else COLOURS["ok"] for p in pts],
        [(result.alignment.threshold, COLOURS["failed"], "outlier")], "control units")
    s = data["summary"]
    rows = []
    for p in photos:
        f = p.figures
        rel = f.get("centre_distance_rel")
        rows.append(
            f'<tr><td>{e(p.name)}</td><td style="color:{COLOURS[p.verdict]};font-weight:bold">{p.verdict}</td>'
            f'<td>{f.get("n_used", 0)}/{f.get("n_marks", 0)}</td><td>{_fmt(f.get("rms_px"), ".2f")}</td>'
            f'<td>{_fmt(f.get("max_px"), ".2f")}</td><td>{_fmt(f.get("dlt_rms_px"), ".2f")}</td>'
            f'<td>{_fmt(f.get("focal_diff_pct"), "+.2f")}</td><td>{_fmt(f.get("pp_diff_px"), ".1f")}</td>'
            f'<td>{_fmt(f.get("rotation_diff_deg"), ".3f")}</td>'
            f'<td>{_fmt(f.get("centre_distance"), ".3g")} ({_fmt(None if rel is None else 100 * rel, ".1f")}%)</td>'
            f'<td>{"<br>".join(e(r) for r in p.reasons)}</td></tr>')
    point_rows = "".join(
        f'<tr><td>{e(p.id)}</td><td>{p.n_marked}</td><td>{p.n_views}</td>'
        f'<td>{_fmt(p.residual, ".4g")}</td><td style="color:{COLOURS["failed"] if p.outlier else "inherit"}">'
        f'{"OUTLIER" if p.outlier else ""}</td><td>{e(p.status)}</td></tr>' for p in result.points)
    sim = data["alignment"]["control_from_colmap"]
    extra = ""
    if result.unchecked:
        extra += f"<p>Registered photos without marks (not checked): {e(', '.join(result.unchecked))}</p>"
    if result.unmatched:
        extra += f"<p>Marked photos not in the COLMAP model: {e(', '.join(result.unmatched))}</p>"
    if result.excluded_photos:
        extra += (f"<p>Left out of the final alignment (failed the first pass): "
                  f"{e(', '.join(result.excluded_photos))}</p>")
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>frontex check</title>
<style>body{{font-family:sans-serif;margin:2em;color:#222}} table{{border-collapse:collapse;margin:1em 0}}
td,th{{border:1px solid #ccc;padding:3px 7px;font-size:13px;text-align:left;vertical-align:top}}
th{{background:#f3f3f3}} code{{background:#f3f3f3;padding:1px 3px}}</style></head><body>
<h1>COLMAP cameras against control points</h1>
<p>COLMAP model: <code>{e(result.sources.get("colmap", ""))}</code>; control points:
<code>{e(result.sources.get("control", ""))}</code></p>
<p><b>{s["ok"]} ok, {s["suspicious"]} suspicious, {s["failed"]} failed</b> of {s["photos_checked"]} marked photos.
{"Failed: " + e(", ".join(s["failed_photos"])) if s["failed_photos"] else ""}</p>{extra}
<h2>Alignment (COLMAP frame to control frame)</h2>
<p>scale {sim["scale"]:.8g}, translation {sim["translation"]}, quaternion (x, y, z, w) {sim["quaternion_xyzw"]};
{s["aligned_points"]} control points, residual RMS {_fmt(result.alignment.rms, ".4g")} control units,
outlier threshold {_fmt(result.alignment.threshold, ".4g")}; outliers: {e(", ".join(s["outliers"]) or "none")}.</p>
{chart_points}
<table><tr><th>point</th><th>marked in</th><th>rays used</th><th>residual</th><th></th><th>status</th></tr>
{point_rows}</table>
<h2>Photos</h2>
{chart_photos}
<table><tr><th>photo</th><th>verdict</th><th>marks used</th><th>RMS px</th><th>max px</th><th>DLT RMS px</th>
<th>focal %</th><th>principal point px</th><th>rotation deg</th><th>centre</th><th>reasons</th></tr>
{"".join(rows)}</table>
<p>Thresholds (suspicious / failed): reprojection {o.reprojection_suspicious_px:g} / {o.reprojection_failed_px:g} px,
focal {o.focal_suspicious_pct:g} / {o.focal_failed_pct:g} %, principal point {o.principal_point_suspicious_px:g} /
{o.principal_point_failed_px:g} px, rotation {o.rotation_suspicious_deg:g} / {o.rotation_failed_deg:g} deg,
centre {100 * o.centre_suspicious_rel:g} / {100 * o.centre_failed_rel:g} % of the distance to the points.</p>
</body></html>
"""
