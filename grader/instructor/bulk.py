"""``grader bulk``: grade a whole class from a folder or a Moodle download, write grades and a report.

Outputs in ``OUT``: ``grades.csv``, ``json/<identifier>.json`` (the ``grader grade --json``
object of each entry), ``report.html``, optionally the filled Moodle worksheet and Gradescope
``results.json`` files. Each entry's JSON is written as soon as it is graded (atomically), so an
interrupted run leaves a consistent partial output that ``--resume`` continues.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import statistics
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

from grader.engine import assignment as assignment_mod
from grader.engine.result import Result, Status
from grader.instructor import csvsafe, report
from grader.instructor.feedback import feedback
from grader.instructor.lms import gradescope, moodle
from grader.sandbox import PoolConfig, WorkerPool


@dataclass
class Row:
    entry: moodle.Entry
    result: Result | None = None
    thumbnail: bytes | None = None
    reused: bool = False

    @property
    def key(self) -> str:
        return re.sub(r"[^\w.-]", "_", f"{self.entry.identifier}")[:100]


@dataclass
class Summary:
    rows: list[Row]
    skipped: list[str]
    unmatched: list[str] = field(default_factory=list)
    worksheet_filled: int = 0
    wall_s: float = 0.0
    interrupted: bool = False
    reference_thumbnail: bytes | None = None

    def graded(self) -> list[Row]:
        return [r for r in self.rows if r.result and r.result.status == Status.graded]

    def errors(self) -> list[Row]:
        return [r for r in self.rows if r.result and r.result.status != Status.graded]

    def median(self) -> float | None:
        scores = [r.result.score for r in self.graded()]  # type: ignore[union-attr]
        return statistics.median(scores) if scores else None

def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def _previous(out: Path) -> dict[str, Result]:
    found = {}
    for path in (out / "json").glob("*.json"):
        try:
            found[path.stem] = Result.model_validate_json(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
    return found


def _rejected(a: assignment_mod.Assignment, message: str, data: bytes | None) -> Result:
    return Result(assignment=a.name, status=Status.rejected, max_score=a.spec.assignment.max_score, message=message,
                  source_sha256=hashlib.sha256(data).hexdigest() if data is not None else "")


def run(source: Path, assignment: str, out: Path, *, jobs: int = 0, worksheet: Path | None = None,
        resume: bool = False, gradescope_out: bool = False, assets: str | None = None, timeout_s: float = 5.0,
        progress=None, broker: str | None = None) -> Summary:
    """Grade every entry of ``source`` into ``out``. ``progress(done, total)`` is called as entries finish."""
    start = time.perf_counter()
    a = assignment_mod.load(assignment)
    collected = moodle.collect(source, a.spec.assignment.student_file)
    out.mkdir(parents=True, exist_ok=True)
    (out / "json").mkdir(exist_ok=True)
    rows = [Row(e) for e in collected.entries]
    _unique_keys(rows)
    previous = _previous(out) if resume else {}
    by_sha: dict[str, list[Row]] = defaultdict(list)
    for row in rows:
        e = row.entry
        if e.data is None:
            row.result = _rejected(a, e.problem or "nothing to grade", None)
            continue
        sha = hashlib.sha256(e.data).hexdigest()
        old = previous.get(row.key)
        if old is not None and old.source_sha256 == sha:
            row.result, row.reused = old, True
            thumb = out / "thumbs" / f"{row.key}.jpg"
            row.thumbnail = thumb.read_bytes() if thumb.is_file() else None
            continue
        by_sha[sha].append(row)
    summary = Summary(rows, collected.skipped)
    todo = {sha: rs[0].entry.data for sha, rs in by_sha.items()}
    done = sum(1 for r in rows if r.result is not None)
    if progress:
        progress(done, len(rows))
    (out / "thumbs").mkdir(exist_ok=True)
    if broker:  # fan out to Celery workers (they bring their own assets configuration)
        from grader.sandbox.celery import CeleryPool

        pool = CeleryPool(broker, assignment=assignment, concurrency=max(jobs, 16), timeout_s=timeout_s)
    else:
        pool = WorkerPool(PoolConfig(assignment=assignment, assets=assets, workers=jobs, timeout_s=timeout_s))
    try:
        ref = pool.grade((a.folder / a.spec.shaders.reference).read_bytes(), thumbnail=160)
        summary.reference_thumbnail = ref.images.get("_thumbnail", {}).get("reference")
        def record(sha: str, outcome) -> int:
            thumb = outcome.images.get("_thumbnail", {}).get("student")
            for row in by_sha[sha]:  # byte-identical files share one grading: the grader is deterministic
                row.result = outcome.result.model_copy(update={"notes": outcome.result.notes + row.entry.notes})
                row.thumbnail = thumb
                _atomic_write(out / "json" / f"{row.key}.json", row.result.model_dump_json(indent=2).encode())
                if thumb:
                    _atomic_write(out / "thumbs" / f"{row.key}.jpg", thumb)
            return len(by_sha[sha])

        later = []  # no verdict (the machine starved a worker): graded again once the rest is done
        for sha, outcome in pool.grade_many(todo.items(), thumbnail=160):
            if outcome.abandoned:
                later.append(sha)
                continue
            done += record(sha, outcome)
            if progress:
                progress(done, len(rows))
        for sha in later:
            done += record(sha, pool.grade(todo[sha], thumbnail=160))
            if progress:
                progress(done, len(rows))
    except KeyboardInterrupt:
        summary.interrupted = True
    finally:
        pool.close()
        for row in rows:
            if row.result is not None and not (out / "json" / f"{row.key}.json").is_file():
                _atomic_write(out / "json" / f"{row.key}.json", row.result.model_dump_json(indent=2).encode())
        summary.wall_s = time.perf_counter() - start
        write_outputs(summary, a, out, worksheet, gradescope_out)
    return summary


def _unique_keys(rows: list[Row]) -> None:
    seen: dict[str, int] = {}
    for row in rows:
        k = row.key
        if k in seen:
            seen[k] += 1
            row.entry.identifier = f"{row.entry.identifier}-{seen[k]}"
        else:
            seen[k] = 1


def write_outputs(summary: Summary, a: assignment_mod.Assignment, out: Path, worksheet: Path | None,
                  gradescope_out: bool) -> None:

    cases = [c.name for c in a.spec.cases]
    buf = [["identifier", "full_name", "score", "max_score", "status", "flags",
            *[f"{c}_score" for c in cases], *[f"{c}_ssim" for c in cases], "feedback", "file", "source_sha256"]]
    for row in summary.rows:
        r = row.result
        if r is None:
            buf.append([row.entry.identifier, row.entry.full_name, "", f"{a.spec.assignment.max_score:g}", "not graded (interrupted)",
                        "", *[""] * (2 * len(cases)), "", row.entry.chosen or "", ""])
            continue
        by_name = {c.name: c for c in r.cases}
        buf.append([row.entry.identifier, row.entry.full_name, f"{r.score:g}", f"{r.max_score:g}", r.status.value,
                    " ".join(r.flags),
                    *[f"{by_name[c].score:.4f}" if c in by_name else "" for c in cases],
                    *[f"{by_name[c].ssim:.5f}" if c in by_name and by_name[c].ssim is not None else "" for c in cases],
                    feedback(r, row.entry), row.entry.chosen or "", r.source_sha256])
    # utf-8-sig: a BOM so that Excel reads UTF-8; csvsafe: names and feedback never run as formulas
    with (out / "grades.csv.tmp").open("w", newline="", encoding="utf-8-sig") as fh:
        csvsafe.writer(fh).writerows(buf)
    os.replace(out / "grades.csv.tmp", out / "grades.csv")
    if worksheet is not None:
        ws = moodle.read_worksheet(worksheet)
        grades = {row.entry.identifier: (row.result.score, feedback(row.result, row.entry))
                  for row in summary.rows if row.result is not None and row.entry.kind != "file"}
        summary.worksheet_filled, summary.unmatched = moodle.fill_worksheet(ws, grades)
        moodle.write_worksheet(ws, out / worksheet.name)
    if gradescope_out:
        for row in summary.rows:
            if row.result is not None:
                folder = out / "gradescope" / row.key
                folder.mkdir(parents=True, exist_ok=True)
                _atomic_write(folder / "results.json",
                              json.dumps(gradescope.results_json(row.result, feedback(row.result, row.entry)), indent=2).encode())
    _atomic_write(out / "report.html", report.render_html(summary, a).encode("utf-8"))
