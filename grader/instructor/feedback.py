"""What a student and an instructor read about one graded entry: the one-line feedback that
goes into grades.csv, the longer summary for Moodle's "Feedback comments" and Gradescope (score,
each visible case, hints), the student's own feedback page (Moodle's feedback files), and the
groups of entries that look copied (same normalised source, or the same render from different
sources). Hidden cases are counted and scored, never named."""

from __future__ import annotations

import hashlib
import html
import re
from collections import defaultdict

from grader.course import wording
from grader.engine import intake
from grader.engine.result import Result, Status, feedback_clauses, flag_text
from grader.engine.result import status_words as result_status_words
from grader.i18n import N_, Text, translator
from grader.instructor import templating
from grader.instructor.run import Entry, Row
from grader.instructor.source_view import source_lines

WEAK = 0.9  # where a result has no per-case points (ramp = "mean"): a case matched below this "differs from the reference"

def status_words(result: Result, lang: str | None = None) -> str:
    """The result's verdict in words (:func:`grader.engine.result.status_words`)."""
    return result_status_words(result.status.value, lang)


def feedback(result: Result, entry: Entry, lang: str | None = None, *, finding: bool = True, score: bool = True) -> str:
    """One line a student can act on, in ``lang`` (English without one): grades.csv's
    ``feedback`` and the report's. ``finding``: end with the most telling finding (the
    gradebook's summary lists every finding on lines of their own, so it leaves it out).
    ``score``: lead with the score (a worksheet comment sits beside the grade: it does not)."""
    _ = translator(lang)
    result = result.localized(lang)
    tail = f" ({_(N_('; ')).join(n.render(lang) for n in entry.notes)})" if entry.notes else ""
    if result.status == Status.graded:
        weak = [c.name for c in result.cases if c.short(WEAK) and c.visible]
        weak_hidden = sum(1 for c in result.cases if c.short(WEAK) and not c.visible)
        if weak_hidden:  # hidden cases are counted, never named
            weak.append(_(N_("1 hidden case")) if weak_hidden == 1 else _(N_("%(n)s hidden cases")) % {"n": weak_hidden})
        parts = [f"{entry.final_score(result):g}/{result.max_score:g}"] if score else []
        if lateness(entry, lang):
            parts.append(lateness(entry, lang))
        if weak:
            parts.append(_(N_("differs from the reference in: %(cases)s")) % {"cases": ", ".join(weak)})
        parts += feedback_clauses(result.flags, lang)
        if finding and result.findings:  # the most telling finding (a known mistake comes first)
            parts.append(result.findings[0].message)
        return (_(N_("; ")).join(parts) + tail).strip()
    if entry.data is None and entry.problem:
        return _(N_("not graded: %(why)s")) % {"why": entry.problem.render(lang)} + tail
    late = f" ({lateness(entry, lang)})" if lateness(entry, lang) else ""
    if result.diagnostics:
        return f"{status_words(result, lang)}: {result.diagnostics[0].located(lang)}{late}{tail}"
    return f"{status_words(result, lang)}: {result.message}{late}{tail}"


def lateness(entry: Entry, lang: str | None = None) -> str | None:
    """How late the entry was and what it cost (``bulk --due``), in ``lang``; None when on time
    or without a schedule. The same wording as the service's pages (:mod:`grader.course.wording`)."""
    late = entry.late
    if late is None or late.late_seconds <= 0:
        return None
    if late.penalty_points:
        return Text(N_("%(late)s: %(points)s points off, %(raw)s before the penalty"),
                    {"late": wording.late(late.late_seconds), "points": f"{late.penalty_points:g}",
                     "raw": f"{late.raw or 0:g}"}).render(lang)
    return Text(N_("%(late)s (no points off)"), {"late": wording.late(late.late_seconds)}).render(lang)


def unusable(result: Result, entry: Entry, lang: str | None = None) -> str | None:
    """Why this entry deserves no grade at all (left blank in the gradebook, with this as the
    comment), or None when its result is a verdict on the shader (a compile error or an endless
    loop earns its 0). Nothing gradable was found, the file is not a shader the grader could
    read (binary, too big, hostile), or the grader itself failed on it."""
    _ = translator(lang)
    if entry.data is None:
        return entry.problem.render(lang) if entry.problem else _(N_("nothing to grade was submitted"))
    if result.status == Status.rejected:
        return _(N_("your file %(file)s could not be graded: %(why)s")) % {
            "file": entry.chosen, "why": result.localized(lang).message}
    if result.status == Status.crashed:
        return _(N_("the grader failed while grading this submission; your teacher will grade it by hand"))
    return None


def case_lines(result: Result, lang: str | None = None) -> list[str]:
    """A line per visible case (what it earned of its worth, its match and SSIM), then the hidden
    cases counted in one line (how many match, and their points in one sum)."""
    _ = translator(lang)
    lines, worth = [], result.worths()
    for c, of in zip(result.cases, worth):
        if c.visible:
            match = _(N_("match %(match)s")) % {"match": f"{c.score * 100:.0f}%"}
            ssim = f", SSIM {c.ssim:.4f}" if c.ssim is not None else ""
            if c.points is not None:  # each case ramped on its own: what it earned of its worth
                pts = _(N_("%(points)s of %(worth)s points")) % {"points": f"{c.points:g}", "worth": f"{of:g}"}
                lines.append(f"{c.name}: {pts} ({match}{ssim})")
            else:
                lines.append(f"{c.name}: {match}{ssim}")
    hidden = [(c, of) for c, of in zip(result.cases, worth) if not c.visible]
    if hidden:
        ok = sum(not c.short(WEAK) for c, _of in hidden)
        line = _(N_("hidden cases: %(ok)d of %(n)d match the reference")) % {"ok": ok, "n": len(hidden)}
        if all(c.points is not None for c, _of in hidden):  # where the rest of the grade went, in one sum
            got = round(sum(c.points for c, _of in hidden), 2)  # type: ignore[misc]
            line += _(N_(", %(points)s of %(worth)s points")) % {"points": f"{got:g}",
                                                                 "worth": f"{round(sum(of for _c, of in hidden), 2):g}"}
        lines.append(line)
    return lines


def feedback_lines(result: Result, entry: Entry, *, max_diagnostics: int = 10, zero: bool = False,
                   lang: str | None = None, score: bool = True) -> list[str]:
    """The summary a student reads in the gradebook, in ``lang``: the score line, each visible
    case, hidden cases counted, hints for the render's flags, every finding once, the compiler's
    messages with line numbers. ``zero``: an unusable submission was given 0
    (``--missing-as-zero``), not left ungraded."""
    _ = translator(lang)
    why = unusable(result, entry, lang)
    if why is not None:
        return [(_(N_("0 points: %(why)s.")) if zero else _(N_("No grade: %(why)s."))) % {"why": why}]
    result = result.localized(lang)
    if result.status != Status.graded and result.diagnostics:  # the status, then every message once
        lines = [status_words(result, lang) + (f" ({_(N_('; ')).join(n.render(lang) for n in entry.notes)})" if entry.notes else "")]
        lines += [x for x in (lateness(entry, lang),) if x]
    else:  # without the score, a line only where there is something to say (lateness, cases, notes)
        lines = [x for x in (feedback(result, entry, lang, finding=False, score=score),) if x or score]
    if result.status == Status.graded:
        lines += case_lines(result, lang)
        lines += [flag_text(f, lang) for f in result.flags if flag_text(f) != f"flag: {f}"]
        lines += [f.message for f in result.findings]
    else:
        diags = result.diagnostics[:max_diagnostics]
        lines += [line for d in diags for line in diagnostic_lines(d, lang)]
        if len(result.diagnostics) > len(diags):
            lines.append(_(N_("… and %(n)d more")) % {"n": len(result.diagnostics) - len(diags)})
    return lines


def diagnostic_lines(d, lang: str | None = None) -> list[str]:
    """A diagnostic as the compiler said it, then our explanation of it (indented, in ``lang``) where there is one."""
    explanation = d.explain(lang) if d.explanation else None
    return [f"{translator(lang)(d.severity)} {d.located(lang)}"] + ([f"  {explanation}"] if explanation else [])


def feedback_html(result: Result, entry: Entry, *, grade: str | None = None, zero: bool = False,
                  lang: str | None = None) -> str:
    """:func:`feedback_lines` as the HTML that Moodle's comments editor stores (FORMAT_HTML):
    text escaped, one paragraph per line. The comment sits beside the worksheet's Grade, so it
    does not say the grade again (docs/GLOSSARY.md): neither the score nor ``grade`` (the
    gradebook's "8.50 / 10.00", kept in the signature for the feedback page's callers)."""
    lines = feedback_lines(result, entry, zero=zero, lang=lang, score=False)
    # quotes stay as they are (Moodle's editor stores them so): only <, > and & are escaped
    return "".join(f"<p>{html.escape(line, quote=False)}</p>" for line in lines)


def feedback_page(result: Result, entry: Entry, *, title: str, grade: str | None = None,
                  pictures: dict[str, dict[str, bytes]] | None = None, lang: str | None = None) -> str:
    """A student's feedback page, one self-contained HTML file (inline CSS and pictures) that
    reads on a phone, in ``lang``: the grade, the summary, each visible case with the student's
    render, the reference and the difference at the result page's size, the student's source with
    each diagnostic's line marked and its message and explanation beside it, as the service's
    result page shows it (:mod:`grader.instructor.source_view`), and each message once: those
    with no line of the source to sit on in a list of their own (templates/feedback.html)."""
    _ = translator(lang)
    why = unusable(result, entry, lang)
    shown = result.localized(lang)
    cases = []
    for c, of in zip(shown.cases, shown.worths()):
        if c.visible:
            pts = _(N_("%(points)s of %(worth)s points")) % {"points": f"{c.points:g}", "worth": f"{of:g}"} \
                if c.points is not None else ""
            cases.append({"name": c.name, "match": f"{c.score * 100:.0f}%", "points": pts,
                          "ssim": f"{c.ssim:.4f}" if c.ssim is not None else "", "pictures": (pictures or {}).get(c.name, {})})
    if why is not None:
        summary = []
    elif result.status == Status.graded:  # the cases have their own sections; the score line leads the page
        names = {c.name + ":" for c in result.cases}
        summary = [line for line in feedback_lines(result, entry, lang=lang)[1:] if not any(line.startswith(n) for n in names)]
    else:  # the compiler's messages are the source's and the list's, not the summary's
        summary = [x for x in (lateness(entry, lang),) if x]
    lines = source_lines(entry.data, shown.diagnostics) if entry.data and why is None else []
    placed = {id(d) for ln in lines for d in ln.diagnostics}
    return templating.render("feedback.html", lang, title=title, why=why, grade=grade, result=shown,
                             score=f"{entry.final_score(result):g} / {result.max_score:g}", status=status_words(result, lang),
                             summary=summary, cases=cases, lines=lines,
                             messages=[d for d in shown.diagnostics if id(d) not in placed],
                             notes=_(N_("; ")).join(n.render(lang) for n in entry.notes))


def normalized_source(data: bytes) -> str | None:
    """Source without comments and white space, for spotting copies; None for non-text."""
    try:
        src = intake.decode(data, precheck=False)
    except intake.Rejected:
        return None
    return re.sub(r"\s+", "", intake.strip_comments(src.text))


def duplicate_groups(rows: list[Row]) -> tuple[list[list[Row]], list[list[Row]]]:
    """Groups with the same normalised source, and groups with identical renders but different sources."""
    by_source: dict[str, list[Row]] = defaultdict(list)
    by_render: dict[str, list[Row]] = defaultdict(list)
    for row in rows:
        if row.entry.data is None:
            continue
        norm = normalized_source(row.entry.data)
        if norm:
            by_source[hashlib.sha256(norm.encode()).hexdigest()].append(row)
        r = row.result
        # identical to the reference is what everyone should get: not a sign of copying
        if r is not None and r.render_sha256 and not (r.cases and all(c.identical for c in r.cases)):
            by_render[r.render_sha256].append(row)
    # one group's members share its files (Moodle before 4.1 gives every member a copy): not copies
    same_source = [g for g in by_source.values() if len(g) > 1 and not (g[0].entry.group and all(r.entry.group == g[0].entry.group for r in g))]
    source_of = {id(r): k for k, g in by_source.items() for r in g}
    same_render = [g for g in by_render.values() if len({source_of.get(id(r)) for r in g}) > 1]
    return same_source, same_render
