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
from markupsafe import escape

from grader.engine import assignment, explain, intake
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
    Mistake("gl_Position in the fragment shader", "vertex_stage", Status.compile_error, _insert("  gl_Position = vec4(0.0);")),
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


# --- the lecture slide's lines, pasted into the fragment shader ------------------------------

# The vertex shader's lines as the slide has them, and its name for the normal map (ggsample09).
SLIDE = ["  vec4 p = mw * pv;", "  vec3 n = normalize((mg * nv).xyz);", "  gl_Position = mc * pv;"]


def _pasted(*, semicolon: bool = True) -> str:
    """ggsample09's reference with the slide's sampler name on line 29 and the slide's vertex
    lines after it (lines 30 to 32); without the ';' of line 29, Mesa stops there."""
    lines = _reference("ggsample09")
    k = _first(lines, r"vec3 nn = ")
    assert k == 28, k
    nn = lines[k].replace("texture(normal,", "texture(nmap,")
    return "\n".join(lines[:k] + [nn if semicolon else nn.rstrip(";")] + SLIDE + lines[k + 1:])


VERTEX_EN = ("This line belongs to the vertex shader: only the vertex shader has {}. It already computes l, h, tc, and "
             "this shader receives them as its inputs (in), so this line can be deleted here.")
VERTEX_JA = ("この行はバーテックスシェーダのものです。{} はバーテックスシェーダにしかありません。バーテックスシェーダはすでに "
             "l, h, tc を計算していて、このシェーダはそれを入力 (in) として受け取るので、この行はここでは削除できます。")
NMAP = {"en": "'nmap' is the lecture slide's name for the texture that the course's program calls 'normal': the "
              "program gives its texture to the sampler named normal. Write normal instead of nmap (declared as "
              "uniform sampler2D normal;).",
        "ja": "'nmap' は講義スライドでの名前で、授業のプログラムではこのテクスチャを 'normal' と呼びます。プログラムは"
              "テクスチャを normal という名前のサンプラに渡します。nmap ではなく normal と書いてください (宣言は uniform "
              "sampler2D normal;)。"}
NOT_SAMPLER = {"en": "texture() needs a sampler and coordinates, as in texture(sampler, coordinate); the first argument "
                     "here is not a sampler: it is a name that is not declared (see the other message on this line).",
               "ja": "texture() にはサンプラと座標が必要です (texture(サンプラ, 座標))。ここでの最初の引数はサンプラではありません。"
                     "宣言されていない名前です (この行のもう一つのメッセージを見てください)。"}
VERTEX_LINES = {30: "mw, pv", 31: "mg, nv", 32: "gl_Position, mc, pv"}


def _vertex(lang: str, names: str) -> str:
    return (VERTEX_EN if lang == "en" else VERTEX_JA).format(names)


def _explained(r, lang: str) -> list[tuple[int | None, str, str]]:
    """(line, message, explanation) of each diagnostic that has an explanation, in ``lang``."""
    return [(d.line, d.message, d.explanation) for d in r.localized(lang).diagnostics if d.explanation]


@pytest.mark.parametrize("lang", ["en", "ja"])
def test_the_slides_vertex_lines_and_sampler_name_are_explained_on_their_lines(pool, lang):
    """Mesa's "'mw' undeclared" is the vertex shader's line, not a name to declare; "'nmap'
    undeclared" is the course's normal; texture(nmap, tc)'s 56 overloads are one error."""
    r = pool.grade(_pasted().encode(), assignment="ggsample09").result
    assert r.status == Status.compile_error
    assert _explained(r, lang) == [
        (29, "'nmap' undeclared", NMAP[lang]),
        (29, "no matching function for call to 'texture(error, vec2)'; candidates are:", NOT_SAMPLER[lang]),
        *((line, f"'{names.split(', ')[0]}' undeclared", _vertex(lang, names)) for line, names in VERTEX_LINES.items())]
    texture = next(d for d in r.diagnostics if d.message.startswith("no matching function for call to 'texture"))
    assert len(texture.candidates) == 56 and texture.candidates[3] == "vec4 texture(sampler2D, vec2)"
    assert not any(re.match(r"^\w+ \w+\(", d.message) for d in r.diagnostics)  # no overload on a line of its own
    assert r.message == "line 29: 'nmap' undeclared"


@pytest.mark.parametrize("lang", ["en", "ja"])
def test_the_pasted_lines_are_explained_where_the_compiler_stopped_before_them(pool, lang):
    """A missing ';' stops Mesa at line 29: the slide's name there and the vertex lines after it
    are found in the source and explained all the same."""
    r = pool.grade(_pasted(semicolon=False).encode(), assignment="ggsample09").result
    assert r.status == Status.compile_error
    said = {"en": "this line uses '{}', the lecture slide's name for the sampler 'normal'",
            "ja": "この行は講義スライドでのサンプラ 'normal' の名前 '{}' を使っています"}[lang]
    uses = {"en": "this line uses {}, which only the vertex shader has", "ja": "この行はバーテックスシェーダにしかない {} を使っています"}[lang]
    got = _explained(r, lang)
    assert [line for line, _, _ in got] == [29, 29, 30, 31, 32] and explain.kind_of(r.diagnostics[0].explanation_text) == "missing_semicolon"
    assert got[1:] == [(29, said.format("nmap"), NMAP[lang]),
                       *((line, uses.format(names), _vertex(lang, names)) for line, names in VERTEX_LINES.items())]


@pytest.mark.parametrize("name", NAMES)
def test_each_assignments_own_vertex_names_are_the_vertex_shaders(pool, name):
    """The names come from the assignment's data (its spec and vertex shader), not from code."""
    a = assignment.load(name)
    mvp = next(u for u, what in a.spec.uniforms.items() if what == "modelview_projection")
    pos = next(n for n, what in a.spec.mesh.attributes.items() if what == "position")
    lines = _reference(name)
    k = _main(lines)
    r = pool.grade("\n".join(lines[:k] + [f"  gl_Position = {mvp} * {pos};"] + lines[k:]).encode(), assignment=name).result
    outputs = ", ".join(intake.stage_io(a.vertex_source(), "out"))
    first = r.diagnostics[0]
    assert (first.line, first.message) == (k + 1, "'gl_Position' undeclared")
    assert first.explanation_text == {"key": explain.TEXTS["vertex_stage"],
                                      "params": {"names": f"gl_Position, {mvp}, {pos}", "outputs": outputs}}
    assert [d.line for d in r.diagnostics if d.explanation] == [k + 1]  # once on its line


@pytest.mark.parametrize("lang", ["en", "ja"])
def test_the_page_folds_the_candidates_behind_one_error(pool, tmp_path, lang):
    """The student page lists the no-matching-function error once, its overloads behind a
    "show all candidates" <details>, and the explanations in the page's language."""
    from fastapi.testclient import TestClient

    from grader.service.app import create_app
    from grader.service.deps import get_settings, get_store
    from grader.service.store import Store
    from grader.settings import Settings

    source = _pasted().encode()
    graded = pool.grade(source, assignment="ggsample09").result
    settings = Settings(data_dir=tmp_path / "data")
    store = Store(settings.data_dir)
    try:
        user = store.upsert_user("s1", "Student", role="student")
        token = store.issue_token(user)
        sub = store.create_submission(user, "ggsample09", source, "ggsample09.frag")
        store.finish(sub.id, graded.model_dump_json(), graded.status.value, 0.0, 0.1)
        app = create_app(settings)
        app.dependency_overrides.update({get_settings: lambda: settings, get_store: lambda: store})
        client = TestClient(app, cookies={"lang": lang})
        html = client.get(f"/s/{sub.id}", headers={"Authorization": f"Bearer {token}"}).text
    finally:
        store.close()
    items = re.findall(r'<li id="diag-\d+">(.*?)</li>(?=<li id="diag-|</ul>)', html, re.S)
    folded = [i for i in items if "texture(error, vec2)" in i]
    assert len(folded) == 1 and "<details" in folded[0]
    summary = {"en": "show all candidates (56)", "ja": "候補をすべて表示 (56 個)"}[lang]
    assert f'<details class="candidates"><summary>{summary}</summary>' in folded[0]
    assert folded[0].count("<li>") == 56 and "<li>vec4 texture(sampler2D, vec2)</li>" in folded[0]
    assert not any(re.search(r": \w+ (?:texture|normalize)\(", i.split("<details")[0]) for i in items)  # none alone
    assert html.count(f'<div class="explain">{escape(NMAP[lang])}</div>') == 2  # in the list and beside line 29
    assert html.count(f'<div class="explain">{escape(_vertex(lang, "gl_Position, mc, pv"))}</div>') == 2
