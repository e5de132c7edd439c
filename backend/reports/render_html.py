"""Self-contained HTML for the session and progress reports (plots embedded as PNG data URIs;
every text from the database is HTML-escaped; no script, no external resource)."""

from __future__ import annotations

import base64
from html import escape
from typing import Any

__all__ = ["fmt_value", "progress_html", "session_html"]

_CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;margin:24px;color:#222;
max-width:960px}h1{font-size:1.4em;margin-bottom:0}
h2{font-size:1.1em;margin-top:1.6em;border-bottom:1px solid #ccc}
table{border-collapse:collapse;font-size:.85em;margin:.4em 0}
td,th{border:1px solid #ddd;padding:3px 6px}
th{background:#f3f3f3;text-align:left}td.num{text-align:right;font-variant-numeric:tabular-nums}
.muted{color:#666;font-size:.85em}.twin{color:#8a5a00}img{max-width:100%}
"""


def fmt_value(v: Any, digits: int = 3) -> str:
    """A number for a report cell (``-`` for missing)."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return f"{v:.{digits}g}" if abs(v) < 1e4 else f"{v:.0f}"
    return escape(str(v))


def _img(title: str, png: bytes) -> str:
    data = base64.b64encode(png).decode()
    return f'<figure><img alt="{escape(title)}" src="data:image/png;base64,{data}"></figure>'


def _page(title: str, body: str) -> str:
    return (f"<!doctype html><html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{escape(title)}</title><style>{_CSS}</style></head><body>{body}</body>"
            "</html>")


def _patient(p: dict[str, Any]) -> str:
    return (f"<p><b>{escape(p['family_name'])}, {escape(p['given_name'])}</b> "
            f"(MRN {escape(p['identifier'])}), born {escape(p['birth_date'])}, "
            f"{escape(p['sex'])}, affected side {escape(p['affected_side'])}<br>"
            f"<span class=muted>{escape(p.get('diagnosis') or '')}</span></p>")


def session_html(report: dict[str, Any], plots: list[tuple[str, bytes]]) -> str:
    s = report["session"]
    ex = s["exercise"]
    parts = [f"<h1>Session report</h1>{_patient(report['patient'])}",
             "<table>",
             f"<tr><th>Session</th><td>{escape(s['id'])}</td></tr>",
             f"<tr><th>Status</th><td>{escape(s['status'])}</td></tr>",
             f"<tr><th>Started</th><td>{escape(s['started_at'] or '-')}</td></tr>",
             f"<tr><th>Ended</th><td>{escape(s['ended_at'] or '-')}</td></tr>",
             f"<tr><th>Exercise</th><td>{escape(ex['name'])} v{ex['version']} "
             f"({escape(ex['mode'])}, {escape(ex['controller'])})</td></tr>",
             f"<tr><th>Robot</th><td>{escape(s['robot']['serial']) if s['robot'] else '-'}</td>"
             "</tr>",
             f"<tr><th>Pain before / after</th><td>{fmt_value(s['pain_before'])} / "
             f"{fmt_value(s['pain_after'])}</td></tr>",
             f"<tr><th>Standard test</th><td>{escape(s['standard_test'] or '-')}</td></tr>",
             f"<tr><th>Analysis version</th><td>{escape(str(report['analysis_version']))}</td>"
             "</tr></table>"]
    parts.append("<h2>Session metrics</h2><table><tr><th>Metric</th><th>Value</th><th>Unit</th>"
                 "</tr>")
    for m in report["metrics"]:
        cls = ' class="twin"' if m["twin_only"] else ""
        parts.append(f"<tr{cls}><td>{escape(m['display'])}</td>"
                     f"<td class=num>{fmt_value(m['value'])}</td><td>{escape(m['unit'])}</td></tr>")
    parts.append("</table><p class=muted>Clinical metrics use the measured joint angles; rows "
                 "marked twin only use the digital twin's true angles and exist only in "
                 "simulation.</p>")
    reps = report["repetitions"]
    if reps:
        keys = ["movement_time", "mean_speed", "peak_speed", "path_length_ratio",
                "initial_direction_error", "velocity_peaks", "sparc", "ldlj", "rms_error_cartesian"]
        parts.append("<h2>Repetitions</h2><table><tr><th>#</th><th>start (s)</th><th>end (s)</th>"
                     "<th>complete</th>" + "".join(f"<th>{escape(k)}</th>" for k in keys) + "</tr>")
        for r in reps:
            parts.append(f"<tr><td>{r['index'] + 1}</td><td class=num>{r['t_start_s']:.1f}</td>"
                         f"<td class=num>{r['t_end_s']:.1f}</td><td>{fmt_value(r['complete'])}</td>"
                         + "".join(f"<td class=num>{fmt_value(r['metrics'].get(k))}</td>"
                                   for k in keys) + "</tr>")
        parts.append("</table>")
    if report["events"]:
        parts.append("<h2>Events</h2><p>" + ", ".join(
            f"{escape(k)}: {n}" for k, n in sorted(report["events"].items())) + "</p>")
    parts.append("<h2>Plots</h2>" + "".join(_img(t, png) for t, png in plots))
    notes = report["info"].get("notes") or []
    if notes:
        items = "".join(f"<li>{escape(n)}</li>" for n in notes)
        parts.append(f"<h2>Notes</h2><ul>{items}</ul>")
    parts.append(f"<p class=muted>Generated {escape(report['generated_at'])} by Pneumarm.</p>")
    return _page(f"Session report {s['id']}", "".join(parts))


def progress_html(report: dict[str, Any], plots: list[tuple[str, bytes]]) -> str:
    per = report["period"]
    parts = [f"<h1>Progress report</h1>{_patient(report['patient'])}",
             f"<p>Period: {escape(per['from'] or per['first_session'] or '-')} to "
             f"{escape(per['to'] or per['last_session'] or '-')}; sessions: "
             f"{report['sessions']['total']} ({report['sessions']['analysed']} analysed); "
             f"analysis version {escape(report['analysis_version'])}</p>",
             "<h2>Trends</h2><table><tr><th>Metric</th><th>Unit</th><th>n</th><th>First</th>"
             "<th>Last</th><th>Change</th><th>Slope / week</th><th>Improving</th></tr>"]
    for tr in report["trends"]:
        parts.append(f"<tr><td>{escape(tr['display'])}</td><td>{escape(tr['unit'])}</td>"
                     f"<td class=num>{tr['n']}</td><td class=num>{fmt_value(tr['first'])}</td>"
                     f"<td class=num>{fmt_value(tr['last'])}</td>"
                     f"<td class=num>{fmt_value(tr['change'])}</td>"
                     f"<td class=num>{fmt_value(tr['slope_per_week'])}</td>"
                     f"<td>{fmt_value(tr['improving'])}</td></tr>")
    parts.append("</table>")
    for st in report["standard_tests"]:
        parts.append(f"<p>Standard test {escape(st['test'])} (analysis "
                     f"{escape(st['analysis_version'])}): {st['sessions']} sessions.</p>")
    parts.append("<h2>Adherence</h2>")
    if not report["adherence"]:
        parts.append("<p>No therapy plan in this period.</p>")
    for p in report["adherence"]:
        parts.append(f"<p><b>{escape(p['name'])}</b> ({escape(p['from'])} to {escape(p['to'])}): "
                     f"{p['done']} of {p['prescribed']} sessions "
                     f"({fmt_value(None if p['adherence'] is None else 100 * p['adherence'])}"
                     " %)</p>")
    parts.append("<h2>Plots</h2>" + "".join(_img(t, png) for t, png in plots))
    parts.append("<h2>Sessions</h2><table><tr><th>Date</th><th>Status</th><th>Exercise</th>"
                 "<th>ROM shoulder (deg)</th><th>ROM elbow (deg)</th><th>SPARC</th>"
                 "<th>Repetitions</th></tr>")
    for r in report["session_rows"]:
        mm = r["metrics"]
        parts.append(f"<tr><td>{escape(r['date'][:10])}</td><td>{escape(r['status'])}</td>"
                     f"<td>{escape(r['exercise'])}</td>"
                     f"<td class=num>{fmt_value(mm.get('rom_shoulder'))}</td>"
                     f"<td class=num>{fmt_value(mm.get('rom_elbow'))}</td>"
                     f"<td class=num>{fmt_value(mm.get('sparc'))}</td>"
                     f"<td class=num>{fmt_value(mm.get('repetitions_completed'))}</td></tr>")
    parts.append("</table>")
    parts.append(f"<p class=muted>Generated {escape(report['generated_at'])} by Pneumarm.</p>")
    return _page(f"Progress report {report['patient']['identifier']}", "".join(parts))
