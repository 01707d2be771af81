"""What the student's pages show beside the score, as data for the templates: the colour a score
earns, the term (their own deadline with its time zone, this submission's lateness, penalty and
final score, an instructor's override, which submission counts), the numbers that "how this is
graded" explains, and the history with the counting submission marked.

Why a module of its own: the page must say the same things the grades export decides, so it
reads :func:`grader.course.term.standing` (the one place that decides which grade counts) and
adds no rule of its own; and pages.py stays the routes."""

from __future__ import annotations

from dataclasses import dataclass

from grader.course import rules, term, wording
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
    it counts (else which one does), the override, and the headline: the grade that counts for
    this page (the override, the assignment's grade, where there is one; else this submission's
    final score after its penalty), the same number the class table and grades.csv show."""
    standing = term.standing(store.course, sub.student_id, sub.assignment, _mine(store, user, sub), max_score)
    final = standing.finals.get(sub.id)
    counting = standing.counting
    own = final.final_score if final and final.final_score is not None else None
    headline = standing.override.score if standing.override is not None else own
    return {"rule": rule_of(standing, settings.timezone), "final": final,
            "late": wording.late(final.late_seconds) if final and final.late_seconds else None,
            "counts": standing.counting_id == sub.id, "counting": counting,
            "counting_when": show(from_epoch(counting.created_at), settings.timezone) if counting else "",
            "override": standing.override, "grade": standing.final_score, "zone": settings.timezone,
            "headline": headline, "own": own,
            "headline_text": "" if headline is None else f"{headline:g} / {max_score:g}"}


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


def case_titles(spec: Assignment | None, lang: str | None) -> dict[str, str]:
    """Each case's title for students in the page's language (the spec's ``title_ja`` in
    Japanese, else its ``title``), by the case's internal name; a case without one keeps its name."""
    if spec is None:
        return {}
    return {c.name: ((c.title_ja if lang == "ja" else "") or c.title or c.name) for c in spec.spec.cases}


def spec_of(catalogue: Catalogue, name: str) -> Assignment | None:
    try:
        return catalogue.load(name)
    except Exception:  # a spec that does not load: the page shows the result without its explanation
        return None


def history(store: Store, settings: Settings, catalogue: Catalogue, user: User, lang: str | None = None) -> list[dict]:
    """The student's submissions, newest first, each with its time in the course's zone, its
    final score (after its penalty) coloured by that score, and whether it is the one that counts
    for its assignment (with the instructor's grade where one replaces it)."""
    subs = store.for_user(user)
    standings: dict[str, term.Standing] = {}
    maxima: dict[str, float] = {}
    for name in sorted({s.assignment for s in subs}):
        spec = spec_of(catalogue, name)
        maxima[name] = spec.spec.assignment.max_score if spec else 100.0
        standings[name] = term.standing(store.course, user.student_id, name, [s for s in subs if s.assignment == name],
                                        maxima[name])
    rows = []
    for s in subs:
        standing, max_score = standings[s.assignment], maxima[s.assignment]
        final = standing.finals.get(s.id)
        score = final.final_score if final and final.final_score is not None and s.state == "done" else None
        counts = standing.counting_id == s.id
        override = standing.override if counts and standing.override is not None else None
        rows.append({"id": s.id, "assignment": s.assignment, "title": title_of(catalogue, s.assignment, lang),
                     "filename": s.filename, "status": s.status, "state": s.state,
                     "created": show(from_epoch(s.created_at), settings.timezone), "counts": counts,
                     "score_text": "" if score is None else f"{score:g}", "late": bool(final and final.late_seconds),
                     "override_text": "" if override is None else f"{override.score:g}",
                     "cls": score_class(score, max_score, s.status == "graded") if s.state == "done" else ""})
    return rows


def title_of(catalogue: Catalogue, name: str, lang: str | None) -> str:
    """An assignment's title in the page's language (the spec's ``title_ja`` in Japanese)."""
    spec = spec_of(catalogue, name)
    if spec is None:
        return name
    a = spec.spec.assignment
    return (a.title_ja or a.title) if lang == "ja" else a.title


def deadline(store: Store, settings: Settings, user: User, assignment: str) -> Rule | None:
    """The student's own schedule for ``assignment`` (their extension's, if any), for the upload form."""
    schedule = term.schedule_for(store.course, user.student_id, assignment)
    if schedule is None:
        return None
    return Rule(show(schedule.due, settings.timezone), show(schedule.opens, settings.timezone),
                show(schedule.close, settings.timezone), schedule.late_penalty, schedule.per, schedule.late_floor,
                schedule.counts, store.extension(user.student_id, assignment) is not None)


@dataclass
class Outlook:
    """What an upload now would meet, for the form: the time left before the student's own due,
    or how late it would be, what the penalty would take from a full score and the most it could
    then earn; and, under "latest counts", the submission it would replace (its final score)."""

    left: object = None  # a Text: the time left before due
    late: object = None  # a Text: how late an upload now is
    penalty: str = ""
    at_most: str = ""
    replaces_when: str = ""
    replaces_score: str = ""
    replaces_id: str = ""


def outlook(store: Store, settings: Settings, user: User, assignment: str, max_score: float) -> Outlook:
    """An upload's prospects at the store's clock's now, from the same rules the grade uses
    (:func:`grader.course.rules.penalty_points` on a full score); nothing here refuses anything."""
    now = store.clock.now()
    standing = term.standing(store.course, user.student_id, assignment, store.for_user(user, assignment, limit=10_000), max_score)
    schedule = standing.schedule or rules.Schedule()
    out = Outlook()
    if schedule.due is not None and rules.state(schedule, now) == "open":
        late_s = rules.late_seconds(schedule, now)
        if late_s:
            points = rules.penalty_points(schedule, max_score, max_score, late_s)
            out.late, out.penalty, out.at_most = wording.late(late_s), f"{points:g}", f"{max_score - points:g}"
        else:
            out.left = wording.duration(int((schedule.due - now).total_seconds()))
    counting = standing.counting
    final = standing.finals.get(counting.id) if counting else None
    if schedule.counts == "latest" and counting and final and final.final_score and standing.override is None:
        out.replaces_when = show(from_epoch(counting.created_at), settings.timezone)
        out.replaces_score, out.replaces_id = f"{final.final_score:g}", counting.id
    return out
