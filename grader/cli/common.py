"""What every command group shares: the two consoles, the common options, where a flag's
default comes from, and the few steps that turn a bad input into a usage error (exit 2).

A flag's default is never written here a second time: it is read from the library function
the command calls (:func:`default`) or from :class:`~grader.settings.Settings` (:func:`setting`),
so the command line and the library cannot disagree.
"""

from __future__ import annotations

import inspect
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import typer
import typer.core
from pydantic import ValidationError
from rich.console import Console
from rich.markup import escape

from grader.course import settings as course_settings
from grader.engine import assignment as assignment_mod
from grader.engine.assets import AssetError, resolve
from grader.engine.intake import DEFAULT_MAX_BYTES
from grader.sandbox import WorkerPool, open_pool
from grader.settings import CourseFileError, Settings

# in logs and pipes (CI), use a width that keeps tables whole
console = Console() if sys.stdout.isatty() else Console(width=160)
err = Console(stderr=True) if sys.stderr.isatty() else Console(stderr=True, width=160)


def default(func: Callable[..., Any], name: str) -> Any:
    """The default of parameter ``name`` in ``func``'s signature (a function, or a dataclass's
    fields): the value a flag shares with the library call it feeds."""
    return inspect.signature(func).parameters[name].default


def setting(name: str) -> Any:
    """The default of the :class:`Settings` field ``name`` (not the environment's value: a
    flag's default is the same on every machine)."""
    return Settings.model_fields[name].default


AssignmentOpt = Annotated[str, typer.Option("--assignment", "-a", help="assignment name or folder")]
AssetsOpt = Annotated[str | None, typer.Option("--assets", help="texture folder for this run only (default: $GRADER_ASSETS, "
                                                                 "else the course's, else built-in)")]
LangOpt = Annotated[str | None, typer.Option("--lang", help="language of what is written: ja or en (default: "
                                                            "$GRADER_LANGUAGE, else the course's, else en)")]
TimeoutOpt = Annotated[float | None, typer.Option("--timeout", help="budget per submission in plain CPU seconds of its worker (wall seconds "
                                                                  "on a GPU); default: $GRADER_BUDGET times the reference's cost")]
DataOpt = Annotated[Path | None, typer.Option("--data", help="data directory (default: $GRADER_DATA_DIR, else submissions/)")]
ASSIGNMENT = setting("default_assignment")
TIMEOUT = setting("timeout_s")


def usage_error(message: str) -> typer.Exit:
    """Print ``error: message`` (markup allowed) on stderr; the caller raises what it returns."""
    err.print(f"[red]error:[/red] {message}")
    return typer.Exit(2)


def load(assignment: str, assets: str | None = None) -> assignment_mod.Assignment:
    """The assignment, with ``assets`` checked too; a name that is not installed, a spec that does
    not validate or a missing assets folder is a usage error (exit 2), never a traceback."""
    try:
        a = assignment_mod.load(assignment)
        resolve(assets)
    except (FileNotFoundError, AssetError, ValueError) as exc:  # pydantic's ValidationError is a ValueError
        raise usage_error(escape(str(exc))) from None
    return a


def check_assets(assets: str | None) -> None:
    """A configured assets folder that cannot serve textures is a usage error (exit 2)."""
    try:
        resolve(assets)
    except AssetError as exc:
        raise usage_error(str(exc)) from None


def read(path: Path) -> bytes:
    """A file's bytes; one that cannot be read is a usage error (exit 2)."""
    try:
        return path.read_bytes()
    except OSError as exc:
        raise usage_error(f"cannot read {path}: {exc.strerror}") from None


def invalid_settings(exc: ValidationError) -> typer.Exit:
    """Say which ``GRADER_*`` variables are malformed (exit 2, not a traceback)."""
    names = (str(e["loc"][0]) if e["loc"] else "?" for e in exc.errors())
    problems = "; ".join(f"{n if n.startswith('GRADER_') else 'GRADER_' + n.upper()}: {e['msg']}"
                         for n, e in zip(names, exc.errors(), strict=True))
    return usage_error(f"invalid setting: {escape(problems)}")


def settings(**flags: Any) -> Settings:
    """The ``GRADER_*`` settings with the flags that were given (not None) on top."""
    try:
        return Settings.with_overrides(**flags)
    except ValidationError as exc:
        raise invalid_settings(exc) from None
    except CourseFileError as exc:  # the data directory's course.json cannot be used
        raise usage_error(escape(str(exc))) from None


def course(data: Path | None = None, *, assets: str | None = None, lang: str | None = None,
           quiet: bool = False) -> tuple[Settings, course_settings.Course]:
    """The settings of a command that grades or writes for people, with the course of ``data``
    (default ``$GRADER_DATA_DIR``, else ``submissions/``) applied: its textures, language and
    time zone, the flags ``assets`` and ``lang`` on top. Every override that differs from the
    course is printed on stderr (``quiet`` leaves that to the caller); a course setting that
    cannot be used, or a folder without the textures, is a usage error (exit 2)."""
    s = settings(data_dir=data)
    try:
        c = course_settings.course(s, assets=assets, lang=lang)
    except course_settings.CourseError as exc:
        raise usage_error(escape(str(exc))) from None
    if not quiet:
        for warning in c.warnings:
            err.print(f"[yellow]warning:[/yellow] {escape(warning)}")
    check_assets(c.assets)
    return course_settings.applied(s, c), c


def local_pool(assignment: str, assets: str | None, workers: int = 1, timeout: float | None = TIMEOUT) -> WorkerPool:
    """A local pool for one command (never Celery: ``GRADER_BROKER_URL`` is the service's), with
    the engine's upload limit; the assignment and assets are checked first (exit 2)."""
    load(assignment, assets)
    try:
        chosen = Settings(broker_url=None, default_assignment=assignment, assets=assets, workers=workers,
                          timeout_s=timeout, max_bytes=DEFAULT_MAX_BYTES)
    except ValidationError as exc:
        raise invalid_settings(exc) from None
    pool = open_pool(chosen)
    assert isinstance(pool, WorkerPool)  # no broker: always the local pool
    return pool


class FlagHelp(typer.core.TyperCommand):
    """Help that shows boolean flags as flags (typer prints ``<bool>`` after them)."""

    def get_params(self, ctx):
        params = super().get_params(ctx)
        for p in params:
            if getattr(p, "is_flag", False) and p.metavar is None:
                p.metavar = ""
        return params

