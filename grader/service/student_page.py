"""What the student's pages show beside the score, as data for the templates: the colour a score
earns, the term (their own deadline with its time zone, this submission's lateness, penalty and
final score, an instructor's override, which submission counts), the numbers that "how this is
graded" explains, and the history with the counting submission marked.

Why a module of its own: the page must say the same things the grades export decides, so it
reads :func:`grader.course.term.standing` (the one place that decides which grade counts) and
adds no rule of its own; and pages.py stays the routes."""

from __future__ import annotations

from dataclasses import dataclass

from grader.course import term, wording
from grader.course.clock import from_epoch, show
from grader.engine.assignment import Assignment
from grader.engine.result import Result
from grader.service.catalogue import Catalogue
from grader.service.store import Store, Submission, User
from grader.settings import Settings

GOOD, FAIR = 0.8, 0.5  # shares of the maximum: green at or above GOOD, amber at or above FAIR, else red


def score_class(score: float | None, max_score: float, graded: bool) -> str:
    """The CSS class of a verdict: by the score, never by the status (a "graded" 0/100 is red)."""
    if not graded or score is None or max_score <= 0:
        return "poor"
    share = score / max_score
    return "good" if share >= GOOD else "fair" if share >= FAIR else "poor"


def _mine(store: Store, user: User, sub: Submission) -> list[Submission]:
    """The submission's student's submissions of its assignment (an instructor may look at anyone's)."""
    if not user.is_instructor:
        return store.for_user(user, sub.assignment, limit=10_000)
    return [s for s in store.for_assignment(sub.assignment) if s.student_id == sub.student_id]


@dataclass
class Rule:
    """The schedule as the page states it (times already in the course's zone)."""

    due: str
    opens: str
    close: str
    penalty: float
    per: str
    floor: float
    counts: str
    extended: bool


def rule_of(standing: term.Standing, zone: str) -> Rule | None:
    s = standing.schedule
    if s is None:
        return None
    return Rule(show(s.due, zone), show(s.opens, zone), show(s.close, zone), s.late_penalty, s.per, s.late_floor, s.counts,
                standing.extension is not None)


def term_info(store: Store, settings: Settings, user: User, sub: Submission, max_score: float) -> dict:
    """This submission under the course's rules: the student's schedule, its own final, whether
    it counts (else which one does), and the override."""
    standing = term.standing(store, sub.student_id, sub.assignment, _mine(store, user, sub), max_score)
    final = standing.finals.get(sub.id)
    counting = standing.counting
    return {"rule": rule_of(standing, settings.timezone), "final": final,
            "late": wording.late(final.late_seconds) if final and final.late_seconds else None,
            "counts": standing.counting_id == sub.id, "counting": counting,
            "counting_when": show(from_epoch(counting.created_at), settings.timezone) if counting else "",
            "override": standing.override, "grade": standing.final_score, "zone": settings.timezone}


def grading_info(spec: Assignment | None, result: Result | None) -> dict:
    """The numbers "how this is graded" names: how many cases are hidden, the low percentile,
    the ramp's ends and the relief credit (the spec's own values, so the text never drifts)."""
    if spec is None:
        return {}
    cases = spec.spec.cases
    return {"hidden": sum(1 for c in cases if not c.visible), "visible": sum(1 for c in cases if c.visible),
            "percentile": f"{spec.spec.scoring.ssim_percentile:g}", "zero_at": f"{spec.spec.grading.zero_at:g}",
            "full_at": f"{spec.spec.grading.full_at:g}", "relief_credit": f"{spec.spec.scoring.relief_credit * 100:g}",
            "max_score": f"{result.max_score if result else spec.spec.assignment.max_score:g}"}


def spec_of(catalogue: Catalogue, name: str) -> Assignment | None:
    try:
        return catalogue.load(name)
    except Exception:  # a spec that does not load: the page shows the result without its explanation
        return None


def history(store: Store, settings: Settings, catalogue: Catalogue, user: User) -> list[dict]:
    """The student's submissions, newest first, each with its time in the course's zone, the
    colour of its score, and whether it is the one that counts for its assignment."""
    subs = store.for_user(user)
    counting: set[str] = set()
    for name in sorted({s.assignment for s in subs}):
        spec = spec_of(catalogue, name)
        max_score = spec.spec.assignment.max_score if spec else 100.0
        standing = term.standing(store, user.student_id, name, [s for s in subs if s.assignment == name], max_score)
        if standing.counting_id:
            counting.add(standing.counting_id)
    rows = []
    for s in subs:
        spec = spec_of(catalogue, s.assignment)
        max_score = spec.spec.assignment.max_score if spec else 100.0
        rows.append({"id": s.id, "assignment": s.assignment, "filename": s.filename, "status": s.status, "state": s.state,
                     "created": show(from_epoch(s.created_at), settings.timezone), "counts": s.id in counting,
                     "score_text": "" if s.score is None else f"{s.score:g}",
                     "cls": score_class(s.score, max_score, s.status == "graded") if s.state == "done" else ""})
    return rows


def deadline(store: Store, settings: Settings, user: User, assignment: str) -> Rule | None:
    """The student's own schedule for ``assignment`` (their extension's, if any), for the upload form."""
    schedule = term.schedule_for(store, user.student_id, assignment)
    if schedule is None:
        return None
    return Rule(show(schedule.due, settings.timezone), show(schedule.opens, settings.timezone),
                show(schedule.close, settings.timezone), schedule.late_penalty, schedule.per, schedule.late_floor,
                schedule.counts, store.extension(user.student_id, assignment) is not None)
