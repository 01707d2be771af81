"""The pose study (issue 17, docs/TRADEOFF.md): conditions, weights, and the pose search, on
exact numbers; and the case weight in a real grading."""

from __future__ import annotations

import json

import numpy as np
import pytest

from grader.engine import assignment as assignment_mod
from grader.engine.metrics import points
from grader.lab import poses, spin
from tests.conftest import shader

A = assignment_mod.load("ggsample09")


def test_the_default_cases_are_three_conditions_weighted_3_1_1():
    conds = spin.conditions(A)
    assert [(c.label, c.count, round(c.weight, 9), c.default_angles) for c in conds] == [
        ("front-right", 5, 3.0, (60.0, 105.0, 300.0, 15.0, 195.0)), ("hidden-variant", 2, 1.0, (135.0, 330.0)),
        ("hidden-glossy", 2, 1.0, (30.0, 90.0))]
    assert spin.weights(conds).round(9).tolist() == [0.6, 0.2, 0.2]
    assert spin.layout(A, (1.0, 0.5)) == [(3, 2), (0, 2), (0, 2)]  # shown poses at full size, hidden at half
    cases = spin.spin_cases(conds, 4)
    assert [c["angle_offset_deg"] for c in cases[:4]] == [0.0, 90.0, 180.0, 270.0] and len(cases) == 12
    assert cases[4]["uniforms"] == {"lightDirection": [-6.0, 3.0, 4.0]} and cases[4]["textures"] == {"normal": {"nz": 3.0}}


def test_points_weigh_cases():
    assert points([1.0, 0.5], zero_at=0.0, full_at=1.0, max_score=100) == 75.0
    assert points([1.0, 0.5], zero_at=0.0, full_at=1.0, max_score=100, weights=[3, 1]) == 87.5


def test_each_case_is_ramped_on_its_own_so_a_perfect_case_buys_back_nothing():
    """Full marks at 0.9: a case at 1.0 earns its half and no more, the case at 0.45 half of its
    half, so 75. Ramping the mean once (the old rule, still ``grading.ramp = "mean"``) lets the
    first case's 0.1 above full marks pay for part of the second's defect: 0.725 ramps to 0.8056."""
    assert points([1.0, 0.45], zero_at=0.0, full_at=0.9, max_score=100) == pytest.approx(75.0)
    assert points([1.0, 0.45], zero_at=0.0, full_at=0.9, max_score=100, per_case=False) == pytest.approx(80.5556, abs=1e-4)
    assert A.spec.grading.ramp == "case" and assignment_mod.Grading().ramp == "case"
    # the pose study's matrices hold those ramped values, and its points are their weighted mean
    g = A.spec.grading
    v = spin.case_values(A, [1.0, 0.5, g.zero_at, g.full_at])
    assert v.round(9).tolist() == [1.0, round((0.5 - g.zero_at) / (g.full_at - g.zero_at), 9), 0.0, 1.0]
    # the spin gold of a one-angle matrix is the engine's grade of those cases, weighted 3 : 1 : 1
    m = {"s": spin.case_values(A, [[0.9], [0.3], [0.7]])}
    want = points([0.9, 0.3, 0.7], zero_at=g.zero_at, full_at=g.full_at, max_score=100, weights=[3, 1, 1])
    assert spin.spin_gold(A, m)["s"] == pytest.approx(want, abs=1e-9) and round(want, 2) == 76.67


def test_the_search_finds_the_subset_whose_mean_is_the_spin_mean():
    """One case per condition, four angles, two submissions: the course-light scores' spin means
    are 0.55 and 0.4, and only angles 1 and 3 give both exactly (the other conditions are flat)."""
    row = np.array([[0.1, 0.55, 1.0, 0.55], [0.5] * 4, [0.5] * 4])
    m = {"s1": row, "s2": np.array([[0.3, 0.4, 0.5, 0.4], [0.5] * 4, [0.5] * 4])}
    pick, (mx, mn) = spin.search_joint(A, [m], counts=[1, 1, 1])
    assert pick[0] in ([1], [3]) and mx == pytest.approx(0.0, abs=1e-9) and mn == pytest.approx(0.0, abs=1e-9)
    # a stability pair that moves angle 1 by 0.5 in s1 rules it out: angle 3 remains
    noisy = {"s1": row.copy()}
    noisy["s1"][0, 1] = 0.05
    pick, _ = spin.search_joint(A, [m], counts=[1, 1, 1], stable=[({"s1": row}, noisy, {"s1": 0.0})], tolerance=1.0)
    assert pick[0] == [3]
    # ... unless the pose-free grade itself moves that much under the perturbation
    moved = spin.selection_points(A, noisy, [[1], [0], [0]])["s1"] - spin.selection_points(A, {"s1": row}, [[1], [0], [0]])["s1"]
    pick, _ = spin.search_joint(A, [m], counts=[1, 1, 1], stable=[({"s1": row}, noisy, {"s1": moved})], tolerance=1.0)
    assert pick[0] == [1]
    # two blocks side by side (the same angles at two sizes): one column from each
    both = {k: np.concatenate([v, v], axis=1) for k, v in m.items()}
    pick, (mx, _) = spin.search_joint(A, [both], counts=[(1, 1), (1, 0), (1, 0)], groups=2)
    assert len(pick[0]) == 2 and pick[0][0] < 4 <= pick[0][1] and mx == pytest.approx(0.0, abs=1e-9)


@pytest.mark.egl
def test_a_case_weight_is_its_share_of_the_grade(pool):
    """The fixed-light shader graded on two cases, the course's light (where it is right) and the
    moved light (where it is wrong): weighting the first 3 : 1 raises its grade exactly as the
    weighted mean says."""
    base = [c.model_dump(exclude_defaults=True) for c in A.spec.cases]
    two = [dict(base[0], weight=1.0), dict(base[5], weight=1.0, scale=1.0)]
    src = shader("calibration/bad/b10_fixed_light.frag")
    got = {}
    for w in (1.0, 3.0):
        cases = [dict(two[0], weight=w), two[1]]
        got[w] = pool.grade(src, overrides=json.dumps({"cases": cases})).result
    s = [c.score for c in got[1.0].cases]
    assert [c.weight for c in got[3.0].cases] == [3.0, 1.0] and [c.score for c in got[3.0].cases] == s
    g = A.spec.grading
    want = points(s, zero_at=g.zero_at, full_at=g.full_at, max_score=100, weights=[3, 1])
    assert got[3.0].score == round(want, 2) and got[3.0].score > got[1.0].score


@pytest.mark.egl
def test_a_half_size_case_scores_as_the_whole_frame_at_half_size(pool):
    """A pose case at ``scale = 0.5`` is the same picture and the same score as that pose on a
    renderer of half the size with the SSIM window and high-pass halved (what the pose study's
    half-size matrix measures)."""
    pose = {"name": "p", "t": 0.0, "angle_offset_deg": 105.0}
    src = shader("calibration/bad/b04_diffuse_only_bump.frag")
    w, h = A.spec.render.size
    scaled = pool.grade(src, overrides=json.dumps({"cases": [dict(pose, scale=0.5)]})).result.cases[0]
    whole = json.dumps({"cases": [pose], "scoring": spin.scoring_scaled(A, 0.5)})
    small = pool.grade(src, overrides=whole, size=(w // 2, h // 2)).result.cases[0]
    assert 0 < scaled.score < 1 and (scaled.score, scaled.ssim, scaled.footprint_px) == (small.score, small.ssim, small.footprint_px)


@pytest.mark.egl
def test_the_golds_table_compares_spin_golds_at_two_resolutions():
    """``grader tradeoff --golds`` on three submissions and four angles: the reference is 100 at
    every resolution, so the rows measure the partial solutions; the ranking is a rank correlation."""
    subs = {name: shader(f"calibration/bad/{name}.frag") for name in ("b04_diffuse_only_bump", "b10_fixed_light")}
    subs["reference"] = shader("reference.frag")
    rows = poses.golds(A, [None], n=4, echo=lambda *_: None, subs=subs)
    assert [(r["assets"], r["scale"], r["angles"]) for r in rows] == [("builtin", 2.0, 2), ("builtin", 0.5, 4)]
    for r in rows:
        assert 0 <= r["mean_err"] <= r["max_err"] < 10 and r["worst"] in subs and -1 <= r["spearman"] <= 1
        assert r["spearman"] == pytest.approx(1.0)  # 100, ~89 and ~33 points keep their order at any resolution
