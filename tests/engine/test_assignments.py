"""Every installed assignment: reference max, starter <= 5 %, calibration bands; and a new one from data only."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from grader.engine import assignment
from grader.instructor import calibrate
from grader.lab import tradeoff
from grader.sandbox import PoolConfig, WorkerPool
from tests.conftest import ROOT, course_assets, requires_course

pytestmark = pytest.mark.egl

NAMES = assignment.available()


def test_the_lecture_is_installed():
    assert {"ggsample09", "specmap", "decal", "cutout", "phong", "parallax", "relief", "emboss", "blinn", "dot3"} <= set(NAMES)


@pytest.fixture(scope="module")
def any_pool():
    with WorkerPool(PoolConfig(workers=2, timeout_s=10)) as p:  # workers load each assignment on first use
        yield p


@pytest.mark.parametrize("name", [n for n in NAMES if n != "ggsample09"])
def test_reference_max_starter_low_bands_hold(any_pool, name):
    a = assignment.load(name)
    ref = any_pool.grade((a.folder / a.spec.shaders.reference).read_bytes(), assignment=name).result
    assert ref.status.value == "graded" and ref.score == ref.max_score, ref.message
    starter = any_pool.grade((a.folder / a.spec.shaders.starter).read_bytes(), assignment=name).result
    assert starter.score <= 0.05 * starter.max_score
    assert sum(not c.visible for c in a.spec.cases) >= 2 and sum(c.visible for c in a.spec.cases) >= 3
    report = calibrate.run(a, any_pool)  # grades for `a`, not the pool's default assignment
    assert len([r for r in report.rows if r.good]) >= 3 and len([r for r in report.rows if not r.good]) >= 3
    assert all(r.inside for r in report.rows), [(r.file, r.result.score, r.low, r.high) for r in report.rows if not r.inside]
    assert report.gap >= report.margin


@pytest.fixture(scope="module")
def course_pool():
    """One pool on the course's textures for every assignment (workers load each on first use):
    the check is the library's own (``calibrate.run`` and its ``ok``), which the CLI prints."""
    with WorkerPool(PoolConfig(workers=2, timeout_s=10, assets=str(course_assets()))) as p:
        yield p


@requires_course
@pytest.mark.parametrize("name", [n for n in NAMES if n != "ggsample09"])
def test_bands_hold_on_course_assets(course_pool, name):
    report = calibrate.run(assignment.load(name), course_pool)
    assert all(r.result.status.value == "graded" for r in report.rows), [(r.file, r.result.message) for r in report.rows]
    assert all(r.inside for r in report.rows), [(r.file, r.result.score, r.low, r.high) for r in report.rows if not r.inside]
    assert report.ok and report.gap is not None and report.gap >= report.margin, (report.gap, report.margin)


@requires_course
def test_calibrate_check_passes_through_the_cli_on_course_assets():
    """The same check as the command a course runs (``grader calibrate --check --assets``), once."""
    proc = subprocess.run([sys.executable, "-m", "grader.cli", "calibrate", "--check", "-a", "phong", "--assets",
                           str(course_assets())], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    assert "phong calibration (course assets)" in proc.stdout.replace("\n", " ")


def test_relief_reference_converges_with_steps():
    rows = tradeoff.iteration_sweep(assignment.load("relief"), echo=lambda *_: None)
    by_n = {r["iterations"]: r for r in rows}
    gold = max(by_n)
    assert by_n[gold]["score"] == 100 and by_n[gold]["min_ssim"] == 1.0
    assert by_n[2]["min_ssim"] < by_n[16]["min_ssim"] < by_n[64]["min_ssim"]  # more steps, closer to the gold march
    assert by_n[32]["min_ssim"] > 0.999
    assert by_n[2]["median_ms"] < by_n[gold]["median_ms"]


def test_scaffold_edit_data_only_and_grade(tmp_path):
    root = tmp_path / "shaders"
    root.mkdir()
    env = {**os.environ, "GRADER_ASSIGNMENTS": str(root)}
    env.pop("GRADER_ASSETS", None)

    def grader(*args):
        return subprocess.run([sys.executable, "-m", "grader.cli", *args], cwd=ROOT, capture_output=True, text=True, env=env)

    # the scaffold starts from an installed assignment; point it at the repository's copy
    made = subprocess.run([sys.executable, "-m", "grader.cli", "assignment", "new", "toon", "--root", str(root)],
                          cwd=ROOT, capture_output=True, text=True)
    assert made.returncode == 0, made.stderr
    folder = root / "toon"
    assert {p.name for p in folder.iterdir()} >= {"assignment.toml", "ggsample09.vert", "starter.frag", "reference.frag", "calibration"}
    # the homework: quantise the diffuse term into 3 bands (toon shading) -- data files only
    spec = folder / "assignment.toml"
    spec.write_text(spec.read_text().replace('student_file = "ggsample09.frag"', 'student_file = "toon.frag"')
                    .replace('title = "Texture mapping 2: tangent-space normal mapping"', 'title = "Toon shading"'))
    ref = folder / "reference.frag"
    ref.write_text(ref.read_text().replace("  vec4 idiff = max(dot(nn, nl), 0.0) * kdiff * ldiff;",
                                           "  vec4 idiff = floor(max(dot(nn, nl), 0.0) * 3.0) / 3.0 * kdiff * ldiff;"))
    listing = grader("assignment", "list")
    assert "toon" in listing.stdout and "Toon shading" in listing.stdout
    student = tmp_path / "toon.frag"
    student.write_text(ref.read_text().replace("floor(max(dot(nn, nl), 0.0) * 3.0) / 3.0", "floor(3.0 * max(dot(nn, nl), 0.0)) / 3.0"))
    graded = grader("grade", str(student), "-a", "toon", "--json")
    assert graded.returncode == 0, graded.stderr
    import json

    body = json.loads(graded.stdout)
    assert body["assignment"] == "toon" and body["status"] == "graded" and body["score"] == 100
    starter = json.loads(grader("grade", str(folder / "starter.frag"), "-a", "toon", "--json").stdout)
    assert starter["score"] < 100
    assert grader("calibrate", "--check", "-a", "toon").returncode == 0  # an empty calibration set passes
    assert grader("assignment", "new", "toon", "--root", str(root)).returncode == 2  # never overwrites


@pytest.mark.parametrize("name", NAMES)
def test_hostile_samples_get_their_verdicts_on_every_assignment(any_pool, name):
    """The hostile kinds are built from any assignment's reference (code at the end of main that
    feeds the spec's fragment output), not from one line of ggsample09's. On the module's pool,
    with a budget of 2 s for these calls."""
    from grader.lab import samples

    a = assignment.load(name)
    hostile = [h for h in samples.hostile_samples(a) if h.name != "1e8-iterations"]  # one timeout is enough
    got = {h.name: o.result for h, o in any_pool.grade_many(((h, h.data) for h in hostile), assignment=name, timeout_s=2.0)}
    wrong = {n: (r.status.value, r.message) for n, r in got.items() if r.status != next(h.expect for h in hostile if h.name == n)}
    assert not wrong, wrong
    assert "nonfinite" in got["nan-factory"].flags  # the added code runs: it reaches the output
    syntax = next(h for h in hostile if h.name == "syntax-error").data.decode().split("\n")
    out = a.spec.render.fragment_output
    assert got["syntax-error"].diagnostics[0].line == syntax.index(f"  {out} = {out}") + 1


def test_shaders_at_the_limits_grade_inside_the_budget():
    """A shader at each pre-check limit (and at the shared one) gets a grade, not a timeout, on
    the default budget: the limits the README states are limits a shader can reach. Those one
    step over are refused before any worker sees them."""
    from grader.lab import samples

    limits = samples.limit_samples(assignment.load("ggsample09"))
    with WorkerPool(PoolConfig(assignment="ggsample09", workers=1)) as pool:
        got = {s.name: pool.grade(s.data).result for s in limits}
    assert {n: r.status.value for n, r in got.items()} == {s.name: s.expect.value for s in limits}


def test_tradeoff_variants_for_every_assignment():
    for name in NAMES:
        a = assignment.load(name)
        ref = (a.folder / a.spec.shaders.reference).read_bytes()
        v = tradeoff.variants(a)
        assert len(v) >= 4 and ref not in v.values(), name
    # a reference without the lecture's template lines gets near misses of its output
    plain = "#version 410 core\nout vec4 colour;\nvoid main()\n{\n  colour = vec4(0.5);\n}\n"
    misses = tradeoff.near_misses(plain, "colour")
    assert set(misses) == set(tradeoff.OUTPUT_EDITS)
    assert misses["darker-10%"] == "#version 410 core\nout vec4 colour;\nvoid main()\n{\n  colour = vec4(0.5);\n  colour.rgb *= 0.9;\n}\n"


def test_tradeoff_runs_on_another_assignment():
    """``grader tradeoff -a phong`` on a tiny configuration: the real sweep, gold included."""
    rows = tradeoff.run("phong", configs=[tradeoff.Config("0.25x", 0.25)], echo=lambda *_: None,
                        gold_config=tradeoff.Config("gold: 0.5x", 0.5))
    assert [r["config"] for r in rows] == ["gold: 0.5x", "0.25x"]
    assert rows[0]["mean_err"] == 0.0 and rows[1]["max_err"] >= rows[1]["mean_err"] >= 0.0 and rows[1]["worst"]
    assert all(r["median_ms"] > 0 for r in rows) and rows[1]["pareto"]
