"""The wrong-assignment hint's text work (no GL): which installed assignment a shader's interface
fits, when another grading is asked for at all, and the page's difference legend against the
colour map the pictures use."""

from __future__ import annotations

import re
from pathlib import Path

from grader.engine import assignment
from grader.engine.pictures import MAGMA
from grader.engine.result import Result
from grader.service import hints
from tests.conftest import ROOT

ALL = [assignment.load(n) for n in assignment.available()]
BY = {a.name: a for a in ALL}


def _grade_never(name: str) -> Result:
    raise AssertionError(f"graded again as {name}: an ordinary submission must cost nothing")


def test_the_answer_to_another_assignment_names_that_one():
    ggsample09 = BY["ggsample09"].read("reference.frag")
    assert hints.candidate(ggsample09, BY["phong"], ALL).name == "ggsample09"  # its normal sampler: not phong's
    assert hints.candidate(BY["phong"].read("reference.frag"), BY["ggsample09"], ALL).name == "phong"  # ia, is, n
    assert hints.candidate(ggsample09, BY["ggsample09"], ALL) is None  # it fits its own: nothing to look for


def test_a_hint_costs_one_grading_and_only_when_plainly_wrong():
    text = BY["ggsample09"].read("reference.frag")
    low = Result(assignment="phong", status="graded", score=3.0)
    asked = []

    def grade_as(name: str) -> Result:
        asked.append(name)
        return Result(assignment=name, status="graded", score=100.0)
    found = hints.hint(text, low, BY["phong"], ALL, grade_as)
    assert asked == ["ggsample09"] and found is not None and found.kind == "wrong_assignment"
    assert found.message.startswith("This looks like the answer to ggsample09, not phong: it fits ggsample09's course program and "
                                    "scores 100 of 100 there.")
    assert found.message_ja is not None and "ggsample09 の解答" in found.message_ja
    fine = Result(assignment="phong", status="graded", score=60.0)
    assert hints.hint(text, fine, BY["phong"], ALL, _grade_never) is None  # not plainly wrong: no grading
    broken = Result(assignment="phong", status="compile_error")
    assert hints.hint(text, broken, BY["phong"], ALL, _grade_never) is None
    assert hints.hint(text, low, BY["phong"], ALL, lambda name: Result(assignment=name, status="graded", score=20.0)) is None


def test_a_vertex_shader_is_named_without_grading():
    found = hints.hint(BY["ggsample09"].vertex_source(), Result(assignment="ggsample09", status="link_error"),
                       BY["ggsample09"], ALL, _grade_never)
    assert found is not None and found.kind == "vertex_shader" and "upload your ggsample09.frag instead" in found.message


def test_the_legend_shows_the_difference_maps_colours():
    """The legend's gradient, in the pictures' CSS that the result page and the feedback pages include."""
    for page in (ROOT / "grader" / "service" / "templates" / "base.html", ROOT / "grader" / "instructor" / "templates" / "feedback.html"):
        assert '{% include "_pictures.css" %}' in page.read_text(), page
    css = Path(ROOT / "grader" / "instructor" / "templates" / "_pictures.css").read_text()
    stops = re.search(r"linear-gradient\(to right, ([^)]*)\)", css).group(1).split(", ")
    assert stops == ["#" + bytes(MAGMA[i]).hex() for i in (0, 64, 128, 192, 255)]
