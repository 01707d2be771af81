"""Students and their tokens in the service's store: ``grader roster import`` and ``grader token create``."""

from __future__ import annotations

import csv
import secrets
import sys
from pathlib import Path
from typing import Annotated

import typer

from grader.cli.common import DataOpt, usage_error
from grader.service.store import Store, User

app = typer.Typer()
roster_app = typer.Typer(help="Student accounts.", no_args_is_help=True)
token_app = typer.Typer(help="Access tokens.", no_args_is_help=True)
app.add_typer(roster_app, name="roster")
app.add_typer(token_app, name="token")


def say_moved(student_id: str, moved: User | None) -> None:
    """Tell the operator that a launched account had to give up a roster student's id."""
    if moved is not None:
        print(f"{student_id}: an account made by an LMS launch had this student id; it is now {moved.student_id} "
              f"({moved.name or 'no name'}; its submissions and LMS links stay with it), and {student_id} is a roster "
              "account of its own: the two never share a token or submissions", file=sys.stderr)


def _roster_rows(csv_file: Path) -> list[dict[str, str]]:
    """The CSV's rows by header; one without a student_id column is a usage error (exit 2)."""
    with csv_file.open(newline="", encoding="utf-8-sig") as fh:
        rows = list(csv.DictReader(fh))
    if not rows or "student_id" not in rows[0]:
        raise usage_error("the roster needs a header row with student_id, name, email")
    return rows


@roster_app.command("import")
def roster_import(csv_file: Path, data: DataOpt = None,
                  rotate: Annotated[bool, typer.Option("--rotate", help="new tokens for every row (the old ones stop working)")] = False) -> None:
    """Create or update students from a CSV (student_id, name, email).

    Prints student_id<TAB>token for the students who get a token: new ones (no token yet), or
    every row with --rotate. Everyone else keeps the token they have, so a late student can be
    added to the file without locking the class out. Empty name or email cells keep the stored
    value. One student's token: `grader token create --student ID --rotate`. A roster row never
    joins an account an LMS launch made: if one has the row's student id, it moves to
    ID@lms-host (said on stderr) and the row gets an account of its own (docs/LTI.md)."""
    store = Store(data)  # None: the settings' data_dir ($GRADER_DATA_DIR, else submissions/)
    rows = _roster_rows(csv_file)
    issued = kept = 0
    for row in rows:
        sid = (row.get("student_id") or "").strip()
        if not sid:
            continue
        user, moved = store.roster_user(sid, (row.get("name") or "").strip(), (row.get("email") or "").strip())
        say_moved(sid, moved)
        if rotate or not store.has_token(user):
            print(f"{sid}\t{store.issue_token(user)}")
            issued += 1
        else:
            kept += 1
    print(f"{issued} token(s) issued, {kept} student(s) kept their token"
          + ("" if rotate or not kept else " (--rotate replaces them)"), file=sys.stderr)


@token_app.command("create")
def token_create(instructor: Annotated[bool, typer.Option("--instructor", help="an instructor token")] = False,
                 student: Annotated[str | None, typer.Option("--student", help="a token for this student id")] = None,
                 name: Annotated[str, typer.Option("--name", help="set the name (default: keep the stored one)")] = "",
                 rotate: Annotated[bool, typer.Option("--rotate",
                                                      help="replace the user's token (the old one and its page sessions stop working)")] = False,
                 data: DataOpt = None) -> None:
    """Issue a token; the token alone is printed on the last line. A user who already has one
    needs --rotate: issuing a token revokes the previous one. An account an LMS launch made never
    gets one: a student id it has is given to a roster account of its own (as roster import does)."""
    store = Store(data)
    if not instructor and not student:
        raise usage_error("say --instructor or --student ID")
    existing = store.user(student) if student else None
    if existing is not None and existing.origin != "roster":  # a launched account: the roster's is made beside it
        existing = None
    if existing is not None and store.has_token(existing) and not rotate:  # refused before anything changes
        raise usage_error(f"{existing.student_id} already has a token; --rotate replaces it (the old one stops working)")
    if instructor:
        user, moved = store.roster_user(student or f"instructor-{secrets.token_hex(3)}",
                                        name or ("" if existing else "Instructor"), role="instructor")
    else:
        user, moved = store.roster_user(student, name)  # type: ignore[arg-type]
    say_moved(user.student_id, moved)
    print(f"token for {user.student_id} ({user.role}):", file=sys.stderr)
    print(store.issue_token(user))
