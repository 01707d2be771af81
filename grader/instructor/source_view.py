"""The student's own source on the service's result page and in the feedback files' pages:
split into numbered lines, each a list of (class, text) pieces from Pygments' GLSL lexer, with
every diagnostic put beside its line. It lives here, below the service, so that both may import it.

Highlighting happens here, on the server, so that the pages need no JavaScript; the markup is
one template's (``grader/instructor/templates/_source.html``, which the service's
``submission.html`` and the feedback page's ``feedback.html`` both import): this module returns
data only, the CSS classes a handful of short names that ``_source.css`` beside it colours. A compile error names a line of the student's file;
the page shows that line marked, its message beside it, so the student sees what it means."""

from __future__ import annotations

from dataclasses import dataclass, field

from pygments.lexers import get_lexer_by_name
from pygments.token import Comment, Keyword, Name, Number, String, Token

from grader.engine import intake
from grader.engine.result import Diagnostic

# The token kinds the page colours, most specific first (a preprocessor line is a Comment too).
_CLASSES = ((Comment.Preproc, "cp"), (Comment, "c"), (Keyword.Type, "kt"), (Keyword, "k"), (Number, "m"),
            (String, "s"), (Name.Builtin, "nb"))
MAX_LINES = 2000  # a 64 KiB file of empty lines would be 65,536 rows; past this the page shows no source


@dataclass
class Line:
    number: int
    pieces: list[tuple[str, str]]  # (css class or "", text)
    diagnostics: list[Diagnostic] = field(default_factory=list)


def _css(ttype) -> str:
    for kind, name in _CLASSES:
        if ttype in kind:
            return name
    return ""


def source_lines(data: bytes, diagnostics: list[Diagnostic]) -> list[Line]:
    """The submission's text (decoded as the grader read it, so line numbers are the ones its
    diagnostics name) as highlighted lines, each diagnostic on its line; diagnostics without a
    line, or naming a line past the end, stay in the page's list only. Empty when the text
    cannot be shown (it was never text, or it is absurdly long)."""
    try:
        text = intake.decode(data, max_bytes=len(data) + 1, precheck=False).text
    except intake.Rejected:
        return []
    if text.count("\n") > MAX_LINES:
        return []
    lines = [Line(1, [])]
    lexer = get_lexer_by_name("glsl", stripnl=False, ensurenl=False)
    for ttype, value in lexer.get_tokens(text):
        css = "" if ttype in Token.Text else _css(ttype)
        for k, part in enumerate(value.split("\n")):
            if k:
                lines.append(Line(len(lines) + 1, []))
            if part:
                lines[-1].pieces.append((css, part))
    if len(lines) > 1 and not lines[-1].pieces:  # the file's final newline ends the last line
        lines.pop()
    for d in diagnostics:
        if d.line is not None and 1 <= d.line <= len(lines):
            lines[d.line - 1].diagnostics.append(d)
    return lines
