"""``grader export moodle``: the service's final grades into a downloaded Moodle grading worksheet
(no LTI), with comments in the course's language (:mod:`grader.instructor.lms.servicegrades`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from grader.cli.common import DataOpt, LangOpt, console, course, load, usage_error
from grader.instructor.lms import servicegrades
from grader.instructor.lms.worksheet import WorksheetError
from grader.instructor.lms.worksheet import read as read_worksheet
from grader.service.export import service_grades
from grader.service.store import Store

app = typer.Typer()
export_app = typer.Typer(help="The service's grades into an LMS's files.", no_args_is_help=True)
app.add_typer(export_app, name="export")


@export_app.command("moodle")
def moodle(worksheet: Annotated[Path, typer.Option("--worksheet", help="the assignment's grading worksheet, as Moodle "
                                                   "downloaded it (Download grading worksheet)")],
           out: Annotated[Path, typer.Option("--out", help="folder for the filled worksheet (same name)")],
           assignment: Annotated[str | None, typer.Option(help="the service's assignment (default: GRADER_DEFAULT_ASSIGNMENT)")] = None,
           encoding: Annotated[str, typer.Option(help="the worksheet's encoding (auto: a BOM, else UTF-8, else cp932)")] = "auto",
           delimiter: Annotated[str | None, typer.Option(help="the worksheet's separator (default: from its header)")] = None,
           overwrite: Annotated[bool, typer.Option(help="replace grades already entered in Moodle")] = False,
           data: DataOpt = None, lang: LangOpt = None) -> None:
    """Fill WORKSHEET with the service's final grades (the counting submission after its late
    penalty, or the override) and comments in the course's language; rows are the students whose
    e-mail address (or its local part, as a student id) the service knows. Upload the file with
    "Upload grading worksheet"."""
    s, c = course(data, lang=lang)
    store = Store(s.data_dir)
    name = assignment or s.default_assignment
    max_score = load(name, s.assets).spec.assignment.max_score
    try:
        ws = read_worksheet(worksheet, encoding=encoding, delimiter=delimiter)
    except WorksheetError as exc:
        raise usage_error(str(exc)) from None
    report = servicegrades.fill(ws, service_grades(store, name, max_score), out, assignment=name,
                                max_score=max_score, lang=c.language, overwrite=overwrite)
    console.print(f"worksheet: {report.filled} rows filled, {report.blank} left blank, {report.kept} kept, "
                  f"{report.locked} locked, {len(report.unmatched_rows)} rows of no student here", markup=False)
    if report.unmatched_entries:
        console.print(f"  no worksheet row for {', '.join(report.unmatched_entries)}", markup=False)
    console.print(f"  wrote {report.path}: upload it with \"Upload grading worksheet\" (docs/LMS.md)", markup=False)
