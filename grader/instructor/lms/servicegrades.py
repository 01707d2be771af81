"""The service's grades into a downloaded Moodle grading worksheet, without LTI (``grader export
moodle``): each row of the worksheet that names a student of the course (its e-mail address, or
its local part as a student id: :func:`.moodle.by_email`, as ``grader bulk`` finds a row's
extension) gets that student's final grade (the counting submission's score after its late
penalty, or the instructor's override: :mod:`grader.course.term`) on the worksheet's scale and the
comment in the course's language, by the same rules and writer as ``grader bulk --worksheet``
(:func:`.moodle.fill_row`, :meth:`.worksheet.Worksheet.render`: a locked row, a grade already
entered, Moodle's encoding, delimiter and header language all stay as they are).

The service's side (reading its store) is the caller's: this module takes one
:class:`ServiceGrade` per student and never imports the service."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from grader.course import rules
from grader.engine.result import Result, Status
from grader.fileio import atomic_write
from grader.i18n import N_, Text
from grader.instructor.lms.moodle import by_email, fill_row
from grader.instructor.lms.worksheet import Worksheet
from grader.instructor.run import Entry, WorksheetReport


@dataclass
class ServiceGrade:
    """One student's standing in the service, as a worksheet row needs it."""

    student_id: str
    name: str
    email: str
    final: float | None  # the grade that counts (None: nothing counts yet)
    result: Result | None = None  # the counting submission's result (None: none, e.g. an override alone)
    source: bytes | None = None  # its source (the comment's compiler messages name its lines)
    late: rules.Final | None = None  # the counting submission's lateness and penalty
    override_reason: str | None = None  # the instructor's override, and why

    def entry(self, assignment: str, max_score: float) -> tuple[Entry, Result]:
        """The grade as the run model's entry and result, for the worksheet's writer."""
        entry = Entry(self.student_id, self.name, "participant", chosen=assignment, data=self.source)
        result = self.result
        if self.override_reason is not None and self.final is not None:
            entry.notes.append(Text(N_("set by your instructor: %(reason)s"), {"reason": self.override_reason}))
            if result is None:  # a grade without a submission (an oral exam): the grade alone
                entry.data = b""
                result = Result(assignment=assignment, status=Status.graded, score=self.final, max_score=max_score)
        if result is None:  # nothing submitted: no grade, and the comment says why
            result = Result(assignment=assignment, status=Status.rejected, score=0, max_score=max_score)
        raw = self.late.raw if self.late is not None else result.score
        late = self.late.late_seconds if self.late is not None else 0
        penalty = self.late.penalty_points if self.late is not None else 0.0
        entry.late = rules.Final(self.student_id, raw, late, penalty, self.final)
        return entry, result


def fill(ws: Worksheet, grades: list[ServiceGrade], out: Path, *, assignment: str, max_score: float,
         lang: str | None, overwrite: bool = False) -> WorksheetReport:
    """Fill ``ws`` with ``grades`` and write it into ``out`` under its own name (never over the
    worksheet read); rows of no student of the service are left as they were and listed."""
    known: dict[str, ServiceGrade] = {}
    for g in grades:
        for key in (g.student_id, g.email):
            if key:
                known.setdefault(key.strip().casefold(), g)
    report = WorksheetReport()
    filled: set[str] = set()
    for i in range(len(ws.rows)):
        grade = by_email(ws, i, known)
        if grade is None:
            if any(v.strip() for v in ws.rows[i].values()):
                report.unmatched_rows.append(ws.cell(i, "identifier") or f"row {i + 2}")
            continue
        entry, result = grade.entry(assignment, max_score)
        fill_row(ws, i, entry, result, {"lang": lang, "overwrite": overwrite}, report)
        filled.add(grade.student_id)
    report.unmatched_entries = [f"{g.name} ({g.student_id})" for g in grades if g.student_id not in filled]
    out.mkdir(parents=True, exist_ok=True)
    target = out / ws.path.name
    if target.resolve() == ws.path.resolve():
        target = out / f"{ws.path.stem}-filled{ws.path.suffix}"
    atomic_write(target, ws.render())
    report.path = target
    return report
