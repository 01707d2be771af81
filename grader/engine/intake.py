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

# One wording of the upload limit for every channel (the page, the API, the CLI): the file's own
# size against GRADER_MAX_BYTES, never the body's (which has a form's envelope around it).
TOO_BIG = N_("the file is %(size)s bytes; the limit is %(limit)s")
OVER_LIMIT = N_("the file is over the limit of %(limit)s")
NOT_SHADER = N_("this is not a shader: the file is %(what)s, not GLSL source text; upload your shader's source (the .frag file)")


def limit_text(max_bytes: int) -> str:
    """``65,536 bytes (64 KiB)``: the limit as every message and the README state it."""
    return f"{max_bytes:,} bytes" + (f" ({max_bytes // 1024} KiB)" if max_bytes % 1024 == 0 else "")


def too_big(size: int, max_bytes: int) -> Text:
    return Text(TOO_BIG, {"size": f"{size:,}", "limit": limit_text(max_bytes)})


# What a binary file a student might pick instead of their shader starts with.
_MAGIC = ((b"\x89PNG\r\n\x1a\n", N_("a PNG image")), (b"\xff\xd8\xff", N_("a JPEG image")), (b"GIF8", N_("a GIF image")),
          (b"%PDF-", N_("a PDF document")), (b"PK\x03\x04", N_("a ZIP archive (or a Word or Excel file)")),
          (b"\x7fELF", N_("a program")), (b"MZ\x90", N_("a program")))


def binary_kind(head: bytes) -> Text | None:
    """What ``head`` (a file's first bytes, or a form body holding it) is when it is plainly
    not text: a known file type by its signature (at the start, or at a form part's start), else
    "binary data" for NUL bytes; None for anything that may be text. The door says "this is not a shader" with it, before size."""
    starts = [0] + [m.end() for m in re.finditer(rb"\r\n\r\n", head[:4096])]  # a form part's data follows its headers
    for magic, what in _MAGIC:
        if any(head.startswith(magic, at) for at in starts):
            return Text(what)
    return Text(N_("binary data (it holds NUL bytes)")) if b"\x00" in head else None


def not_a_shader(what: Text) -> Text:
    return Text(NOT_SHADER, {"what": what})


@dataclass
class Diagnostic:
    line: int | None
    severity: str  # "error" or "warning"
    message: str | Text  # the driver's own words (str), or ours
    explanation: Text | None = None  # ours beside it: what it means and what to do (grader/engine/explain.py)
    candidates: list[str] = field(default_factory=list)  # the overloads the driver listed after "candidates are:"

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
        what = binary_kind(data)
        raise Rejected(not_a_shader(what) if what is not None else too_big(len(data), max_bytes))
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
    what = binary_kind(data)
    if what is not None:
        raise Rejected(not_a_shader(what))
    controls = len(_CONTROL_RE.findall(data))
    if controls:
        raise Rejected(not_a_shader(Text(N_("binary data (it holds %(n)s control byte(s))"), {"n": controls})))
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


def _log_line(raw: str, line_offset: int) -> Diagnostic | None:
    """One line of a driver's log as a diagnostic (the driver's words), or None for noise."""
    if not raw.strip() or _NOISE.match(raw):
        return None
    for fmt in _LOG_FORMATS:
        m = fmt.match(raw)
        if m:
            return Diagnostic(int(m.group("line")) + line_offset, m.group("sev").lower(), _clip(_tidy(m.group("msg"))))
    m = _LINELESS.match(raw)
    return Diagnostic(None, m.group("sev").lower(), _clip(_tidy(m.group("msg")))) if m else None


# Mesa (ast_function.cpp, no_matching_function_error()) follows its "no matching function for call
# to `f(...)'; candidates are:" with one message per overload, "   vec4 f(sampler2D, vec2)", on the
# same line: they belong to that one error.
_CANDIDATES = re.compile(r"^no matching function for call to '(\w+)\(.*; candidates are:$")


def _candidate_of(diag: Diagnostic, header: Diagnostic) -> bool:
    """Whether ``diag`` is one of the overloads listed after the error ``header``."""
    if not isinstance(diag.message, str) or not _PROTOTYPE.match(diag.message):
        return False
    name = _CANDIDATES.match(str(header.message))
    return bool(name and diag.line == header.line and diag.message.split("(")[0].split()[-1] == name.group(1))


_PROTOTYPE = re.compile(r"^\w+ \w+\([\w, ]*\)$")  # "vec4 texture(sampler2D, vec2)"


def parse_log(log: str, line_offset: int = 0, text: str | None = None,
              stages: explain.Stages | None = None) -> list[Diagnostic]:
    """Diagnostics from a Mesa, NVIDIA or AMD info log, on the student's line numbers.

    With the student's ``text``, a syntax error that a missing ``;`` causes is moved from the
    next token (where compilers report it) to the line that lacks the semicolon. A candidate list
    goes into its error's ``candidates``. With the assignment's ``stages`` too, a name of the
    vertex shader or of the slides is explained, and every line that uses one gets a diagnostic
    even where the driver stopped before it (:meth:`grader.engine.explain.Stages.unreached`).
    """
    out: list[Diagnostic] = []
    seen = set()
    header: Diagnostic | None = None  # the last error, whose candidates may follow
    for raw in log.splitlines():
        diag = _log_line(raw, line_offset)
        if diag is None:
            continue
        if header is not None and _candidate_of(diag, header):
            if header is out[-1]:  # a repeated error (not kept) goes with its list
                header.candidates.append(str(diag.message))
            continue
        if text is not None:
            diag = _missing_semicolon(diag, text)
        diag = header = _explained(diag, text, stages)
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
    if text is not None and stages is not None:
        out = _with_unreached(out, text, stages)
    return _once_a_line(out)


def _with_unreached(out: list[Diagnostic], text: str, stages: explain.Stages) -> list[Diagnostic]:
    """``out`` and, after them, a diagnostic for each line using a vertex shader's or a slide's
    name that none of ``out`` explains so (the driver never reached it, or was cut off)."""
    said = {(d.line, d.explanation.key) for d in out if d.explanation is not None}
    extra = [Diagnostic(line, "error", message, why) for line, message, why in stages.unreached(text)
             if (line, why.key) not in said]
    return (out + extra)[:MAX_DIAGNOSTICS]


def _once_a_line(out: list[Diagnostic]) -> list[Diagnostic]:
    """The same explanation on one line once: at its first diagnostic (Mesa says "'mw' undeclared"
    and "'pv' undeclared" of one pasted line, and one explanation names both)."""
    given: set[tuple[int | None, Text]] = set()
    for d in out:
        if d.explanation is not None and (d.line, d.explanation) in given:
            d.explanation = None
        elif d.explanation is not None:
            given.add((d.line, d.explanation))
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


def _explained(diag: Diagnostic, text: str | None, stages: explain.Stages | None = None) -> Diagnostic:
    """``diag`` with our explanation of the driver's words beside them (:mod:`grader.engine.explain`),
    on the line the explanation is about where the driver named another one (or none)."""
    if diag.explanation is not None or not isinstance(diag.message, str):
        return diag
    found = explain.explain(diag.message, diag.line, text, stages)
    if found is None:
        return diag
    return Diagnostic(found.line if found.line is not None else diag.line, diag.severity, diag.message, found.text)


def _tidy(msg: str) -> str:
    # Mesa quotes as `name'; show 'name'.
    return re.sub(r"`([^'`]*)'", r"'\1'", msg.strip())
