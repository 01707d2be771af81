"""The class report: one self-contained HTML file (inline CSS, images and a few lines of sort script)."""

from __future__ import annotations

import base64
import html
import time

from grader.engine.assignment import Assignment
from grader.engine.result import Status
from grader.instructor.feedback import duplicate_groups, feedback
from grader.instructor.run import Row, Summary

_CSS = """
body { font: 14px/1.4 system-ui, sans-serif; margin: 1.5em; color: #1d1d1f; }
h1 { margin-bottom: .2em; } .meta { color: #555; }
table { border-collapse: collapse; margin: 1em 0; } th, td { padding: .3em .6em; border-bottom: 1px solid #ddd; text-align: left; vertical-align: middle; }
th { cursor: pointer; background: #f3f3f6; position: sticky; top: 0; } th:hover { background: #e6e6ee; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
img.thumb { width: 80px; height: 80px; object-fit: contain; background: #fff; border: 1px solid #ddd; }
.bad { color: #c62828; } .ok { color: #1b7f2a; } .warn { color: #a15c00; }
section { margin: 1.5em 0; } .group { margin: .3em 0; }
"""

_SORT = """
document.querySelectorAll('table.sortable th').forEach((th, i) => th.addEventListener('click', () => {
  const table = th.closest('table'), body = table.tBodies[0], rows = Array.from(body.rows);
  const asc = th.dataset.dir !== 'asc'; th.dataset.dir = asc ? 'asc' : 'desc';
  const key = r => { const c = r.cells[i]; const v = c.dataset.sort ?? c.textContent.trim(); const n = parseFloat(v); return isNaN(n) ? v.toLowerCase() : n; };
  rows.sort((a, b) => { const x = key(a), y = key(b); return (x < y ? -1 : x > y ? 1 : 0) * (asc ? 1 : -1); });
  rows.forEach(r => body.appendChild(r));
}));
"""


def _img(data: bytes | None, alt: str) -> str:
    if not data:
        return ""
    return f'<img class="thumb" alt="{html.escape(alt)}" src="data:image/jpeg;base64,{base64.b64encode(data).decode()}">'


def _histogram(scores: list[float], max_score: float, bins: int = 10) -> str:
    counts = [0] * bins
    for s in scores:
        counts[min(int(s / max_score * bins), bins - 1)] += 1
    top = max(counts) or 1
    w, h, pad = 32, 120, 20
    bars = []
    for i, c in enumerate(counts):
        bh = c / top * h
        x = pad + i * w
        lo = i * max_score / bins
        bars.append(f'<rect x="{x + 2}" y="{pad + h - bh:.1f}" width="{w - 4}" height="{bh:.1f}" fill="#5b6ee1"><title>{lo:g}–{lo + max_score / bins:g}: {c}</title></rect>'
                    f'<text x="{x + w / 2}" y="{pad + h + 14}" font-size="10" text-anchor="middle">{lo:g}</text>'
                    f'<text x="{x + w / 2}" y="{pad + h - bh - 3:.1f}" font-size="10" text-anchor="middle">{c or ""}</text>')
    return (f'<svg id="histogram" width="{2 * pad + bins * w}" height="{2 * pad + h}" role="img" aria-label="score histogram">'
            + "".join(bars) + "</svg>")


def _mistakes(graded: list[Row], a: Assignment) -> str:
    """What the lecture should revisit: how many graded entries show each finding, most first,
    with what it means (a known mistake's hint; else the first message of that kind)."""
    e = html.escape
    counts: dict[str, int] = {}
    meaning: dict[str, str] = {}
    for row in graded:
        for f in {f.tag: f for f in row.result.findings}.values():
            counts[f.tag] = counts.get(f.tag, 0) + 1
            meaning.setdefault(f.tag, f.message)
    if not counts:
        return "<section id='findings'><h2>Mistakes across the class</h2><p>No findings.</p></section>"
    top = max(counts.values())
    out = ["<section id='findings'><h2>Mistakes across the class</h2>",
           f"<p class='meta'>Entries (of {len(graded)} graded) whose render or program shows each finding: "
           "what the lecture should revisit.</p><table id='mistakes'><thead><tr><th>finding</th><th>entries</th>"
           "<th></th><th>what it means</th></tr></thead><tbody>"]
    for tag, n in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])):
        out.append(f"<tr><td>{e(tag)}</td><td class='num'>{n}</td><td><svg width='160' height='12' role='img' "
                   f"aria-label='{n} entries'><rect width='{160 * n / top:.1f}' height='12' fill='#e1825b'/></svg></td>"
                   f"<td>{e(meaning[tag])}</td></tr>")
    out.append("</tbody></table></section>")
    return "".join(out)


def render_html(summary: Summary, a: Assignment) -> str:
    """The report of a graded run."""

    e = html.escape
    rows = summary.rows
    graded = summary.graded()
    max_score = a.spec.assignment.max_score
    assets = next((r.result.assets for r in rows if r.result), "builtin")
    median = summary.median()
    out = [f"<!doctype html><html lang='en'><head><meta charset='utf-8'><title>{e(a.name)} report</title><style>{_CSS}</style></head><body>",
           f"<h1>{e(a.name)} — class report</h1>",
           f"<p class='meta'>{len(rows)} entries · {len(graded)} graded · {len(summary.errors())} with errors · "
           f"median {'' if median is None else f'{median:g}'} / {max_score:g} · {assets} assets · "
           f"{summary.wall_s:.1f} s · {time.strftime('%Y-%m-%d %H:%M')}"
           + (" · <strong class='bad'>interrupted: partial results</strong>" if summary.interrupted else "") + "</p>",
           "<section><h2>Scores</h2>", _histogram([r.result.score for r in graded], max_score), "</section>",
           _mistakes(graded, a),
           "<section><h2>Everyone</h2><table class='sortable' id='students'><thead><tr><th>identifier</th><th>name</th>"
           "<th>score</th><th>status</th><th>flags</th><th>findings</th><th>render</th><th>reference</th><th>feedback</th></tr></thead><tbody>"]
    for row in rows:
        r = row.result
        status = r.status.value if r else "not graded"
        cls = "ok" if r and r.status == Status.graded else "bad"
        out.append(f"<tr id='row-{e(row.key)}'><td>{e(row.entry.identifier)}</td><td>{e(row.entry.full_name)}</td>"
                   f"<td class='num' data-sort='{r.score if r else -1}'>{'' if r is None else f'{r.score:g}'}</td>"
                   f"<td class='{cls}'>{e(status)}</td><td class='warn'>{e(' '.join(r.flags) if r else '')}</td>"
                   f"<td>{e(' '.join(f.tag for f in r.findings) if r else '')}</td>"
                   f"<td>{_img(row.thumbnail, 'render of ' + row.entry.full_name)}</td><td>{_img(summary.reference_thumbnail, 'reference')}</td>"
                   f"<td>{e(feedback(r, row.entry) if r else '')}</td></tr>")
    out.append("</tbody></table></section>")

    def listing(title: str, anchor: str, statuses: set[str]) -> None:
        hits = [row for row in rows if row.result and row.result.status.value in statuses]
        out.append(f"<section id='{anchor}'><h2>{title} ({len(hits)})</h2><ul>")
        for row in hits:
            out.append(f"<li>{e(row.entry.full_name)} ({e(row.entry.identifier)}): {e(feedback(row.result, row.entry))}</li>")
        out.append("</ul></section>")

    listing("Compile and link errors", "compile-errors", {"compile_error", "link_error"})
    listing("Timeouts and crashes", "timeouts", {"timeout", "crashed"})
    listing("Rejected files", "rejected", {"rejected"})
    same_source, same_render = duplicate_groups(rows)
    out.append(f"<section id='duplicates'><h2>Possible copies</h2><h3>Same source after removing comments and white space ({len(same_source)} groups)</h3>")
    for g in same_source:
        out.append("<p class='group'>" + ", ".join(f"{e(r.entry.full_name)} ({e(r.entry.identifier)})" for r in g) + "</p>")
    out.append(f"<h3>Identical renders from different sources ({len(same_render)} groups; renders equal to the reference are not listed)</h3>")
    for g in same_render:
        out.append("<p class='group'>" + ", ".join(f"{e(r.entry.full_name)} ({e(r.entry.identifier)})" for r in g) + "</p>")
    out.append("</section>")
    ws = summary.worksheet
    unmatched_entries = ws.unmatched_entries if ws else []
    if summary.skipped or summary.unmatched or unmatched_entries:
        out.append("<section id='skipped'><h2>Not used</h2><ul>")
        out += [f"<li>skipped {e(s)}</li>" for s in summary.skipped]
        out += [f"<li>worksheet row left unchanged (no submission): {e(u)}</li>" for u in summary.unmatched]
        out += [f"<li>submission with no worksheet row: {e(u)}</li>" for u in unmatched_entries]
        out.append("</ul></section>")
    if ws is not None:
        out.append(f"<section id='worksheet'><h2>Moodle worksheet</h2><p>{ws.filled} grades filled, {ws.blank} left blank "
                   f"(no usable submission; the comment says why), {ws.kept} already entered in Moodle and kept, "
                   f"{ws.overwritten} overwritten, {ws.locked} locked in Moodle.</p></section>")
    out.append(f"<script>{_SORT}</script></body></html>")
    return "\n".join(out)
