"""The wrong-assignment hint: a submission that is plainly another installed assignment's (or a
vertex shader) is told so, with the right assignment named, so that the student does not spend
another of the hour's submissions guessing why the correct answer got 0.

What it costs: nothing for an ordinary submission. A vertex shader is recognised from its text
(it writes ``gl_Position``). Another assignment is considered only when the verdict is plainly
wrong (a link error, or a graded score under :data:`LOW` of the maximum) *and* the shader's
interface (its ``in`` variables and its samplers) does not fit this assignment's course program
but does fit another's; then that one assignment (the tightest fit) grades it once more, and
the hint is given only when it scores far better there. Text work only here; the grading is the
dispatcher's pool."""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from dataclasses import dataclass

from grader.engine import intake
from grader.engine.assignment import Assignment
from grader.engine.precheck import strip_comments
from grader.engine.result import Finding, Result
from grader.i18n import N_, Text

LOW = 0.3  # a score under 30 % of the maximum is "plainly wrong" enough to look elsewhere
BETTER = 0.5  # the other assignment must give at least 50 % of its maximum, and this much more than here

VERTEX = N_("This is a vertex shader (it sets gl_Position), not the fragment shader %(assignment)s grades: "
            "upload your %(file)s instead.")
OTHER = N_("This looks like the answer to %(other)s, not %(assignment)s: it fits %(other)s's course program and "
           "scores %(score)s of %(max)s there. Did you choose the wrong assignment? Submit it to %(other)s.")

_SAMPLER = re.compile(r"\buniform\s+(?:(?:lowp|mediump|highp)\s+)?\w*sampler\w*\s+(\w+)")
_POSITION = re.compile(r"\bgl_Position\s*=")


@dataclass(frozen=True)
class Shape:
    """A fragment shader's interface: its inputs (name -> type) and its samplers."""

    inputs: dict[str, str]
    samplers: frozenset[str]


def shape_of(text: str) -> Shape:
    code = strip_comments(text)
    inputs = {name: typ for name, (typ, _) in intake.stage_io(text, "in").items()}
    return Shape(inputs, frozenset(_SAMPLER.findall(code)))


def is_vertex_shader(text: str) -> bool:
    return _POSITION.search(strip_comments(text)) is not None


_OUTPUTS: dict[str, tuple[tuple[int, int, int], dict[str, str]]] = {}  # vertex shader path -> (its stat, its outputs)


def _vertex_outputs(a: Assignment) -> dict[str, str] | None:
    """``a``'s vertex shader's outputs (name -> type), read and parsed again only when the file
    changes (its stat): a plainly wrong upload is compared with every installed assignment, and
    reading and parsing each one's vertex shader every time was most of what a hint cost."""
    path = a.folder / a.spec.shaders.vertex
    try:
        st = os.stat(path)
        key = (st.st_ino, st.st_mtime_ns, st.st_size)
        cached = _OUTPUTS.get(str(path))
        if cached is not None and cached[0] == key:
            return cached[1]
        outs = {name: typ for name, (typ, _) in intake.stage_io(a.vertex_source(), "out").items()}
    except OSError:
        return None
    _OUTPUTS[str(path)] = (key, outs)
    return outs


def slack(shape: Shape, a: Assignment) -> int | None:
    """How loosely ``shape`` fits ``a``'s course program (its vertex outputs and textures not
    used; 0 is a perfect fit), or None when it does not fit: an input the vertex shader does not
    output (by name and type), or a sampler the assignment binds no texture to."""
    outs = _vertex_outputs(a)
    if outs is None:
        return None
    samplers = {t.sampler for t in a.spec.textures}
    if any(outs.get(name) != typ for name, typ in shape.inputs.items()) or not shape.samplers <= samplers:
        return None
    return len(outs) - len(shape.inputs) + len(samplers) - len(shape.samplers)


def finding(key: str, params: dict[str, str | int | float]) -> Finding:
    english = Text(key, params).render(None)
    japanese = Text(key, params).render("ja")
    kind = "vertex_shader" if key == VERTEX else "wrong_assignment"
    return Finding(kind=kind, message=english, message_ja=japanese if japanese != english else None, key=key, params=params)


def plainly_wrong(r: Result) -> bool:
    return r.status.value == "link_error" or (r.status.value == "graded" and r.score < LOW * r.max_score)


def candidate(text: str, current: Assignment, others: list[Assignment],
              may_suggest: Callable[[str], bool] | None = None) -> Assignment | None:
    """The other assignment that this shader's interface fits most tightly, when it does not
    fit ``current``'s; None otherwise (then no extra grading is done). ``may_suggest``: whether
    an assignment may be named to this student (open for them); asked only of the fits, tightest
    first, so the choice is the tightest fit among those it allows."""
    shape = shape_of(text)
    if not shape.inputs or slack(shape, current) is not None:
        return None
    fits = sorted((s, a.name) for a in others if a.name != current.name and (s := slack(shape, a)) is not None)
    best = next((name for _, name in fits if may_suggest is None or may_suggest(name)), None)
    return next((a for a in others if a.name == best), None)


def hint(text: str, r: Result, current: Assignment, others: list[Assignment],
         grade_as: Callable[[str], Result], may_suggest: Callable[[str], bool] | None = None, *,
         vertex: bool | None = None) -> Finding | None:
    """The hint for a submission of ``current`` with verdict ``r`` (None: no hint). ``grade_as``
    grades it for another assignment by name; it is called at most once, and only for a
    plainly wrong verdict of a shader that fits another assignment and not this one (and that
    ``may_suggest`` allows, see :func:`candidate`). ``vertex``: whether ``text`` is a vertex
    shader, where the caller knows already (None: found here)."""
    if vertex if vertex is not None else is_vertex_shader(text):
        return finding(VERTEX, {"assignment": current.name, "file": current.spec.assignment.student_file})
    if not plainly_wrong(r):
        return None
    other = candidate(text, current, others, may_suggest)
    if other is None:
        return None
    there = grade_as(other.name)
    here = r.score / r.max_score if r.status.value == "graded" and r.max_score else 0.0
    ratio = there.score / there.max_score if there.status.value == "graded" and there.max_score else 0.0
    if ratio < BETTER or ratio - here < BETTER:
        return None
    return finding(OTHER, {"assignment": current.name, "other": other.name, "score": f"{there.score:g}",
                           "max": f"{there.max_score:g}"})


def add_hint(r: Result, found: Finding | None) -> Result:
    """``r`` with the hint first among its findings (the page shows findings above the
    pictures, and the one-line feedback takes the first)."""
    if found is None:
        return r
    return r.model_copy(update={"findings": [found, *r.findings]})

