"""PDF reports: reportlab's platypus for the layout, matplotlib PNGs for the plots.

Why reportlab and not matplotlib's ``PdfPages``: the reports are mostly text and tables that
must flow over pages (a progress report over 100 sessions lists every session), with headers,
page numbers and real, extractable text (what clinics archive and what the tests read back
with pypdf). PdfPages only places figures; the tables would have to be laid out by hand in
figure coordinates. Matplotlib still draws the plots, embedded as images.
"""

from __future__ import annotations

import io
from typing import Any
from xml.sax.saxutils import escape

from reportlab.lib import colors
from reportlab.lib.pagesizes import A4
from reportlab.lib.styles import ParagraphStyle, getSampleStyleSheet
from reportlab.lib.units import mm
from reportlab.platypus import (
    Image,
    KeepTogether,
    Paragraph,
    SimpleDocTemplate,
    Spacer,
    Table,
    TableStyle,
)

from backend.reports.render_html import fmt_value

__all__ = ["progress_pdf", "session_pdf"]

_STYLES = getSampleStyleSheet()
_BODY = _STYLES["BodyText"]
_SMALL = ParagraphStyle("small", parent=_BODY, fontSize=7.5, leading=9)
_H1, _H2 = _STYLES["Heading1"], _STYLES["Heading2"]
_WIDTH = A4[0] - 30 * mm


def _table(rows: list[list[Any]], widths: list[float] | None = None) -> Table:
    t = Table(rows, colWidths=widths, repeatRows=1)
    t.setStyle(TableStyle([
        ("FONT", (0, 0), (-1, -1), "Helvetica", 7.5),
        ("FONT", (0, 0), (-1, 0), "Helvetica-Bold", 7.5),
        ("BACKGROUND", (0, 0), (-1, 0), colors.HexColor("#eeeeee")),
        ("GRID", (0, 0), (-1, -1), 0.25, colors.HexColor("#bbbbbb")),
        ("VALIGN", (0, 0), (-1, -1), "TOP"),
    ]))
    return t


def _image(png: bytes) -> Image:
    img = Image(io.BytesIO(png))
    scale = _WIDTH / img.imageWidth
    img.drawWidth, img.drawHeight = _WIDTH, img.imageHeight * scale
    return img


def _doc(title: str, footer: str) -> tuple[io.BytesIO, SimpleDocTemplate, Any]:
    buf = io.BytesIO()
    doc = SimpleDocTemplate(buf, pagesize=A4, leftMargin=15 * mm, rightMargin=15 * mm,
                            topMargin=15 * mm, bottomMargin=15 * mm, title=title,
                            author="Pneumarm", subject=title)

    def on_page(canvas: Any, d: Any) -> None:
        canvas.saveState()
        canvas.setFont("Helvetica", 7)
        canvas.drawString(15 * mm, 8 * mm, footer)
        canvas.drawRightString(A4[0] - 15 * mm, 8 * mm, f"page {d.page}")
        canvas.restoreState()

    return buf, doc, on_page


def _patient(p: dict[str, Any]) -> Paragraph:
    return Paragraph(
        f"<b>{escape(p['family_name'])}, {escape(p['given_name'])}</b> (MRN "
        f"{escape(p['identifier'])}), born {escape(p['birth_date'])}, {escape(p['sex'])}, "
        f"affected side {escape(p['affected_side'])}", _BODY)


def session_pdf(report: dict[str, Any], plots: list[tuple[str, bytes]]) -> bytes:
    s = report["session"]
    ex = s["exercise"]
    buf, doc, on_page = _doc(f"Session report {s['id']}",
                             f"Pneumarm session report, analysis {report['analysis_version']}, "
                             f"generated {report['generated_at']}")
    story: list[Any] = [Paragraph("Session report", _H1), _patient(report["patient"]),
                        Spacer(1, 4 * mm)]
    info = [["Session", s["id"]], ["Status", s["status"]],
            ["Started", s["started_at"] or "-"], ["Ended", s["ended_at"] or "-"],
            ["Exercise", f"{ex['name']} v{ex['version']} ({ex['mode']}, {ex['controller']})"],
            ["Robot", s["robot"]["serial"] if s["robot"] else "-"],
            ["Pain before / after",
             f"{fmt_value(s['pain_before'])} / {fmt_value(s['pain_after'])}"],
            ["Standard test", s["standard_test"] or "-"],
            ["Analysis version", str(report["analysis_version"])]]
    story.append(_table([["Item", "Value"], *[[a, Paragraph(escape(str(b)), _SMALL)]
                                             for a, b in info]], [40 * mm, _WIDTH - 40 * mm]))
    story += [Paragraph("Session metrics", _H2)]
    rows = [["Metric", "Value", "Unit"]]
    for m in report["metrics"]:
        rows.append([m["display"], fmt_value(m["value"]), m["unit"]])
    story.append(_table(rows, [110 * mm, 30 * mm, 25 * mm]))
    story.append(Paragraph("Clinical metrics use the measured joint angles; metrics marked "
                           "twin only use the digital twin's true angles.", _SMALL))
    reps = report["repetitions"]
    if reps:
        keys = ["movement_time", "mean_speed", "path_length_ratio", "velocity_peaks", "sparc",
                "ldlj", "rms_error_cartesian"]
        story.append(Paragraph("Repetitions", _H2))
        head = ["#", "start s", "end s", "done", *[k.replace("_", " ") for k in keys]]
        body = [[str(r["index"] + 1), f"{r['t_start_s']:.1f}", f"{r['t_end_s']:.1f}",
                 fmt_value(r["complete"]), *[fmt_value(r["metrics"].get(k)) for k in keys]]
                for r in reps]
        story.append(_table([head, *body]))
    story.append(Paragraph("Plots", _H2))
    for title, png in plots:
        story.append(KeepTogether([Paragraph(escape(title), _SMALL), _image(png)]))
    notes = report["info"].get("notes") or []
    if notes:
        story.append(Paragraph("Notes", _H2))
        story += [Paragraph(escape(n), _SMALL) for n in notes]
    doc.build(story, onFirstPage=on_page, onLaterPages=on_page)
    return buf.getvalue()


def progress_pdf(report: dict[str, Any], plots: list[tuple[str, bytes]]) -> bytes:
    p = report["patient"]
    per = report["period"]
    buf, doc, on_page = _doc(f"Progress report {p['identifier']}",
                             f"Pneumarm progress report, analysis {report['analysis_version']}, "
                             f"generated {report['generated_at']}")
    story: list[Any] = [Paragraph("Progress report", _H1), _patient(p),
        Paragraph(f"Period: {escape(per['from'] or per['first_session'] or '-')} to "
                  f"{escape(per['to'] or per['last_session'] or '-')}. Sessions: "
                  f"{report['sessions']['total']} ({report['sessions']['analysed']} analysed).",
                  _BODY), Spacer(1, 3 * mm)]
    story.append(Paragraph("Trends", _H2))
    rows = [["Metric", "Unit", "n", "First", "Last", "Change", "Slope/week", "Improving"]]
    for tr in report["trends"]:
        rows.append([Paragraph(escape(tr["display"]), _SMALL), tr["unit"], str(tr["n"]),
                     fmt_value(tr["first"]), fmt_value(tr["last"]), fmt_value(tr["change"]),
                     fmt_value(tr["slope_per_week"]), fmt_value(tr["improving"])])
    story.append(_table(rows, [62 * mm, 14 * mm, 10 * mm, 17 * mm, 17 * mm, 17 * mm, 19 * mm,
                               18 * mm]))
    story.append(Paragraph("Adherence to the therapy plan", _H2))
    if not report["adherence"]:
        story.append(Paragraph("No therapy plan in this period.", _BODY))
    for plan in report["adherence"]:
        pct = None if plan["adherence"] is None else 100 * plan["adherence"]
        story.append(Paragraph(f"<b>{escape(plan['name'])}</b> ({plan['from']} to {plan['to']}): "
                               f"{plan['done']} of {plan['prescribed']} sessions "
                               f"({fmt_value(pct)} %)", _BODY))
    story.append(Paragraph("Plots", _H2))
    for title, png in plots:
        story.append(KeepTogether([Paragraph(escape(title), _SMALL), _image(png)]))
    story.append(Paragraph("Sessions", _H2))
    rows = [["Date", "Status", "Exercise", "ROM sh. deg", "ROM el. deg", "RMS err. mm",
             "SPARC", "Reps"]]
    for r in report["session_rows"]:
        mm_ = r["metrics"]
        rows.append([r["date"][:10], r["status"], Paragraph(escape(r["exercise"]), _SMALL),
                     fmt_value(mm_.get("rom_shoulder")), fmt_value(mm_.get("rom_elbow")),
                     fmt_value(mm_.get("rms_error_cartesian")), fmt_value(mm_.get("sparc")),
                     fmt_value(mm_.get("repetitions_completed"))])
    story.append(_table(rows, [20 * mm, 18 * mm, 52 * mm, 18 * mm, 18 * mm, 20 * mm, 18 * mm,
                               12 * mm]))
    fma = report["clinical"]["fma_ue"]
    if fma:
        story.append(Paragraph("FMA-UE motor scores", _H2))
        story.append(_table([["Date", "Total (0-66)"]] +
                            [[x["date"][:10], str(x["total"])] for x in fma]))
    doc.build(story, onFirstPage=on_page, onLaterPages=on_page)
    return buf.getvalue()
