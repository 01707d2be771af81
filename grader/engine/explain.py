"""What a compiler or linker message means, in the student's language, beside the driver's words.

Mesa's GLSL compiler says ``initializer of type vec4 cannot be assigned to variable of type
vec3``; a student in week three needs to hear what that means and what to do about it. This
module holds a table of the messages Mesa (22.3.6, the grader's driver) gives for the mistakes
students make, each with an explanation kept as a :class:`~grader.i18n.Text` (rendered late, in
the reader's language). The driver's own words are never replaced: an explanation goes beside
them. Nothing here is about one assignment, only about GLSL and Mesa, so the table is code (the names
of an assignment's vertex shader and of its slides come from its data: :class:`Stages`); the
formats are cited from Mesa's source (``src/compiler/glsl/``) and each was confirmed by compiling
a broken shader (``tests/engine/test_compile_explanations.py`` does so for every assignment).

A few messages name the wrong place: Mesa reports a missing ``}`` at the end of the file and a
missing ``main`` with no line at all. For those, :func:`explain` also moves the diagnostic to the
line that needs the change (the unclosed ``{``, the misspelt ``main``), as the missing-``;`` rule
in :mod:`grader.engine.intake` does.

It also names the constructs that Mesa accepts in a ``#version 410 core`` shader but a strict core
profile (macOS, where many students run the course's program) refuses: :func:`core_profile_uses`.
Text only: no GL.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from grader.engine.precheck import strip_comments
from grader.i18n import N_, Text

if TYPE_CHECKING:
    from grader.engine.assignment import Spec

# --- the explanations, by id ------------------------------------------------------------------

TEXTS: dict[str, str] = {
    "type_mismatch": N_("The value is a %(have)s but the variable is a %(want)s, and GLSL never converts between "
                        "vector sizes or kinds by itself. Make both sides the same type: take components with a "
                        "swizzle (v.xyz), or build the type you need (vec4(v, 1.0))."),
    "vector_size": N_("The two sides of this operator are vectors of different sizes (say a vec3 and a vec4). "
                      "Make them the same size with a swizzle (v.xyz) or a constructor (vec4(v, 1.0))."),
    "int_float": N_("A value of type %(have)s cannot go into a variable of type %(want)s: GLSL turns an int into a float by itself, but never a "
                    "float into an int. Write the number as the type you mean (2.0 for a float), declare the "
                    "variable with the type of its value, or convert explicitly: int(x), float(i)."),
    "int_float_operator": N_("The operands have types that GLSL cannot bring together here (a float where an int is "
                             "needed, or the other way round). Convert one of them explicitly: int(x), float(i)."),
    "modulo_float": N_("The operator %(op)s works on integers only. For floats use mod(x, y)."),
    "index_float": N_("An array index must be an int: write a[1], or a[int(x)] for a computed index."),
    "undeclared": N_("'%(name)s' is not declared at this point. Declare it before its first use (for example "
                     "vec3 %(name)s = ...;), and check its spelling: GLSL tells upper and lower case apart."),
    "undeclared_similar": N_("'%(name)s' is not declared at this point. Did you mean '%(similar)s'? GLSL tells "
                             "upper and lower case apart; otherwise declare it before its first use."),
    "unknown_function": N_("There is no function called '%(name)s': neither a GLSL built-in nor one your shader "
                           "defines (before this line). Check its spelling."),
    "unknown_function_similar": N_("There is no function called '%(name)s'. Did you mean %(similar)s()? (GLSL's "
                                   "names are in American spelling and case-sensitive.)"),
    "old_texture_function": N_("%(name)s() is the old name of a texture lookup: core GLSL from version 4.20 (and "
                               "a strict core profile, as on macOS) has only %(core)s(). Write %(core)s(sampler, "
                               "coordinate): it works for every sampler type."),
    "wrong_arguments": N_("%(name)s() has no version that takes (%(args)s): check how many arguments it needs and "
                          "their types (dot() takes two vectors of the same size). The compiler lists the versions "
                          "that exist."),
    "constructor_arguments": N_("A %(name)s is built from exactly as many components as it has: vec3(v.xy, 1.0) "
                                "or vec3(v) from a vec4, not more and not fewer."),
    "old_fragcolor": N_("%(name)s does not exist in core GLSL from version 4.20 (nor in a strict core profile, "
                        "as on macOS). Declare your own output at the top (for example out vec4 fc;) and write to "
                        "that."),
    "fragcolor_and_output": N_("The shader writes both gl_FragColor and its own output '%(name)s'; only one may "
                               "be written. Write to '%(name)s' only (gl_FragColor is the old, compatibility "
                               "form)."),
    "old_qualifier": N_("'%(name)s' is the old name of a shader input: core GLSL (from version 4.20, and a strict "
                        "core profile, as on macOS) writes 'in' instead, as in: in vec3 l;"),
    "read_only": N_("'%(name)s' cannot be assigned here: a fragment shader's inputs (in), its uniforms and its "
                    "constants are read-only. Copy the value into a local variable of the same type and change "
                    "the copy."),
    "swizzle": N_("'.%(mask)s' is not a selection of components: use letters of one set only (x y z w, or r g b a, "
                  "or s t p q), and only those the vector has (a vec3 has no w, a vec2 no z)."),
    "missing_main": N_("The shader has no function void main(void), where GL starts it for every fragment. Check "
                       "that it is spelt main (in lower case) and not inside a comment or an #if."),
    "missing_main_similar": N_("The shader has no function void main(void), where GL starts it for every fragment; "
                               "this line defines '%(name)s' instead. Rename it to main."),
    "unwritten_input": N_("The fragment shader can only read what the vertex shader writes: its outputs (out) "
                          "reach the inputs (in) of the same name. Use one of the names it provides, spelt the same "
                          "way, or compute this value here instead of declaring it as an input."),
    "interface_type": N_("An input must have exactly the type of the vertex shader's output of the same name "
                         "(%(vertex_type)s here). Declare it with that type, and convert after reading it if you "
                         "need another one."),
    "redeclared": N_("'%(name)s' is declared twice in the same scope; a second declaration does not change the "
                     "first one. To give it a new value, leave out the type (%(name)s = ...;); for a second "
                     "variable, choose another name."),
    "redefined_function": N_("The function '%(name)s' is defined twice with the same parameters. Remove one "
                             "definition, or rename one of them."),
    "expected_semicolon": N_("The compiler expected a ';' (or a ',') before this word: a statement here may lack its "
                             "';', or an operator may be missing between two names or numbers."),
    "missing_semicolon": N_("Every statement and declaration ends with ';'. The compiler notices a missing one only "
                            "at the next word, so its own message is about the next line; add the ';' at the end of "
                            "this line."),
    "unclosed_brace": N_("The '{' on this line is never closed: the file ended before its '}' (the compiler "
                         "noticed only at the end, on line %(end)s). Add the missing '}' so that each block "
                         "closes where it should."),
    "unexpected_end": N_("The file ended in the middle of a function or a statement: a '}' or a ')' is missing "
                         "somewhere above."),
    "vertex_stage": N_("This line belongs to the vertex shader: only the vertex shader has %(names)s. It already "
                       "computes %(outputs)s, and this shader receives them as its inputs (in), so this line can be "
                       "deleted here."),
    "slide_name": N_("'%(name)s' is the lecture slide's name for the texture that the course's program calls "
                     "'%(sampler)s': the program gives its texture to the sampler named %(sampler)s. Write %(sampler)s "
                     "instead of %(name)s (declared as uniform %(type)s %(sampler)s;)."),
    "texture_not_sampler": N_("%(name)s() needs a sampler and coordinates, as in %(name)s(sampler, coordinate); the "
                              "first argument here is not a sampler but a %(have)s. Pass one of the shader's uniform "
                              "samplers first."),
    "texture_undeclared_sampler": N_("%(name)s() needs a sampler and coordinates, as in %(name)s(sampler, "
                                     "coordinate); the first argument here is not a sampler: it is a name that is not "
                                     "declared (see the other message on this line)."),
    "extra_brace": N_("This '}' closes a function too early, so the code after it is outside any function (the "
                      "compiler noticed on line %(end)s). Remove the extra '}', or add the '{' it was meant to "
                      "close."),
}

#: the mistake each explanation is about (tests and docs/FEEDBACK.md group them so)
KINDS: dict[str, str] = {
    "type_mismatch": "type_mismatch", "vector_size": "type_mismatch",
    "int_float": "int_float", "int_float_operator": "int_float", "modulo_float": "int_float", "index_float": "int_float",
    "undeclared": "undeclared", "undeclared_similar": "undeclared",
    "unknown_function": "unknown_function", "unknown_function_similar": "unknown_function",
    "old_texture_function": "core_profile", "old_fragcolor": "core_profile", "fragcolor_and_output": "core_profile",
    "old_qualifier": "core_profile",
    "wrong_arguments": "wrong_arguments", "constructor_arguments": "wrong_arguments",
    "read_only": "read_only", "swizzle": "swizzle",
    "missing_main": "missing_main", "missing_main_similar": "missing_main",
    "unwritten_input": "unwritten_input", "interface_type": "interface_type",
    "redeclared": "redeclared", "redefined_function": "redeclared",
    "missing_semicolon": "missing_semicolon", "expected_semicolon": "missing_semicolon",
    "unclosed_brace": "unbalanced_braces", "unexpected_end": "unbalanced_braces", "extra_brace": "unbalanced_braces",
    "vertex_stage": "vertex_stage", "slide_name": "undeclared",
    "texture_not_sampler": "wrong_arguments", "texture_undeclared_sampler": "wrong_arguments",
}


def text(which: str, /, **params: str | int) -> Text:
    """The explanation ``which`` of :data:`TEXTS` with its values."""
    return Text(TEXTS[which], params)


def kind_of(explanation: Text | dict | None) -> str | None:
    """The mistake an explanation (a Text or its JSON) is about, or None."""
    key = explanation.key if isinstance(explanation, Text) else (explanation or {}).get("key")
    return next((KINDS[n] for n, k in TEXTS.items() if k == key), None)


# --- the table: Mesa's message formats -------------------------------------------------------

@dataclass(frozen=True)
class Found:
    """An explanation, and the line it is about when that is not the driver's."""

    text: Text
    line: int | None = None


# (what the student's text, the driver's line and the match give) -> an explanation, or None
Explainer = Callable[[re.Match, str | None, int | None], Found | None]


def _simple(name: str) -> Explainer:
    """The explanation ``name`` with the pattern's named groups as its values."""
    return lambda m, _text, _line: Found(text(name, **m.groupdict()))


# Messages as parse_log keeps them: Mesa's `name' quoting already turned into 'name'.
RULES: list[tuple[re.Pattern, Explainer]] = []


def _rule(pattern: str) -> Callable[[Explainer], Explainer]:
    def add(fn: Explainer) -> Explainer:
        RULES.append((re.compile(pattern), fn))
        return fn
    return add


_NUMERIC = re.compile(r"^(?:[iu]?vec[234]|int|uint|float)$")


def _is_int_float(have: str, want: str) -> bool:
    """Whether two types differ only in int versus float (``vec2`` and ``ivec2``, ``float`` and ``int``)."""
    strip = re.compile(r"^[iu]?(vec[234])$|^(?:u?int|float)$")
    return (bool(_NUMERIC.match(have) and _NUMERIC.match(want)) and have != want
            and strip.sub(r"\1", have) == strip.sub(r"\1", want))


# ast_to_hir.cpp, validate_assignment(): "%s of type %s cannot be assigned to variable of type %s"
# ("initializer" or "value"); do_assignment(): "could not implicitly convert %s to %s"
@_rule(r"^(?:initializer|value) of type (?P<have>\w+) cannot be assigned to variable of type (?P<want>\w+)$"
       r"|^could not implicitly convert (?P<have2>\w+) to (?P<want2>\w+)$")
def _type_mismatch(m, _text, _line):
    have, want = m.group("have") or m.group("have2"), m.group("want") or m.group("want2")
    if "error" in (have, want):  # a consequence of an earlier error, which has its own explanation
        return None
    return Found(text("int_float" if _is_int_float(have, want) else "type_mismatch", have=have, want=want))


# ast_to_hir.cpp, arithmetic_result_type(): "vector size mismatch for arithmetic operator"
_rule(r"^vector size mismatch for arithmetic operator$")(_simple("vector_size"))
# ast_to_hir.cpp, arithmetic_result_type() / relational_result_type()
_rule(r"^could not implicitly convert operands to (?:arithmetic|relational) operator$")(_simple("int_float_operator"))
# ast_to_hir.cpp, modulus_result_type(): "LHS of operator %% must be an integer" (and RHS)
_rule(r"^[LR]HS of operator (?P<op>%) must be an integer$")(_simple("modulo_float"))
# ast_array_index.cpp, _mesa_ast_array_index_to_hir(): "array index must be integer type"
_rule(r"^array index must be integer type$")(_simple("index_float"))

_OLD_TEXTURE = {"texture2D": "texture", "texture1D": "texture", "texture3D": "texture", "textureCube": "texture",
                "shadow2D": "texture", "texture2DProj": "textureProj", "texture2DLod": "textureLod",
                "textureCubeLod": "textureLod", "texture2DProjLod": "textureProjLod"}
_OLD_OUTPUTS = ("gl_FragColor", "gl_FragData")
_BUILTINS = ("normalize", "length", "distance", "dot", "cross", "reflect", "refract", "faceforward", "texture",
             "textureLod", "textureProj", "textureOffset", "texelFetch", "textureSize", "mix", "clamp", "step",
             "smoothstep", "max", "min", "abs", "sign", "floor", "ceil", "fract", "mod", "pow", "exp", "exp2",
             "log", "log2", "sqrt", "inversesqrt", "sin", "cos", "tan", "asin", "acos", "atan", "radians", "degrees",
             "transpose", "inverse", "determinant", "dFdx", "dFdy", "fwidth", "any", "all", "not", "lessThan",
             "greaterThan", "equal")
_DECLARED = re.compile(r"\b(?:float|int|uint|bool|[biud]?vec[234]|mat[234](?:x[234])?|sampler\w+)\s+(\w+)")
_DEFINED = re.compile(r"^\s*\w+\s+(\w+)\s*\([^;{]*\)\s*\{?\s*$", re.M)


def _one_edit(a: str, b: str) -> bool:
    """Whether ``b`` is ``a`` with one character changed, added or dropped."""
    if abs(len(a) - len(b)) > 1:
        return False
    if len(a) == len(b):
        return sum(x != y for x, y in zip(a, b)) == 1
    short, long = sorted((a, b), key=len)
    return any(long[:k] + long[k + 1:] == short for k in range(len(long)))


def _similar(name: str, candidates) -> str | None:
    """The one name the student probably meant: the same but for case, else (a short name, where
    any two look alike) the only one a single typing slip away, else the closest by difflib."""
    pool = sorted(set(candidates) - {name})
    same = [c for c in pool if c.lower() == name.lower()]
    if same:
        return same[0]
    if len(name) <= 3:
        near = [c for c in pool if _one_edit(name, c)]
        return near[0] if len(near) == 1 else None
    found = difflib.get_close_matches(name, pool, n=1, cutoff=0.6)
    return found[0] if found else None


# ast_to_hir.cpp, ast_identifier::hir(): "`%s' undeclared"
@_rule(r"^'(?P<name>\w+)' undeclared$")
def _undeclared(m, src, _line):
    name = m.group("name")
    if name in _OLD_OUTPUTS:
        return Found(text("old_fragcolor", name=name))
    similar = _similar(name, _DECLARED.findall(strip_comments(src))) if src else None
    return Found(text("undeclared_similar", name=name, similar=similar) if similar else text("undeclared", name=name))


# ast_function.cpp, no_matching_function_error(): "no function with name '%s'"
@_rule(r"^no function with name '(?P<name>\w+)'$")
def _unknown_function(m, src, _line):
    name = m.group("name")
    if name in _OLD_TEXTURE:
        return Found(text("old_texture_function", name=name, core=_OLD_TEXTURE[name]))
    own = _DEFINED.findall(strip_comments(src)) if src else []
    similar = _similar(name, [*_BUILTINS, *own])
    return Found(text("unknown_function_similar", name=name, similar=similar) if similar
                 else text("unknown_function", name=name))


# ast_function.cpp, no_matching_function_error(): "no matching function for call to `%s'; candidates are:"
# (the candidates follow, a message each, and get no explanation of their own)
@_rule(r"^no matching function for call to '(?P<name>\w+)\((?P<args>[^)]*)\)'; candidates are:$")
def _wrong_arguments(m, _text, _line):
    name, args = m.group("name"), m.group("args").split(", ")
    if _SAMPLING.match(name) and not re.match(r"^[iu]?sampler", args[0]):  # GLSL: a lookup's first argument is a sampler
        if args[0] == "error":
            return Found(text("texture_undeclared_sampler", name=name))
        return Found(text("texture_not_sampler", name=name, have=args[0]))
    if "error" in args:  # an argument that failed already has its explanation
        return None
    return Found(text("wrong_arguments", name=name, args=m.group("args")))


_SAMPLING = re.compile(r"^(?:texture\w*|texelFetch\w*)$")  # the built-ins that take a sampler first


# ast_function.cpp, process_vec_mat_constructor() / ast_function_expression::hir():
# "too many parameters to `%s' constructor", "too few components to construct `%s'"
_rule(r"^too many parameters to '(?P<name>\w+)' constructor$|^too few components to construct '(?P<name2>\w+)'$")(
    lambda m, _t, _l: Found(text("constructor_arguments", name=m.group("name") or m.group("name2"))))
# ast_to_hir.cpp (the user-output check after the whole shader): "fragment shader writes to both `%s' and `%s'"
@_rule(r"^fragment shader writes to both 'gl_Frag(?:Color|Data)' and '(?P<name>\w+)'$")
def _fragcolor_and_output(m, src, _line):
    """Mesa gives this one no line (``0:0(0)``): it is about the first write to gl_FragColor."""
    where = re.search(r"\bgl_Frag(?:Color|Data)\b", strip_comments(src or ""))
    return Found(text("fragcolor_and_output", name=m.group("name")), _line_of(src or "", where.start()) if where else None)
# glsl_lexer.ll, the reserved words of GLSL 4.20+: "illegal use of reserved word `%s'"
_rule(r"^illegal use of reserved word '(?P<name>varying|attribute)'$")(_simple("old_qualifier"))
# ast_to_hir.cpp, apply_type_qualifier_to_variable(): "`attribute' variables may not be declared in the %s shader"
_rule(r"^'(?P<name>attribute)' variables may not be declared in the fragment shader$")(_simple("old_qualifier"))
# ast_to_hir.cpp, do_assignment(): "assignment to read-only variable '%s'"
_rule(r"^assignment to read-only variable '(?P<name>\w+)'$")(_simple("read_only"))
# hir_field_selection.cpp, _mesa_ast_field_selection_to_hir(): "invalid swizzle / mask `%s'"
_rule(r"^invalid swizzle / mask '(?P<mask>\w+)'$")(_simple("swizzle"))
# ast_to_hir.cpp, ast_declarator_list::hir() / get_variable_being_redeclared(): "`%s' redeclared"
_rule(r"^'(?P<name>\w+)' redeclared$")(_simple("redeclared"))
# ast_to_hir.cpp, ast_function::hir(): "function `%s' redefined"
_rule(r"^function '(?P<name>\w+)' redefined$")(_simple("redefined_function"))
# glsl_parser.yy (bison's verbose errors, through yyerror): "syntax error, unexpected X, expecting ',' or ';'"
# (intake's missing-';' rule moves it to the line that lacks the ';' when the line before this one does)
_rule(r"^syntax error, unexpected .*, expecting ',' or ';'$")(_simple("expected_semicolon"))


def _line_of(code: str, pos: int) -> int:
    return code.count("\n", 0, pos) + 1


def _indent(code: str, pos: int) -> int:
    start = code.rfind("\n", 0, pos) + 1
    line = code[start:code.find("\n", start) if "\n" in code[start:] else len(code)]
    return len(line) - len(line.lstrip())


def _braces(code: str) -> tuple[list[tuple[int, int]], list[int]]:
    """The ``{ }`` pairs of ``code`` as (open, close) offsets, and the offsets of unclosed ``{``."""
    stack, pairs = [], []
    for m in re.finditer(r"[{}]", code):
        if m.group() == "{":
            stack.append(m.start())
        elif stack:
            pairs.append((stack.pop(), m.start()))
    return sorted(pairs), stack


def _misaligned(code: str, pairs) -> tuple[int, int] | None:
    """The first pair whose ``}`` is not indented as the line of its ``{``: where a brace went
    missing (or one too many) when the student indents as the course's shaders do."""
    return next(((o, c) for o, c in pairs if _indent(code, o) != _indent(code, c)), None)


# glsl_parser.yy: a block still open at the end of the file, "syntax error, unexpected end of file"
@_rule(r"^syntax error, unexpected end of file$")
def _unclosed(_m, src, line):
    if not src:
        return Found(text("unexpected_end"))
    code = strip_comments(src)
    pairs, unclosed = _braces(code)
    if not unclosed:
        return Found(text("unexpected_end"))
    pair = _misaligned(code, pairs)
    at = pair[0] if pair else unclosed[-1]
    return Found(text("unclosed_brace", end=line or _line_of(code, len(code))), _line_of(code, at))


# glsl_parser.yy: code after a function's body closed too early, "syntax error, unexpected X, expecting end of file"
@_rule(r"^syntax error, unexpected .*, expecting end of file$")
def _extra_brace(m, src, line):
    if not src or line is None or "ERROR_TOK" in m.string:  # ERROR_TOK: after a lexer error, which has its own
        return None
    code = strip_comments(src)
    before = len("\n".join(code.split("\n")[: line - 1]))
    pairs, _ = _braces(code[:before])
    closes = [c for o, c in pairs if not any(o2 < o < c2 for o2, c2 in pairs)]  # closing an outermost block
    if not closes:
        return None
    pair = _misaligned(code, [p for p in pairs if p[1] in closes])
    return Found(text("extra_brace", end=line), _line_of(code, pair[1] if pair else closes[-1]))


# linker.cpp, link_intrastage_shaders(): "%s shader lacks `main'" (no line: the linker has none)
@_rule(r"^(?P<stage>fragment) shader lacks 'main'$")
def _missing_main(_m, src, _line):
    for m in re.finditer(r"^\s*void\s+(\w+)\s*\(", strip_comments(src or ""), re.M):
        if m.group(1).lower() == "main" or difflib.SequenceMatcher(None, m.group(1).lower(), "main").ratio() >= 0.7:
            return Found(text("missing_main_similar", name=m.group(1)), _line_of(src or "", m.start(1)))
    return Found(text("missing_main"))


# link_varyings.cpp, cross_validate_types_and_qualifiers():
# "%s shader output `%s' declared as type `%s', but %s shader input declared as type `%s'" (no line)
@_rule(r"^vertex shader output '(?P<name>\w+)' declared as type '(?P<vertex_type>[\w\[\]]+)', "
       r"but fragment shader input declared as type '[\w\[\]]+'$")
def _interface_type(m, src, _line):
    where = re.search(rf"^\s*(?:\w+\s+)*in\s+\w+\s+{m.group('name')}\b", strip_comments(src or ""), re.M)
    return Found(text("interface_type", vertex_type=m.group("vertex_type")),
                 _line_of(src or "", where.end()) if where else None)


def explain(message: str, line: int | None, src: str | None = None, stages: Stages | None = None) -> Found | None:
    """The explanation of one of the driver's messages (as :func:`grader.engine.intake.parse_log`
    tidies it), with the line it is about when that is not ``line``; None for a message the table
    does not know or one that only follows from an earlier error. ``src`` is the student's text,
    for the rules that look at it (a similar name, the unclosed brace); without it they say less.
    ``stages``: the assignment's names (:class:`Stages`), for an undeclared one of them."""
    m = _UNDECLARED.match(message)
    if m and stages is not None:
        found = stages.explain_name(m.group("name"), src or "", line)
        if found is not None:
            return found
    for pattern, fn in RULES:
        m = pattern.match(message)
        if m:
            return fn(m, src, line)
    return None


# --- names of the assignment's other stage and of the course's slides ------------------------

_UNDECLARED = re.compile(r"^'(?P<name>\w+)' undeclared$")
# GLSL's built-ins that only a vertex shader has
_VERTEX_BUILTINS = ("gl_Position", "gl_PointSize", "gl_ClipDistance", "gl_VertexID", "gl_InstanceID")
_ASSIGNED = re.compile(r"^\s*(\w+)\s*(?:\.\w+)?\s*[-+*/]?=(?!=)", re.M)  # the name a statement assigns to
_STAGE_DECL = re.compile(r"^\s*(?:layout\s*\([^)]*\)\s*)?(?:(?:flat|smooth|noperspective|centroid|highp|mediump|lowp|invariant)\s+)*"
                         r"(in|out|uniform)\s+\w+\s+(\w+)", re.M)
_WORD = re.compile(r"\b[A-Za-z_]\w*\b")


def _source_line(src: str | None, line: int | None) -> str:
    """Line ``line`` (1-based) of ``src`` without its comments, or nothing."""
    lines = strip_comments(src).split("\n") if src and line else []
    return lines[line - 1] if line and 0 < line <= len(lines) else ""


def _own(code: str) -> set[str]:
    """The names a shader's text (without comments) makes its own: those it declares, and those it
    assigns to but GLSL's vertex built-ins (a vertex shader's inputs and uniforms are read-only
    there too: parallax's ``nv = normalize(v)`` is a local of the student's, not a pasted line)."""
    return set(_DECLARED.findall(code)) | (set(_ASSIGNED.findall(code)) - set(_VERTEX_BUILTINS))


@dataclass(frozen=True)
class Stages:
    """What an assignment's data names beside the student's shader: the vertex shader's inputs
    and uniforms (and GLSL's vertex-only built-ins), which a fragment shader does not have; its
    outputs, which the fragment shader receives; and the course's other names for the samplers."""

    vertex_only: tuple[str, ...]
    vertex_outputs: tuple[str, ...]
    aliases: dict[str, tuple[str, str]]  # the slide's name -> (the sampler's name, its GLSL type)

    @classmethod
    def of(cls, vertex_text: str, spec: Spec) -> Stages:
        """From the vertex shader's ``in``/``uniform``/``out`` declarations and the spec
        (:class:`grader.engine.assignment.Spec`: its attributes, uniforms and textures)."""
        decls = _STAGE_DECL.findall(strip_comments(vertex_text))
        outputs = tuple(n for q, n in decls if q == "out")
        only = [n for q, n in decls if q != "out"] + list(spec.mesh.attributes) + list(spec.uniforms)
        only += list(_VERTEX_BUILTINS)
        aliases = {a: (t.sampler, "samplerCube" if t.is_cube else "sampler2D") for t in spec.textures for a in t.aliases}
        return cls(tuple(n for n in dict.fromkeys(only) if n not in outputs), outputs, aliases)

    def _vertex_text(self, names) -> Text:
        return text("vertex_stage", names=", ".join(names), outputs=", ".join(self.vertex_outputs))

    def _alias_text(self, name: str) -> Text:
        sampler, typ = self.aliases[name]
        return text("slide_name", name=name, sampler=sampler, type=typ)

    def _vertex_names(self, line_text: str, own: set[str]) -> list[str]:
        """The vertex shader's names on a line that the shader does not make its own (:func:`_own`)."""
        return [w for w in dict.fromkeys(_WORD.findall(line_text)) if w in self.vertex_only and w not in own]

    def explain_name(self, name: str, src: str, line: int | None) -> Found | None:
        """The explanation of ``'name' undeclared`` on line ``line`` of ``src``, when the name is
        the vertex shader's (naming every one of its names on the line) or a slide's."""
        if name in self.aliases:
            return Found(self._alias_text(name))
        own = _own(strip_comments(src))
        if name in self.vertex_only and name not in own:
            on_line = self._vertex_names(_source_line(src, line), own)
            return Found(self._vertex_text(on_line if name in on_line else [name]))
        return None

    def unreached(self, src: str) -> list[tuple[int, Text, Text]]:
        """``(line, message, explanation)`` for each line of ``src`` that uses a name of the
        vertex shader or of the slides which ``src`` does not declare, found in the text itself:
        the compiler may stop (or be cut off) before it reaches them."""
        code = strip_comments(src)
        own = _own(code)
        found = []
        for k, line in enumerate(code.split("\n"), 1):
            if line.lstrip().startswith("#"):
                continue
            vertex = self._vertex_names(line, own)
            alias = next((w for w in _WORD.findall(line) if w in self.aliases and w not in own), None)
            if alias is not None:
                found.append((k, Text(N_("this line uses '%(name)s', the lecture slide's name for the sampler "
                                         "'%(sampler)s'"), {"name": alias, "sampler": self.aliases[alias][0]}),
                              self._alias_text(alias)))
            if vertex:
                found.append((k, Text(N_("this line uses %(names)s, which only the vertex shader has"),
                                      {"names": ", ".join(vertex)}), self._vertex_text(vertex)))
        return found


# --- constructs a strict core profile refuses ------------------------------------------------

_CORE_FORMS = [(re.compile(rf"\b{old}\s*\("), old, f"{new}()") for old, new in _OLD_TEXTURE.items()] + [
    (re.compile(r"\bgl_FragColor\b"), "gl_FragColor", "out vec4"),
    (re.compile(r"\bgl_FragData\b"), "gl_FragData", "out vec4"),
    (re.compile(r"^\s*varying\b", re.M), "varying", "in"),
    (re.compile(r"^\s*attribute\b", re.M), "attribute", "in"),
]


def core_profile_uses(src: str) -> list[tuple[str, str, int]]:
    """``(construct, its core form, first line)`` for each construct of the old (compatibility)
    GLSL in ``src`` (outside comments) that Mesa compiles in a ``core`` shader of version 4.10 or
    older but a strict core profile (macOS) refuses, in the order they first appear."""
    code = strip_comments(src)
    found = []
    for pattern, old, new in _CORE_FORMS:
        m = pattern.search(code)
        if m:
            found.append((old, new, _line_of(code, m.start() + len(m.group()) - len(m.group().lstrip()))))
    return sorted(found, key=lambda f: f[2])
