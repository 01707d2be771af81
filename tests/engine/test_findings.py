"""Findings on real renders: known mistakes, unread inputs, unset uniforms, non-finite and
out-of-range pixels, unlit renders (docs/FEEDBACK.md)."""

from __future__ import annotations

import json

import pytest

from grader.engine import assignment
from grader.engine.findings import mistake_id
from grader.engine.result import CaseResult, Finding, Result, Status
from tests import mistake_rewrites
from tests.conftest import SHADERS, requires_course, shader, variant

pytestmark = pytest.mark.egl

A = assignment.load("ggsample09")
BAD = [b.file for b in A.calibration.shaders if b.file.startswith("bad/")]
GOOD = [b.file for b in A.calibration.shaders if b.file.startswith("good/")]
VISIBLE = [c.name for c in A.spec.cases if c.visible]
HIDDEN = sum(1 for c in A.spec.cases if not c.visible)
REFERENCE = (SHADERS / "reference.frag").read_text()


def kinds(r: Result) -> dict[str, list[Finding]]:
    out: dict[str, list[Finding]] = {}
    for f in r.findings:
        out.setdefault(f.kind, []).append(f)
    return out


def known(r: Result) -> str | None:
    return next((f.mistake for f in r.findings if f.kind == "known_mistake"), None)


@pytest.mark.parametrize("file", BAD)
def test_each_calibration_mistake_is_named(pool, file):
    r = pool.grade(shader("calibration/" + file)).result
    want = mistake_id(file.split("/")[-1][:-5])
    assert known(r) == want
    f = kinds(r)["known_mistake"][0]
    band = next(b for b in A.calibration.shaders if b.file == file)
    assert f.message == band.hint and f.message_ja == band.hint_ja and f.message_ja
    assert set(f.cases) <= set(VISIBLE) and 0 <= f.hidden_cases <= HIDDEN and (f.cases or f.hidden_cases)


@pytest.mark.parametrize("file", GOOD)
def test_good_shaders_get_no_findings(pool, file):
    r = pool.grade(shader("calibration/" + file)).result
    assert r.findings == []


@pytest.mark.parametrize("mistake,name,source", list(mistake_rewrites.rewrites(REFERENCE)),
                         ids=[f"{m}-{n}" for m, n, _ in mistake_rewrites.rewrites(REFERENCE)])
def test_rewrites_of_a_mistake_are_named(pool, mistake, name, source):
    assert known(pool.grade(source.encode()).result) == mistake


def test_a_render_close_to_nothing_known_names_no_mistake(pool):
    # the reference with the highlight halved: wrong, but like none of the known mistakes
    r = pool.grade(variant("* kspec * lspec;", "* kspec * lspec * 0.5;")).result
    assert r.score < r.max_score and known(r) is None


def test_unread_inputs_are_named_by_role(pool):
    r = pool.grade(shader("calibration/bad/b07_untextured.frag")).result
    (f,) = kinds(r)["unread_input"]
    assert f.params == {"name": "color"} and "never reads the colour map" in f.message
    assert f.cases == VISIBLE and f.hidden_cases == HIDDEN
    r = pool.grade(shader("calibration/bad/b06_no_specular.frag")).result
    assert [f.params["name"] for f in kinds(r)["unread_input"]] == ["h"]
    assert "never reads `h`" in kinds(r)["unread_input"][0].message
    r = pool.grade(shader("calibration/bad/b18_unlit_color.frag")).result
    msgs = {f.params["name"]: f.message for f in kinds(r)["unread_input"]}
    assert set(msgs) == {"normal", "l", "h"} and "normal map" in msgs["normal"]


def test_unset_uniforms(pool):
    src = variant("uniform sampler2D normal;", "uniform sampler2D normal;\nuniform sampler2D bump;\n"
                  "uniform float shininess;\nuniform float gain = 1.0;")
    src = src.replace(b"texture(normal, tc).xyz", b"texture(bump, tc).xyz").replace(b"kshi)", b"shininess) * gain")
    r = pool.grade(src).result
    got = {f.params["name"]: f.message for f in kinds(r)["unset_uniform"]}
    assert set(got) == {"bump", "shininess"}  # gain has an initializer
    assert "not set by the course program" in got["bump"] and "texture unit 0 (`color`)" in got["bump"]
    assert "its value is always 0" in got["shininess"]


def test_nonfinite_says_where(pool):
    r = pool.grade(variant("  fc = texture(color, tc)", "  fc = sqrt(tc.x - 0.5) * texture(color, tc)")).result
    (f,) = kinds(r)["nonfinite"]
    nan_visible = [c.name for c in r.cases if c.visible and c.nonfinite_pixels]
    assert f.cases == nan_visible and nan_visible
    assert f.hidden_cases == sum(1 for c in r.cases if not c.visible and c.nonfinite_pixels)
    assert nan_visible[0] in f.message and "NaN" in f.message


def test_out_of_range_with_a_range_check(pool):
    src = variant("  fc = texture(color, tc)", "  fc = 2.0 * texture(color, tc)")
    r = pool.grade(src, range_check=True).result
    (f,) = kinds(r)["out_of_range"]
    assert f.cases == VISIBLE and "outside [0, 1]" in f.message and VISIBLE[0] in f.message
    assert "out_of_range" not in kinds(pool.grade(src).result)  # counted only when asked


@pytest.mark.parametrize("file", ["calibration/bad/b15_normal_as_color.frag", "calibration/bad/b18_unlit_color.frag"])
def test_unlit_renders_earn_nothing_and_say_why(pool, file):
    r = pool.grade(shader(file)).result
    assert r.score <= 5
    (f,) = kinds(r)["unlit"]
    assert f.cases == VISIBLE and f.hidden_cases == HIDDEN and "does not change when the light moves" in f.message


@requires_course
def test_unlit_normal_map_earns_nothing_on_course_assets(course_pool):
    r = course_pool.grade(shader("calibration/bad/b15_normal_as_color.frag")).result
    assert r.assets == "course" and r.score <= 5 and "unlit" in kinds(r)


def test_a_fixed_light_is_not_unlit(pool):
    # the diffuse ignores the light, the highlight does not: lit, and relief credit stays
    r = pool.grade(shader("calibration/bad/b10_fixed_light.frag")).result
    assert "unlit" not in kinds(r) and r.score > 20


def test_findings_in_the_json_contract(pool):
    r = pool.grade(shader("calibration/bad/b05_flipped_y.frag")).result
    data = json.loads(r.model_dump_json())
    (f,) = data["findings"]
    assert {"kind", "mistake", "message", "message_ja", "cases", "hidden_cases"} <= set(f)
    assert f["kind"] == "known_mistake" and f["mistake"] == "flipped_y"
    student = json.loads(r.for_student().model_dump_json())
    assert student["findings"] == data["findings"]


def test_for_student_never_names_a_hidden_case():
    cases = [CaseResult(name="front", visible=True, score=0.5), CaseResult(name="secret", visible=False, score=0.1)]
    f = Finding(kind="nonfinite", message="m", cases=["front", "secret"], hidden_cases=0)
    s = Result(assignment="ggsample09", status=Status.graded, cases=cases, findings=[f]).for_student()
    assert s.findings[0].cases == ["front"] and s.findings[0].hidden_cases == 1
    assert "secret" not in s.model_dump_json() and [c.name for c in s.cases] == ["front", "hidden case 1"]


def test_the_student_page_shows_findings_above_the_pictures():
    from types import SimpleNamespace

    from grader.service import pages

    r = Result(assignment="ggsample09", status=Status.graded, score=28,
               cases=[CaseResult(name="front", visible=True, score=0.3, ssim=0.5, ssim_low=0.2)],
               findings=[Finding(kind="known_mistake", mistake="flipped_y", message="Lit from <below>", cases=["front"],
                                 hidden_cases=2)])
    sub = SimpleNamespace(assignment="ggsample09", filename="x.frag", detail=None, grade_s=0.1, score=28)
    html = pages.templates.env.get_template("submission.html").render(
        user=SimpleNamespace(is_instructor=False, name="s"), sub=sub, r=r, done=True, created="now",
        images={"front": {"student": "", "reference": "", "diff": ""}}, score_text="28 / 100", flag_text={},
        status_text="graded", lang="en", case_titles={"front": "Front"})
    assert 'data-mistake="flipped_y"' in html and "Lit from &lt;below&gt;" in html and "2 hidden" in html
    assert html.index('id="findings"') < html.index('class="card cases"')
