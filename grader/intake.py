"""Student source as text: decode, limits, interface check, and driver diagnostics mapped to
the student's own line numbers. Text only: no GL, no numpy.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

DEFAULT_MAX_BYTES = 64 * 1024
MAX_NESTING = 200  # parenthesis depth; Mesa's recursive-descent compiler overflows its stack far above
MAX_STATEMENT = 16 * 1024  # characters in one statement; chained expressions of ~40 KB crash Mesa
MAX_MACROS = 2000
MAX_MACRO_TOKENS = 100_000  # estimated tokens one macro expands to; nested doubling crashes Mesa's preprocessor


class Rejected(Exception):
    """The bytes are not a shader the grader will try to build (a reason a student can act on)."""


@dataclass
class Diagnostic:
    line: int | None
    severity: str  # "error" or "warning"
    message: str

    def __str__(self) -> str:
        where = f"line {self.line}: " if self.line else ""
        return f"{where}{self.message}"


@dataclass
class Source:
    """A decoded submission. ``compile_text`` is what the driver sees; line ``k`` of it is
    line ``k + line_offset`` of the student's file."""

    text: str  # decoded, BOM removed, newlines normalised to \n (for display)
    compile_text: str
    line_offset: int
    encoding: str
    notes: list[str] = field(default_factory=list)

    @property
    def may_drop_fragments(self) -> bool:
        """Whether the shader could leave a pixel of the geometry unwritten or change its
        depth: ``discard``, ``gl_FragDepth`` or ``gl_SampleMask`` anywhere in the text
        (comments included), or token pasting or a line continuation, which could spell them."""
        return _DROPS_FRAGMENTS.search(self.compile_text.replace("\\\n", "")) is not None


_DROPS_FRAGMENTS = re.compile(r"discard|gl_FragDepth|gl_SampleMask|##")


_CONTROL = set(range(0, 32)) - {9, 10, 12, 13}
_CONTROL_RE = re.compile(rb"[\x00-\x08\x0b\x0e-\x1f]")
_NON_ASCII = re.compile(r"[^\x00-\x7f]")


def decode(data: bytes, max_bytes: int = DEFAULT_MAX_BYTES, *, precheck: bool = True) -> Source:
    """Turn uploaded bytes into a :class:`Source`, or raise :class:`Rejected` with a reason.

    ``precheck`` runs the cheap complexity checks that keep compiler-crashing input (deep
    nesting, huge statements, exponential macros) away from the driver.
    """
    if len(data) > max_bytes:
        raise Rejected(f"file is {len(data):,} bytes; the limit is {max_bytes:,} bytes")
    notes: list[str] = []
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
        notes.append("removed a UTF-8 byte-order mark")
    if not data.strip():
        raise Rejected("file is empty")
    if b"\x00" in data:
        raise Rejected("file contains NUL bytes: this looks like a binary file, not GLSL source")
    controls = len(_CONTROL_RE.findall(data))
    if controls:
        raise Rejected(f"file contains {controls} control byte(s): this looks like a binary file, not GLSL source")
    text, encoding = _decode_text(data)
    if encoding != "utf-8":
        notes.append(f"decoded as {encoding}")
    text = text.replace("\r\n", "\n").replace("\r", "\n")
    # The driver gets ASCII: a non-ASCII character (only legal in comments) becomes one space,
    # so columns and lines stay where they were.
    ascii_text = _NON_ASCII.sub(" ", text)
    stripped = ascii_text.lstrip()
    offset = ascii_text[: len(ascii_text) - len(stripped)].count("\n")
    src = Source(text, stripped.rstrip() + "\n", offset, encoding, notes)
    if precheck:
        _complexity(src)
    return src


TEXT_ENCODINGS = ("utf-8", "cp932", "euc_jp")  # UTF-8, and the Japanese encodings the course's files use


def _decode_text(data: bytes) -> tuple[str, str]:
    for enc in TEXT_ENCODINGS:
        try:
            return data.decode(enc), enc
        except UnicodeDecodeError:
            continue
    return data.decode("latin-1"), "latin-1"


def check_text(data: bytes) -> None:
    """Raise :class:`Rejected` unless ``data`` is non-empty text in UTF-8 or a course encoding,
    without NUL or control bytes: the service's test at the door (it answers 422)."""
    body = data[3:] if data.startswith(b"\xef\xbb\xbf") else data
    if not body.strip():
        raise Rejected("file is empty")
    if b"\x00" in body:
        raise Rejected("file contains NUL bytes: this looks like a binary file, not GLSL source")
    if _CONTROL_RE.search(body):
        raise Rejected("file contains control bytes: this looks like a binary file, not GLSL source")
    for enc in TEXT_ENCODINGS:
        try:
            body.decode(enc)
            return
        except UnicodeDecodeError:
            continue
    raise Rejected("file is not UTF-8 (or Shift_JIS / EUC-JP) text")


def _complexity(src: Source) -> None:
    """Cheap checks that keep compiler-crashing inputs away from the driver."""
    code = strip_comments(src.text)
    depth = worst = 0
    for ch in code:
        if ch in "([{":
            depth += 1
            worst = max(worst, depth)
        elif ch in ")]}":
            depth -= 1
    if worst > MAX_NESTING:
        raise Rejected(f"brackets nest {worst} deep; the grader accepts at most {MAX_NESTING}")
    longest = max((len(s) for s in code.split(";")), default=0)
    if longest > MAX_STATEMENT:
        raise Rejected(f"one statement is {longest:,} characters long; the grader accepts at most {MAX_STATEMENT:,}")
    defines = re.findall(r"^[ \t]*#[ \t]*define[ \t]+(\w+)(?:\([^)]*\))?(.*)$", code, re.M)
    if len(defines) > MAX_MACROS:
        raise Rejected(f"{len(defines)} macro definitions; the grader accepts at most {MAX_MACROS}")
    size: dict[str, int] = {}
    for name, body in defines:
        tokens = re.findall(r"\w+|\S", body)
        size[name] = sum(size.get(t, 1) for t in tokens) or 1
        if size[name] > MAX_MACRO_TOKENS:
            raise Rejected(f"macro '{name}' expands to more than {MAX_MACRO_TOKENS:,} tokens")


def strip_comments(text: str) -> str:
    """Replace comments by spaces, keeping newlines so line numbers survive."""
    def blank(m: re.Match) -> str:
        return re.sub(r"[^\n]", " ", m.group(0))
    return re.sub(r"//[^\n]*|/\*.*?(\*/|\Z)", blank, text, flags=re.S)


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
            have = ", ".join(sorted(outs)) or "nothing"
            problems.append(Diagnostic(line, "error", f"input '{name}' is not an output of the vertex shader (it provides: {have})"))
        elif outs[name][0] != typ:
            problems.append(Diagnostic(line, "error", f"input '{name}' is declared {typ} but the vertex shader outputs {outs[name][0]}"))
    return problems


# --- driver logs -----------------------------------------------------------------------------

_LOG_FORMATS = [
    # Mesa: 0:12(5): error: `nm' undeclared
    re.compile(r"^\s*\d+:(?P<line>\d+)\(\d+\):\s*(?P<sev>error|warning)\s*:\s*(?P<msg>.*)$", re.I),
    # NVIDIA: 0(12) : error C1008: undefined variable "nm"
    re.compile(r"^\s*\d+\((?P<line>\d+)\)\s*:\s*(?P<sev>error|warning)\s+\w*\d*\s*:\s*(?P<msg>.*)$", re.I),
    # AMD / ANGLE / glslang: ERROR: 0:12: 'nm' : undeclared identifier
    re.compile(r"^\s*(?P<sev>ERROR|WARNING)\s*:\s*\d+:(?P<line>\d+)\s*:\s*(?P<msg>.*)$", re.I),
]
_LINELESS = re.compile(r"^\s*(?P<sev>error|warning)\s*:\s*(?P<msg>.*)$", re.I)
_NOISE = re.compile(r"^\s*(GLSL (Compiler|Linker) failed|=+|(vertex|fragment|geometry|tess_\w+)_shader)\s*$", re.I)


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
                diag = Diagnostic(int(m.group("line")) + line_offset, m.group("sev").lower(), _tidy(m.group("msg")))
                break
        if diag is None:
            m = _LINELESS.match(raw)
            if m:
                diag = Diagnostic(None, m.group("sev").lower(), _tidy(m.group("msg")))
        if diag is None:
            continue
        if text is not None:
            diag = _missing_semicolon(diag, text)
        key = (diag.line, diag.message)
        if key not in seen:
            seen.add(key)
            out.append(diag)
    if not out and log.strip():
        lines = [ln for ln in log.splitlines() if ln.strip() and not _NOISE.match(ln)]
        out.append(Diagnostic(None, "error", _tidy(" ".join(lines)[:500] or "the driver rejected the shader")))
    return out


def _missing_semicolon(diag: Diagnostic, text: str) -> Diagnostic:
    if diag.line is None or "syntax error" not in diag.message or "';'" not in diag.message:
        return diag
    lines = strip_comments(text).split("\n")
    k = diag.line - 2  # index of the previous line
    while k >= 0 and not lines[k].strip():
        k -= 1
    if k < 0 or lines[k].rstrip().endswith((";", "{", "}")) or lines[k].lstrip().startswith("#"):
        return diag
    return Diagnostic(k + 1, diag.severity, f"missing ';' at the end of this line? (compiler: {diag.message})")


def _tidy(msg: str) -> str:
    # Mesa quotes as `name'; show 'name'.
    return re.sub(r"`([^'`]*)'", r"'\1'", msg.strip())
