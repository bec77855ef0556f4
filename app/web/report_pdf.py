"""A visit's report (app/report.py) as a PDF, drawn with fpdf2: text, tables, and the region over its
healthy reference as vector lines (no browser, no image library)."""

from __future__ import annotations

from typing import Any

from fpdf import FPDF

from app.services.report import summary_rows
from engine.region.margins import HEEL_M, TOE_M

PLOT_X_RANGE = (-0.25, 0.35)  # m, as the dashboard's plots
PLOT_W, PLOT_H = 120.0, 78.0  # mm
WARNING_COLOUR = (170, 70, 0)
COLOURS = {"region_pbr": (0, 0, 128), "region_br": (0, 0, 128), "reference_pbr": (128, 128, 128)}
LATIN1 = str.maketrans(
    {
        "–": "-",
        "—": "-",
        "−": "-",
        "·": "*",
        "ω": "omega",
        "≥": ">=",
        "≤": "<=",
        "’": "'",
        "“": '"',
        "”": '"',
        "…": "...",
    }
)


def latin1(text: object) -> str:
    """The PDF's core fonts are Latin-1: the few other characters the service writes, spelled out."""
    return str(text).translate(LATIN1).encode("latin-1", "replace").decode("latin-1")


class ReportPDF(FPDF):
    def __init__(self, title: str) -> None:
        super().__init__(format="A4", unit="mm")
        self.report_title = latin1(title)
        self.set_auto_page_break(True, margin=15)
        self.set_title(self.report_title)
        self.set_creator("balance-service")

    def footer(self) -> None:
        self.set_y(-12)
        self.set_font("Helvetica", "I", 8)
        self.cell(0, 5, latin1(f"{self.report_title}: page {self.page_no()}"), align="C")

    def heading(self, text: str) -> None:
        self.ln(2)
        self.set_font("Helvetica", "B", 12)
        self.cell(0, 7, latin1(text), new_x="LMARGIN", new_y="NEXT")
        self.set_font("Helvetica", "", 9)

    def paragraph(self, text: str, size: float = 9, style: str = "") -> None:
        self.set_font("Helvetica", style, size)
        self.multi_cell(0, 4.5, latin1(text), new_x="LMARGIN", new_y="NEXT")

    def rows(self, rows: list[tuple], widths: tuple[float, ...], header: tuple[str, ...] | None = None) -> None:
        self.set_font("Helvetica", "", 8.5)
        with self.table(col_widths=widths, text_align="LEFT", first_row_as_headings=header is not None) as table:
            for row in ([header] if header else []) + list(rows):
                cells = table.row()
                for value in row:
                    cells.cell(latin1(value))
        self.ln(1)


def report_pdf(report: dict[str, Any]) -> bytes:
    s, visit = report["subject"], report["visit"]
    pdf = ReportPDF(f"Balance report: {s.label}, visit v{visit['version']} ({visit['date']})")
    pdf.add_page()
    pdf.set_font("Helvetica", "B", 15)
    pdf.cell(0, 9, pdf.report_title, new_x="LMARGIN", new_y="NEXT")
    pdf.paragraph(f"Generated {report['generated_at']}.", 8, "I")
    _who(pdf, report)
    _profile(pdf, report)
    _region(pdf, report)
    _recordings(pdf, report)
    _change(pdf, report)
    pdf.heading("Provenance")
    pdf.rows(report["provenance"], (50, 130))
    return bytes(pdf.output())


def _who(pdf: ReportPDF, report: dict) -> None:
    s, visit = report["subject"], report["visit"]
    pdf.heading("Subject and visit")
    age = f"{report['age']} years" if report["age"] is not None else "not stated"
    rows = [
        ("subject", f"{s.label} (#{s.id})"),
        ("visit", f"v{visit['version']} of {report['visit_count']}, {visit['date']}"),
        ("age at the visit", age),
        ("sex", s.sex or "not stated"),
        ("height", f"{s.height_m:g} m" if s.height_m else "not stated"),
        ("mass", f"{s.mass_kg:g} kg" if s.mass_kg else "not stated"),
    ]
    if visit["note"]:
        rows.append(("visit note", visit["note"]))
    if s.notes:
        rows.append(("notes", s.notes))
    pdf.rows(rows, (50, 130))


def _profile(pdf: ReportPDF, report: dict) -> None:
    p = report["profile"]
    pdf.heading(f"Muscle profile: {p['description']}")
    rows = [(label, f"{r:g}", f"{l:g}") for label, r, l in p["rows"]]
    pdf.rows(rows, (70, 30, 30), ("muscle group (strength, 1 = healthy)", "right", "left"))
    pdf.paragraph(
        f"Activation time constant x{p['tau_act_scale']:g}, deactivation x{p['tau_deact_scale']:g} "
        f"(1 = healthy). Profile digest {p['digest']}."
    )


def _region(pdf: ReportPDF, report: dict) -> None:
    region, summary = report["region"], report["summary"]
    pdf.heading("Balance region")
    if region is None:
        pdf.paragraph("No region was computed for this visit.")
        return
    pdf.paragraph(
        f"Region #{region.id} ({region.controller}, {region.strategy}), computed "
        f"{region.created_at.date().isoformat()}; PBR area {region.pbr_area:.4f} m*m/s."
    )
    if region.adaptation_warning:
        _warning(pdf, f"Region #{region.id} ({region.controller}). {region.adaptation_warning}")
    if summary is not None and summary.reference_status == "matched":
        pdf.paragraph(
            f"Compared with healthy reference #{summary.reference_id}, sampled the same way "
            f"({summary.reference_trials} trials)."
        )
    elif summary is not None:
        pdf.paragraph(f"No matched reference: {summary.note}", style="B")
    _plot(pdf, report)
    if summary is None or summary.text is None:
        pdf.paragraph("No healthy reference region to compare with yet.")
        return
    pdf.paragraph(f"{summary.reading.capitalize()}. {summary.text}", 9.5, "")
    pdf.rows(summary_rows(summary), (55, 125))
    pdf.paragraph(f"Reading: {summary.thresholds}.", 8)
    for caveat in summary.caveats:
        pdf.paragraph(f"- {caveat}", 8, "I")


def _warning(pdf: ReportPDF, text: str) -> None:
    """A paragraph the reader must not miss: bold, in the dashboard's warning colour."""
    pdf.set_text_color(*WARNING_COLOUR)
    pdf.paragraph(text, 9.5, "B")
    pdf.set_text_color(0, 0, 0)


def _plot(pdf: ReportPDF, report: dict) -> None:
    """The region's PBR (solid) and BR (dashed) over the reference's PBR (grey), with the LIP limits."""
    outlines, omega = report["outlines"], report["omega"] or 3.0
    points = [pt for rings in outlines.values() for ring in rings for pt in ring]
    if not points:
        return
    v_lo = min(min(v for _, v in points) * 1.1, -0.1)
    v_hi = max(max(v for _, v in points) * 1.1, 0.1)
    if pdf.will_page_break(PLOT_H + 12):
        pdf.add_page()
    left, top = pdf.l_margin + 12, pdf.get_y() + 6
    (x_lo, x_hi) = PLOT_X_RANGE

    def at(x: float, v: float) -> tuple[float, float]:
        return left + (x - x_lo) / (x_hi - x_lo) * PLOT_W, top + (v_hi - v) / (v_hi - v_lo) * PLOT_H

    pdf.set_draw_color(0, 0, 0)
    pdf.set_line_width(0.2)
    pdf.rect(left, top, PLOT_W, PLOT_H)
    with pdf.rect_clip(left, top, PLOT_W, PLOT_H):
        pdf.set_draw_color(150, 150, 150)
        with pdf.local_context(dash_pattern={"dash": 1.2, "gap": 1.2}):
            for u in (TOE_M, HEEL_M):
                pdf.line(*at(x_lo, omega * (u - x_lo)), *at(x_hi, omega * (u - x_hi)))
            pdf.set_draw_color(0, 0, 0)
            pdf.line(*at(x_lo, 0.0), *at(x_hi, 0.0))
        for name in ("reference_pbr", "region_br", "region_pbr"):
            pdf.set_draw_color(*COLOURS[name])
            pdf.set_line_width(0.5 if name != "region_br" else 0.3)
            dash = {"dash": 1.5, "gap": 1.0} if name == "region_br" else {"dash": 0, "gap": 0}
            with pdf.local_context(dash_pattern=dash):
                for ring in outlines.get(name, []):
                    pdf.polyline([at(x, v) for x, v in ring])
    pdf.set_font("Helvetica", "", 7)
    pdf.set_text_color(0, 0, 0)
    for x in (-0.2, -0.1, 0.0, 0.1, 0.2, 0.3):
        px, _ = at(x, v_lo)
        pdf.text(px - 2, top + PLOT_H + 3.5, f"{x:g}")
    for v in (v_lo, 0.0, v_hi):
        _, py = at(x_lo, v)
        pdf.text(left - 10, py + 1, f"{v:.2f}")
    pdf.text(left + PLOT_W / 2 - 25, top + PLOT_H + 7.5, "COM x relative to the ankle (m)")
    pdf.text(left - 11, top - 3.5, "v (m/s)")
    key_x = left + PLOT_W + 3
    for i, (name, label) in enumerate(
        (("region_pbr", "region PBR"), ("region_br", "region BR (dashed)"), ("reference_pbr", "healthy PBR"))
    ):
        pdf.set_text_color(*COLOURS[name])
        pdf.text(key_x, top + 5 + 5 * i, label)
    pdf.set_text_color(120, 120, 120)
    pdf.text(key_x, top + 20, "LIP limits (dashed)")
    pdf.set_text_color(0, 0, 0)
    pdf.set_y(top + PLOT_H + 10)


def _recordings(pdf: ReportPDF, report: dict) -> None:
    pdf.heading("Force-platform recordings")
    if not report["recordings"]:
        pdf.paragraph("No recording was imported for this visit.")
        return
    rows = []
    for rec in report["recordings"]:
        for method, m in (rec["margins"] or {}).items():
            exit_s = "never" if m["first_exit_time_s"] is None else f"{m['first_exit_time_s']:.2f} s"
            rows.append(
                (
                    f"{rec['label']} (#{rec['id']}, {rec['duration_s']:.0f} s)",
                    method.replace("_", " "),
                    f"{100 * m['fraction_inside']:.1f}%",
                    f"{100 * m['min_margin_m']:.2f} cm at {m['min_margin_time_s']:.2f} s",
                    exit_s,
                )
            )
        if not rec["margins"]:
            rows.append((f"{rec['label']} (#{rec['id']})", "-", "no region", "-", "-"))
    pdf.rows(rows, (50, 30, 25, 45, 30), ("recording", "COM method", "time inside", "minimum margin", "first exit"))
    pdf.paragraph(
        "Margins against the visit's region (its BR): distance to the edge in (x, v / omega), positive inside.", 8
    )


def _change(pdf: ReportPDF, report: dict) -> None:
    pdf.heading("Change since the previous visit")
    c = report["change"]
    if c is None:
        pdf.paragraph("No earlier visit with a region to compare with.")
        return
    pdf.paragraph(
        f"Against visit v{c['previous_version']} ({c['previous_date']}, region #{c['previous_region_id']}): "
        f"PBR area {c['area_pct_points']:+.0f} percentage points of the healthy reference, reach forward "
        f"{c['forward_cm']:+.1f} cm, backward {c['backward_cm']:+.1f} cm; reading {c['previous_reading']} -> "
        f"{c['reading']}."
        + ("" if c["both_matched"] else " One of the two readings is not against a matched reference.")
    )
