"""The rules of a course term, as data and arithmetic: a schedule, late penalties (Canvas's
LatePolicy), extensions, overrides, and which submission counts. No storage, no clock of its
own: callers pass the times."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from datetime import datetime
from typing import Literal

INTERVAL_S = {"hour": 3600, "day": 86400}


@dataclass(frozen=True)
class Schedule:
    """One assignment's term. ``due`` None: never late; ``opens``/``close`` None: open from the
    start / until for ever. The penalty is ``late_penalty`` percent of max_score per started
    ``per`` interval after ``due``, never taking a grade below ``late_floor`` percent of max_score
    (nor raising one). The order of its times is not checked here (:mod:`grader.course.changes`
    refuses a change that puts them out of order), so that reading a stored or combined schedule
    never raises; every rule below is total in any order."""

    due: datetime | None = None
    opens: datetime | None = None
    close: datetime | None = None
    late_penalty: float = 0.0  # percent of max_score per started interval
    per: Literal["hour", "day"] = "day"
    late_floor: float = 0.0  # percent of max_score
    counts: Literal["latest", "best"] = "latest"

    def __post_init__(self) -> None:
        if self.per not in INTERVAL_S:
            raise ValueError(f"per must be hour or day, not {self.per!r}")
        if self.counts not in ("latest", "best"):
            raise ValueError(f"counts must be latest or best, not {self.counts!r}")
        if not (0 <= self.late_penalty <= 100 and 0 <= self.late_floor <= 100):
            raise ValueError("late penalty and floor are percentages from 0 to 100")

    def extended(self, due: datetime, close: datetime | None = None) -> Schedule:
        """The schedule of a student with an extension to ``due``: their close is ``close``,
        else the later of the class's close and their due."""
        mine = close if close is not None else (max(self.close, due) if self.close else None)
        return replace(self, due=due, close=mine)


def late_seconds(schedule: Schedule, submitted: datetime) -> int:
    """Whole seconds after due (0 on time: exactly at due is on time)."""
    if schedule.due is None or submitted <= schedule.due:
        return 0
    return math.ceil((submitted - schedule.due).total_seconds())


def penalty_points(schedule: Schedule, raw: float, max_score: float, late_s: int) -> float:
    """``min(PCT x started intervals late, max(0, raw - floor))`` in points of ``max_score``:
    one second late is one interval; the floor is ``late_floor`` percent of max_score."""
    if late_s <= 0 or schedule.late_penalty <= 0:
        return 0.0
    intervals = math.ceil(late_s / INTERVAL_S[schedule.per])
    per = schedule.late_penalty / 100 * max_score
    floor = schedule.late_floor / 100 * max_score
    return round(min(per * intervals, max(0.0, raw - floor)), 2)


def state(schedule: Schedule, now: datetime) -> Literal["before", "open", "closed"]:
    """Whether uploads are taken at ``now``: before ``opens``, open, or after ``close``."""
    if schedule.opens and now < schedule.opens:
        return "before"
    if schedule.close and now > schedule.close:
        return "closed"
    return "open"


@dataclass(frozen=True)
class Graded:
    """One submission as the rules see it."""

    id: str
    submitted: datetime
    raw: float | None  # the grade (None: not graded, or no verdict yet)


@dataclass(frozen=True)
class Final:
    """A submission's standing under the rules."""

    id: str
    raw: float | None
    late_seconds: int
    penalty_points: float
    final_score: float | None


def standing(schedule: Schedule, sub: Graded, max_score: float, override: float | None = None) -> Final:
    """Raw grade, lateness, penalty and final score (an override is the final score)."""
    late = late_seconds(schedule, sub.submitted)
    penalty = penalty_points(schedule, sub.raw, max_score, late) if sub.raw is not None else 0.0
    final = override if override is not None else (None if sub.raw is None else round(sub.raw - penalty, 2))
    return Final(sub.id, sub.raw, late, penalty, final)


def counting(schedule: Schedule, subs: list[Graded], max_score: float) -> Final | None:
    """The submission that counts: ``latest`` the last submitted before close, ``best`` the one
    with the highest grade after penalties (the earliest of equals); None without one."""
    eligible = [s for s in subs if schedule.close is None or s.submitted <= schedule.close]
    if not eligible:
        return None
    ranked = [standing(schedule, s, max_score) for s in sorted(eligible, key=lambda s: s.submitted)]
    if schedule.counts == "latest":
        return ranked[-1]
    graded = [f for f in ranked if f.final_score is not None]
    return max(graded, key=lambda f: f.final_score, default=ranked[-1])  # type: ignore[arg-type, return-value]
