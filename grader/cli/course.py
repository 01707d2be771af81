"""The course term from the command line: ``grader schedule set|show``, ``grader extension
grant|list|revoke``, ``grader override set|clear`` and ``grader audit``. Times are read and shown
in the course's time zone (``GRADER_TIMEZONE``); every change is in the audit log."""

from __future__ import annotations

import getpass
from typing import Annotated

import typer

from grader.cli.common import DataOpt, settings, usage_error
from grader.course import rules
from grader.course.clock import clock_for, parse_time, show
from grader.course.term import describe
from grader.service.store import Store

app = typer.Typer()
schedule_app = typer.Typer(help="When an assignment opens, is due and closes, and its late policy.", no_args_is_help=True)
extension_app = typer.Typer(help="A student's own due time.", no_args_is_help=True)
override_app = typer.Typer(help="An instructor's final score for a student, with a reason.", no_args_is_help=True)
app.add_typer(schedule_app, name="schedule")
app.add_typer(extension_app, name="extension")
app.add_typer(override_app, name="override")

WHO = "cli:" + getpass.getuser()
TimeOpt = Annotated[str | None, typer.Option(help="ISO time; without an offset, in the course's time zone")]


def _open(data) -> tuple[Store, str]:
    s = settings(data_dir=data)
    store = Store(s.data_dir)
    store.clock = clock_for(s.clock_file)
    return store, s.timezone


def _time(text: str | None, zone: str):
    try:
        return parse_time(text, zone) if text else None
    except ValueError as exc:
        raise usage_error(str(exc)) from None


@schedule_app.command("set")
def schedule_set(assignment: str, due: TimeOpt = None, opens: TimeOpt = None, close: TimeOpt = None,
                 late_penalty: Annotated[float, typer.Option(help="percent of max_score per started interval")] = 0.0,
                 per: Annotated[str, typer.Option(help="hour or day")] = "day",
                 late_floor: Annotated[float, typer.Option(help="percent of max_score a penalty never goes below")] = 0.0,
                 counts: Annotated[str, typer.Option(help="latest or best")] = "latest",
                 reason: Annotated[str, typer.Option(help="why, for the audit log")] = "", data: DataOpt = None) -> None:
    """Set an assignment's schedule (it takes effect at once)."""
    store, zone = _open(data)
    try:
        schedule = rules.Schedule(due=_time(due, zone), opens=_time(opens, zone), close=_time(close, zone),
                                  late_penalty=late_penalty, per=per, late_floor=late_floor, counts=counts)  # type: ignore[arg-type]
    except ValueError as exc:
        raise usage_error(str(exc)) from None
    store.set_schedule(assignment, schedule, WHO, reason)
    _print_schedule(assignment, schedule, zone)


@schedule_app.command("show")
def schedule_show(assignment: Annotated[str | None, typer.Argument()] = None, data: DataOpt = None) -> None:
    """Print the schedules (no schedule: always open, nothing late)."""
    store, zone = _open(data)
    from grader.engine import assignment as assignment_mod

    for name in [assignment] if assignment else assignment_mod.available():
        _print_schedule(name, store.schedule(name), zone)


def _print_schedule(name: str, s: rules.Schedule | None, zone: str) -> None:
    if s is None:
        print(f"{name}\tno schedule (always open, nothing late)")
        return
    print(f"{name}\topens {show(s.opens, zone) or '-'}\tdue {show(s.due, zone) or '-'}\tcloses {show(s.close, zone) or '-'}"
          f"\tlate {s.late_penalty:g}% per {s.per}, floor {s.late_floor:g}%\tcounts {s.counts}")


@extension_app.command("grant")
def extension_grant(student: Annotated[str, typer.Option()], assignment: Annotated[str, typer.Option()],
                    due: Annotated[str, typer.Option(help="ISO time; without an offset, in the course's time zone")],
                    close: TimeOpt = None, reason: Annotated[str, typer.Option()] = "", data: DataOpt = None) -> None:
    """Give a student their own due time (and close: without one, the later of the class's and theirs)."""
    store, zone = _open(data)
    store.grant_extension(student, assignment, _time(due, zone), _time(close, zone), WHO, reason)  # type: ignore[arg-type]
    print(f"{student}\t{assignment}\tdue {show(_time(due, zone), zone)}")


@extension_app.command("list")
def extension_list(assignment: Annotated[str | None, typer.Option()] = None, data: DataOpt = None) -> None:
    store, zone = _open(data)
    for e in store.extensions(assignment):
        print(f"{e.student_id}\t{e.assignment}\tdue {show(e.due, zone)}\tcloses {show(e.close, zone) or '-'}")


@extension_app.command("revoke")
def extension_revoke(student: Annotated[str, typer.Option()], assignment: Annotated[str, typer.Option()],
                     reason: Annotated[str, typer.Option()] = "", data: DataOpt = None) -> None:
    store, _ = _open(data)
    if not store.revoke_extension(student, assignment, WHO, reason):
        raise usage_error(f"{student} has no extension for {assignment}")


def _override(student: str, assignment: str, score: float | None, reason: str, data) -> None:
    store, _ = _open(data)
    try:
        changed = store.set_override(student, assignment, score, reason, WHO)
    except ValueError as exc:
        raise usage_error(str(exc)) from None
    if not changed:
        raise usage_error(f"{student} has no override for {assignment}")


@override_app.command("set")
def override_set(student: Annotated[str, typer.Option()], assignment: Annotated[str, typer.Option()],
                 score: Annotated[float, typer.Option()], reason: Annotated[str, typer.Option()], data: DataOpt = None) -> None:
    """The student's final score for the assignment everywhere, until cleared."""
    _override(student, assignment, score, reason, data)


@override_app.command("clear")
def override_clear(student: Annotated[str, typer.Option()], assignment: Annotated[str, typer.Option()],
                   reason: Annotated[str, typer.Option()], data: DataOpt = None) -> None:
    _override(student, assignment, None, reason, data)


@app.command("audit")
def audit(assignment: Annotated[str | None, typer.Option()] = None, data: DataOpt = None) -> None:
    """Every schedule, extension, override and class regrade change, oldest first."""
    store, zone = _open(data)
    for e in store.audit(assignment):
        print(f"{show(e.at, zone)}\t{e.who}\t{e.what}\t{e.assignment}\t{e.student_id or '-'}"
              f"\t{describe(e.old, zone)} -> {describe(e.new, zone)}\t{e.reason}")


