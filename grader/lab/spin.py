"""The pose-free grade (the *spin gold*) and the choice of poses against it (issue 17).

A case is a *condition* (its light, its texture overrides, its tilt: everything but where the spin
has the object) at one *pose* (the spin angle). The rubric weighs conditions: ggsample09's five
cases are three poses of the course's condition, one of a moved light with a stronger bump and
one of a glossy surface, so the course's condition carries 3/5 of the grade. A pose-free grade of
the same rubric integrates each condition over the whole spin: this module grades every
submission at ``n`` spin angles evenly spaced over 360 degrees for each condition (one grading,
``n`` cases per condition), and from those per-case scores computes

* the **spin gold**: each condition's mean case value over the spin, weighted as the default case
  set weighs the conditions, mapped to points by the spec's ramp; it does not depend on any choice
  of poses, and with the SSIM window scaled with the render (``scale``) a 2x spin gold measures
  what the 1x grade measures, on better-resolved pictures;
* the grade of any **selection** of those poses (the default's count per condition), so choosing
  poses is a search over the per-case score matrix, not a re-render per candidate: for each
  condition the subset of its count whose mean case value stays closest to the condition's spin
  mean for every submission (max over submissions first, mean second).

The matrices hold each case's *value*: its score ramped on its own where the spec ramps per
case (``grading.ramp = "case"``, the default: a grade is then the weighted mean of those values,
``grader.engine.metrics.points``), its raw score where it ramps the mean once. Either way a grade is
linear in the values (below the one clip), so these sums are exact for the grades the engine gives.
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass

import numpy as np

from grader.engine import assignment as assignment_mod
from grader.engine import metrics
from grader.sandbox import PoolConfig, WorkerPool

POSE_KEYS = {"name", "title", "title_ja", "t", "visible", "angle_offset_deg", "weight", "scale"}  # a pose and its names; the rest is its condition


@dataclass(frozen=True)
class Condition:
    label: str  # the first default case of the condition
    base: dict  # that case, less its pose
    cases: tuple[assignment_mod.Case, ...]  # the default cases of this condition, in case order
    default_angles: tuple[float, ...]  # their spin angles, degrees in [0, 360)

    @property
    def count(self) -> int:
        return len(self.cases)

    @property
    def weight(self) -> float:
        """The cases' weights together: the condition's share of the grade."""
        return sum(c.weight for c in self.cases)

    @property
    def visible(self) -> bool:
        return self.cases[0].visible


def spin_angle(a: assignment_mod.Assignment, case: assignment_mod.Case) -> float:
    """Where the spin has the object in ``case``, in degrees [0, 360)."""
    return (math.degrees(a.spec.animation.radians_per_cycle * case.t) + case.angle_offset_deg) % 360.0


def conditions(a: assignment_mod.Assignment) -> list[Condition]:
    """The default cases grouped by everything but their pose, in case order."""
    groups: dict[str, list[assignment_mod.Case]] = {}
    for c in a.spec.cases:
        groups.setdefault(condition_key(c), []).append(c)
    return [Condition(cs[0].name, cs[0].model_dump(exclude=POSE_KEYS, exclude_defaults=True), tuple(cs),
                      tuple(round(spin_angle(a, c), 3) for c in cs)) for cs in groups.values()]


def spin_cases(conds: list[Condition], n: int) -> list[dict]:
    """Each condition at ``n`` spin angles 360/n apart, starting at 0 (t = 0, the angle as offset)."""
    return [dict(c.base, name=f"{c.label}@{360.0 * k / n:g}", t=0.0, visible=c.visible, angle_offset_deg=360.0 * k / n)
            for c in conds for k in range(n)]


def scoring_scaled(a: assignment_mod.Assignment, scale: float) -> dict:
    """The spec's pixel-sized scoring parameters scaled with the render, so the SSIM window and the
    high-pass cover the same part of the object at every resolution."""
    sc = a.spec.scoring
    return {"ssim_sigma": sc.ssim_sigma * scale, "highpass_sigma": sc.highpass_sigma * scale}


def case_matrix(a: assignment_mod.Assignment, subs: dict[str, bytes], n: int, assets: str | None, *,
                scale: float = 1.0, scaled_window: bool = True, noise_lsb: int = 0, timeout_s: float = 120.0,
                memory_mb: int = 4096) -> dict[str, np.ndarray]:
    """Per submission, its case values (:func:`case_values`) at ``n`` spin angles per condition: an
    array ``[condition, angle]`` in :func:`conditions` order. ``noise_lsb``: every texture with that
    much uniform noise (as ``grader stress``'s stability check adds it)."""
    conds = conditions(a)
    w, h = a.spec.render.size
    cases = spin_cases(conds, n)
    if noise_lsb:
        for c in cases:
            c["textures"] = {t.sampler: dict(c.get("textures", {}).get(t.sampler, {}), noise_lsb=noise_lsb, seed=7)
                             for t in a.spec.textures}
    overrides = {"cases": cases}
    if scaled_window and scale != 1.0:
        overrides["scoring"] = scoring_scaled(a, scale)
    cfg = PoolConfig(assignment=a.loaded_as, assets=assets, workers=1, size=(int(w * scale), int(h * scale)),
                     overrides=json.dumps(overrides), timeout_s=timeout_s, memory_mb=memory_mb)
    out = {}
    with WorkerPool(cfg) as pool:
        for name, data in subs.items():
            r = pool.grade(data).result
            if len(r.cases) != len(conds) * n:  # not graded (a calibration shader always compiles)
                raise RuntimeError(f"{name}: {r.status.value}: {r.message}")
            out[name] = case_values(a, [c.score for c in r.cases]).reshape(len(conds), n)
    return out


def case_values(a: assignment_mod.Assignment, scores) -> np.ndarray:
    """What a case adds to the mean a grade is made of: its ramped score where the spec ramps each
    case, its score where it ramps the mean."""
    g = a.spec.grading
    if g.ramp == "case":
        return metrics.ramp(scores, zero_at=g.zero_at, full_at=g.full_at)
    return np.asarray(scores, dtype=np.float64)


def points(a: assignment_mod.Assignment, mean: np.ndarray | float) -> np.ndarray:
    """Points from a weighted mean of case values (``grader.engine.metrics.points``)."""
    g = a.spec.grading
    unit = np.clip(np.asarray(mean), 0.0, 1.0) if g.ramp == "case" else metrics.ramp(mean, zero_at=g.zero_at, full_at=g.full_at)
    return unit * a.spec.assignment.max_score


def weights(conds: list[Condition]) -> np.ndarray:
    """The conditions' shares of the grade, as the default case set gives them."""
    total = sum(c.weight for c in conds)
    return np.array([c.weight / total for c in conds])


def spin_gold(a: assignment_mod.Assignment, m: dict[str, np.ndarray]) -> dict[str, float]:
    """Each submission's pose-free grade: conditions weighted as the default weighs them, each at
    its mean over the spin."""
    wts = weights(conditions(a))
    return {k: float(points(a, wts @ v.mean(axis=1))) for k, v in m.items()}


def selection_points(a: assignment_mod.Assignment, m: dict[str, np.ndarray], pick: list[list[int]]) -> dict[str, float]:
    """Each submission's grade when the case set is the picked angle indices of each condition."""
    wts = weights(conditions(a))
    return {k: float(points(a, sum(wt * v[c, idx].mean() for c, (wt, idx) in enumerate(zip(wts, pick)))))
            for k, v in m.items()}


def errors(got: dict[str, float], gold: dict[str, float]) -> dict:
    d = {k: abs(got[k] - gold[k]) for k in gold}
    worst = max(d, key=d.get)
    return {"mean_err": float(np.mean(list(d.values()))), "max_err": d[worst], "worst": worst}


def search_joint(a: assignment_mod.Assignment, matrices: list[dict[str, np.ndarray]], counts: list | None = None,
                 stable: list[tuple[dict[str, np.ndarray], dict[str, np.ndarray], dict[str, float]]] = (),
                 tolerance: float = 1.0, groups: int = 1, top: int = 50,
                 shown_between: tuple[float, float] | None = None) -> tuple[list[list[int]], tuple[float, float]]:
    """The selection of spin angles (column indices) per condition whose grades are closest to the
    spin gold in points over every submission of every matrix given: least max error, then least
    mean error.

    A matrix may hold ``groups`` blocks of angle columns side by side (the same angles at full
    size, then at half size, ...); the gold is the first block's. ``counts[c]`` is the number of
    columns condition ``c`` takes (from the first block), or a tuple of numbers per block. Each
    condition's ``top`` subsets closest to its own spin mean (max deviation over submissions) are
    kept, and the conditions are then searched together, so one condition's deviation may offset
    another's only where it does so for every submission. ``shown_between`` (degrees): the first
    condition's first-block (full-size, shown) poses must include one in that range, so the
    pictures a student sees show what that range shows. ``stable`` triples (matrices, the same
    submissions perturbed, each one's pose-free grade change under that perturbation) rule out a
    selection that moves a grade more than ``tolerance`` points beyond that change. Conditions
    keep the default case set's weights. Returns the selection and its (max, mean) error."""
    conds = conditions(a)
    counts = [c if isinstance(c, tuple) else (c,) for c in (counts or [c.count for c in conds])]
    wts = weights(conds)
    main = np.stack([v for m in matrices for v in m.values()])  # [submission, condition, column]
    n = main.shape[2] // groups
    base = [v for b, _, _ in stable for v in b.values()]
    pert = [p[k] for b, p, _ in stable for k in b]
    allowed = np.array([mv[k] for b, _, mv in stable for k in b])
    stack = np.concatenate([main] + ([np.stack(base), np.stack(pert)] if base else []))
    n_main, n_pair = main.shape[0], len(base)
    gold = points(a, np.einsum("c,sc->s", wts, main[:, :, :n].mean(axis=2)))
    options = []  # per condition: (column lists, [option, row] mean case value)
    for c, per_group in enumerate(counts):
        blocks = [list(itertools.combinations(range(g * n, (g + 1) * n), k)) for g, k in enumerate(per_group)]
        combos = [sum(parts, ()) for parts in itertools.product(*blocks)]
        if c == 0 and shown_between is not None:
            lo, hi = shown_between
            combos = [cb for cb in combos if any(lo <= 360.0 * i / n <= hi for i in cb if i < n)]
        rows = main[:, c, :]
        target = rows[:, :n].mean(axis=1)
        dev = np.stack([np.abs(rows[:, list(cb)].mean(axis=1) - target) for cb in combos])
        keep = np.lexsort((dev.mean(axis=1), dev.max(axis=1)))[:top]
        combos = [combos[i] for i in keep]
        options.append((combos, np.stack([stack[:, c, list(cb)].mean(axis=1) for cb in combos])))
    order = sorted(range(len(conds)), key=lambda c: -len(options[c][0]))
    big, rest = order[0], order[1:]
    grid = np.zeros((1, stack.shape[0]))
    grid_idx: list[tuple[int, ...]] = [()]
    for c in rest:
        _, means = options[c]
        grid = (grid[:, None, :] + wts[c] * means[None, :, :]).reshape(-1, stack.shape[0])
        grid_idx = [gi + (j,) for gi in grid_idx for j in range(len(means))]
    best = None
    for i, row in enumerate(options[big][1]):
        pts = points(a, grid + wts[big] * row)
        err = np.abs(pts[:, :n_main] - gold)
        mx, mn = err.max(axis=1), err.mean(axis=1)
        if n_pair:
            moved = pts[:, n_main + n_pair:] - pts[:, n_main:n_main + n_pair]
            mx = np.where(np.abs(moved - allowed).max(axis=1) <= tolerance, mx, np.inf)
        j = int(np.lexsort((mn, mx))[0])
        key = (float(mx[j]), float(mn[j]))
        if best is None or key < best[0]:
            best = (key, i, grid_idx[j])
    if best is None or not np.isfinite(best[0][0]):
        raise ValueError("no selection keeps every grade within the tolerance")
    (key, i, gj) = best
    pick: list[list[int]] = [[] for _ in conds]
    pick[big] = list(options[big][0][i])
    for c, j in zip(rest, gj):
        pick[c] = list(options[c][0][j])
    return pick, key


def layout(a: assignment_mod.Assignment, scales: tuple[float, ...]) -> list[tuple[int, ...]]:
    """How many cases each condition of the spec has at each of ``scales``."""
    return [tuple(sum(1 for case in cond.cases if case.scale == sc) for sc in scales) for cond in conditions(a)]


def condition_key(case: assignment_mod.Case) -> str:
    """What makes ``case`` the condition it is: everything but its pose."""
    return json.dumps(case.model_dump(exclude=POSE_KEYS, exclude_defaults=True), sort_keys=True)
