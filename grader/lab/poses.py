"""``grader tradeoff --poses`` and ``--golds``: the pose study (issue 17). It grades the spec's
own cases with the sweep's measurement (:mod:`.tradeoff`) and holds them, and the poses
:func:`~grader.lab.spin.search_joint` picks, against the pose-free grade of :mod:`.spin`. It sits
above both, so the sweep depends on the spin gold and never on the study.
"""

from __future__ import annotations

import numpy as np

from grader.engine import assignment as assignment_mod
from grader.engine.assets import resolve
from grader.lab import tradeoff
from grader.lab.spin import case_matrix, conditions, errors, layout, search_joint, selection_points, spin_gold


def study(a: assignment_mod.Assignment, asset_sets: list[str | None], n: int = 24, echo=print,
          shown_between: tuple[float, float] | None = None) -> dict:
    """``grader tradeoff --poses``: per asset set, the spec's own cases graded for real (time and
    error against the spin gold), and the selection :func:`search_joint` picks over all sets for
    the calibration shaders with the spec's layout (how many cases each condition has at each
    case scale), the grader adding at most 1 point to any calibration shader's pose-free grade
    change under +-1 LSB texture noise. Returns ``{"sets": {kind: {...}}, "pick": {label: [(angle,
    scale)]}, "layout": ...}``."""
    subs = tradeoff.submissions(a)
    calib = {b.file for b in a.calibration.shaders}
    conds = conditions(a)
    for cond in conds:  # the search means a condition's columns with equal weights
        if len({c.weight for c in cond.cases}) > 1:
            raise ValueError(f"{a.name}: the cases of condition {cond.label!r} differ in weight; the pose search needs them equal")
    scales = tuple(sorted({c.scale for c in a.spec.cases}, reverse=True))
    if scales[0] != 1.0:
        scales = (1.0, *scales)  # the gold is at full size
    plan = layout(a, scales)
    out: dict = {"sets": {}, "layout": plan, "scales": scales}
    mats, stable = [], []
    for assets in asset_sets:
        kind = resolve(assets).kind
        echo(f"  {kind}: {len(subs)} submissions at {n} spin angles per condition, scales {', '.join(map(str, scales))} ...")
        m = _side_by_side([case_matrix(a, subs, n, assets, scale=sc) for sc in scales])
        cs = {k: subs[k] for k in calib}
        noisy = _side_by_side([case_matrix(a, cs, n, assets, scale=sc, noise_lsb=1) for sc in scales])
        default = tradeoff.measure(a, tradeoff.Config("default"), subs, assets)
        gold = spin_gold(a, {k: v[:, :n] for k, v in m.items()})
        gold_noisy = spin_gold(a, {k: v[:, :n] for k, v in noisy.items()})
        out["sets"][kind] = {"matrix": m, "noisy": noisy, "gold": gold, "default": default,
                             "default_err": errors(default["scores"], gold)}
        mats.append({k: v for k, v in m.items() if k in calib})
        stable.append(({k: m[k] for k in noisy}, noisy, {k: gold_noisy[k] - gold[k] for k in noisy}))
    pick, key = search_joint(a, mats, plan, stable=stable, tolerance=1.0, groups=len(scales), shown_between=shown_between)
    out["pick"] = {c.label: [(360.0 * (i % n) / n, scales[i // n]) for i in idx] for c, idx in zip(conds, pick)}
    for s in out["sets"].values():
        got = selection_points(a, s["matrix"], pick)
        s["pick_err"] = errors(got, s["gold"])
    return out


def golds(a: assignment_mod.Assignment, asset_sets: list[str | None], n: int = 24, echo=print,
          subs: dict[str, bytes] | None = None) -> list[dict]:
    """``grader tradeoff --golds``: is the spin gold pose-limited or resolution-limited? Per asset
    set, the spin gold at 2x (``n / 2`` angles: a 2x render costs four times as much) and at 0.5x
    (``n`` angles), the SSIM window and high-pass scaled with the render, against the 1x gold at
    ``n`` angles: mean and max difference in points, and Spearman's rank correlation over the
    submissions (default: the calibration set and the generated variants). Rows ``{"assets",
    "scale", "angles", "mean_err", "max_err", "worst", "spearman"}``."""
    from scipy.stats import spearmanr  # only this study needs scipy

    subs = subs or tradeoff.submissions(a)
    rows = []
    for assets in asset_sets:
        kind = resolve(assets).kind
        echo(f"  {kind}: the 1x spin gold ({n} angles) ...")
        base = spin_gold(a, case_matrix(a, subs, n, assets))
        for scale, angles in ((2.0, max(1, n // 2)), (0.5, n)):
            echo(f"  {kind}: the {scale:g}x spin gold ({angles} angles) ...")
            other = spin_gold(a, case_matrix(a, subs, angles, assets, scale=scale))
            keys = sorted(base)
            rho = float(spearmanr([base[k] for k in keys], [other[k] for k in keys]).statistic)
            rows.append({"assets": kind, "scale": scale, "angles": angles, **errors(other, base), "spearman": rho})
    return rows


def _side_by_side(ms: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    return {k: np.concatenate([m[k] for m in ms], axis=1) for k in ms[0]}
