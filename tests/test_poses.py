"""The pose study (issue 17, docs/TRADEOFF.md): conditions, weights, and the pose search, on
exact numbers; and the case weight in a real grading."""

from __future__ import annotations

import json

import numpy as np
import pytest

from grader.engine import assignment as assignment_mod
from grader.engine.metrics import points
from grader.lab import poses
from grader.sandbox import PoolConfig, WorkerPool

from .conftest import shader

A = assignment_mod.load("ggsample09")


def test_the_default_cases_are_three_conditions_weighted_3_1_1():
    conds = poses.conditions(A)
    assert [(c.label, c.count, c.weight, c.default_angles) for c in conds] == [
        ("sea-highlight", 3, 3.0, (120.0, 210.0, 330.0)), ("hidden-variant", 1, 1.0, (30.0,)),
        ("hidden-glossy", 1, 1.0, (270.0,))]
    assert poses.weights(conds).tolist() == [0.6, 0.2, 0.2]
    cases = poses.spin_cases(conds, 4)
    assert [c["angle_offset_deg"] for c in cases[:4]] == [0.0, 90.0, 180.0, 270.0] and len(cases) == 12
    assert cases[4]["uniforms"] == {"lightDirection": [-6.0, 3.0, 4.0]} and cases[4]["textures"] == {"normal": {"nz": 3.0}}


def test_points_weigh_cases():
    assert points([1.0, 0.5], zero_at=0.0, full_at=1.0, max_score=100) == 75.0
    assert points([1.0, 0.5], zero_at=0.0, full_at=1.0, max_score=100, weights=[3, 1]) == 87.5


def test_the_search_finds_the_subset_whose_mean_is_the_spin_mean():
    """One case per condition, four angles, two submissions: the course-light scores' spin means
    are 0.55 and 0.4, and only angles 1 and 3 give both exactly (the other conditions are flat)."""
    row = np.array([[0.1, 0.55, 1.0, 0.55], [0.5] * 4, [0.5] * 4])
    m = {"s1": row, "s2": np.array([[0.3, 0.4, 0.5, 0.4], [0.5] * 4, [0.5] * 4])}
    pick, (mx, mn) = poses.search_joint(A, [m], counts=[1, 1, 1])
    assert pick[0] in ([1], [3]) and mx == pytest.approx(0.0, abs=1e-9) and mn == pytest.approx(0.0, abs=1e-9)
    # a stability pair that moves angle 1 by 0.5 in s1 rules it out: angle 3 remains
    noisy = {"s1": row.copy()}
    noisy["s1"][0, 1] = 0.05
    pick, _ = poses.search_joint(A, [m], counts=[1, 1, 1], stable=[({"s1": row}, noisy)], tolerance=1.0)
    assert pick[0] == [3]


@pytest.mark.egl
def test_a_case_weight_is_its_share_of_the_grade():
    """The fixed-light shader graded on two cases, the course's light (where it is right) and the
    moved light (where it is wrong): weighting the first 3 : 1 raises its grade exactly as the
    weighted mean says."""
    base = [c.model_dump(exclude_defaults=True) for c in A.spec.cases]
    two = [base[0], base[3]]
    src = shader("calibration/bad/b10_fixed_light.frag")
    got = {}
    for w in (1.0, 3.0):
        cases = [dict(two[0], weight=w), two[1]]
        with WorkerPool(PoolConfig(workers=1, overrides=json.dumps({"cases": cases}))) as pool:
            got[w] = pool.grade(src).result
    s = [c.score for c in got[1.0].cases]
    assert [c.weight for c in got[3.0].cases] == [3.0, 1.0] and [c.score for c in got[3.0].cases] == s
    g = A.spec.grading
    want = points(s, zero_at=g.zero_at, full_at=g.full_at, max_score=100, weights=[3, 1])
    assert got[3.0].score == round(want, 2) and got[3.0].score > got[1.0].score
