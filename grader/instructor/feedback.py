"""What a student and an instructor read about one graded entry: the one-line feedback that
goes into grades.csv, the longer summary for Moodle's "Feedback comments" and Gradescope (score,
each visible case, hints), the student's own feedback page (Moodle's feedback files), and the
groups of entries that look copied (same normalised source, or the same render from different
sources). Hidden cases are counted and scored, never named."""

from __future__ import annotations

import base64
import hashlib
import html
import re
from collections import defaultdict

from grader.engine import intake
from grader.engine.result import FLAG_TEXT, Result, Status, feedback_clauses
from grader.instructor.run import Entry, Row

WEAK = 0.9  # where a result has no per-case points (ramp = "mean"): a case matched below this "differs from the reference"


def feedback(result: Result, entry: Entry) -> str:
    """One line a student can act on."""
    notes = "; ".join(entry.notes)
    tail = f" ({notes})" if notes else ""
    if result.status == Status.graded:
        weak = [c.name for c in result.cases if c.short(WEAK) and c.visible]
        weak_hidden = sum(1 for c in result.cases if c.short(WEAK) and not c.visible)
        if weak_hidden:  # hidden cases are counted, never named
            weak.append(f"{weak_hidden} hidden case{'s' if weak_hidden > 1 else ''}")
        parts = [f"{result.score:g}/{result.max_score:g}"]
        if weak:
            parts.append("differs from the reference in: " + ", ".join(weak))
        parts += feedback_clauses(result.flags)
        if result.findings:  # the most telling finding (a known mistake comes first)
            parts.append(result.findings[0].message)
        return "; ".join(parts) + tail
    if entry.data is None and entry.problem:
        return f"not graded: {entry.problem}{tail}"
    if result.diagnostics:
        return f"{result.status.value.replace('_', ' ')}: {result.diagnostics[0].located()}{tail}"
    return f"{result.status.value}: {result.message}{tail}"


def unusable(result: Result, entry: Entry) -> str | None:
    """Why this entry deserves no grade at all (left blank in the gradebook, with this as the
    comment), or None when its result is a verdict on the shader (a compile error or an endless
    loop earns its 0). Nothing gradable was found, the file is not a shader the grader could
    read (binary, too big, hostile), or the grader itself failed on it."""
    if entry.data is None:
        return entry.problem or "nothing to grade was submitted"
    if result.status == Status.rejected:
        return f"your file {entry.chosen} could not be graded: {result.message}"
    if result.status == Status.crashed:
        return "the grader failed while grading this submission; your teacher will grade it by hand"
    return None


def feedback_lines(result: Result, entry: Entry, *, max_diagnostics: int = 10, zero: bool = False) -> list[str]:
    """The summary a student reads in the gradebook: the score line, each visible case, hidden
    cases counted, hints for the render's flags, the compiler's messages with line numbers.
    ``zero``: an unusable submission was given 0 (``--missing-as-zero``), not left ungraded."""
    why = unusable(result, entry)
    if why is not None:
        return [f"{'0 points' if zero else 'No grade'}: {why}."]
    if result.status != Status.graded and result.diagnostics:  # the status, then every message once
        lines = [result.status.value.replace("_", " ") + (f" ({'; '.join(entry.notes)})" if entry.notes else "")]
    else:
        lines = [feedback(result, entry)]
    if result.status == Status.graded:
        worth = result.worths()
        for c, of in zip(result.cases, worth):
            if c.visible:
                ssim = f", SSIM {c.ssim:.4f}" if c.ssim is not None else ""
                if c.points is not None:  # each case ramped on its own: what it earned of its worth
                    lines.append(f"{c.name}: {c.points:g} of {of:g} points (match {c.score * 100:.0f}%{ssim})")
                else:
                    lines.append(f"{c.name}: match {c.score * 100:.0f}%{ssim}")
        hidden = [(c, of) for c, of in zip(result.cases, worth) if not c.visible]
        if hidden:
            ok = sum(not c.short(WEAK) for c, _ in hidden)
            line = f"hidden cases: {ok} of {len(hidden)} match the reference"
            if all(c.points is not None for c, _ in hidden):  # where the rest of the grade went, in one sum
                got = round(sum(c.points for c, _ in hidden), 2)
                line += f", {got:g} of {round(sum(of for _, of in hidden), 2):g} points"
            lines.append(line)
        lines += [FLAG_TEXT[f] for f in result.flags if f in FLAG_TEXT]
        lines += [f.message for f in result.findings]
    else:
        diags = result.diagnostics[:max_diagnostics]
        lines += [line for d in diags for line in _diagnostic_lines(d)]
        if len(result.diagnostics) > len(diags):
            lines.append(f"… and {len(result.diagnostics) - len(diags)} more")
    return lines


def _diagnostic_lines(d) -> list[str]:
    """A diagnostic as the compiler said it, then our explanation of it (indented) where there is one."""
    return [f"{d.severity} {d.located()}"] + ([f"  {d.explanation}"] if d.explanation else [])


def feedback_html(result: Result, entry: Entry, *, grade: str | None = None, zero: bool = False) -> str:
    """:func:`feedback_lines` as the HTML that Moodle's comments editor stores (FORMAT_HTML):
    text escaped, one paragraph per line. ``grade`` ("8.50 / 10.00") leads when the gradebook's
    scale is not the grader's."""
    lines = feedback_lines(result, entry, zero=zero)
    if grade and unusable(result, entry) is None:
        lines.insert(0, f"Grade: {grade}")
    return "".join(f"<p>{html.escape(line, quote=False)}</p>" for line in lines)


def _img(data: bytes | None, alt: str, mime: str) -> str:
    if not data:
        return ""
    return (f'<img alt="{html.escape(alt)}" src="data:{mime};base64,{base64.b64encode(data).decode()}">')


def feedback_page(result: Result, entry: Entry, *, title: str, grade: str | None = None,
                  pictures: dict[str, dict[str, bytes]] | None = None) -> str:
    """A student's feedback page, one self-contained HTML file (inline CSS and pictures): the
    grade, the summary, each visible case with the student's render, the reference and the
    difference, and the compiler's messages."""
    e = html.escape
    pictures = pictures or {}
    why = unusable(result, entry)
    out = ["<!doctype html><html><head><meta charset='utf-8'>",
           f"<title>{e(title)}</title><style>body{{font:15px/1.45 system-ui,sans-serif;margin:1.5em;color:#1d1d1f}}"
           "figure{display:inline-block;margin:.3em}img{width:220px;height:auto;border:1px solid #ccc}"
           "figcaption{font-size:12px;color:#555}pre{background:#f5f5f7;padding:.6em;white-space:pre-wrap}"
           ".bad{color:#c62828}</style></head><body>",
           f"<h1>{e(title)}</h1>"]
    if why is not None:
        out.append(f"<p class='bad'><strong>No grade:</strong> {e(why)}.</p>")
    else:
        score = f"{result.score:g} / {result.max_score:g}"
        out.append(f"<p><strong>Score: {e(grade or score)}</strong>" + (f" ({e(score)})" if grade else "")
                   + f" · {e(result.status.value.replace('_', ' '))}</p>")
        out += [f"<p>{e(line)}</p>" for line in feedback_lines(result, entry)[1:]
                if not any(line.startswith(c.name + ":") for c in result.cases)]
    for c, of in zip(result.cases, result.worths()):
        if not c.visible:
            continue
        pics = pictures.get(c.name, {})
        ssim = f" · SSIM {c.ssim:.4f}" if c.ssim is not None else ""
        pts = f" · {c.points:g} of {of:g} points" if c.points is not None else ""
        out.append(f"<section><h2>{e(c.name)}: {c.score * 100:.0f}%{pts}{ssim}</h2>")
        for kind, label in (("student", "your render"), ("reference", "reference"), ("diff", "difference")):
            data = pics.get(kind)
            if data:
                mime = "image/png" if data[:4] == b"\x89PNG" else "image/jpeg"
                out.append(f"<figure>{_img(data, label, mime)}<figcaption>{label}</figcaption></figure>")
        out.append("</section>")
    if result.diagnostics:
        out.append("<h2>Compiler messages</h2><pre>" + e("\n".join(line for d in result.diagnostics for line in _diagnostic_lines(d)))
                   + "</pre>")
    if entry.notes:
        out.append("<p>" + e("; ".join(entry.notes)) + "</p>")
    out.append("</body></html>")
    return "\n".join(out)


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
