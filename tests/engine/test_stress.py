"""Numerical stability: extreme cases stay finite, metric edge cases stay meaningful, grades are stable."""

from __future__ import annotations

import json
import math

import pytest

from grader.engine import assignment
from grader.lab import stress
from grader.sandbox import PoolConfig, WorkerPool
from tests.conftest import SHADERS, shader

pytestmark = pytest.mark.egl


def _grade_on(pool, cases: list[dict], data: bytes, size=None):
    """``data`` graded on ``cases`` only (at ``size``), on the session's pool."""
    return pool.grade(data, range_check=True, overrides=json.dumps({"cases": cases}), size=size, timeout_s=30).result


def test_pole_views_and_back_light_stay_finite(pool):
    a = assignment.load("ggsample09")
    cases = [c for c in stress.load_cases(a) if c["name"] in ("pole-facing-camera", "light-behind", "extreme-bumps", "step-edge-heights")]
    assert len(cases) == 4
    r = _grade_on(pool, cases, shader("reference.frag"))
    assert r.status.value == "graded" and r.score == 100
    for c in r.cases:
        assert math.isfinite(c.score) and c.footprint_px > 10000
        # the course's tangent is normalize(0) at the pole; the reference's max() swallows the NaN
        assert c.nonfinite_pixels == 0
    assert all(c.identical for c in r.cases)


def test_reference_nonfinite_pixels_are_excluded_and_reported(tmp_path, monkeypatch):
    """Where the reference itself is NaN, pixels are left out of scoring and reported, never counted."""
    import shutil

    root = tmp_path / "shaders"
    shutil.copytree(SHADERS, root / "ggsample09")
    ref = root / "ggsample09" / "reference.frag"
    text = ref.read_text()
    ref.write_text(text.replace("  fc = texture(color, tc)", "  if (tc.x < 0.15) { fc = vec4(sqrt(-1.0 - tc.x)); return; }\n  fc = texture(color, tc)", 1))  # noqa: E501
    monkeypatch.setenv("GRADER_ASSIGNMENTS", str(root))  # the workers spawned below inherit it
    with WorkerPool(PoolConfig(workers=1, timeout_s=30)) as p:
        clean = p.grade(shader("reference.frag")).result  # the finite original against the NaN reference
        itself = p.grade(ref.read_bytes()).result
    assert "reference_nonfinite" in clean.flags
    assert sum(c.excluded_px for c in clean.cases) > 1000
    assert all(math.isfinite(c.score) for c in clean.cases)
    assert clean.score >= 95  # the pixels that differ are exactly the excluded ones
    assert itself.score == 100 and "nonfinite" in itself.flags


def test_tiny_render_is_finite(pool):
    r = _grade_on(pool, [{"name": "tiny", "t": 0.15}], shader("calibration/bad/b05_flipped_y.frag"), size=(16, 16))
    assert r.status.value == "graded" and math.isfinite(r.score) and 0 <= r.score <= 100


def test_metric_edge_cases_are_finite_and_near_zero():
    a = assignment.load("ggsample09")
    for name, r in stress.metric_edges(a):
        assert stress.finite_and_meaningful(r), (name, r)
        assert r.score <= 5, (name, r.score)
    nan = dict(stress.metric_edges(a))["all NaN"]
    assert "nonfinite" in nan.flags


def test_grades_are_stable_under_jitter_and_texture_noise():
    a = assignment.load("ggsample09")
    files = ["good/g03_helper.frag", "bad/b02_no_remap.frag", "bad/b04_diffuse_only_bump.frag", "bad/b06_no_specular.frag",
             "good/g01_no_normalize.frag"]
    rows = {r["file"]: r for r in stress.stability(a, files=files)}
    # The grader adds at most 1 point to what a perturbation does to the grade over the whole spin.
    # g01 skips normalize(): +-1 LSB on the normal map is +-1 % of normal length, which pow(., 40)
    # turns into +-40 % of the highlight, so its pose-free grade itself drops under the noise
    # (7.7 points on the built-in textures); a grade that stayed put would be the wrong one.
    for f in files:
        assert rows[f]["max_excess"] <= 1.0, rows[f]
        assert all(rows[f]["deltas"][k] <= 1.0 for k in ("+0.5 deg", "-0.5 deg")), rows[f]  # jitter moves no pose-free grade
    assert rows["good/g01_no_normalize.frag"]["gold_moved"] < -3  # the noise really changes how right g01 is
    assert rows["good/g03_helper.frag"]["gold_moved"] == 0.0  # a normalizing shader's does not
