"""``grader``: the command line, one module per command group, each command a few lines over a
library function whose defaults it shares (:mod:`grader.cli.common`).

=====================  ==================================================
module                 commands
=====================  ==================================================
:mod:`.grading`        ``grade``, ``render``
:mod:`.assignments`    ``calibrate``, ``refs check|update``, ``assignment list|new``
:mod:`.bulk`           ``bulk``, ``gradescope package|run``
:mod:`.lab`            ``tradeoff``, ``stress``, ``bench``
:mod:`.service`        ``serve``, ``worker``
:mod:`.accounts`       ``roster import``, ``token create``
:mod:`.lti`            ``lti add-platform|show|allow-instructor|score-policy``
:mod:`.course`         ``course set|show``, ``schedule set|show``, ``extension grant|list|revoke``, ``override set|clear``, ``audit``
:mod:`.export`         ``export moodle``
=====================  ==================================================

A group's module is imported only when one of its commands runs (or help lists them), so
``grader grade`` never loads the web service and ``grader serve`` never loads the lab.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Iterator, MutableMapping
from typing import Any

import typer
import typer.core
import typer.main

# every command and the module that defines it, in the order ``grader --help`` lists them
COMMANDS = {
    "grade": "grading", "render": "grading", "calibrate": "assignments", "bulk": "bulk", "tradeoff": "lab",
    "stress": "lab", "bench": "lab", "worker": "service", "serve": "service", "refs": "assignments",
    "gradescope": "bulk", "roster": "accounts", "token": "accounts", "lti": "lti", "assignment": "assignments",
    "course": "course", "schedule": "course", "extension": "course", "override": "course", "audit": "course",
    "export": "export",
}


class _Commands(MutableMapping[str, Any]):  # Any: typer's own (vendored) click Command
    """The root's commands by name, each group's module imported when one of its commands is
    first asked for; the names alone (for "did you mean ...") import nothing."""

    def __init__(self) -> None:
        self._loaded: dict[str, Any] = {}

    def __getitem__(self, name: str) -> Any:
        if name not in self._loaded and name in COMMANDS:
            module = importlib.import_module(f"{__name__}.{COMMANDS[name]}")
            self._loaded.update(typer.main.get_group(module.app).commands)
        return self._loaded[name]

    def __setitem__(self, name: str, command: Any) -> None:
        self._loaded[name] = command

    def __delitem__(self, name: str) -> None:
        del self._loaded[name]

    def __iter__(self) -> Iterator[str]:
        return iter(dict.fromkeys([*COMMANDS, *self._loaded]))

    def __len__(self) -> int:
        return len(set(COMMANDS) | set(self._loaded))


class _LazyGroup(typer.core.TyperGroup):
    """typer's root group over :class:`_Commands` instead of a dict of commands built up front."""

    def __init__(self, **attrs) -> None:
        super().__init__(**attrs)
        self.commands = _Commands()


app = typer.Typer(cls=_LazyGroup, add_completion=False, no_args_is_help=True, help="Autograder for GLSL shader homework.")


@app.callback()
def _root() -> None:
    # typer builds a group (not a lone command) only for an app with a callback or registered commands
    pass


def main() -> None:
    """``grader``: a ``course.json`` that cannot be used, met by any command's ``Settings()``, is
    a usage error (exit 2 and the sentence), never a traceback."""
    from grader.settings import CourseFileError

    try:
        app()
    except CourseFileError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
