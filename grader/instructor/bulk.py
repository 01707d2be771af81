"""``grader bulk``: grade a whole class from a folder or a Moodle download, write grades and a report.

Outputs in ``OUT``: ``grades.csv``, ``json/<identifier>.json`` (the ``grader grade --json``
object of each entry; :func:`file_key` says how an identifier becomes a file name, one per
entry whatever the names), ``thumbs/`` (the report's pictures), ``report.html``, and with a
Moodle download ``pictures/`` and ``<assignment>-moodle-feedback.zip`` (Moodle's feedback files);
optionally the filled Moodle worksheet and Gradescope ``results.json`` files. Each entry's JSON
is written as soon as it is graded (atomically), so an interrupted run leaves a consistent
partial output that ``--resume`` continues. ``manifest.json`` lists what the run wrote; the next
run into the same folder removes what it no longer writes (a student who left the class).

The run, step by step (:func:`run`): let every collector read and check its own inputs (the
Moodle worksheet), collect the entries with the first collector that accepts the source, let the
collectors check those inputs against them, plan (reuse ``--resume`` results, grade
byte-identical files once), grade on the pool, then hand the graded run to every exporter and
tidy the output folder. The plugins are :mod:`grader.instructor.lms.registry`'s: nothing here
names a format.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from grader.course import rules
from grader.course.clock import DEFAULT_ZONE
from grader.course.rules import Schedule
from grader.course.term import raw_grade
from grader.engine import assignment as assignment_mod
from grader.engine.intake import DEFAULT_MAX_BYTES
from grader.engine.result import Result, Status
from grader.fileio import atomic_write
from grader.i18n import N_, Text
from grader.instructor.lms import registry
from grader.instructor.lms.archive import SourceError
from grader.instructor.lms.base import ExportContext, Exporter
from grader.instructor.run import Entry, MixedTextures, Row, Summary, file_key, texture_sets
from grader.sandbox import PoolConfig, open_pool
from grader.settings import DEFAULT_TIMEOUT_S, Settings

THUMBNAIL_PX = 160
OUR_FOLDERS = ("json", "thumbs", "pictures")  # per-entry files live here (and in the exporters' folders)
MANIFEST = "manifest.json"


@dataclass
class Options:
    jobs: int = 0
    worksheet: Path | None = None
    encoding: str = "auto"  # the worksheet's
    delimiter: str | None = None  # the worksheet's; None: found from its header
    overwrite: bool = False  # replace grades already entered in Moodle
    missing_as_zero: bool = False  # 0.00 instead of a blank grade for an entry with nothing usable
    resume: bool = False
    gradescope: bool = False
    feedback_zip: bool = True  # Moodle's feedback-files ZIP, for a Moodle download
    assets: str | None = None
    timeout_s: float | None = DEFAULT_TIMEOUT_S
    broker: str | None = None
    lang: str | None = None  # the outputs' language (the CLI passes the course's); None: English
    allow_mixed: bool = False  # export results graded with different texture sets all the same
    schedule: Schedule | None = None  # --due and the late policy (grader/course/rules.py); needs the worksheet
    zone: str = DEFAULT_ZONE  # the course's: how the worksheet's submission times are read
    # the course's extensions of this assignment (--data): student id or e-mail address (case
    # folded) -> their due; a worksheet row takes the one its e-mail address names (Moodle's wins)
    extensions: dict[str, datetime] = field(default_factory=dict)


@dataclass
class Plan:
    todo: dict[str, bytes]  # sha256 -> bytes still to grade
    rows_by_sha: dict[str, list[Row]]  # byte-identical files share one grading: the grader is deterministic
    done: int  # entries already with a result (reused, or nothing to grade)


def run(source: Path, assignment: str, out: Path, *, progress: Callable[[int, int], None] | None = None,
        options: Options | None = None, **kw: Any) -> Summary:
    """Grade every entry of ``source`` into ``out``. ``progress(done, total)`` is called as
    entries finish. Options come as an :class:`Options` or as its fields by keyword."""
    opts = options or Options(**kw)
    start = time.perf_counter()
    a = assignment_mod.load(assignment)
    collectors, exporters = registry.collectors(), registry.exporters()
    inputs = _inputs(opts)
    if opts.schedule is not None and opts.worksheet is None:
        raise SourceError("--due needs --worksheet: each submission's time is its row's Last modified (submission)")
    for collector in collectors:
        collector.prepare(inputs)
    collected = registry.collect(source, a.spec.assignment.student_file, collectors)
    rows = _rows(collected.entries)
    for collector in collectors:
        collector.check([r.entry for r in rows], inputs)
    for folder in ("", *OUR_FOLDERS):
        (out / folder).mkdir(parents=True, exist_ok=True)
    summary = Summary(rows, collected.skipped, collected.format, schedule=opts.schedule, zone=opts.zone)
    ctx = ExportContext(summary, a, out, options=inputs)
    ctx.shared["pictures_of"] = lambda key: pictures_of(out, key)
    plan = _plan(rows, a, out, opts.resume)
    _check_reused(rows, a, opts)
    try:
        _grade(plan, a, out, opts, summary, progress, pictures=any(x.pictures and x.enabled(ctx) for x in exporters))
    except KeyboardInterrupt:
        summary.interrupted = True
    finally:
        _apply_schedule(rows, opts.schedule, a.spec.assignment.max_score)
        _write_missing_json(rows, out)
        summary.wall_s = time.perf_counter() - start
        summary.textures = texture_sets(r.result for r in rows if r.result)
        if len(summary.textures) <= 1 or opts.allow_mixed:
            _export(ctx, exporters)
            _tidy(out, summary, OUR_FOLDERS + tuple(f for x in exporters for f in x.folders))
    if len(summary.textures) > 1 and not opts.allow_mixed:  # Celery workers with other textures, say
        raise MixedTextures(summary.textures, f"nothing was exported from {out} (the JSON of each entry is there)")
    return summary


def _apply_schedule(rows: list[Row], schedule: Schedule | None, max_score: float) -> None:
    """Each graded entry's lateness, penalty and final score under ``schedule``, by the service's
    rule (:func:`grader.course.rules.standing`: Canvas's late policy), from its submission time
    in the worksheet; an entry without one (no time, or nothing gradable) is on time."""
    if schedule is None:
        return
    for row in rows:
        r = row.result
        if r is None or row.entry.data is None:
            continue
        raw = raw_grade("done", r.status.value, r.score)
        mine = schedule.extended(row.entry.extension_due) if row.entry.extension_due else schedule
        at = row.entry.submitted_at or mine.due or datetime.min.replace(tzinfo=UTC)  # no time: on time
        row.entry.late = rules.standing(mine, rules.Graded(row.key, at, raw), max_score)


def _check_reused(rows: list[Row], a: assignment_mod.Assignment, opts: Options) -> None:
    """``--resume`` would mix: results kept from an earlier run graded with another texture set
    than this run's (the course's textures were set, or changed, in between). Refused before
    anything is graded, with the counts, unless ``opts.allow_mixed``. Celery workers bring their
    own textures, so with a broker only the run's end can tell."""
    if opts.allow_mixed or opts.broker or not any(r.reused for r in rows):
        return
    from grader.engine.assets import resolve, texture_set

    now = (resolve(opts.assets).kind, texture_set(resolve(opts.assets), a))
    sets = texture_sets(r.result for r in rows if r.reused and r.result)
    if any(s != now for s in sets):
        sets[now] += sum(1 for r in rows if r.result is None)  # what this run would grade
        raise MixedTextures(sets, "--resume would keep results graded with other textures than this run's")


def _inputs(opts: Options) -> dict[str, Any]:
    """The options the plugins read (and add to: :meth:`grader.instructor.lms.base.Collector.prepare`)."""
    return {"worksheet": opts.worksheet, "encoding": opts.encoding, "delimiter": opts.delimiter,
            "overwrite": opts.overwrite, "missing_as_zero": opts.missing_as_zero, "gradescope": opts.gradescope,
            "feedback_zip": opts.feedback_zip, "lang": opts.lang, "schedule": opts.schedule, "zone": opts.zone,
            "extensions": opts.extensions}


def _rows(entries: list[Entry]) -> list[Row]:
    """A row per entry, each with files of its own. Two entries with one identifier (a folder
    and a file of that name) become ``name`` and ``name-2``; of two identifiers that come to one
    file name ("a b" and "a_b"), the second keeps its name and its files get the hashed name."""
    rows: list[Row] = []
    identifiers: set[str] = set()
    keys: set[str] = set()
    for entry in entries:
        base, n = entry.identifier, 1
        while entry.identifier in identifiers:
            n += 1
            entry.identifier = f"{base}-{n}"
        identifiers.add(entry.identifier)
        key, salt = file_key(entry.identifier), 0
        while key in keys:  # the hash of the identifier (with a count, should even that be taken)
            key, salt = file_key(entry.identifier + "\0" * salt, hashed=True), salt + 1
        keys.add(key)
        rows.append(Row(entry, key=key))
    return rows


def _previous(out: Path) -> dict[str, Result]:
    found = {}
    for path in (out / "json").glob("*.json"):
        try:
            found[path.stem] = Result.model_validate_json(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
    return found


def _rejected(a: assignment_mod.Assignment, message: str | Text, data: bytes | None) -> Result:
    return Result(assignment=a.name, status=Status.rejected, max_score=a.spec.assignment.max_score, message=message,
                  source_sha256=hashlib.sha256(data).hexdigest() if data is not None else "")


def _plan(rows: list[Row], a: assignment_mod.Assignment, out: Path, resume: bool) -> Plan:
    """What is left to grade: entries with nothing to grade are judged at once, ``--resume``
    keeps results whose source is unchanged, byte-identical files are graded once."""
    previous = _previous(out) if resume else {}
    by_sha: dict[str, list[Row]] = defaultdict(list)
    for row in rows:
        e = row.entry
        if e.data is None:
            row.result = _rejected(a, e.problem or Text(N_("nothing to grade was submitted")), None)
            continue
        sha = hashlib.sha256(e.data).hexdigest()
        old = previous.get(row.key)
        if old is not None and old.source_sha256 == sha:
            row.result, row.reused = old, True
            thumb = out / "thumbs" / f"{row.key}.jpg"
            row.thumbnail = thumb.read_bytes() if thumb.is_file() else None
            continue
        by_sha[sha].append(row)
    todo = {sha: rs[0].entry.data for sha, rs in by_sha.items()}
    return Plan(todo, by_sha, sum(1 for r in rows if r.result is not None))  # type: ignore[misc]


def pool_settings(assignment: str, opts: Options, gradings: int) -> Settings:
    """What a run grades on: Celery workers only with ``opts.broker`` (``GRADER_BROKER_URL`` is
    the service's), at least 16 tasks in flight there (they bring their own assets); else local
    workers with the engine's upload limit, whatever ``GRADER_MAX_BYTES`` says (a class's files
    are graded as the command line grades one): ``opts.jobs`` of them, or as many as
    ``gradings`` pay for (:meth:`PoolConfig.workers_for`)."""
    return Settings(broker_url=opts.broker, default_assignment=assignment, assets=opts.assets,
                    workers=PoolConfig(workers=opts.jobs).workers_for(gradings),
                    inflight=max(opts.jobs, 16), timeout_s=opts.timeout_s, max_bytes=DEFAULT_MAX_BYTES)


def _grade(plan: Plan, a: assignment_mod.Assignment, out: Path, opts: Options, summary: Summary,
           progress: Callable[[int, int], None] | None, *, pictures: bool) -> None:
    """Grade what the plan left on the pool, recording each result as it comes; entries the
    machine starved (no verdict) are graded again once the rest is done."""
    total, done = len(summary.rows), plan.done
    if progress:
        progress(done, total)
    grade_options: dict[str, Any] = {"thumbnail": THUMBNAIL_PX}
    if pictures:  # each visible case's render, reference and difference, for the feedback pages
        grade_options.update(images=True, image_format="jpeg")
    settings = pool_settings(a.name, opts, gradings=len(plan.todo) + 1)  # the reference's grading too
    pool = open_pool(settings)
    summary.workers = 0 if settings.broker_url else settings.workers
    try:
        ref = pool.grade((a.folder / a.spec.shaders.reference).read_bytes(), **grade_options)
        summary.reference_thumbnail = ref.images.get("_thumbnail", {}).get("reference")
        if pictures:
            _save_reference_pictures(out, ref.images)
        later = []
        for sha, outcome in pool.grade_many(plan.todo.items(), **grade_options):
            if outcome.abandoned:
                later.append(sha)
                continue
            done += _record(out, plan.rows_by_sha[sha], outcome)
            if progress:
                progress(done, total)
        for sha in later:
            done += _record(out, plan.rows_by_sha[sha], pool.grade(plan.todo[sha], **grade_options))
            if progress:
                progress(done, total)
    finally:
        pool.close()


def _record(out: Path, rows: list[Row], outcome) -> int:
    """Keep one grading's result for every entry with that file: its JSON, thumbnail and pictures."""
    thumb = outcome.images.get("_thumbnail", {}).get("student")
    for row in rows:
        row.result = outcome.result.with_notes(row.entry.notes)
        row.thumbnail = thumb
        atomic_write(out / "json" / f"{row.key}.json", row.result.model_dump_json(indent=2).encode())
        if thumb:
            atomic_write(out / "thumbs" / f"{row.key}.jpg", thumb)
        for case, pics in outcome.images.items():
            if case.startswith("_"):
                continue
            folder = out / "pictures" / row.key
            folder.mkdir(parents=True, exist_ok=True)
            for kind in ("student", "diff"):
                if kind in pics:
                    atomic_write(folder / f"{case}.{kind}{_suffix(pics[kind])}", pics[kind])
    return len(rows)


def _suffix(data: bytes) -> str:
    return ".png" if data[:4] == b"\x89PNG" else ".jpg"


def _save_reference_pictures(out: Path, images: dict[str, dict[str, bytes]]) -> None:
    folder = out / "pictures" / "_reference"
    folder.mkdir(parents=True, exist_ok=True)
    for case, pics in images.items():
        if not case.startswith("_") and "reference" in pics:
            atomic_write(folder / f"{case}{_suffix(pics['reference'])}", pics["reference"])


def pictures_of(out: Path, key: str) -> dict[str, dict[str, bytes]]:
    """An entry's pictures as :func:`_record` kept them: ``{case: {"student", "reference", "diff"}}``."""
    got: dict[str, dict[str, bytes]] = defaultdict(dict)
    for path in sorted((out / "pictures" / key).glob("*.*.*")):
        case, kind = path.name.split(".")[:2]
        got[case][kind] = path.read_bytes()
    for case in list(got):
        ref = next((out / "pictures" / "_reference").glob(f"{case}.*"), None)
        if ref is not None:
            got[case]["reference"] = ref.read_bytes()
    return dict(got)


def _write_missing_json(rows: list[Row], out: Path) -> None:
    for row in rows:
        if row.result is not None and not (out / "json" / f"{row.key}.json").is_file():
            atomic_write(out / "json" / f"{row.key}.json", row.result.model_dump_json(indent=2).encode())


def _export(ctx: ExportContext, exporters: list[Exporter]) -> None:
    """Hand the graded run to every enabled exporter, in order."""
    for exporter in exporters:
        if exporter.enabled(ctx):
            exporter.write(ctx)
    ctx.summary.worksheet = ctx.shared.get("worksheet")
    ctx.summary.messages += ctx.messages
    ctx.summary.written += ctx.written


def _produced(out: Path, summary: Summary) -> set[str]:
    """Every file of ``out`` this run stands behind (relative paths)."""
    files = {p.relative_to(out).as_posix() for p in summary.written}
    for row in summary.rows:
        if row.result is None:
            continue
        files.add(f"json/{row.key}.json")
        for path in [out / "thumbs" / f"{row.key}.jpg", *(out / "pictures" / row.key).glob("*")]:
            if path.is_file():
                files.add(path.relative_to(out).as_posix())
    files |= {p.relative_to(out).as_posix() for p in (out / "pictures" / "_reference").glob("*") if p.is_file()}
    return files


def _tidy(out: Path, summary: Summary, folders: tuple[str, ...]) -> None:
    """Remove what an earlier run into ``out`` wrote and this one no longer does (listed in the
    manifest, never anything else), then write this run's manifest. An interrupted run removes
    nothing: ``--resume`` may still reuse it."""
    try:
        old = set(json.loads((out / MANIFEST).read_text(encoding="utf-8")).get("files", []))
    except (OSError, ValueError, AttributeError):
        old = set()
    produced = _produced(out, summary)
    if summary.interrupted:
        produced |= old
    else:
        for rel in sorted(old - produced):
            path = out / rel
            if ".." not in Path(rel).parts and path.is_file():
                path.unlink()
        for folder in folders:  # and the per-entry folders left empty
            for d in sorted((out / folder).glob("**/"), key=lambda p: -len(p.parts)):
                if d != out / folder and d.is_dir() and not any(d.iterdir()):
                    d.rmdir()
    body = {"files": sorted(produced | {MANIFEST})}
    atomic_write(out / MANIFEST, json.dumps(body, indent=1).encode())
