"""Student source as text: decode, limits, interface check, and driver diagnostics mapped to
the student's own line numbers. Text only: no GL, no numpy.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from grader.engine.result import line_prefix
from grader.i18n import N_

DEFAULT_MAX_BYTES = 64 * 1024
MAX_NESTING = 200  # parenthesis depth; Mesa's recursive-descent compiler overflows its stack far above
MAX_STATEMENT = 16 * 1024  # characters in one statement; chained expressions of ~40 KB crash Mesa
MAX_MACROS = 2000
MAX_MACRO_TOKENS = 100_000  # estimated tokens one macro expands to; nested doubling crashes Mesa's preprocessor
MAX_EXPANDED_TOKENS = 10 * MAX_MACRO_TOKENS  # estimated tokens the whole shader expands to
# Elements in one array: a sound shader uses a few dozen; on llvmpipe 16,384 floats cost ~5 CPU s
# to compile, 65,536 more than 10 s, and `float big[100000000]` segfaults the code generator.
MAX_ARRAY_ELEMENTS = 4096


class Rejected(Exception):
    """The bytes are not a shader the grader will try to build (a reason a student can act on)."""


@dataclass
class Diagnostic:
    line: int | None
    severity: str  # "error" or "warning"
    message: str

    def __str__(self) -> str:
        return f"{line_prefix(self.line)}{self.message}"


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


_BOM = b"\xef\xbb\xbf"
_CONTROL_RE = re.compile(rb"[\x00-\x08\x0b\x0e-\x1f]")  # C0 controls but tab, newline, form feed, CR
_NON_ASCII = re.compile(r"[^\x00-\x7f]")


def decode(data: bytes, max_bytes: int = DEFAULT_MAX_BYTES, *, precheck: bool = True) -> Source:
    """Turn uploaded bytes into a :class:`Source`, or raise :class:`Rejected` with a reason.

    ``precheck`` runs the cheap complexity checks that keep compiler-crashing input (deep
    nesting, huge statements, exponential macros) away from the driver.
    """
    if len(data) > max_bytes:
        raise Rejected(N_("file is %(size)s bytes; the limit is %(limit)s bytes")
                       % {"size": f"{len(data):,}", "limit": f"{max_bytes:,}"})
    data, notes = _screen(data)
    text, encoding = _decode_text(data) or (data.decode("latin-1"), "latin-1")
    if encoding != "utf-8":
        notes.append(N_("decoded as %(encoding)s") % {"encoding": encoding})
    text = text.replace("\r\n", "\n").replace("\r", "\n")
    # The driver gets ASCII: a non-ASCII character (only legal in comments) becomes one space,
    # so columns and lines stay where they were.
    ascii_text = _NON_ASCII.sub(" ", text)
    stripped = ascii_text.lstrip()
    offset = ascii_text[: len(ascii_text) - len(stripped)].count("\n")
    compile_text, n_line = _LINE_DIRECTIVE.subn("", stripped.rstrip() + "\n")
    if n_line:  # the driver would number lines from the directive on: report the file's own lines
        notes.append(N_("ignored %(n)s #line directive(s), so messages name the lines of your file") % {"n": n_line})
    src = Source(text, compile_text, offset, encoding, notes)
    if precheck:
        _complexity(src)
    return src


# A `#line` directive, replaced by an empty line (the line count stays) before the driver sees it.
_LINE_DIRECTIVE = re.compile(r"^[ \t]*#[ \t]*line\b[^\n]*", re.M)

TEXT_ENCODINGS = ("utf-8", "cp932", "euc_jp")  # UTF-8, and the Japanese encodings the course's files use


def _screen(data: bytes) -> tuple[bytes, list[str]]:
    """The bytes without a UTF-8 byte-order mark (and a note saying so), or :class:`Rejected`
    for an empty file, NUL bytes or control bytes."""
    notes: list[str] = []
    if data.startswith(_BOM):
        data = data[len(_BOM):]
        notes.append(N_("removed a UTF-8 byte-order mark"))
    if not data.strip():
        raise Rejected(N_("file is empty"))
    if b"\x00" in data:
        raise Rejected(N_("file contains NUL bytes: this looks like a binary file, not GLSL source"))
    controls = len(_CONTROL_RE.findall(data))
    if controls:
        raise Rejected(N_("file contains %(n)s control byte(s): this looks like a binary file, not GLSL source")
                       % {"n": controls})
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
        raise Rejected(N_("file is not UTF-8 (or Shift_JIS / EUC-JP) text"))


def _complexity(src: Source) -> None:
    """Cheap checks that keep compiler-crashing inputs away from the driver. Comments count for
    nothing (a block of commented-out code is no risk), and neither does white space."""
    code = strip_comments(src.text)
    depth = worst = 0
    for ch in code:
        if ch in "([{":
            depth += 1
            worst = max(worst, depth)
        elif ch in ")]}":
            depth -= 1
    if worst > MAX_NESTING:
        raise Rejected(N_("brackets nest %(depth)s deep; the grader accepts at most %(limit)s")
                       % {"depth": worst, "limit": MAX_NESTING})
    longest = max((len(_WHITE.sub("", s)) for s in code.split(";")), default=0)
    if longest > MAX_STATEMENT:
        raise Rejected(N_("one statement is %(length)s characters long; the grader accepts at most %(limit)s")
                       % {"length": f"{longest:,}", "limit": f"{MAX_STATEMENT:,}"})
    _macro_sizes(code)
    _array_sizes(code)


_WHITE = re.compile(r"\s+")
_DEFINE = re.compile(r"^[ \t]*#[ \t]*define[ \t]+(\w+)(\([^)]*\))?(.*)$", re.M)
_TOKEN = re.compile(r"\w+|\S")


def _macro_sizes(code: str) -> None:
    """Estimate how many tokens each macro, and the code that uses them, expands to; refuse a
    macro bomb before the preprocessor (which crashes on one) sees it.

    Each macro gets a linear bound ``fixed + per_arg * (size of its largest argument)``: an
    object-like macro has ``per_arg`` 0, a parameter token counts 0 + 1, any other token 1 + 0,
    and an invocation of a function-like macro ``M(a, b)`` counts
    ``fixed_M + per_arg_M * max(size a, size b)``. ``#define D(x) x x`` is 0 + 2x; nested six deep
    through ``D2(x) D1(D1(x))`` and so on it is 0 + 2**32 x, refused at its definition. Macro
    bodies are taken as written (the last definition of a name counts), which over-estimates
    rather than misses."""
    defines = _DEFINE.findall(code)
    if len(defines) > MAX_MACROS:
        raise Rejected(N_("%(n)s macro definitions; the grader accepts at most %(limit)s")
                       % {"n": len(defines), "limit": MAX_MACROS})
    sizes: dict[str, tuple[int, int, bool]] = {}  # name -> (fixed, per_arg, function-like)
    for name, params, body in defines:
        names = {p.strip() for p in params[1:-1].split(",") if p.strip()} if params else set()
        fixed, per_arg = _expansion(_TOKEN.findall(body), sizes, names)
        if max(fixed, per_arg) > MAX_MACRO_TOKENS:
            what = (N_("macro '%(name)s' repeats its argument %(n)s times; the grader accepts at most %(limit)s tokens per macro")
                    if per_arg > MAX_MACRO_TOKENS else
                    N_("macro '%(name)s' expands to %(n)s tokens; the grader accepts at most %(limit)s tokens per macro"))
            raise Rejected(what % {"name": name, "n": f"{per_arg if per_arg > MAX_MACRO_TOKENS else fixed:,}",
                                   "limit": f"{MAX_MACRO_TOKENS:,}"})
        sizes[name] = (fixed, per_arg, bool(params))
    if sizes:
        body = "\n".join(ln for ln in code.split("\n") if not ln.lstrip().startswith("#"))
        total, _ = _expansion(_TOKEN.findall(body), sizes, set())
        if total > MAX_EXPANDED_TOKENS:
            raise Rejected(N_("the shader's macros expand to about %(n)s tokens; the grader accepts at most %(limit)s")
                           % {"n": f"{total:,}", "limit": f"{MAX_EXPANDED_TOKENS:,}"})


def _expansion(tokens: list[str], sizes: dict[str, tuple[int, int, bool]], params: set[str]) -> tuple[int, int]:
    """``(fixed, per_arg)`` for a token sequence (see :func:`_macro_sizes`); capped far above the
    limits so a bomb's estimate stays a small number."""
    cap = 1 << 62
    fixed = per_arg = 0
    i = 0
    while i < len(tokens):
        tok = tokens[i]
        macro = sizes.get(tok)
        if tok in params:
            per_arg += 1
        elif macro is not None and macro[2] and i + 1 < len(tokens) and tokens[i + 1] == "(":
            args, i = _arguments(tokens, i + 1)
            parts = [_expansion(a, sizes, params) for a in args] or [(0, 0)]
            arg_fixed, arg_per = max(p[0] for p in parts), max(p[1] for p in parts)
            fixed += macro[0] + macro[1] * arg_fixed
            per_arg += macro[1] * arg_per
        elif macro is not None and not macro[2]:
            fixed += macro[0]
        else:
            fixed += 1
        fixed, per_arg = min(fixed, cap), min(per_arg, cap)
        i += 1
    return fixed, per_arg


def _arguments(tokens: list[str], open_at: int) -> tuple[list[list[str]], int]:
    """The comma-separated arguments of the call whose ``(`` is at ``open_at``, and the index
    of its ``)`` (the last token when it is never closed)."""
    args: list[list[str]] = [[]]
    depth = 0
    for j in range(open_at, len(tokens)):
        tok = tokens[j]
        if tok == "(":
            depth += 1
            if depth == 1:
                continue
        elif tok == ")":
            depth -= 1
            if depth == 0:
                return [a for a in args if a], j
        elif tok == "," and depth == 1:
            args.append([])
            continue
        args[-1].append(tok)
    return [a for a in args if a], len(tokens) - 1


_ARRAY_DECL = re.compile(r"\b\w+\s*((?:\[[^\[\]]*\]\s*)+)")
_INT_CONST = re.compile(r"\b(?:const\s+)?(?:u?int)\s+(\w+)\s*=\s*([^;]{1,256});")
_SIMPLE_DEFINE = re.compile(r"^[ \t]*#[ \t]*define[ \t]+(\w+)[ \t]+([^\n]+)$", re.M)


def _array_sizes(code: str) -> None:
    """Refuse an array whose element count (all dimensions together) is absurd for a shader.
    Sizes are integer literals, integer constants and object-like macros with plain arithmetic;
    a size the check cannot work out is left to the driver."""
    known: dict[str, str] = {n: v for n, v in _SIMPLE_DEFINE.findall(code)}
    known.update({n: v for n, v in _INT_CONST.findall(code)})
    for m in _ARRAY_DECL.finditer(code):
        count = 1
        for dim in re.findall(r"\[([^\[\]]*)\]", m.group(1)):
            value = _int_value(dim, known)
            if value is None:
                break
            count *= max(value, 1)
        if count > MAX_ARRAY_ELEMENTS:
            line = code.count("\n", 0, m.start()) + 1
            raise Rejected(line_prefix(line) + N_("an array of %(n)s elements; the grader accepts at most %(limit)s")
                           % {"n": f"{count:,}", "limit": f"{MAX_ARRAY_ELEMENTS:,}"})


_INT_LITERAL = re.compile(r"0[xX][0-9a-fA-F]+|\d+")
_NAME = re.compile(r"[A-Za-z_]\w*")
_NAME_DEPTH = 8  # array sizes may name constants defined through other names, this deep
_MAX_SIZE_TOKENS = 200  # a longer size expression is left to the driver


def _substitute(expr: str, known: dict[str, str]) -> str:
    """``expr`` with the names in ``known`` replaced by their (parenthesised) definitions."""
    for _ in range(_NAME_DEPTH):
        replaced = _NAME.sub(lambda m: f"({known[m.group(0)]})" if m.group(0) in known else m.group(0), expr)
        if replaced == expr:
            break
        expr = replaced
    return expr


def _int_value(expr: str, known: dict[str, str]) -> int | None:
    """The value of a constant integer expression (literals, known names, ``+ - * / %`` and
    parentheses), or None when it is anything else. A small parser, not ``eval``."""
    tokens = re.findall(r"0[xX][0-9a-fA-F]+[uU]?|\d+[uU]?|[A-Za-z_]\w*|\S", _substitute(expr, known))
    if len(tokens) > _MAX_SIZE_TOKENS:
        return None
    pos = 0

    def atom() -> int | None:
        nonlocal pos
        if pos >= len(tokens):
            return None
        tok = tokens[pos].rstrip("uU")
        pos += 1
        if tok == "(":
            value = sum_()
            if value is None or pos >= len(tokens) or tokens[pos] != ")":
                return None
            pos += 1
            return value
        if tok in "+-" and tok:
            value = atom()
            return None if value is None else (value if tok == "+" else -value)
        if _INT_LITERAL.fullmatch(tok):
            return int(tok, 16) if tok[:2] in ("0x", "0X") else int(tok, 8 if tok.startswith("0") and len(tok) > 1 else 10)
        return None

    def product() -> int | None:
        nonlocal pos
        value = atom()
        while value is not None and pos < len(tokens) and tokens[pos] in ("*", "/", "%"):
            op = tokens[pos]
            pos += 1
            right = atom()
            if right is None or (op != "*" and right == 0):
                return None
            value = value * right if op == "*" else int(value / right) if op == "/" else value % right
            if abs(value) > 1 << 62:
                return 1 << 62
        return value

    def sum_() -> int | None:
        nonlocal pos
        value = product()
        while value is not None and pos < len(tokens) and tokens[pos] in ("+", "-"):
            op = tokens[pos]
            pos += 1
            right = product()
            if right is None:
                return None
            value = value + right if op == "+" else value - right
        return value

    try:
        value = sum_()
    except ValueError:  # e.g. an "octal" literal with an 8 or 9 in it
        return None
    return value if pos == len(tokens) else None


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
            have = ", ".join(sorted(outs)) or N_("nothing")
            problems.append(Diagnostic(line, "error", N_("input '%(name)s' is not an output of the vertex shader "
                                                          "(it provides: %(have)s)") % {"name": name, "have": have}))
        elif outs[name][0] != typ:
            problems.append(Diagnostic(line, "error", N_("input '%(name)s' is declared %(type)s but the vertex shader "
                                                          "outputs %(vertex_type)s")
                                       % {"name": name, "type": typ, "vertex_type": outs[name][0]}))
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
        key = (diag.line, diag.message)
        if key not in seen:
            seen.add(key)
            out.append(diag)
            if len(out) >= MAX_DIAGNOSTICS:
                break
    if not out and log.strip():
        lines = [ln for ln in log.splitlines() if ln.strip() and not _NOISE.match(ln)]
        out.append(Diagnostic(None, "error", _clip(_tidy(" ".join(lines)[:500]) or N_("the driver rejected the shader"))))
    return out


def _missing_semicolon(diag: Diagnostic, text: str) -> Diagnostic:
    if diag.line is None or "syntax error" not in diag.message or "';'" not in diag.message:
        return diag
    lines = strip_comments(text).split("\n")
    k = min(diag.line - 2, len(lines) - 1)  # index of the previous line (a line past the end: the last)
    while k >= 0 and not lines[k].strip():
        k -= 1
    if k < 0 or lines[k].rstrip().endswith((";", "{", "}")) or lines[k].lstrip().startswith("#"):
        return diag
    # Ours, translated on the page; the compiler's words in it stay as the driver wrote them.
    return Diagnostic(k + 1, diag.severity, N_("missing ';' at the end of this line? (compiler: %(compiler)s)")
                      % {"compiler": diag.message})


def _tidy(msg: str) -> str:
    # Mesa quotes as `name'; show 'name'.
    return re.sub(r"`([^'`]*)'", r"'\1'", msg.strip())
