"""A whole class at once and the LMS formats: ``grader bulk`` (:func:`grader.instructor.bulk.run`)
and ``grader gradescope package|run`` (:mod:`grader.instructor.lms.gradescope`)."""

from __future__ import annotations

import os
import sys
import time
from datetime import datetime
from pathlib import Path
from typing import Annotated

import typer
from pydantic import ValidationError
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from grader.cli.common import (
    ASSIGNMENT,
    TIMEOUT,
    AssetsOpt,
    AssignmentOpt,
    DataOpt,
    FlagHelp,
    LangOpt,
    TimeoutOpt,
    console,
    course,
    err,
    invalid_settings,
    load,
    usage_error,
)
from grader.course import rules
from grader.course.clock import parse_time
from grader.instructor import bulk as bulk_mod
from grader.instructor.lms import gradescope as gs
from grader.instructor.lms.archive import SourceError
from grader.instructor.lms.moodle import NoRowMatches
from grader.instructor.lms.worksheet import WorksheetError
from grader.instructor.run import MixedTextures, describe_sets
from grader.settings import Settings

app = typer.Typer()
gradescope_app = typer.Typer(help="Gradescope's autograder: package it; run it (inside Gradescope's container).", no_args_is_help=True)
app.add_typer(gradescope_app, name="gradescope")


class LineProgress:
    """Progress for logs (CI, nohup): a line every ``every`` entries with the count, the rate
    and the time left; stderr that is a terminal gets a live bar instead."""

    def __init__(self, every: int) -> None:
        self.every, self.start = max(every, 1), time.perf_counter()
        self.first: int | None = None  # the count at the first call (entries that needed no grading)
        self.last = 0

    def __call__(self, done: int, total: int) -> None:
        if self.first is None:
            self.first = self.last = done
            print(f"grading {total - done} of {total} entries" + (f" ({done} need no grading)" if done else ""),
                  file=sys.stderr, flush=True)
            return
        if done - self.last < self.every and done < total:
            return
        self.last = done
        elapsed = time.perf_counter() - self.start
        rate = (done - self.first) / elapsed if elapsed > 0 else 0.0
        eta = f"{(total - done) / rate:.0f} s" if rate > 0 else "-"
        print(f"graded {done}/{total} ({rate:.1f} entries/s, ETA {eta})", file=sys.stderr, flush=True)


BULK_EPILOG = (
    "Outputs in OUT: grades.csv (UTF-8 with BOM), json/<id>.json (each entry's grader grade --json), "
    "report.html, thumbs/; for a Moodle download also <assignment>-moodle-feedback.zip (\"Upload multiple "
    "feedback files in a zip\") and pictures/; with --worksheet the filled worksheet (same name; upload it "
    "with \"Upload grading worksheet\"); with --gradescope gradescope/<id>/results.json; manifest.json (what "
    "the run wrote: a later run into OUT removes what it no longer writes). docs/LMS.md walks through it.\n\n"
    "Textures, language: the course's (grader course show --data DATA), --assets and --lang for this run only.\n\n"
    "Exit codes: 0 done; 1 the worksheet matches none of the submissions (nothing graded), or the results were "
    "graded with different texture sets (nothing exported; --allow-mixed); 2 usage error "
    "(input that is no ZIP or folder, a worksheet Moodle would refuse, unknown assignment or assets); "
    "130 interrupted (the output holds what was graded: run again with --resume).")
_DEFAULT = bulk_mod.Options()  # every flag's default is the library's: a default Options' field


@app.command(cls=FlagHelp, epilog=BULK_EPILOG)
def bulk(source: Annotated[Path, typer.Argument(
                                                help="Moodle \"Download all submissions\" ZIP, the folder it unpacks to, or a folder of "
                                                     ".frag files")],
         out: Annotated[Path, typer.Option("--out", help="output folder")],
         assignment: AssignmentOpt = ASSIGNMENT, assets: AssetsOpt = None,
         jobs: Annotated[int, typer.Option("--jobs", "-j", help="grading workers (0: one per 16 files, at most cores + 1)")] = _DEFAULT.jobs,
         worksheet: Annotated[Path | None, typer.Option("--worksheet",
                                                        help="Moodle offline grading worksheet CSV to fill "
                                                            "(Grade, Feedback comments)")] = _DEFAULT.worksheet,
         encoding: Annotated[str, typer.Option("--encoding",
                                               help="the worksheet's encoding: auto (a BOM, else UTF-8, else cp932), "
                                                    "utf-8, cp932, ...")] = _DEFAULT.encoding,
         delimiter: Annotated[str | None, typer.Option("--delimiter",
                                                       help="the worksheet's separator: comma, semicolon, tab, colon (default: found from "
                                                            "its header)")] = _DEFAULT.delimiter,
         overwrite: Annotated[bool, typer.Option("--overwrite",
                                                 help="replace grades already entered in Moodle (default: keep them)")] = _DEFAULT.overwrite,
         missing_as_zero: Annotated[bool, typer.Option("--missing-as-zero",
                                                       help="0 for a submission with nothing gradable (default: leave the grade blank, the "
                                                            "comment says why)")] = _DEFAULT.missing_as_zero,
         feedback_zip: Annotated[bool, typer.Option("--feedback-zip/--no-feedback-zip",
                                                    help="write Moodle's feedback-files ZIP for a Moodle download")] = _DEFAULT.feedback_zip,
         resume: Annotated[bool, typer.Option("--resume", help="skip entries already graded in OUT with the same content")] = _DEFAULT.resume,
         gradescope: Annotated[bool, typer.Option("--gradescope", help="also write Gradescope results.json files")] = _DEFAULT.gradescope,
         progress_every: Annotated[int, typer.Option("--progress-every", help="when stderr is not a terminal: a progress line every N entries")] = 25,
         timeout: TimeoutOpt = TIMEOUT,
         broker: Annotated[str | None, typer.Option("--broker", help="Celery broker URL: grade on the worker farm")] = _DEFAULT.broker,
         data: DataOpt = None, lang: LangOpt = None,
         due: Annotated[str | None, typer.Option("--due", help="the due time (ISO; without an offset, in the course's "
                                                  "time zone): lateness from each worksheet row's Last modified "
                                                  "(submission); needs --worksheet")] = None,
         late_penalty: Annotated[float | None, typer.Option("--late-penalty",
                                                            help="percent of the points per started --per interval late")] = None,
         per: Annotated[str | None, typer.Option("--per", help="hour or day")] = None,
         late_floor: Annotated[float | None, typer.Option("--late-floor",
                                                          help="percent of the points a penalty never goes below")] = None,
         allow_mixed: Annotated[bool, typer.Option("--allow-mixed",
                                                   help="export results graded with different texture sets "
                                                        "(default: refuse, saying how many of each)")] = _DEFAULT.allow_mixed) -> None:
    """Grade a whole class with the course's textures, in the course's language: grades.csv,
    per-entry JSON, report.html, and the Moodle worksheet and feedback files (or Gradescope
    results) to upload."""
    s, c = course(data, assets=assets, lang=lang)
    load(assignment, s.assets)
    schedule = late_policy(due, late_penalty, per, late_floor, s.timezone)
    opts = bulk_mod.Options(jobs=jobs, worksheet=worksheet, encoding=encoding, delimiter=delimiter, overwrite=overwrite,
                            missing_as_zero=missing_as_zero, feedback_zip=feedback_zip, resume=resume,
                            gradescope=gradescope, assets=s.assets, timeout_s=timeout, broker=broker, lang=c.language,
                            allow_mixed=allow_mixed, schedule=schedule, zone=s.timezone,
                            extensions=course_extensions(s.data_dir, assignment) if schedule else {})
    try:
        summary = _run_with_progress(source, assignment, out, opts, progress_every)
    except (NoRowMatches, MixedTextures) as exc:
        err.print(f"[red]error:[/red] {escape(str(exc))}")
        raise typer.Exit(1) from None
    except (SourceError, WorksheetError) as exc:
        raise usage_error(escape(str(exc))) from None
    except ValidationError as exc:  # a malformed GRADER_* variable, read for the pool
        if exc.title != Settings.__name__:
            raise
        raise invalid_settings(exc) from None
    _print_summary(summary, out, c.texture_label)
    if summary.interrupted:
        err.print("[yellow]interrupted: the output holds what was graded; run again with --resume[/yellow]")
        raise typer.Exit(130)


def course_extensions(data_dir: Path, assignment: str) -> dict[str, datetime]:
    """The extensions of ``assignment`` kept in the data directory (``grader extension grant``),
    by student id and by the roster's e-mail address (case folded), for ``bulk --due``; none when
    the directory has no database (nothing is created)."""
    if not (data_dir / "grader.db").exists():
        return {}
    from grader.service.store import Store

    store = Store(data_dir)
    emails = {u.student_id: u.email for u in store.users()}
    got: dict[str, datetime] = {}
    for ext in store.extensions(assignment):
        got[ext.student_id.casefold()] = ext.due
        if emails.get(ext.student_id):
            got[emails[ext.student_id].strip().casefold()] = ext.due
    return got


def late_policy(due: str | None, penalty: float | None, per: str | None, floor: float | None,
                zone: str) -> rules.Schedule | None:
    """The schedule ``--due`` and its late policy make (the service's rule, grader/course/rules.py:
    its defaults are the policy's), or None without ``--due``; a usage error for a time that does
    not read or a policy that cannot be."""
    if due is None:
        if any(v is not None for v in (penalty, per, floor)):
            raise usage_error("--late-penalty, --per and --late-floor need --due")
        return None
    given = {k: v for k, v in (("late_penalty", penalty), ("per", per), ("late_floor", floor)) if v is not None}
    try:
        return rules.Schedule(due=parse_time(due, zone), **given)  # type: ignore[arg-type]
    except ValueError as exc:
        raise usage_error(escape(str(exc))) from None


def _run_with_progress(source: Path, assignment: str, out: Path, opts: bulk_mod.Options, every: int) -> bulk_mod.Summary:
    """:func:`grader.instructor.bulk.run` with progress on stderr: a live bar on a terminal, else lines."""
    if not sys.stderr.isatty():
        return bulk_mod.run(source, assignment, out, options=opts, progress=LineProgress(every))
    columns = (TextColumn("grading"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), TextColumn("eta"), TimeRemainingColumn())
    with Progress(*columns, console=err, transient=False) as bar:
        task = bar.add_task("grading", total=None)
        return bulk_mod.run(source, assignment, out, options=opts,
                            progress=lambda done, total: bar.update(task, completed=done, total=total))


def _print_summary(summary: bulk_mod.Summary, out: Path, textures: str) -> None:
    """What the run did, the texture set first: a grade is only the course's when its textures are."""
    graded, errors = summary.graded(), summary.errors()
    median = summary.median()
    reused = sum(r.reused for r in summary.rows)
    sets = describe_sets(summary.textures) if summary.textures else f"nothing graded with {textures}"
    console.print(f"{len(summary.rows)} entries: {len(graded)} graded, {len(errors)} with errors"
                  + (f", {reused} reused (--resume)" if reused else "")
                  + f"; median score {'-' if median is None else f'{median:g}'}; {summary.wall_s:.1f} s; graded {sets}",
                  markup=False)
    for s in summary.skipped:
        console.print(f"  skipped {s}", markup=False)
    ws = summary.worksheet
    if ws is not None:
        console.print(f"worksheet: {ws.filled} rows filled, {len(ws.unmatched_rows)} left unchanged"
                      + (f" ({', '.join(ws.unmatched_rows[:10])})" if ws.unmatched_rows else ""), markup=False)
        console.print(f"  {ws.blank} left blank (no usable submission; the comment says why; --missing-as-zero writes 0), "
                      f"{ws.kept} kept (a grade was already entered in Moodle; --overwrite replaces it), "
                      f"{ws.overwritten} overwritten, {ws.locked} locked in Moodle", markup=False)
        if ws.unmatched_entries:
            console.print(f"  no worksheet row for {len(ws.unmatched_entries)} submission(s): {', '.join(ws.unmatched_entries[:10])}", markup=False)
        console.print(f"  wrote {ws.path}: upload it with \"Upload grading worksheet\" (docs/LMS.md)", markup=False)
    for line in summary.messages:
        console.print(line, markup=False)
    console.print(f"wrote {out / 'grades.csv'}, {out / 'report.html'}, {out / 'json'}/", markup=False)


@gradescope_app.command("package", cls=FlagHelp, epilog="Exit codes: 0 written; 2 usage error (unknown assignment or assets).")
def gradescope_package(assignment: AssignmentOpt = ASSIGNMENT, assets: AssetsOpt = None,
                       out: Annotated[Path, typer.Option("--out", help="the zip to write")] = Path("autograder.zip"),
                       data: DataOpt = None, lang: LangOpt = None) -> None:
    """Write autograder.zip (setup.sh, run_autograder, the grader, the assignment, the course's
    textures and language): upload it as the Gradescope assignment's autograder."""
    s, c = course(data, assets=assets, lang=lang)
    load(assignment, s.assets)
    names = gs.package(assignment, out, assets=s.assets, lang=c.language)
    console.print(f"wrote {out} ({len(names)} files: setup.sh, run_autograder, the grader, {assignment}, "
                  f"{c.texture_label}, language {c.language})", markup=False)


@gradescope_app.command("run", cls=FlagHelp, epilog="Exit codes: 0 results.json written; 2 usage error.")
def gradescope_run(assignment: AssignmentOpt = ASSIGNMENT, assets: AssetsOpt = None,
                   root: Annotated[Path | None, typer.Option("--root",
                                                             help="Gradescope's folder (default: $AUTOGRADER_ROOT, else /autograder)")] = None,
                   timeout: TimeoutOpt = TIMEOUT, data: DataOpt = None, lang: LangOpt = None) -> None:
    """Grade ROOT/submission/ and write ROOT/results/results.json (what run_autograder does, with
    the package's course: --data is the folder holding its course.json)."""
    # AUTOGRADER_ROOT is Gradescope's variable (its run_autograder script reads it too), not a grader setting
    base = root or Path(os.environ.get("AUTOGRADER_ROOT") or gs.DEFAULT_ROOT)
    s, c = course(data, assets=assets, lang=lang)
    load(assignment, s.assets)
    body = gs.grade_submission(assignment, base, assets=s.assets, timeout_s=timeout, lang=c.language)
    print(f"{body['extra_data']['status']}: score {body['score']}; wrote {base / 'results' / 'results.json'}")
