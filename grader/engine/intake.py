"""Student source as text: decode, limits, interface check, and driver diagnostics mapped to
the student's own line numbers. Text only: no GL, no numpy.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from grader.engine import explain
from grader.engine.precheck import Rejected, check, strip_comments
from grader.engine.result import line_prefix
from grader.i18n import N_, Text

DEFAULT_MAX_BYTES = 64 * 1024


@dataclass
class Diagnostic:
    line: int | None
    severity: str  # "error" or "warning"
    message: str | Text  # the driver's own words (str), or ours
    explanation: Text | None = None  # ours beside it: what it means and what to do (grader/engine/explain.py)

    def __str__(self) -> str:
        return f"{line_prefix(self.line)}{self.message}"

    def as_text(self) -> Text:
        """The located message as a :class:`Text`: ours keeps its key, the driver's words are a
        value that stays as it is (only the ``line N:`` before them is translated)."""
        if isinstance(self.message, Text):
            return Text(self.message.key, self.message.params, line=self.line)
        return Text("%(message)s", {"message": self.message}, line=self.line)


@dataclass
class Source:
    """A decoded submission. ``compile_text`` is what the driver sees; line ``k`` of it is
    line ``k + line_offset`` of the student's file."""

    text: str  # decoded, BOM removed, newlines normalised to \n (for display)
    compile_text: str
    line_offset: int
    encoding: str
    notes: list[Text] = field(default_factory=list)

    @property
    def may_drop_fragments(self) -> bool:
        """Whether the shader could leave a pixel of the geometry unwritten or change its
        depth: ``discard``, ``gl_FragDepth`` or ``gl_SampleMask`` anywhere in the text
        (comments included), or token pasting or a line continuation, which could spell them."""
        return _DROPS_FRAGMENTS.search(self.compile_text.replace("\\\n", "")) is not None


_DROPS_FRAGMENTS = re.compile(r"discard|gl_FragDepth|gl_SampleMask|##")


_BOM = b"\xef\xbb\xbf"
_CONTROL_RE = re.compile(rb"[\x00-\x08\x0b\x0e-\x1f]")  # C0 controls but tab, newline, form feed, CR
_NON_ASCII = re.compile(r"[^\x00-\x7f]")


def decode(data: bytes, max_bytes: int = DEFAULT_MAX_BYTES, *, precheck: bool = True) -> Source:
    """Turn uploaded bytes into a :class:`Source`, or raise :class:`Rejected` with a reason.

    ``precheck`` runs the cheap complexity checks that keep compiler-crashing input (deep
    nesting, huge statements, exponential macros) away from the driver.
    """
    if len(data) > max_bytes:
        raise Rejected(Text(N_("file is %(size)s bytes; the limit is %(limit)s bytes"), {"size": f"{len(data):,}", "limit": f"{max_bytes:,}"}))
    data, notes = _screen(data)
    text, encoding = _decode_text(data) or (data.decode("latin-1"), "latin-1")
    if encoding != "utf-8":
        notes.append(Text(N_("decoded as %(encoding)s"), {"encoding": encoding}))
    text = text.replace("\r\n", "\n").replace("\r", "\n")
    # The driver gets ASCII: a non-ASCII character (only legal in comments) becomes one space,
    # so columns and lines stay where they were.
    ascii_text = _NON_ASCII.sub(" ", text)
    stripped = ascii_text.lstrip()
    offset = ascii_text[: len(ascii_text) - len(stripped)].count("\n")
    compile_text, n_line = _LINE_DIRECTIVE.subn("", stripped.rstrip() + "\n")
    if n_line:  # the driver would number lines from the directive on: report the file's own lines
        notes.append(Text(N_("ignored %(n)s #line directive(s), so messages name the lines of your file"), {"n": n_line}))
    src = Source(text, compile_text, offset, encoding, notes)
    if precheck:
        check(src.text)
    return src


# A `#line` directive, replaced by an empty line (the line count stays) before the driver sees it.
_LINE_DIRECTIVE = re.compile(r"^[ \t]*#[ \t]*line\b[^\n]*", re.M)

TEXT_ENCODINGS = ("utf-8", "cp932", "euc_jp")  # UTF-8, and the Japanese encodings the course's files use


def _screen(data: bytes) -> tuple[bytes, list[Text]]:
    """The bytes without a UTF-8 byte-order mark (and a note saying so), or :class:`Rejected`
    for an empty file, NUL bytes or control bytes."""
    notes: list[Text] = []
    if data.startswith(_BOM):
        data = data[len(_BOM):]
        notes.append(Text(N_("removed a UTF-8 byte-order mark")))
    if not data.strip():
        raise Rejected(Text(N_("file is empty")))
    if b"\x00" in data:
        raise Rejected(Text(N_("file contains NUL bytes: this looks like a binary file, not GLSL source")))
    controls = len(_CONTROL_RE.findall(data))
    if controls:
        raise Rejected(Text(N_("file contains %(n)s control byte(s): this looks like a binary file, not GLSL source"), {"n": controls}))
    return data, notes


def _decode_text(data: bytes) -> tuple[str, str] | None:
    """``(text, encoding)`` in the first of :data:`TEXT_ENCODINGS` that decodes ``data``, or None."""
    for enc in TEXT_ENCODINGS:
        try:
            return data.decode(enc), enc
        except UnicodeDecodeError:
            continue
    return None


def check_text(data: bytes) -> None:
    """Raise :class:`Rejected` unless ``data`` is non-empty text in UTF-8 or a course encoding,
    without NUL or control bytes: the service's test at the door (it answers 422)."""
    body, _ = _screen(data)
    if _decode_text(body) is None:
        raise Rejected(Text(N_("file is not UTF-8 (or Shift_JIS / EUC-JP) text")))


# --- interface check -------------------------------------------------------------------------

_QUALIFIERS = r"(?:(?:layout\s*\([^)]*\)|flat|smooth|noperspective|centroid|sample|highp|mediump|lowp|invariant|precise)\s+)*"
_DECL = re.compile(r"^\s*" + _QUALIFIERS + r"(in|out)\s+" + _QUALIFIERS + r"(\w+)\s+([\w\s,\[\]]+?)\s*;", re.M)


def stage_io(text: str, direction: str) -> dict[str, tuple[str, int]]:
    """Global ``in``/``out`` variables of a shader: name -> (type, 1-based line)."""
    code = strip_comments(text)
    found: dict[str, tuple[str, int]] = {}
    for m in _DECL.finditer(code):
        if m.group(1) != direction:
            continue
        line = code.count("\n", 0, m.start(2)) + 1
        for raw in m.group(3).split(","):
            name = raw.split("[")[0].strip()
            if name:
                found[name] = (m.group(2) + ("[]" if "[" in raw else ""), line)
    return found


def check_interface(fragment: Source, vertex_text: str) -> list[Diagnostic]:
    """Fragment inputs must match vertex outputs by name and type.

    Mesa enforces this only from GLSL 4.20, NVIDIA and AMD always: a renamed input that links
    on llvmpipe fails on the student's own GPU, so the grader reports it as a link error.
    """
    outs = stage_io(vertex_text, "out")
    problems = []
    for name, (typ, line) in stage_io(fragment.text, "in").items():
        if name not in outs:
            have: str | Text = ", ".join(sorted(outs)) or Text(N_("nothing"))
            problems.append(Diagnostic(line, "error", Text(N_("input '%(name)s' is not an output of the vertex shader "
                                                               "(it provides: %(have)s)"), {"name": name, "have": have}),
                                       explain.text("unwritten_input")))
        elif outs[name][0] != typ:
            problems.append(Diagnostic(line, "error", Text(N_("input '%(name)s' is declared %(type)s but the vertex shader "
                                                               "outputs %(vertex_type)s"),
                                                            {"name": name, "type": typ, "vertex_type": outs[name][0]}),
                                       explain.text("interface_type", vertex_type=outs[name][0])))
    return problems


# --- driver logs -----------------------------------------------------------------------------

_LOG_FORMATS = [
    # Mesa: 0:12(5): error: `nm' undeclared
    re.compile(r"^\s*\d+:(?P<line>\d+)\(\d+\):\s*(?P<sev>error|warning)\s*:\s*(?P<msg>.*)$", re.I),
    # Mesa's preprocessor: 0:26(1): preprocessor error: #error ...
    re.compile(r"^\s*\d+:(?P<line>\d+)\(\d+\):\s*preprocessor\s+(?P<sev>error|warning)\s*:\s*(?P<msg>.*)$", re.I),
    # NVIDIA: 0(12) : error C1008: undefined variable "nm"
    re.compile(r"^\s*\d+\((?P<line>\d+)\)\s*:\s*(?P<sev>error|warning)\s+\w*\d*\s*:\s*(?P<msg>.*)$", re.I),
    # AMD / ANGLE / glslang: ERROR: 0:12: 'nm' : undeclared identifier
    re.compile(r"^\s*(?P<sev>ERROR|WARNING)\s*:\s*\d+:(?P<line>\d+)\s*:\s*(?P<msg>.*)$", re.I),
]
_LINELESS = re.compile(r"^\s*(?P<sev>error|warning)\s*:\s*(?P<msg>.*)$", re.I)
_NOISE = re.compile(r"^\s*(GLSL (Compiler|Linker) failed|=+|(vertex|fragment|geometry|tess_\w+)_shader)\s*$", re.I)


# A driver echoes a student's text (an ``#error`` line) into its log: the messages kept are bounded,
# in number and in length, before anything (the pages' translation) works on them.
MAX_DIAGNOSTICS = 50
MAX_MESSAGE = 300


def _clip(msg: str) -> str:
    return msg if len(msg) <= MAX_MESSAGE else msg[:MAX_MESSAGE] + "…"


def parse_log(log: str, line_offset: int = 0, text: str | None = None) -> list[Diagnostic]:
    """Diagnostics from a Mesa, NVIDIA or AMD info log, on the student's line numbers.

    With the student's ``text``, a syntax error that a missing ``;`` causes is moved from the
    next token (where compilers report it) to the line that lacks the semicolon.
    """
    out: list[Diagnostic] = []
    seen = set()
    for raw in log.splitlines():
        if not raw.strip() or _NOISE.match(raw):
            continue
        diag = None
        for fmt in _LOG_FORMATS:
            m = fmt.match(raw)
            if m:
                diag = Diagnostic(int(m.group("line")) + line_offset, m.group("sev").lower(),
                                  _clip(_tidy(m.group("msg"))))
                break
        if diag is None:
            m = _LINELESS.match(raw)
            if m:
                diag = Diagnostic(None, m.group("sev").lower(), _clip(_tidy(m.group("msg"))))
        if diag is None:
            continue
        if text is not None:
            diag = _missing_semicolon(diag, text)
        diag = _explained(diag, text)
        key = (diag.line, diag.message)
        if key not in seen:
            seen.add(key)
            out.append(diag)
            if len(out) >= MAX_DIAGNOSTICS:
                break
    if not out and log.strip():
        lines = [ln for ln in log.splitlines() if ln.strip() and not _NOISE.match(ln)]
        joined = _clip(_tidy(" ".join(lines)[:500]))
        out.append(Diagnostic(None, "error", joined or Text(N_("the driver rejected the shader"))))
    return out


def _missing_semicolon(diag: Diagnostic, text: str) -> Diagnostic:
    if diag.line is None or not isinstance(diag.message, str) or "syntax error" not in diag.message \
            or "';'" not in diag.message:
        return diag
    lines = strip_comments(text).split("\n")
    k = min(diag.line - 2, len(lines) - 1)  # index of the previous line (a line past the end: the last)
    while k >= 0 and not lines[k].strip():
        k -= 1
    if k < 0 or lines[k].rstrip().endswith((";", "{", "}")) or lines[k].lstrip().startswith("#"):
        return diag
    # Ours, translated on the page; the compiler's words in it stay as the driver wrote them.
    return Diagnostic(k + 1, diag.severity, Text(N_("missing ';' at the end of this line? (compiler: %(compiler)s)"),
                                                 {"compiler": diag.message}), explain.text("missing_semicolon"))


def _explained(diag: Diagnostic, text: str | None) -> Diagnostic:
    """``diag`` with our explanation of the driver's words beside them (:mod:`grader.engine.explain`),
    on the line the explanation is about where the driver named another one (or none)."""
    if diag.explanation is not None or not isinstance(diag.message, str):
        return diag
    found = explain.explain(diag.message, diag.line, text)
    if found is None:
        return diag
    return Diagnostic(found.line if found.line is not None else diag.line, diag.severity, diag.message, found.text)


def _tidy(msg: str) -> str:
    # Mesa quotes as `name'; show 'name'.
    return re.sub(r"`([^'`]*)'", r"'\1'", msg.strip())
