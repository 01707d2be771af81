"""Measured findings (issue 35, docs/FEEDBACK.md "Measured findings"): mistakes that no
calibration set holds, graded through the real worker pool, each get their measured finding
with its exact tag and numbers; no correct shader of any assignment measures anything; the
measurement's draws leave nothing that reaches a later grade."""

from __future__ import annotations

import pytest

from grader.engine import assets, assignment, grading, intake, measure
from grader.engine.assignment import SpecError
from grader.instructor.lms.gradescope import results_json
from tests.conftest import requires_course

pytestmark = pytest.mark.egl

MEASURED = [name for name in assignment.available() if assignment.load(name).spec.probe is not None]

# (assignment, name, old, new, tag, params without the tag): none of these is a calibration shader
MISTAKES = [
    ("ggsample09", "channels-bgr", "texture(normal, tc).xyz * 2.0 - 1.0", "texture(normal, tc).zyx * 2.0 - 1.0",
     "normal.channels:bgr", {"channels": "bgr", "x": "B", "y": "G", "z": "R", "ex": "R", "ey": "G", "ez": "B"}),
    ("ggsample09", "negated-z", "vec3 nn = normalize(texture(normal, tc).xyz * 2.0 - 1.0);",
     "vec3 nn = normalize(texture(normal, tc).xyz * 2.0 - 1.0); nn.z = -nn.z;", "normal.sign:z", {"axes": "z"}),
    ("ggsample09", "steeper", "vec3 nn = normalize(texture(normal, tc).xyz * 2.0 - 1.0);",
     "vec3 nn = texture(normal, tc).xyz * 2.0 - 1.0; nn = normalize(vec3(nn.xy * 2.0, nn.z));",
     "normal.strength", {"factor": 2.0}),
    ("ggsample09", "normal-flipped-t", "vec3 nn = normalize(texture(normal, tc).xyz * 2.0 - 1.0);",
     "vec3 nn = normalize(texture(normal, vec2(tc.x, 1.0 - tc.y)).xyz * 2.0 - 1.0);",
     "normal.texcoord", {"lookup": "flip_v", "expression": "(s, 1 - t)"}),
    ("ggsample09", "mask-colour-alpha", "step(texture(normal, tc).w, 0.0) * ispec", "step(texture(color, tc).a, 0.0) * ispec",
     "specular.region:nowhere", {"name": "color", "value": "1"}),
    ("ggsample09", "mask-land", "step(texture(normal, tc).w, 0.0) * ispec", "step(0.001, texture(normal, tc).w) * ispec",
     "specular.region:land", {"name": "normal"}),
    ("ggsample09", "colour-flipped-s", "fc = texture(color, tc)", "fc = texture(color, vec2(1.0 - tc.x, tc.y))",
     "color.texcoord", {"lookup": "flip_u", "expression": "(1 - s, t)"}),
    ("ggsample09", "ambient-halved", "vec4 iamb = kamb * lamb;", "vec4 iamb = 0.5 * kamb * lamb;",
     "ambient:scaled", {"ratio": 0.5}),
    ("ggsample09", "shininess-halved", "const float kshi  = 40.0;", "const float kshi  = 20.0;",
     "specular.exponent", {"exponent": 20, "reference": 40}),
    ("blinn", "shininess-quartered", "const float kshi  = 40.0;", "const float kshi  = 10.0;",
     "specular.exponent", {"exponent": 10, "reference": 40}),
    ("ggsample09", "wrapped-diffuse", "max(dot(nn, nl), 0.0)", "max((dot(nn, nl) + 0.5) / 1.5, 0.0)",
     "diffuse.wrap", {"wrap": 0.5}),
    ("ggsample09", "diffuse-from-h", "max(dot(nn, nl), 0.0)", "max(dot(nn, normalize(h)), 0.0)", "diffuse.vector:h", {}),
    ("blinn", "diffuse-from-h", "max(dot(nn, nl), 0.0)", "max(dot(nn, normalize(h)), 0.0)", "diffuse.vector:h", {}),
    ("ggsample09", "gamma-encoded", "step(texture(normal, tc).w, 0.0) * ispec;",
     "step(texture(normal, tc).w, 0.0) * ispec; fc = pow(fc, vec4(1.0 / 2.2));", "output.curve", {"gain": 1.0, "gamma": 0.45}),
    ("blinn", "no-ambient", "vec4 iamb = kamb * lamb;", "vec4 iamb = vec4(0.0);", "ambient:missing", {}),
    ("blinn", "bu-negated", "vec2 b = texture(gradient, tc).xy * 2.0 - 1.0;",
     "vec2 b = (texture(gradient, tc).xy * 2.0 - 1.0) * vec2(-1.0, 1.0);", "normal.sign:x", {"axes": "x"}),
    ("blinn", "gradient-flipped-t", "vec2 b = texture(gradient, tc).xy * 2.0 - 1.0;",
     "vec2 b = texture(gradient, vec2(tc.x, 1.0 - tc.y)).xy * 2.0 - 1.0;",
     "normal.texcoord", {"lookup": "flip_v", "expression": "(s, 1 - t)"}),
    ("blinn", "mask-colour-alpha", "step(texture(gradient, tc).w, 0.0) * ispec", "step(texture(color, tc).a, 0.0) * ispec",
     "specular.region:nowhere", {"name": "color", "value": "1"}),
    ("blinn", "doubled-gradient", "vec2 b = texture(gradient, tc).xy * 2.0 - 1.0;",
     "vec2 b = (texture(gradient, tc).xy * 2.0 - 1.0) * 2.0;", "normal.strength", {"factor": 2.0}),
    ("dot3", "channels-bgr", "vec3 nn = texture(normal, tc).xyz * 2.0 - 1.0;", "vec3 nn = texture(normal, tc).zyx * 2.0 - 1.0;",
     "normal.channels:bgr", {"channels": "bgr", "x": "B", "y": "G", "z": "R", "ex": "R", "ey": "G", "ez": "B"}),
    ("dot3", "negated-x", "vec3 nn = texture(normal, tc).xyz * 2.0 - 1.0;",
     "vec3 nn = (texture(normal, tc).xyz * 2.0 - 1.0) * vec3(-1.0, 1.0, 1.0);", "normal.sign:x", {"axes": "x"}),
    ("dot3", "normal-flipped-s", "vec3 nn = texture(normal, tc).xyz * 2.0 - 1.0;",
     "vec3 nn = texture(normal, vec2(1.0 - tc.x, tc.y)).xyz * 2.0 - 1.0;",
     "normal.texcoord", {"lookup": "flip_u", "expression": "(1 - s, t)"}),
    ("dot3", "colour-swapped", "fc = texture(color, tc)", "fc = texture(color, tc.yx)",
     "color.texcoord", {"lookup": "swap", "expression": "(t, s)"}),
    ("dot3", "wrapped-diffuse", "max(dot(nn, nl), 0.0)", "max((dot(nn, nl) + 0.5) / 1.5, 0.0)",
     "diffuse.wrap", {"wrap": 0.5}),
    ("dot3", "darkened", "fc = texture(color, tc) * (iamb + idiff);", "fc = 0.7 * texture(color, tc) * (iamb + idiff);",
     "output.curve", {"gain": 0.7, "gamma": 1.0}),
    ("dot3", "ambient-doubled", "vec4 iamb = kamb * lamb;", "vec4 iamb = 2.0 * kamb * lamb;", "ambient:scaled", {"ratio": 2.0}),
]


def rewritten(name: str, old: str, new: str) -> bytes:
    a = assignment.load(name)
    text = a.read(a.spec.shaders.reference)
    assert text.count(old) == 1, old
    return text.replace(old, new).encode()


def test_the_assignments_with_maps_measure():
    assert {"ggsample09", "blinn", "dot3"} <= set(MEASURED)


@pytest.mark.parametrize("name,label,old,new,tag,params", MISTAKES, ids=[f"{m[0]}-{m[1]}" for m in MISTAKES])
def test_a_mistake_no_calibration_holds_gets_its_measured_finding(pool, name, label, old, new, tag, params):
    r = pool.grade(rewritten(name, old, new), assignment=name).result
    assert r.score < r.max_score
    measured = [f for f in r.findings if f.kind == "measured"]
    assert [f.tag for f in measured] == [tag]
    f = measured[0]
    assert f.params == {"tag": tag, **params}
    assert f.key and f.message_ja and f.message_ja != f.message and f.cases == [] and f.hidden_cases == 0


def test_a_highlight_masked_by_the_colour_maps_alpha_is_told_the_mask_is_shut(pool):
    """The issue's example: told "the specular term is missing" before; the student wrote it."""
    r = pool.grade(rewritten("ggsample09", "step(texture(normal, tc).w, 0.0) * ispec",
                             "step(texture(color, tc).a, 0.0) * ispec")).result
    assert [f.kind for f in r.findings] == ["measured"]
    assert r.findings[0].message == ("The highlight is masked out everywhere: the mask reads the colour map's alpha, "
                                     "which is 1 on the whole map.")
    assert r.findings[0].message_ja == ("ハイライトがどこでも遮られています。マスクはカラーマップのアルファを読んでいますが、"
                                        "その値はマップ全体で 1 です。")


@pytest.mark.parametrize("name", MEASURED)
def test_no_correct_shader_measures_anything(name):
    """Every good calibration shader (CRLF, BOM, Shift_JIS, helpers, without normalize ...) and
    the reference, measured whatever their grade (a grade measures only below full marks)."""
    a = assignment.load(name)
    g = grading.Grader(a, assets.resolve(None))
    try:
        files = [a.folder / "calibration" / b.file for b in a.calibration.shaders if b.file.startswith("good/")]
        for path in [a.folder / a.spec.shaders.reference, *files]:
            src = intake.decode(path.read_bytes())
            with g.renderer.program(src.compile_text, a.vertex_source()) as program:
                for depth in (True, False):
                    assert g.finder.measured(program, depth) == [], path.name
    finally:
        g.close()


@pytest.mark.parametrize("name", ["blinn", "dot3"])
def test_good_shaders_graded_get_no_measured_findings(pool, name):
    a = assignment.load(name)
    for b in a.calibration.shaders:
        if b.file.startswith("good/"):
            r = pool.grade((a.folder / "calibration" / b.file).read_bytes(), assignment=name).result
            assert [f for f in r.findings if f.kind == "measured"] == [], b.file


def test_a_known_mistake_leads_and_is_not_repeated(pool):
    """flipped_y's own shader measures normal.sign:y: its hint says it, so the measurement adds
    only what the hint does not (here: the halved ambient)."""
    a = assignment.load("ggsample09")
    text = (a.folder / "calibration/bad/b05_flipped_y.frag").read_text()
    assert "vec4 iamb = kamb * lamb;" in text
    r = pool.grade(text.replace("vec4 iamb = kamb * lamb;", "vec4 iamb = 0.5 * kamb * lamb;").encode()).result
    assert r.findings[0].kind == "known_mistake" and r.findings[0].mistake == "flipped_y"
    assert [f.tag for f in r.findings if f.kind == "measured"] == ["ambient:scaled"]


def test_every_known_mistake_measures_as_its_own_shader(pool):
    """A calibration shader's own measured tags are its hint's: none is repeated, none
    contradicts, every one keeps its name."""
    a = assignment.load("ggsample09")
    for b in a.calibration.shaders:
        if b.file.startswith("bad/"):
            r = pool.grade((a.folder / "calibration" / b.file).read_bytes()).result
            assert r.findings[0].kind == "known_mistake", b.file
            assert [f for f in r.findings if f.kind == "measured"] == [], b.file


def test_the_measurement_leaves_nothing_for_a_later_grade(pool):
    reference = assignment.load("ggsample09").read("reference.frag").encode()
    before = pool.grade(reference).result
    for _ in range(2):  # measured twice: the same findings, and the next grade the same render
        r = pool.grade(rewritten("ggsample09", "fc = texture(color, tc)", "fc = texture(color, vec2(1.0 - tc.x, tc.y))")).result
        assert [f.tag for f in r.findings if f.kind == "measured"] == ["color.texcoord"]
    after = pool.grade(reference).result
    assert (after.score, after.render_sha256, after.findings) == (before.score, before.render_sha256, before.findings) == \
        (100.0, before.render_sha256, [])


def test_a_probe_names_maps_the_spec_has():
    with pytest.raises(SpecError, match="probe: sampler 'color' must be a texture of kind"):
        assignment.load("ggsample09", overrides={"probe": {"normal": "color"}})
    with pytest.raises(SpecError, match="matrix uniform"):
        assignment.load("ggsample09", overrides={"probe": {"light": "mw"}})
    assert assignment.load("ggsample09").spec.probe == assignment.Probe(
        light="lightDirection", normal="normal", color="color", region="normal")


def test_probe_images_are_the_documented_texels():
    n = measure.N
    px = assets.probe_pixels("color", "decode")
    assert px is not None and px.shape == (n, n, 4)
    assert px[0, :, 0].tolist() == [round((i + 0.5) / n * 255) for i in range(n)] and (px[..., 2] == 255).all()
    region = assets.probe_pixels("normal_from_height", "region")
    assert region is not None and region[0, :, 3].tolist() == [0] * (n // 2) + [255] * (n // 2)
    assert region[0, 0, :3].tolist() == [128, 128, 255]
    assert assets.probe_pixels("normalization_cube", "decode") is None


def test_a_measured_finding_reaches_gradescope_in_the_readers_language(pool):
    r = pool.grade(rewritten("ggsample09", "vec4 iamb = kamb * lamb;", "vec4 iamb = 0.5 * kamb * lamb;")).result
    extra = results_json(r, "", lang="ja")["extra_data"]["findings"]
    assert [(f["kind"], f["params"]) for f in extra] == [("measured", {"tag": "ambient:scaled", "ratio": 0.5})]
    assert r.localized("ja").findings[0].message == "シェーダの環境光の項は参照解の 0.5 倍です。光の当たらない側が暗すぎるか明るすぎます。"


@requires_course
@pytest.mark.parametrize("case", [m for m in MISTAKES if m[0] == "ggsample09" and m[1] in
                                  ("mask-colour-alpha", "mask-land", "channels-bgr", "gamma-encoded")], ids=lambda m: m[1])
def test_the_course_textures_measure_alike(course_pool, case):
    name, _label, old, new, tag, params = case
    r = course_pool.grade(rewritten(name, old, new), assignment=name).result
    assert r.assets == "course"
    assert [(f.tag, f.params) for f in r.findings if f.kind == "measured"] == [(tag, {"tag": tag, **params})]
