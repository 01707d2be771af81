"""The limits for untrusted shaders: cheap checks on the text, before any driver sees it.

A shader that would crash the compiler, or cost it more than the CPU budget, is refused here
with a reason the student can act on (:class:`Rejected`), instead of costing two workers and a
``crashed`` or a ``timeout``. Each limit below was measured on llvmpipe (docs/PERFORMANCE.md,
"Limits for untrusted shaders", ``benchmarks/limits.py``): a shader at the limit grades well
inside the default 10 CPU seconds, and the README states the same numbers. Text only: no GL.
"""

from __future__ import annotations

import re
from collections import Counter

from grader.errors import GraderError
from grader.i18n import N_, Text

MAX_NESTING = 200  # parenthesis depth; Mesa's recursive-descent compiler overflows its stack far above
MAX_STATEMENT = 16 * 1024  # characters in one statement; chained expressions of ~40 KB crash Mesa
MAX_MACROS = 2000
MAX_MACRO_TOKENS = 100_000  # estimated tokens one macro expands to; nested doubling crashes Mesa's preprocessor
MAX_EXPANDED_TOKENS = 10 * MAX_MACRO_TOKENS  # estimated tokens the whole shader expands to
# Array elements and case labels share one budget: a shader may use either up to its limit, and
# both together up to one limit's worth (half the elements and half the labels, say).
# Array elements, all arrays of the shader together: dynamic indexing is lowered to a chain of
# selects, so one 4,096-float constant array costs llvmpipe ~8 CPU s, four of them more than 10.
MAX_ARRAY_ELEMENTS = 512
# `case` and `default` labels, all switches together: 600 cases cost more than 10 CPU s.
MAX_CASE_LABELS = 256
# Tokens once macros are expanded and every call replaced by its function's body, as the
# compiler inlines them: 21 functions each calling the previous twice (2**20 calls) crash it,
# and 50,000 tokens of calls that share nothing cost ~4 CPU s.
MAX_INLINED_TOKENS = 32_768


class Rejected(GraderError):
    """The bytes are not a shader the grader will try to build: ``text`` is the reason a student
    can act on (rendered in their language by whoever shows it); ``str()`` is its English."""

    def __init__(self, text: Text):
        super().__init__(text.render())
        self.text = text


def check(text: str) -> None:
    """Raise :class:`Rejected` if ``text`` is over a limit. Comments count for nothing (a block
    of commented-out code is no risk), and neither does white space."""
    code = strip_comments(text)
    depth = worst = 0
    for ch in code:
        if ch in "([{":
            depth += 1
            worst = max(worst, depth)
        elif ch in ")]}":
            depth -= 1
    if worst > MAX_NESTING:
        raise Rejected(Text(N_("brackets nest %(depth)s deep; the grader accepts at most %(limit)s"), {"depth": worst, "limit": MAX_NESTING}))
    longest = max((len(_WHITE.sub("", s)) for s in code.split(";")), default=0)
    if longest > MAX_STATEMENT:
        raise Rejected(Text(N_("one statement is %(length)s characters long; the grader accepts at most %(limit)s"),
                            {"length": f"{longest:,}", "limit": f"{MAX_STATEMENT:,}"}))
    _macro_sizes(code)
    elements = _array_sizes(code)
    tokens = _program_tokens(code)
    labels = _case_labels(tokens)
    _inlined_size(tokens)
    if elements / MAX_ARRAY_ELEMENTS + labels / MAX_CASE_LABELS > 1:
        raise Rejected(Text(N_("together, the shader's %(labels)s case labels (limit %(label_limit)s) and %(elements)s array "
                               "elements (limit %(element_limit)s) are more than the grader accepts: they share one budget"),
                            {"labels": f"{labels:,}", "label_limit": f"{MAX_CASE_LABELS:,}", "elements": f"{elements:,}",
                             "element_limit": f"{MAX_ARRAY_ELEMENTS:,}"}))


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
        raise Rejected(Text(N_("%(n)s macro definitions; the grader accepts at most %(limit)s"), {"n": len(defines), "limit": MAX_MACROS}))
    sizes: dict[str, tuple[int, int, bool]] = {}  # name -> (fixed, per_arg, function-like)
    for name, params, body in defines:
        names = {p.strip() for p in params[1:-1].split(",") if p.strip()} if params else set()
        fixed, per_arg = _expansion(_TOKEN.findall(body), sizes, names)
        if max(fixed, per_arg) > MAX_MACRO_TOKENS:
            what = (N_("macro '%(name)s' repeats its argument %(n)s times; the grader accepts at most %(limit)s tokens per macro")
                    if per_arg > MAX_MACRO_TOKENS else
                    N_("macro '%(name)s' expands to %(n)s tokens; the grader accepts at most %(limit)s tokens per macro"))
            raise Rejected(Text(what, {"name": name, "n": f"{per_arg if per_arg > MAX_MACRO_TOKENS else fixed:,}",
                                   "limit": f"{MAX_MACRO_TOKENS:,}"}))
        sizes[name] = (fixed, per_arg, bool(params))
    if sizes:
        body = "\n".join(ln for ln in code.split("\n") if not ln.lstrip().startswith("#"))
        total, _ = _expansion(_TOKEN.findall(body), sizes, set())
        if total > MAX_EXPANDED_TOKENS:
            raise Rejected(Text(N_("the shader's macros expand to about %(n)s tokens; the grader accepts at most %(limit)s"),
                                {"n": f"{total:,}", "limit": f"{MAX_EXPANDED_TOKENS:,}"}))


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
    of its ``)`` (the last token when it is never closed); ``M()`` has one empty argument."""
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
                return args, j
        elif tok == "," and depth == 1:
            args.append([])
            continue
        args[-1].append(tok)
    return args, len(tokens) - 1


# `name[dims]` anywhere (declarations and constant indexes alike: an index is below its array's
# size, so the largest dims seen per name is the array's size), and `type[dims] name` declarations.
_ARRAY = re.compile(r"\b([A-Za-z_]\w*)\s*((?:\[[^\[\]]*\]\s*)+)(?:([A-Za-z_]\w*)\s*[;=,)])?")
_TYPE = re.compile(r"(?:float|double|u?int|bool|[biud]?vec[234]|d?mat[234](?:x[234])?)")
_INT_CONST = re.compile(r"\b(?:const\s+)?(?:u?int)\s+(\w+)\s*=\s*([^;]{1,256});")
_SIMPLE_DEFINE = re.compile(r"^[ \t]*#[ \t]*define[ \t]+(\w+)[ \t]+([^\n]+)$", re.M)


def inlined_tokens(text: str) -> int:
    """How many tokens ``text`` is once its macros are expanded and its calls inlined (what
    :data:`MAX_INLINED_TOKENS` bounds), for tools that build shaders at the limit."""
    return _inlined_size(_program_tokens(strip_comments(text)), limit=None)


def _array_sizes(code: str) -> int:
    """Refuse arrays whose elements (all dimensions, all arrays of the shader together) are more
    than :data:`MAX_ARRAY_ELEMENTS`. Sizes are integer literals, integer constants and
    object-like macros with plain arithmetic; a size the check cannot work out is left to the
    driver. The elements counted are returned. An array counts once however often it is named (``a[4096] = float[4096](...)``
    is one array: a constructor's ``type[n](`` names no array)."""
    known: dict[str, str] = {n: v for n, v in _SIMPLE_DEFINE.findall(code)}
    known.update({n: v for n, v in _INT_CONST.findall(code)})
    sizes: dict[str, int] = {}
    for m in _ARRAY.finditer(code):
        name = m.group(1)
        if _TYPE.fullmatch(name):
            if not m.group(3):
                continue  # a constructor, or `type[n]` as a parameter or return type
            name = m.group(3)
        count = 1
        for dim in re.findall(r"\[([^\[\]]*)\]", m.group(2)):
            value = _int_value(dim, known)
            if value is None:
                count = 0  # not a constant: an index, or a size left to the driver
                break
            count *= max(value, 1)
        if count <= sizes.get(name, 0):
            continue
        sizes[name] = count
        total = sum(sizes.values())
        if total > MAX_ARRAY_ELEMENTS:
            line = code.count("\n", 0, m.start()) + 1
            if count > MAX_ARRAY_ELEMENTS:
                raise Rejected(Text(N_("an array of %(n)s elements; the grader accepts at most %(limit)s"),
                                    {"n": f"{count:,}", "limit": f"{MAX_ARRAY_ELEMENTS:,}"}, line=line))
            raise Rejected(Text(N_("the shader's arrays have %(n)s elements in all; the grader accepts at most "
                                     "%(limit)s"), {"n": f"{total:,}", "limit": f"{MAX_ARRAY_ELEMENTS:,}"}, line=line))
    return sum(sizes.values())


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



# --- what the compiler parses: macros expanded, functions inlined ----------------------------

_PP_TOKEN = re.compile(r"\w+|##|\S")
_IDENT = re.compile(r"[A-Za-z_]\w*")
_NOT_CALLS = frozenset({"if", "for", "while", "switch", "return", "layout", "do", "else"})
_MAX_MACRO_DEPTH = 64  # macros expanded inside macros this deep; deeper ones are left as written


class _TooBig(Exception):
    """The expansion passed its cap (the shader is over :data:`MAX_INLINED_TOKENS` already)."""


def _program_tokens(code: str) -> list[str]:
    """The tokens of ``code`` as the compiler parses them: directives dropped, macros expanded
    (both branches of an ``#if`` kept, which over-counts rather than misses), ``##`` pasted.
    Raises :class:`Rejected` once they pass :data:`MAX_INLINED_TOKENS`: inlining only adds."""
    code = code.replace("\\\n", "")
    macros: dict[str, tuple[list[str] | None, list[str]]] = {}
    for name, params, body in _DEFINE.findall(code):
        names = [p.strip() for p in params[1:-1].split(",")] if params else None
        macros[name] = (names, _PP_TOKEN.findall(body))
    body = "\n".join(ln for ln in code.split("\n") if not ln.lstrip().startswith("#"))
    try:
        return _expand(_PP_TOKEN.findall(body), macros, frozenset(), [])
    except _TooBig:
        raise Rejected(Text(N_("the shader is more than %(limit)s tokens once its macros are expanded; the grader "
                          "accepts at most %(limit)s"), {"limit": f"{MAX_INLINED_TOKENS:,}"})) from None


def _expand(tokens: list[str], macros: dict[str, tuple[list[str] | None, list[str]]], hide: frozenset[str],
            out: list[str]) -> list[str]:
    """Append ``tokens`` to ``out`` with macros expanded (a macro is not expanded inside its
    own expansion, as in C); raises :class:`_TooBig` past :data:`MAX_INLINED_TOKENS`."""
    i = 0
    while i < len(tokens):
        tok = tokens[i]
        macro = macros.get(tok) if tok not in hide and len(hide) < _MAX_MACRO_DEPTH else None
        params, body = macro if macro is not None else (None, [])
        if macro is not None and params is None:
            _expand(body, macros, hide | {tok}, out)
        elif macro is not None and i + 1 < len(tokens) and tokens[i + 1] == "(":
            args, i = _arguments(tokens, i + 1)
            _expand(_substituted(params or [], args, body), macros, hide | {tok}, out)
        else:
            out.append(tok)
        if len(out) > MAX_INLINED_TOKENS:
            raise _TooBig
        i += 1
    return out


def _substituted(params: list[str], args: list[list[str]], body: list[str]) -> list[str]:
    """A function-like macro's body with its parameters replaced by the call's arguments and
    ``a ## b`` pasted into one token."""
    by_name = dict(zip(params, args))
    out: list[str] = []
    paste = False
    for tok in body:
        if tok == "##":
            paste = bool(out)
            continue
        part = by_name.get(tok, [tok])
        if paste and part:
            out[-1] += part[0]
            part = part[1:]
        out.extend(part)
        paste = False
    return out


def _case_labels(tokens: list[str]) -> int:
    """How many ``case`` and ``default`` labels ``tokens`` have; refused over the limit."""
    labels = sum(tok in ("case", "default") for tok in tokens)
    if labels > MAX_CASE_LABELS:
        raise Rejected(Text(N_("the shader's switch statements have %(n)s case labels; the grader accepts at most %(limit)s"),
                            {"n": f"{labels:,}", "limit": f"{MAX_CASE_LABELS:,}"}))
    return labels


def _inlined_size(tokens: list[str], limit: int | None = MAX_INLINED_TOKENS) -> int:
    """Refuse a shader whose functions, inlined as the compiler inlines every call (GLSL has no
    recursion), come to more than :data:`MAX_INLINED_TOKENS`: the tokens outside functions
    plus, for every function, its body with each call replaced by the callee's inlined body.
    Overloads of a name count as the largest of them. Returns that size."""
    bodies, outside = _functions(tokens)
    calls = {name: [(len(body), Counter(body[j] for j in range(len(body) - 1)
                                        if body[j] in bodies and body[j + 1] == "(")) for body in overloads]
             for name, overloads in bodies.items()}
    cost: dict[str, int] = {}
    for root in calls:  # callees before callers, without recursion (a chain may be thousands long)
        stack, entered = [root], set()
        while stack:
            name = stack[-1]
            if name in cost:
                stack.pop()
                continue
            pending = [c for own, called in calls[name] for c in called if c not in cost and c not in entered]
            if name not in entered and pending:
                entered.add(name)
                stack.extend(pending)
                continue
            cost[name] = min(max(own + sum(n * cost.get(c, 0) for c, n in called.items()) for own, called in calls[name]),
                             1 << 62)  # a call back into a function being sized (recursion: a compile error) counts 0
            stack.pop()
    total = outside + sum(cost[name] * len(overloads) for name, overloads in bodies.items())
    if limit is not None and total > limit:
        raise Rejected(Text(N_("the shader is %(n)s tokens once its function calls are inlined (as the compiler does); the "
                          "grader accepts at most %(limit)s"), {"n": f"{total:,}", "limit": f"{MAX_INLINED_TOKENS:,}"}))
    return total


def _functions(tokens: list[str]) -> tuple[dict[str, list[list[str]]], int]:
    """Function bodies by name (each overload's), and how many tokens are outside them."""
    bodies: dict[str, list[list[str]]] = {}
    outside = i = 0
    while i < len(tokens):
        if tokens[i] == "(" and i and _IDENT.fullmatch(tokens[i - 1]) and tokens[i - 1] not in _NOT_CALLS:
            close = _closing(tokens, i, "(", ")")
            if close + 1 < len(tokens) and tokens[close + 1] == "{":
                end = _closing(tokens, close + 1, "{", "}")
                bodies.setdefault(tokens[i - 1], []).append(tokens[close + 2:end])
                outside += close + 2 - i
                i = end + 1
                continue
        outside += 1
        i += 1
    return bodies, outside


def _closing(tokens: list[str], at: int, open_: str, close: str) -> int:
    """The index of the bracket that closes the one at ``at`` (the last token if none does)."""
    depth = 0
    for j in range(at, len(tokens)):
        depth += (tokens[j] == open_) - (tokens[j] == close)
        if depth == 0:
            return j
    return len(tokens) - 1


def strip_comments(text: str) -> str:
    """Replace comments by spaces, keeping newlines so line numbers survive."""
    def blank(m: re.Match) -> str:
        return re.sub(r"[^\n]", " ", m.group(0))
    return re.sub(r"//[^\n]*|/\*.*?(\*/|\Z)", blank, text, flags=re.S)
