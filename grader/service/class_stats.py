"""The class table's statistics and notes, as report.html has them for a bulk run: the median of
the final grades (the standings' own, after penalties and overrides), the histogram of those
grades, the findings most common among the counting submissions (what the lecture should
revisit), and each extension's reason (from the audit entry that granted it).

Why a module of its own: instructor_views formats one row; these read the whole class, and
reuse the report's histogram (:func:`grader.instructor.report.histogram`) so both look alike."""

from __future__ import annotations

import statistics

from grader.course.store import AuditEntry
from grader.course.term import Standing
from grader.engine.result import Result
from grader.instructor.report import histogram


def extension_reasons(entries: list[AuditEntry]) -> dict[str, str]:
    """Each student's extension's reason: that of the latest entry granting it (oldest first in)."""
    reasons: dict[str, str] = {}
    for e in entries:
        if e.what == "extension" and e.student_id:
            if e.new is None:
                reasons.pop(e.student_id, None)
            else:
                reasons[e.student_id] = e.reason
    return reasons


def _findings(st: Standing, lang: str | None) -> set[tuple[str, str]]:
    """The counting submission's findings, once each: (tag, its message in ``lang``)."""
    sub = st.counting
    text = getattr(sub, "result_json", None) if sub is not None else None
    if not text:
        return set()
    try:
        result = Result.model_validate_json(text)
    except ValueError:  # a result an older version stored in another form: no findings from it
        return set()
    return {(f.tag, f.localized_message(lang)) for f in result.findings}


def class_stats(standings: list[Standing], max_score: float, lang: str | None) -> dict:
    """The median of the final grades, their histogram, and the findings by how many counting
    submissions show them (most first, each with the first message of that kind)."""
    finals = [st.final_score for st in standings if st.final_score is not None]
    counts: dict[str, int] = {}
    meaning: dict[str, str] = {}
    for st in standings:
        for tag, message in sorted(_findings(st, lang)):
            counts[tag] = counts.get(tag, 0) + 1
            meaning.setdefault(tag, message)
    top = max(counts.values(), default=1)
    mistakes = [{"tag": tag, "n": n, "bar": f"{160 * n / top:.1f}", "meaning": meaning[tag]}
                for tag, n in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))]
    return {"median": f"{statistics.median(finals):g}" if finals else "", "graded": len(finals),
            "bars": histogram(finals, max_score) if finals else [], "mistakes": mistakes}
