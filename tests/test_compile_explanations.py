"""The corpus of compile and link mistakes: every kind, made in every assignment's reference.

Each mistake is a small textual edit of a reference fragment shader (every assignment where the
edit applies), graded through real workers and Mesa: the verdict must be the compile or link
error, the first diagnostic (the one a student reads first, and the result's message) must carry
the explanation of that mistake, and it must be on the line the edit touched. A new Mesa that
words a message differently, or a rule that stops matching, fails here by name. The constructs
Mesa accepts but a strict core profile refuses are graded as before and named in a finding.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass

import pytest

from grader.engine import assignment, explain
from grader.engine.result import Status
from grader.i18n import Text

pytestmark = pytest.mark.egl

NAMES = assignment.available()
Lines = list[str]


@dataclass(frozen=True)
class Mistake:
    name: str
    kind: str  # explain.KINDS' mistake
    status: Status
    edit: Callable[[Lines], tuple[Lines, int] | None]  # the shader's lines -> (edited lines, 1-based line) or None


def _main(lines: Lines) -> int:
    """Index of the line after ``void main(void)``'s ``{``."""
    k = next(i for i, s in enumerate(lines) if s.startswith("void main"))
    return next(i for i in range(k, len(lines)) if "{" in lines[i]) + 1


def _first(lines: Lines, pattern: str, start: int = 0) -> int | None:
    return next((i for i in range(start, len(lines)) if re.search(pattern, lines[i])), None)


def _sub(pattern: str, repl: str, *, in_main: bool = True, version: str | None = None, count: int = 1):
    """The first line matching ``pattern`` (in main, or anywhere) with ``repl``; optionally a new ``#version``."""
    def edit(lines: Lines):
        k = _first(lines, pattern, _main(lines) if in_main else 0)
        if k is None:
            return None
        out = list(lines)
        out[k] = re.sub(pattern, repl, out[k], count=count)
        if version:
            out[0] = f"#version {version}"
        return out, k + 1
    return edit


def _insert(line: str, after: str | None = None, *, copy: str | None = None):
    """A new line after main's ``{`` (or after the first line matching ``after``); ``copy``: a copy of
    the first line in main matching it."""
    def edit(lines: Lines):
        k = _main(lines) if after is None else _first(lines, after)
        if k is None:
            return None
        k += 0 if after is None else 1
        new = line
        if copy is not None:
            src = _first(lines, copy, _main(lines))
            if src is None:
                return None
            k, new = src + 1, lines[src]
        return lines[:k] + [new] + lines[k:], k + 1
    return edit


def _output_to_fragcolor(lines: Lines):
    """No ``out vec4 fc;`` (an empty line in its place) and every ``fc`` written as gl_FragColor, in GLSL 4.50."""
    k = _first(lines, r"^out vec4 fc;")
    if k is None:
        return None
    out = [re.sub(r"\bfc\b", "gl_FragColor", s) for s in lines]
    out[k], out[0] = "", "#version 450 core"
    return out, _first(out, r"gl_FragColor") + 1


_VEC3 = r"^(\s*)vec3 (\w+) = ([^;]*);"
MISTAKES = [
    Mistake("vec4 into a vec3", "type_mismatch", Status.compile_error, _sub(_VEC3, r"\1vec3 \2 = vec4(\3, 1.0);")),
    Mistake("vec3 into the vec4 output", "type_mismatch", Status.compile_error, _sub(r"^(\s*)fc = ([^;]*);", r"\1fc = (\2).xyz;")),
    Mistake("undeclared name", "undeclared", Status.compile_error, _sub(r"\bl\b", "lightv")),
    Mistake("normalise", "unknown_function", Status.compile_error, _sub(r"\bnormalize\(", "normalise(")),
    Mistake("texture2D in GLSL 4.50", "core_profile", Status.compile_error,
            _sub(r"\btexture\(", "texture2D(", version="450 core", count=0)),
    Mistake("dot with one argument", "wrong_arguments", Status.compile_error, _sub(r"\bdot\((\w+), (\w+)\)", r"dot(\1)")),
    Mistake("gl_FragColor in GLSL 4.50", "core_profile", Status.compile_error, _output_to_fragcolor),
    Mistake("varying in GLSL 4.50", "core_profile", Status.compile_error,
            _sub(r"^in vec3 l;", "varying vec3 l;", in_main=False, version="450 core")),
    Mistake("attribute in a fragment shader", "core_profile", Status.compile_error,
            _sub(r"^in vec3 l;", "attribute vec3 l;", in_main=False)),
    Mistake("writing to an input", "read_only", Status.compile_error, _insert("  l = normalize(l);")),
    Mistake("invalid swizzle", "swizzle", Status.compile_error, _insert("  vec2 q = l.xw;")),
    Mistake("float into an int", "int_float", Status.compile_error, _insert("  int k = 0.5;")),
    Mistake("% on floats", "int_float", Status.compile_error, _insert("  float q = 5.0 % 2.0;")),
    Mistake("main misspelt", "missing_main", Status.link_error, _sub(r"^void main\(", "void mian(", in_main=False)),
    Mistake("an input the vertex shader does not write", "unwritten_input", Status.link_error,
            _insert("in vec3 lightDir;", after=r"^in vec3 l;")),
    Mistake("an input of another type", "interface_type", Status.link_error, _sub(r"^in vec3 l;", "in vec4 l;", in_main=False)),
    Mistake("a variable declared twice", "redeclared", Status.compile_error, _insert("", copy=_VEC3)),
    Mistake("missing ;", "missing_semicolon", Status.compile_error, _sub(_VEC3, r"\1vec3 \2 = \3")),
    Mistake("a { never closed", "unbalanced_braces", Status.compile_error, _insert("  if (l.x > 2.0) {")),
    Mistake("a } too many", "unbalanced_braces", Status.compile_error, _sub(_VEC3 + r"(.*)$", r"\1vec3 \2 = \3; }\4")),
]


def _reference(name: str) -> Lines:
    a = assignment.load(name)
    return (a.folder / a.spec.shaders.reference).read_text().split("\n")


def test_every_explanation_kind_is_in_the_corpus():
    """Each mistake the table explains is made at least once below (or has its own test)."""
    assert set(explain.KINDS.values()) == {m.kind for m in MISTAKES}


@pytest.mark.parametrize("mistake", MISTAKES, ids=lambda m: m.name)
def test_each_mistake_is_explained_on_the_edited_line(pool, mistake):
    applied = 0
    for name in NAMES:
        edited = mistake.edit(_reference(name))
        if edited is None:
            continue
        lines, line = edited
        r = pool.grade("\n".join(lines).encode(), assignment=name).result
        where = f"{name}: {[(d.line, d.message, d.explanation) for d in r.diagnostics]}"
        assert r.status == mistake.status, where
        first = r.diagnostics[0]
        assert explain.kind_of(first.explanation_text) == mistake.kind, where
        assert first.line == line, where
        assert first.explanation == Text.from_json(first.explanation_text).render(), where
        applied += 1
    assert applied >= 5, applied  # the edit applies to most of the ten assignments


def _old_glsl(lines: Lines) -> tuple[Lines, dict[str, int]]:
    """The reference in the compatibility GLSL that Mesa still compiles as ``#version 410 core``:
    ``varying`` inputs, ``texture2D`` lookups (of 2D samplers) and gl_FragColor for the output; and the line of each."""
    out = [re.sub(r"^in ", "varying ", s) for s in lines]
    flat = "|".join(re.findall(r"^uniform sampler2D (\w+);", "\n".join(lines), re.M))  # textureCube for a cube map
    out = [re.sub(rf"\btexture\((?=(?:{flat})\b)", "texture2D(", s) for s in out]
    k = _first(out, r"^out vec4 fc;")
    out = [re.sub(r"\bfc\b", "gl_FragColor", s) for s in out]
    out[k] = ""
    return out, {name: _first(out, rf"\b{name}\b") + 1 for name in ("varying", "texture2D", "gl_FragColor")}


@pytest.mark.parametrize("name", NAMES)
def test_old_glsl_is_graded_as_mesa_sees_it_and_named_for_a_strict_core_profile(pool, name):
    """Mesa compiles them, so the score is the reference's; a strict core profile (macOS) would
    refuse each, so a finding names it, its line and its core form."""
    lines, at = _old_glsl(_reference(name))
    r = pool.grade("\n".join(lines).encode(), assignment=name).result
    assert r.status == Status.graded and r.score == r.max_score, r.message
    core = {f.params["name"]: f for f in r.findings if f.kind == "core_profile"}
    assert set(core) == set(at), core
    for construct, line in at.items():
        assert core[construct].params["line"] == line
        assert core[construct].message.startswith(f"Line {line} ")
        assert core[construct].message_ja and str(line) in core[construct].message_ja
    assert core["texture2D"].params["core"] == "texture()" and core["varying"].params["core"] == "in"
    assert "out vec4 fc;" in core["gl_FragColor"].message
