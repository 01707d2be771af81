"""The class report: one self-contained HTML file (inline CSS, images and a few lines of sort
script), in the course's language, from ``templates/report.html``.

Python gathers what the report says (counts, the histogram's bars, the findings across the
class, each row's one-line feedback) and the template lays it out; the words are the template's
and the catalogue's, so the report reads in Japanese for a Japanese course like everything else
a student or instructor receives."""

from __future__ import annotations

from grader.course.clock import SystemClock, show
from grader.engine.assignment import Assignment
from grader.engine.result import Status, texture_label
from grader.i18n import N_, Text, translator
from grader.instructor import templating
from grader.instructor.feedback import duplicate_groups, feedback, lateness, status_words
from grader.instructor.run import Row, Summary, texture_sets


def histogram(scores: list[float], max_score: float, bins: int = 10) -> list[dict]:
    """The score histogram's bars: where each is drawn, its range and count."""
    counts = [0] * bins
    for s in scores:
        counts[min(int(s / max_score * bins), bins - 1)] += 1
    top = max(counts) or 1
    w, h, pad = 32, 120, 20
    bars = []
    for i, c in enumerate(counts):
        bh = c / top * h
        lo = i * max_score / bins
        bars.append({"x": pad + i * w, "y": f"{pad + h - bh:.1f}", "width": w - 4, "height": f"{bh:.1f}", "count": c,
                     "low": f"{lo:g}", "high": f"{lo + max_score / bins:g}", "mid": pad + i * w + w / 2,
                     "label_y": pad + h + 14, "count_y": f"{pad + h - bh - 3:.1f}"})
    return bars


def mistakes(graded: list[Row], lang: str | None) -> list[dict]:
    """What the lecture should revisit: how many graded entries show each finding, most first,
    with what it means (a known mistake's hint; else the first message of that kind)."""
    counts: dict[str, int] = {}
    meaning: dict[str, str] = {}
    for row in graded:
        for f in {f.tag: f for f in row.result.findings}.values():  # type: ignore[union-attr]
            counts[f.tag] = counts.get(f.tag, 0) + 1
            meaning.setdefault(f.tag, f.localized_message(lang))
    top = max(counts.values(), default=1)
    return [{"tag": tag, "n": n, "bar": f"{160 * n / top:.1f}", "meaning": meaning[tag]}
            for tag, n in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))]


def _row(row: Row, lang: str | None) -> dict:
    r = row.result
    return {"key": row.key, "identifier": row.entry.identifier, "name": row.entry.full_name,
            "score": "" if r is None else f"{row.entry.final_score(r):g}", "sort": row.entry.final_score(r) if r else -1,
            "late": lateness(row.entry, lang) or "",
            "status": status_words(r, lang) if r else translator(lang)(N_("not graded")),
            "ok": bool(r and r.status == Status.graded), "flags": " ".join(r.flags) if r else "",
            "findings": " ".join(f.tag for f in r.findings) if r else "", "thumbnail": row.thumbnail,
            "feedback": feedback(r, row.entry, lang) if r else ""}


def render_html(summary: Summary, a: Assignment, lang: str | None = None) -> str:
    """The report of a graded run, in ``lang`` (English without one)."""
    rows, graded = summary.rows, summary.graded()
    _ = translator(lang)
    sets = texture_sets([r.result for r in rows if r.result])
    median = summary.median()

    def listing(statuses: set[str]) -> list[dict]:
        return [_row(row, lang) for row in rows if row.result and row.result.status.value in statuses]

    same_source, same_render = duplicate_groups(rows)
    return templating.render(
        "report.html", lang, assignment=a.name, summary=summary, max_score=f"{a.spec.assignment.max_score:g}",
        median="" if median is None else f"{median:g}", graded=len(graded), errors=len(summary.errors()),
        textures=[{"label": _(texture_label(kind)), "set": ts, "n": n} for (kind, ts), n in sets.items()],
        when=show(SystemClock().now(), summary.zone), bars=histogram(summary.final_scores(), a.spec.assignment.max_score),
        mistakes=mistakes(graded, lang), rows=[_row(row, lang) for row in rows],
        compile_errors=listing({"compile_error", "link_error"}), timeouts=listing({"timeout", "crashed"}),
        rejected=listing({"rejected"}), same_source=[[_row(r, lang) for r in g] for g in same_source],
        same_render=[[_row(r, lang) for r in g] for g in same_render],
        unmatched_entries=summary.worksheet.unmatched_entries if summary.worksheet else [], ws=summary.worksheet,
        late_policy=late_policy(summary, lang))


def late_policy(summary: Summary, lang: str | None) -> str:
    """The run's late policy in a sentence (``bulk --due``), or "" without one."""
    s = summary.schedule
    if s is None:
        return ""
    per = translator(lang)(N_("day") if s.per == "day" else N_("hour"))
    return Text(N_("Due %(due)s: %(pct)s%% of the points off per started %(per)s late, never below %(floor)s%%; the "
                   "scores are after the penalty."),
                {"due": show(s.due, summary.zone), "pct": f"{s.late_penalty:g}", "per": per,
                 "floor": f"{s.late_floor:g}"}).render(lang)
