"""The course from the command line: ``grader course set|show`` (its textures, language and time
zone, kept in the data directory), ``grader schedule set|show``, ``grader extension
grant|list|revoke``, ``grader override set|clear`` and ``grader audit``. Times are read and shown
in the course's time zone (``GRADER_TIMEZONE`` overrides it); every term change is in the audit log."""

from __future__ import annotations

import getpass
from typing import Annotated

import typer
from rich.markup import escape

from grader.cli.common import DataOpt, course, settings, usage_error
from grader.course import changes, rules
from grader.course import settings as course_settings
from grader.course.clock import clock_for, show
from grader.course.store import Extension
from grader.course.term import Rules, describe
from grader.service.store import Store

app = typer.Typer()
course_app = typer.Typer(help="The course's textures, language and time zone, in the data directory: every "
                              "command and the service use them.", no_args_is_help=True)
app.add_typer(course_app, name="course")
schedule_app = typer.Typer(help="When an assignment opens, is due and closes, and its late policy.", no_args_is_help=True)
extension_app = typer.Typer(help="A student's own due time.", no_args_is_help=True)
override_app = typer.Typer(help="An instructor's final score for a student, with a reason.", no_args_is_help=True)
app.add_typer(schedule_app, name="schedule")
app.add_typer(extension_app, name="extension")
app.add_typer(override_app, name="override")

WHO = "cli:" + getpass.getuser()
TimeOpt = Annotated[str | None, typer.Option(help="ISO time; without an offset, in the course's time zone")]


def _open(data) -> tuple[Store, str]:
    s, _ = course(data)  # the course's time zone, unless GRADER_TIMEZONE overrides it (said on stderr)
    store = Store(s.data_dir)
    store.clock = clock_for(s.clock_file)
    return store, s.timezone


@course_app.command("set")
def course_set(assets: Annotated[str | None, typer.Option(help="folder with the course's textures (color.tga, height.tga)")] = None,
               language: Annotated[str | None, typer.Option(help="language of everything students and instructors "
                                                                     "receive: ja or en")] = None,
               timezone: Annotated[str | None, typer.Option(help="IANA time zone of the course's times (Asia/Tokyo)")] = None,
               assignments: Annotated[str | None, typer.Option(help="the assignments the course uses, comma-separated "
                                                                        "(students see only these); '' for all")] = None,
               data: DataOpt = None) -> None:
    """Set the course's textures, language or time zone (what is not given is kept); restart
    the service and its workers afterwards, which read it when they start."""
    s = settings(data_dir=data)
    try:
        course_settings.save(s.data_dir, assets=assets, language=language, timezone=timezone, assignments=assignments)
    except course_settings.CourseError as exc:
        raise usage_error(str(exc)) from None
    _show(data)


@course_app.command("show")
def course_show(data: DataOpt = None) -> None:
    """What every channel grades and writes with here: the course's settings after any override."""
    _show(data)


def _show(data) -> None:
    from grader.engine import assignment as assignment_mod
    from grader.engine.assets import resolve, texture_set

    s, c = course(data)
    a = assignment_mod.load(s.default_assignment)
    print(f"course in {course_settings.path(s.data_dir)}")
    print(f"textures\t{c.texture_label}" + (f" ({c.assets})" if c.assets else "")
          + f"\tset {texture_set(resolve(c.assets), a)} ({a.name})\t[{c.source['assets']}]")
    print(f"language\t{c.language}\t[{c.source['language']}]")
    print(f"assignments\t{', '.join(s.course_assignments) or 'every installed assignment'}")
    print(f"time zone\t{c.timezone}\t[{c.source['timezone']}]")


def _term(data) -> tuple[changes.Term, Store]:
    """The one door for term changes (:mod:`grader.course.changes`) from the command line: the
    data directory's store, the course's zone and the installed assignments. The running service
    sees the change in its audit log (``GRADER_COURSE_POLL``) and posts what it moved."""
    store, zone = _open(data)
    from grader.engine import assignment as assignment_mod

    def max_score(name: str) -> float:
        if name not in assignment_mod.available():
            raise KeyError(name)
        return assignment_mod.load(name).spec.assignment.max_score

    return changes.Term(store.course, is_student=lambda sid: store.user(sid) is not None, zone=zone, max_score=max_score), store


def _refused(exc: changes.ChangeRefused) -> typer.Exit:
    return usage_error(escape(exc.text.render()))


@schedule_app.command("set")
def schedule_set(assignment: str, due: TimeOpt = None, opens: TimeOpt = None, close: TimeOpt = None,
                 no_opens: Annotated[bool, typer.Option("--no-opens", help="remove the opening time")] = False,
                 no_due: Annotated[bool, typer.Option("--no-due", help="remove the due time")] = False,
                 no_close: Annotated[bool, typer.Option("--no-close", help="remove the closing time")] = False,
                 late_penalty: Annotated[float | None, typer.Option(help="percent of max_score per started interval")] = None,
                 per: Annotated[str | None, typer.Option(help="hour or day")] = None,
                 late_floor: Annotated[float | None, typer.Option(help="percent of max_score a penalty never goes below")] = None,
                 counts: Annotated[str | None, typer.Option(help="latest or best")] = None,
                 reason: Annotated[str, typer.Option(help="why, for the audit log")] = "", data: DataOpt = None) -> None:
    """Change an assignment's schedule (at once): only what is given changes; --no-opens,
    --no-due and --no-close remove a time (``grader schedule clear`` removes the schedule)."""
    given = {"opens": opens, "due": due, "close": close, "late_penalty": late_penalty, "per": per,
             "late_floor": late_floor, "counts": counts}
    values: dict = {k: v for k, v in given.items() if v is not None}
    for name, remove in (("opens", no_opens), ("due", no_due), ("close", no_close)):
        if remove and name in values:
            raise usage_error(f"--{name} and --no-{name} say opposite things")
        if remove:
            values[name] = None
    term, _ = _term(data)
    try:
        schedule = changes.set_schedule(term, assignment, WHO, reason, **values)
    except changes.ChangeRefused as exc:
        raise _refused(exc) from None
    _print_schedule(assignment, schedule, term.zone)


@schedule_app.command("clear")
def schedule_clear(assignment: str, reason: Annotated[str, typer.Option(help="why, for the audit log")] = "",
                   data: DataOpt = None) -> None:
    """Remove an assignment's schedule: always open, nothing late."""
    term, _ = _term(data)
    try:
        changes.clear_schedule(term, assignment, WHO, reason)
    except changes.ChangeRefused as exc:
        raise _refused(exc) from None
    _print_schedule(assignment, None, term.zone)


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
    term, store = _term(data)
    try:
        ext = changes.grant_extension(term, student, assignment, due, close, WHO, reason)
    except changes.ChangeRefused as exc:
        raise _refused(exc) from None
    _print_extension(ext, Rules.read(store.course, ext.assignment), term.zone)


def _print_extension(e: Extension, term: Rules, zone: str) -> None:
    """One extension with the close that applies to the student, and where it comes from."""
    mine = term.schedule_for(e.student_id)
    close = mine.close if mine else e.close
    where = "" if e.close is not None or close is None else " (the later of the class's close and this due)"
    print(f"{e.student_id}\t{e.assignment}\tdue {show(e.due, zone)}\tcloses {show(close, zone) or 'never'}{where}")


@extension_app.command("list")
def extension_list(assignment: Annotated[str | None, typer.Option()] = None, data: DataOpt = None) -> None:
    """Every extension, with the close that applies to the student."""
    store, zone = _open(data)
    found = store.extensions(assignment)
    if not found:
        print("no extensions" + (f" for {assignment}" if assignment else ""))
    terms: dict[str, Rules] = {}
    for e in found:
        _print_extension(e, terms.setdefault(e.assignment, Rules.read(store.course, e.assignment)), zone)


@extension_app.command("revoke")
def extension_revoke(student: Annotated[str, typer.Option()], assignment: Annotated[str, typer.Option()],
                     reason: Annotated[str, typer.Option()] = "", data: DataOpt = None) -> None:
    term, _ = _term(data)
    try:
        changes.revoke_extension(term, student, assignment, WHO, reason)
    except changes.ChangeRefused as exc:
        raise _refused(exc) from None
    print(f"{student}\t{assignment}\textension revoked")


@override_app.command("set")
def override_set(student: Annotated[str, typer.Option()], assignment: Annotated[str, typer.Option()],
                 score: Annotated[str, typer.Option(help="from 0 to the assignment's max_score")],
                 reason: Annotated[str, typer.Option()], data: DataOpt = None) -> None:
    """The student's final score for the assignment everywhere, until cleared."""
    term, _ = _term(data)
    try:
        o = changes.set_override(term, student, assignment, score, reason, WHO)
    except changes.ChangeRefused as exc:
        raise _refused(exc) from None
    print(f"{o.student_id}\t{o.assignment}\tfinal score {o.score:g} of {term.max_score(o.assignment):g} "
          f"(override)\t{_one_line(o.reason)}")


@override_app.command("clear")
def override_clear(student: Annotated[str, typer.Option()], assignment: Annotated[str, typer.Option()],
                   reason: Annotated[str, typer.Option()], data: DataOpt = None) -> None:
    term, _ = _term(data)
    try:
        changes.clear_override(term, student, assignment, reason, WHO)
    except changes.ChangeRefused as exc:
        raise _refused(exc) from None
    print(f"{student}\t{assignment}\toverride cleared")


def _one_line(text: str | None) -> str:
    """``text`` with every character that is not printable (a newline, a tab, an escape) written
    as its escape: one audit entry is one line of tab-separated fields, whatever it holds."""
    if text is None:
        return "-"
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in text)


@app.command("audit")
def audit(assignment: Annotated[str | None, typer.Option()] = None, data: DataOpt = None) -> None:
    """Every schedule, extension, override and class regrade change, oldest first."""
    store, zone = _open(data)
    for e in store.audit(assignment):
        fields = (show(e.at, zone), e.who, e.what, e.assignment, e.student_id, f"{describe(e.old, zone, e.what)} -> "
                  f"{describe(e.new, zone, e.what)}", e.reason)
        print("\t".join(_one_line(f) for f in fields))
