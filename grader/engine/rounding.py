"""Splitting points into parts that add up, shown to 0.01: each case's worth of the assignment's
points, each case's part of a grade. Pure numpy, so that a result's breakdown can be shown by the
service without the metrics' image libraries."""

from __future__ import annotations

import numpy as np


def steps(exact: np.ndarray, total_steps: int, cap: np.ndarray | None = None) -> np.ndarray | None:
    """Whole steps near ``exact`` adding up to ``total_steps``, each between 0 and its ``cap``
    (largest remainder): each part rounded down, then the leftover steps one at a time to the
    parts still below their cap, non-zero parts before zero ones and among those the part that
    lost most to rounding; steps too many are taken back one at a time from the non-zero parts
    that lost least. None when no such parts exist."""
    cap = np.full(exact.shape, np.inf) if cap is None else cap
    out = np.minimum(np.floor(exact + 1e-9), cap)
    left = int(round(total_steps - out.sum()))
    for _ in range(abs(left)):
        lost = exact - out  # in [0, 1) until a step is added or taken
        if left > 0:
            room = out < cap
            pick = np.where(room, 2.0 * (exact > 0) + lost, -np.inf)
        else:
            room = out > 0
            pick = np.where(room, -lost, -np.inf)
        if not room.any():
            return None
        out[int(np.argmax(pick))] += 1 if left > 0 else -1
    return out


def shares(weights: list[float], total: float, *, decimals: int = 2) -> list[float]:
    """``total`` split in proportion to ``weights``, each part rounded to ``decimals`` so that the
    parts add up to ``total`` rounded alike (largest remainder: the parts that lost most to
    rounding down get the leftover steps), so a breakdown shown to a student sums to its total."""
    if not len(weights):
        return []
    step = 10.0 ** -decimals
    w = np.nan_to_num(np.asarray(weights, dtype=np.float64), nan=0.0)
    exact = w / w.sum() * total / step if w.size and w.sum() > 0 else np.zeros_like(w)
    parts = steps(exact, int(round(total / step)))
    assert parts is not None  # without a cap the steps always add up
    return [round(float(v) * step, decimals) for v in parts]
