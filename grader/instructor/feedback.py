"""What a student and an instructor read about one graded entry: the one-line feedback that
goes into grades.csv, the Moodle worksheet and Gradescope, and the groups of entries that look
copied (same normalised source, or the same render from different sources)."""

from __future__ import annotations

import hashlib
import re
from collections import defaultdict
from typing import TYPE_CHECKING

from grader.engine import intake
from grader.engine.result import Result, Status
from grader.instructor.lms import moodle

if TYPE_CHECKING:  # bulk imports this module: the type only, never at run time
    from grader.instructor.bulk import Row


def feedback(result: Result, entry: moodle.Entry) -> str:
    """One line a student can act on."""
    notes = "; ".join(entry.notes)
    tail = f" ({notes})" if notes else ""
    if result.status == Status.graded:
        weak = [c.name for c in result.cases if c.score < 0.9 and c.visible]
        weak_hidden = sum(1 for c in result.cases if c.score < 0.9 and not c.visible)
        if weak_hidden:  # hidden cases are counted, never named
            weak.append(f"{weak_hidden} hidden case{'s' if weak_hidden > 1 else ''}")
        parts = [f"{result.score:g}/{result.max_score:g}"]
        if weak:
            parts.append("differs from the reference in: " + ", ".join(weak))
        if "nonfinite" in result.flags:
            parts.append("some pixels are NaN/Inf")
        if "empty_render" in result.flags:
            parts.append("nothing was drawn")
        return "; ".join(parts) + tail
    if result.diagnostics:
        d = result.diagnostics[0]
        where = f"line {d.line}: " if d.line else ""
        return f"{result.status.value.replace('_', ' ')}: {where}{d.message}{tail}"
    return f"{result.status.value}: {result.message}{tail}"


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
    same_source = [g for g in by_source.values() if len(g) > 1]
    source_of = {id(r): k for k, g in by_source.items() for r in g}
    same_render = [g for g in by_render.values() if len({source_of.get(id(r)) for r in g}) > 1]
    return same_source, same_render
