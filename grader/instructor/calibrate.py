"""``grader calibrate``: grade every calibration shader and compare with its expected band."""

from __future__ import annotations

from dataclasses import dataclass

from grader.engine.assignment import Assignment
from grader.engine.result import Result
from grader.sandbox import GradingPool


@dataclass
class Row:
    file: str
    low: float
    high: float
    why: str
    result: Result

    @property
    def good(self) -> bool:
        return self.file.startswith("good/")

    @property
    def inside(self) -> bool:
        return self.result.status.value == "graded" and self.low <= self.result.score <= self.high


@dataclass
class Report:
    rows: list[Row]
    margin: float

    @property
    def gap(self) -> float | None:
        """Worst known-good score minus best known-bad score (points)."""
        good = [r.result.score for r in self.rows if r.good]
        bad = [r.result.score for r in self.rows if not r.good]
        return min(good) - max(bad) if good and bad else None

    @property
    def ok(self) -> bool:
        gap = self.gap
        return all(r.inside for r in self.rows) and (gap is None or gap >= self.margin)


def run(assignment: Assignment, pool: GradingPool) -> Report:
    """Grade ``assignment``'s calibration shaders on ``pool`` (for that assignment, whatever the
    pool's default) and compare each score with its band."""
    bands = assignment.calibration.shaders
    items = [(b, (assignment.folder / "calibration" / b.file).read_bytes()) for b in bands]
    results = {b.file: o.result for b, o in pool.grade_many(items, assignment=assignment.loaded_as)}
    rows = [Row(b.file, b.low, b.high, b.why, results[b.file]) for b in bands]
    return Report(rows, assignment.calibration.margin)
