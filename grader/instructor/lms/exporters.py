"""The exporters of every run, whatever its format: grades.csv and the class report (the order
all exporters run in is :data:`.registry.EXPORTERS`)."""

from __future__ import annotations

from datetime import datetime
from zoneinfo import ZoneInfo

from grader.fileio import atomic_open, atomic_write
from grader.i18n import N_, translator
from grader.instructor import csvsafe, report
from grader.instructor.feedback import feedback
from grader.instructor.lms.base import ExportContext, Exporter


class GradesCsvExporter(Exporter):
    """``grades.csv``: one row per entry; UTF-8 with a BOM (Excel shows Japanese names), and no
    cell a spreadsheet would run as a formula (:mod:`grader.instructor.csvsafe`)."""

    name = "grades-csv"

    def write(self, ctx: ExportContext) -> None:
        a = ctx.assignment
        cases = [c.name for c in a.spec.cases]
        lang = ctx.options.get("lang")
        _ = translator(lang)
        buf = [["identifier", "full_name", "score", "max_score", "status", "flags", "findings",
                *[f"{c}_score" for c in cases], *[f"{c}_ssim" for c in cases], "feedback", "file", "source_sha256"]]
        term = ctx.summary.schedule is not None  # bulk --due: the late policy's columns, after today's
        if term:
            buf[0] += ["submitted_at", "late_seconds", "penalty_points", "final_score"]
        for row in ctx.summary.rows:
            r = row.result
            if r is None:
                buf.append([row.entry.identifier, row.entry.full_name, "", f"{a.spec.assignment.max_score:g}",
                            _(N_("not graded (interrupted)")), "", "", *[""] * (2 * len(cases)), "", row.entry.chosen or "", ""]
                           + ([""] * 4 if term else []))
                continue
            by_name = {c.name: c for c in r.cases}
            buf.append([row.entry.identifier, row.entry.full_name, f"{r.score:g}", f"{r.max_score:g}", r.status.value,
                        " ".join(r.flags), " ".join(f.tag for f in r.findings),
                        *[f"{by_name[c].score:.4f}" if c in by_name else "" for c in cases],
                        *[f"{by_name[c].ssim:.5f}" if c in by_name and by_name[c].ssim is not None else "" for c in cases],
                        feedback(r, row.entry, lang), row.entry.chosen or "", r.source_sha256]
                       + (term_cells(row, ctx.summary.zone) if term else []))
        with atomic_open(ctx.wrote(ctx.out / "grades.csv"), "w", newline="", encoding="utf-8-sig") as fh:
            csvsafe.writer(fh).writerows(buf)


def local_iso(at: datetime, zone: str) -> str:
    """``at`` in the course's ``zone`` with its offset, as every page shows times:
    ``2027-01-16T00:00:34+09:00``."""
    return at.astimezone(ZoneInfo(zone)).isoformat(timespec="seconds")


def term_cells(row, zone: str) -> list[str]:
    """submitted_at (ISO, in the course's zone with its offset), late_seconds, penalty_points
    and final_score of an entry."""
    late, at = row.entry.late, row.entry.submitted_at
    return [local_iso(at, zone) if at else "", str(late.late_seconds) if late else "",
            f"{late.penalty_points:g}" if late else "", f"{late.final_score:g}" if late and late.final_score is not None else ""]


class ReportExporter(Exporter):
    """``report.html``: the class at a glance (:mod:`grader.instructor.report`)."""

    name = "report"

    def write(self, ctx: ExportContext) -> None:
        atomic_write(ctx.wrote(ctx.out / "report.html"), report.render_html(ctx.summary, ctx.assignment, ctx.options.get("lang")).encode("utf-8"))

