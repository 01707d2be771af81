"""``grader``: the command line. Each command is a few lines over the engine's public API."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Annotated, Optional

import typer
import typer.core
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from grader import i18n
from grader.engine import assignment as assignment_mod
from grader.engine.assets import AssetError, resolve
from grader.engine.result import Result, Status
from grader.instructor import calibrate as calibrate_mod
from grader.sandbox import PoolConfig, WorkerPool
from grader.settings import DEFAULT_TIMEOUT_S

app = typer.Typer(add_completion=False, no_args_is_help=True, help="Autograder for GLSL shader homework.")
# in logs and pipes (CI), use a width that keeps tables whole
console = Console() if sys.stdout.isatty() else Console(width=160)
err = Console(stderr=True) if sys.stderr.isatty() else Console(stderr=True, width=160)

AssignmentOpt = Annotated[str, typer.Option("--assignment", "-a", help="assignment name or folder")]
AssetsOpt = Annotated[Optional[str], typer.Option("--assets", help="course assets folder (default: $GRADER_ASSETS, else built-in)")]
TimeoutOpt = Annotated[float, typer.Option("--timeout", help="budget per submission in CPU seconds of its worker (wall seconds on a GPU)")]


def _load(assignment: str, assets: str | None = None) -> assignment_mod.Assignment:
    """The assignment, with ``assets`` checked too; a name that is not installed, a spec that does
    not validate or a missing assets folder is a usage error (exit 2), never a traceback."""
    try:
        a = assignment_mod.load(assignment)
        resolve(assets)
    except (FileNotFoundError, AssetError, ValueError) as exc:  # pydantic's ValidationError is a ValueError
        err.print(f"[red]error:[/red] {escape(str(exc))}")
        raise typer.Exit(2)
    return a


def _pool(assignment: str, assets: str | None, workers: int = 1, timeout: float = DEFAULT_TIMEOUT_S) -> WorkerPool:
    _load(assignment, assets)
    return WorkerPool(PoolConfig(assignment=assignment, assets=assets, workers=workers, timeout_s=timeout))


def _read(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except OSError as exc:
        err.print(f"[red]error:[/red] cannot read {path}: {exc.strerror}")
        raise typer.Exit(2)


@app.command()
def grade(file: Path, assignment: AssignmentOpt = "ggsample09", assets: AssetsOpt = None,
          as_json: Annotated[bool, typer.Option("--json", help="print exactly one JSON object")] = False,
          images: Annotated[Optional[Path], typer.Option("--images", help="write student/reference/diff PNGs of visible cases here")] = None,
          flip: Annotated[bool, typer.Option("--flip", help="also compute NVIDIA FLIP (slower)")] = False,
          timeout: TimeoutOpt = DEFAULT_TIMEOUT_S,
          lang: Annotated[str, typer.Option("--lang", help="language of the messages: en (default) or ja")] = "en") -> None:
    """Grade one fragment shader."""
    if i18n.normalize(lang) is None:
        err.print(f"[red]unknown language {lang!r}[/red]: use one of {', '.join(i18n.LANGUAGES)}")
        raise typer.Exit(2)
    data = _read(file)
    with _pool(assignment, assets, timeout=timeout) as pool:
        outcome = pool.grade(data, images=images is not None, flip=flip or images is not None)
    result = outcome.result.localized(lang)
    if outcome.abandoned:  # no verdict: the machine did not run the worker enough to reach its budget
        err.print(f"[red]no verdict:[/red] {result.message}")
        raise typer.Exit(3)
    if images is not None:
        images.mkdir(parents=True, exist_ok=True)
        for case, pngs in outcome.images.items():
            for kind, png in pngs.items():
                (images / f"{case}-{kind}.png").write_bytes(png)
    if as_json:
        sys.stdout.write(result.model_dump_json() + "\n")
    else:
        _print_result(file, result)


def _print_result(file: Path, r: Result) -> None:
    colour = {"graded": "green" if r.score >= 0.95 * r.max_score else "yellow"}.get(r.status.value, "red")
    console.print(f"[bold]{file.name}[/bold]  [{colour}]{r.status.value}[/{colour}]  "
                  f"score [bold]{r.score:g}[/bold] / {r.max_score:g}   ({r.assets} assets, {r.elapsed_s:.2f} s)")
    if r.message and r.status != Status.graded:
        console.print(f"  {r.message}")
    for d in r.diagnostics:
        console.print(f"  [red]{d.severity}[/red] {d.located()}")
    if r.cases:
        table = Table("case", "shown", "score", "SSIM", "SSIM p5", "relief", "FLIP", "NaN px")
        for c in r.cases:
            table.add_row(c.name, "yes" if c.visible else "hidden", f"{c.score:.2f}", f"{c.ssim:.4f}",
                          f"{c.ssim_low:.4f}", "-" if c.relief is None else f"{c.relief:.2f}",
                          "-" if c.flip is None else f"{c.flip:.4f}", str(c.nonfinite_pixels))
        console.print(table)
    for flag in r.flags:
        console.print(f"  [yellow]flag[/yellow] {flag}")
    for f in r.findings:
        console.print(f"  [cyan]finding[/cyan] {escape(f.tag)}: {escape(f.message)}")
    for note in r.notes:
        console.print(f"  note: {note}")


@app.command()
def render(file: Path, t: Annotated[float, typer.Option("--t", help="animation phase in [0, 1)")] = 0.0,
           out: Annotated[Path, typer.Option("--out", help="PNG to write")] = Path("frame.png"),
           assignment: AssignmentOpt = "ggsample09", assets: AssetsOpt = None, timeout: TimeoutOpt = DEFAULT_TIMEOUT_S) -> None:
    """Render one frame exactly as the course's program shows it at phase t."""
    data = _read(file)
    with _pool(assignment, assets, timeout=timeout) as pool:
        outcome = pool.render(data, t)
    if outcome.png is None:
        _print_result(file, outcome.result)
        raise typer.Exit(1)
    out.write_bytes(outcome.png)
    flags = f" (flags: {', '.join(outcome.result.flags)})" if outcome.result.flags else ""
    console.print(f"wrote {out} at t = {t:g} with {outcome.result.assets} assets{flags}")


@app.command()
def calibrate(assignment: AssignmentOpt = "ggsample09", assets: AssetsOpt = None,
              check: Annotated[bool, typer.Option("--check", help="exit 1 when a band or the margin fails")] = False,
              workers: Annotated[int, typer.Option("--workers", "-j")] = 0) -> None:
    """Grade the calibration set and compare every shader with its expected band."""
    spec = _load(assignment, assets)
    with _pool(assignment, assets, workers=workers) as pool:
        report = calibrate_mod.run(spec, pool)
    table = Table("shader", "status", "score", "band", "min case", "mean SSIM", "", title=f"{spec.name} calibration ({resolve(assets).kind} assets)")
    for row in report.rows:
        r = row.result
        mark = "[green]ok[/green]" if row.inside else "[red]OUT[/red]"
        min_case = min((c.score for c in r.cases), default=0.0)
        mean_ssim = sum(c.ssim or 0 for c in r.cases) / len(r.cases) if r.cases else 0.0
        table.add_row(row.file, r.status.value, f"{r.score:.1f}", f"{row.low:g}-{row.high:g}", f"{min_case:.2f}", f"{mean_ssim:.4f}", mark)
    console.print(table)
    for row in report.rows:
        if row.result.status.value != "graded":  # say why, so a failed check can be diagnosed from its log
            console.print(f"{row.file}: {row.result.status.value}: {row.result.message}", markup=False)
    gap = report.gap
    console.print(f"gap between worst known-good and best known-bad: {gap:.1f} points (margin {report.margin:g})"
                  if gap is not None else "no gap: the set needs both good and bad shaders")
    if check and not report.ok:
        err.print("[red]calibration check failed[/red]")
        raise typer.Exit(1)


refs_app = typer.Typer(help="Golden renders of the references and drift checks.", no_args_is_help=True)
app.add_typer(refs_app, name="refs")


def _assignments_arg(assignment: str | None) -> list[str]:
    return [assignment] if assignment else assignment_mod.available()


@refs_app.command("check")
def refs_check(assignment: Annotated[Optional[str], typer.Option("--assignment", "-a", help="default: every installed one")] = None,
               assets: AssetsOpt = None,
               out: Annotated[Path, typer.Option("--out", help="where new and difference images go on failure")] = Path("refs-failures")) -> None:
    """Re-render every reference and starter and compare with the goldens; exit 1 on drift."""
    from grader.instructor import refs

    failed = False
    loaded = {name: _load(name, assets) for name in _assignments_arg(assignment)}
    kind = resolve(assets).kind
    for name, a in loaded.items():
        with _pool(name, assets) as pool:
            arrays, info = pool.references(name)
        checks = refs.check(a, arrays, info, kind, out / a.name)
        table = Table("case", "role", "max |d| LSB", ">1 LSB", "SSIM", "FLIP", "", title=f"{a.name} references ({kind} assets; {info['renderer']})")
        for c in checks:
            fmt = lambda v, f: "-" if v is None else format(v, f)  # noqa: E731
            table.add_row(c.case, c.role, fmt(c.max_abs, "d"), fmt(c.share_over_1, ".3%"), fmt(c.ssim, ".5f"), fmt(c.flip, ".4f"),
                          ("[green]ok[/green]" + (" (identical)" if c.hash_equal else "")) if c.ok else f"[red]FAIL[/red] {c.reason}")
        console.print(table)
        bad = [c for c in checks if not c.ok]
        if bad:
            failed = True
            err.print(f"[red]{a.name}: {len(bad)} reference frame(s) drifted[/red]; new and difference images in {out / a.name}/ "
                      "(if the change is intended: `grader refs update`)")
    if failed:
        raise typer.Exit(1)


@refs_app.command("update")
def refs_update(assignment: Annotated[Optional[str], typer.Option("--assignment", "-a")] = None, assets: AssetsOpt = None) -> None:
    """Regenerate goldens and manifest (built-in: PNGs and numbers; course assets: numbers only)."""
    from grader.instructor import refs

    loaded = {name: _load(name, assets) for name in _assignments_arg(assignment)}
    kind = resolve(assets).kind
    for name, a in loaded.items():
        with _pool(name, assets) as pool:
            arrays, info = pool.references(name)
        changes = refs.update(a, arrays, info, kind)
        console.print(f"{a.name} ({kind} assets): " + (", ".join(changes) if changes else "no change"))


class _FlagHelp(typer.core.TyperCommand):
    """Help that shows boolean flags as flags (typer prints ``<bool>`` after them)."""

    def get_params(self, ctx):
        params = super().get_params(ctx)
        for p in params:
            if getattr(p, "is_flag", False) and p.metavar is None:
                p.metavar = ""
        return params


class _LineProgress:
    """Progress for logs (CI, nohup): a line every ``every`` entries with the count, the rate
    and the time left; stderr that is a terminal gets a live bar instead."""

    def __init__(self, every: int) -> None:
        self.every, self.start, self.first, self.last = max(every, 1), time.perf_counter(), None, None

    def __call__(self, done: int, total: int) -> None:
        if self.first is None:
            self.first = self.last = done
            print(f"grading {total - done} of {total} entries" + (f" ({done} need no grading)" if done else ""),
                  file=sys.stderr, flush=True)
            return
        if done - self.last < self.every and done < total:
            return
        self.last = done
        elapsed = time.perf_counter() - self.start
        rate = (done - self.first) / elapsed if elapsed > 0 else 0.0
        eta = f"{(total - done) / rate:.0f} s" if rate > 0 else "-"
        print(f"graded {done}/{total} ({rate:.1f} entries/s, ETA {eta})", file=sys.stderr, flush=True)


BULK_EPILOG = (
    "Outputs in OUT: grades.csv (UTF-8 with BOM), json/<id>.json (each entry's grader grade --json), "
    "report.html, thumbs/; for a Moodle download also <assignment>-moodle-feedback.zip (\"Upload multiple "
    "feedback files in a zip\") and pictures/; with --worksheet the filled worksheet (same name; upload it "
    "with \"Upload grading worksheet\"); with --gradescope gradescope/<id>/results.json; manifest.json (what "
    "the run wrote: a later run into OUT removes what it no longer writes). docs/LMS.md walks through it.\n\n"
    "Exit codes: 0 done; 1 the worksheet matches none of the submissions (nothing graded); 2 usage error "
    "(input that is no ZIP or folder, a worksheet Moodle would refuse, unknown assignment or assets); "
    "130 interrupted (the output holds what was graded: run again with --resume).")


@app.command(cls=_FlagHelp, epilog=BULK_EPILOG)
def bulk(source: Annotated[Path, typer.Argument(help="Moodle \"Download all submissions\" ZIP, the folder it unpacks to, or a folder of .frag files")],
         out: Annotated[Path, typer.Option("--out", help="output folder")],
         assignment: AssignmentOpt = "ggsample09", assets: AssetsOpt = None,
         jobs: Annotated[int, typer.Option("--jobs", "-j", help="grading workers (0: one per core, plus one)")] = 0,
         worksheet: Annotated[Optional[Path], typer.Option("--worksheet", help="Moodle offline grading worksheet CSV to fill (Grade, Feedback comments)")] = None,
         encoding: Annotated[str, typer.Option("--encoding", help="the worksheet's encoding: auto (a BOM, else UTF-8, else cp932), utf-8, cp932, ...")] = "auto",
         delimiter: Annotated[Optional[str], typer.Option("--delimiter", help="the worksheet's separator: comma, semicolon, tab, colon (default: found from its header)")] = None,
         overwrite: Annotated[bool, typer.Option("--overwrite", help="replace grades already entered in Moodle (default: keep them)")] = False,
         missing_as_zero: Annotated[bool, typer.Option("--missing-as-zero", help="0 for a submission with nothing gradable (default: leave the grade blank, the comment says why)")] = False,
         feedback_zip: Annotated[bool, typer.Option("--feedback-zip/--no-feedback-zip", help="write Moodle's feedback-files ZIP for a Moodle download")] = True,
         resume: Annotated[bool, typer.Option("--resume", help="skip entries already graded in OUT with the same content")] = False,
         gradescope: Annotated[bool, typer.Option("--gradescope", help="also write Gradescope results.json files")] = False,
         progress_every: Annotated[int, typer.Option("--progress-every", help="when stderr is not a terminal: a progress line every N entries")] = 25,
         timeout: TimeoutOpt = DEFAULT_TIMEOUT_S,
         broker: Annotated[Optional[str], typer.Option("--broker", help="Celery broker URL: grade on the worker farm")] = None) -> None:
    """Grade a whole class: grades.csv, per-entry JSON, report.html, and the Moodle worksheet and
    feedback files (or Gradescope results) to upload."""
    from grader.instructor import bulk as bulk_mod
    from grader.instructor.lms.archive import SourceError
    from grader.instructor.lms.moodle import NoRowMatches
    from grader.instructor.lms.worksheet import WorksheetError

    _load(assignment, assets)
    opts = bulk_mod.Options(jobs=jobs, worksheet=worksheet, encoding=encoding, delimiter=delimiter, overwrite=overwrite,
                            missing_as_zero=missing_as_zero, feedback_zip=feedback_zip, resume=resume,
                            gradescope=gradescope, assets=assets, timeout_s=timeout, broker=broker)
    try:
        summary = _bulk_with_progress(bulk_mod, source, assignment, out, opts, progress_every)
    except NoRowMatches as exc:
        err.print(f"[red]error:[/red] {escape(str(exc))}")
        raise typer.Exit(1)
    except (SourceError, WorksheetError) as exc:
        err.print(f"[red]error:[/red] {escape(str(exc))}")
        raise typer.Exit(2)
    _print_bulk(summary, out)
    if summary.interrupted:
        err.print("[yellow]interrupted: the output holds what was graded; run again with --resume[/yellow]")
        raise typer.Exit(130)


def _bulk_with_progress(bulk_mod, source: Path, assignment: str, out: Path, opts, every: int):
    if not sys.stderr.isatty():
        return bulk_mod.run(source, assignment, out, options=opts, progress=_LineProgress(every))
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    columns = (TextColumn("grading"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), TextColumn("eta"), TimeRemainingColumn())
    with Progress(*columns, console=err, transient=False) as bar:
        task = bar.add_task("grading", total=None)
        return bulk_mod.run(source, assignment, out, options=opts,
                            progress=lambda done, total: bar.update(task, completed=done, total=total))


def _print_bulk(summary, out: Path) -> None:
    graded, errors = summary.graded(), summary.errors()
    median = summary.median()
    reused = sum(r.reused for r in summary.rows)
    console.print(f"{len(summary.rows)} entries: {len(graded)} graded, {len(errors)} with errors"
                  + (f", {reused} reused (--resume)" if reused else "")
                  + f"; median score {'-' if median is None else f'{median:g}'}; {summary.wall_s:.1f} s", markup=False)
    for s in summary.skipped:
        console.print(f"  skipped {s}", markup=False)
    ws = summary.worksheet
    if ws is not None:
        console.print(f"worksheet: {ws.filled} rows filled, {len(ws.unmatched_rows)} left unchanged"
                      + (f" ({', '.join(ws.unmatched_rows[:10])})" if ws.unmatched_rows else ""), markup=False)
        console.print(f"  {ws.blank} left blank (no usable submission; the comment says why; --missing-as-zero writes 0), "
                      f"{ws.kept} kept (a grade was already entered in Moodle; --overwrite replaces it), "
                      f"{ws.overwritten} overwritten, {ws.locked} locked in Moodle", markup=False)
        if ws.unmatched_entries:
            console.print(f"  no worksheet row for {len(ws.unmatched_entries)} submission(s): {', '.join(ws.unmatched_entries[:10])}", markup=False)
        console.print(f"  wrote {ws.path}: upload it with \"Upload grading worksheet\" (docs/LMS.md)", markup=False)
    for line in summary.messages:
        console.print(line, markup=False)
    console.print(f"wrote {out / 'grades.csv'}, {out / 'report.html'}, {out / 'json'}/", markup=False)


gradescope_app = typer.Typer(help="Gradescope's autograder: package it; run it (inside Gradescope's container).", no_args_is_help=True)
app.add_typer(gradescope_app, name="gradescope")


@gradescope_app.command("package", cls=_FlagHelp, epilog="Exit codes: 0 written; 2 usage error (unknown assignment or assets).")
def gradescope_package(assignment: AssignmentOpt = "ggsample09", assets: AssetsOpt = None,
                       out: Annotated[Path, typer.Option("--out", help="the zip to write")] = Path("autograder.zip")) -> None:
    """Write autograder.zip (setup.sh, run_autograder, the grader, the assignment): upload it as
    the Gradescope assignment's autograder."""
    from grader.instructor.lms import gradescope as gs

    _load(assignment, assets)
    names = gs.package(assignment, out, assets=assets)
    console.print(f"wrote {out} ({len(names)} files: setup.sh, run_autograder, the grader, {assignment}"
                  + (", the course textures" if assets else ", built-in textures") + ")", markup=False)


@gradescope_app.command("run", cls=_FlagHelp, epilog="Exit codes: 0 results.json written; 2 usage error.")
def gradescope_run(assignment: AssignmentOpt = "ggsample09", assets: AssetsOpt = None,
                   root: Annotated[Optional[Path], typer.Option("--root", help="Gradescope's folder (default: $AUTOGRADER_ROOT, else /autograder)")] = None,
                   timeout: TimeoutOpt = DEFAULT_TIMEOUT_S) -> None:
    """Grade ROOT/submission/ and write ROOT/results/results.json (what run_autograder does)."""
    import os

    from grader.instructor.lms import gradescope as gs

    base = root or Path(os.environ.get("AUTOGRADER_ROOT") or gs.DEFAULT_ROOT)
    _load(assignment, assets)
    body = gs.grade_submission(assignment, base, assets=assets, timeout_s=timeout)
    print(f"{body['extra_data']['status']}: score {body['score']}; wrote {base / 'results' / 'results.json'}")


@app.command()
def tradeoff(assignment: AssignmentOpt = "ggsample09", assets: AssetsOpt = None,
             plot: Annotated[Optional[Path], typer.Option("--plot", help="write the error-vs-time plot (PNG)")] = None,
             poses: Annotated[bool, typer.Option("--poses", help="instead: the pose study (grades over the whole spin, pose search)")] = False,
             golds: Annotated[bool, typer.Option("--golds", help="instead: the spin gold at 2x and 0.5x against the 1x one")] = False,
             spin: Annotated[int, typer.Option("--spin", help="--poses, --golds: spin angles per condition")] = 24,
             shown_between: Annotated[Optional[tuple[float, float]], typer.Option(
                 "--shown-between", help="--poses: one shown pose of the first condition within these degrees")] = None) -> None:
    """Sweep render scale, MSAA, case set and metric; print time and score error against a gold configuration."""
    from grader.lab import tradeoff as tradeoff_mod

    a = _load(assignment, assets)
    if golds and poses:
        raise typer.BadParameter("--golds and --poses are two studies: run one at a time")
    if golds:
        from grader.lab import poses as poses_mod

        t = Table("assets", "spin gold", "mean |d| vs 1x", "max |d|", "worst", "Spearman",
                  title=f"{a.name}: spin golds at other resolutions against the 1x one ({spin} angles)")
        for r in poses_mod.golds(a, [None] + ([assets] if assets else []), spin, echo=console.print):
            t.add_row(r["assets"], f"{r['scale']:g}x, {r['angles']} angles", f"{r['mean_err']:.2f}", f"{r['max_err']:.2f}",
                      r["worst"], f"{r['spearman']:.4f}")
        console.print(t)
        return
    if poses:
        from grader.lab import poses as poses_mod

        study = poses_mod.study(a, [None] + ([assets] if assets else []), spin, echo=console.print,
                                shown_between=shown_between)
        t = Table("assets", "cases", "median ms", "mean |d| vs spin gold", "max |d|", "worst",
                  title=f"{a.name}: grades against each condition over the whole spin ({spin} angles)")
        for kind, s in study["sets"].items():
            d, p = s["default_err"], s["pick_err"]
            t.add_row(kind, "the spec's", f"{s['default']['median_ms']:.1f}", f"{d['mean_err']:.2f}", f"{d['max_err']:.2f}", d["worst"])
            t.add_row(kind, "searched", "", f"{p['mean_err']:.2f}", f"{p['max_err']:.2f}", p["worst"])
        console.print(t)
        console.print("searched poses (degrees of spin, at scale): " + "; ".join(
            f"{k}: {', '.join(f'{ang:g}' + ('' if sc == 1.0 else f' at {sc:g}') for ang, sc in vs)}" for k, vs in study["pick"].items()))
        return
    if a.spec.iteration is not None:
        it = tradeoff_mod.iteration_sweep(a, assets, echo=console.print)
        t_it = Table(a.spec.iteration.uniform, "median ms per submission", "score against the gold count", "min case SSIM",
                     title=f"{a.name}: the reference's own cost against accuracy (gold: {a.spec.iteration.gold})")
        for r in it:
            t_it.add_row(str(r["iterations"]), f"{r['median_ms']:.1f}", f"{r['score']:.2f}", f"{r['min_ssim']:.5f}")
        console.print(t_it)
    rows = tradeoff_mod.run(assignment, assets, echo=console.print)
    table = Table("configuration", "median ms", "mean |d|", "max |d|", "worst submission", "Pareto")
    for r in rows:
        table.add_row(r["config"], f"{r['median_ms']:.1f}", f"{r['mean_err']:.2f}", f"{r['max_err']:.2f}", r["worst"],
                      "yes" if r["pareto"] else "")
    console.print(table)
    if plot is not None:
        tradeoff_mod.plot(rows, plot, a.name)
        console.print(f"wrote {plot}")


@app.command()
def stress(shader: Annotated[Optional[Path], typer.Argument(help="shader to stress (default: the reference)")] = None,
           assignment: AssignmentOpt = "ggsample09", assets: AssetsOpt = None,
           stability: Annotated[bool, typer.Option("--stability/--no-stability", help="also grade the calibration set under jitter and noise")] = True) -> None:
    """Extreme cases (poles, grazing light, bump strength, shininess, sizes), metric edge cases, score stability."""
    from grader.lab import stress as stress_mod

    a = _load(assignment, assets)
    data = _read(shader) if shader else (a.folder / a.spec.shaders.reference).read_bytes()
    rows = stress_mod.extreme_cases(a, data, assets)
    table = Table("case", "status", "score", "NaN/Inf px", "out of [0,1] px", "reference NaN px (excluded)", "footprint px", "note",
                  title=f"{a.name}: {shader or 'reference'} on extreme cases ({resolve(assets).kind} assets)")
    for r in rows:
        table.add_row(r.case, r.status, f"{r.score:.1f}", str(r.nonfinite_px), str(r.out_of_range_px),
                      str(r.reference_nonfinite_px), str(r.footprint_px), r.note)
    console.print(table)
    edges = stress_mod.metric_edges(a, assets)
    t2 = Table("render", "status", "score", "flags", "finite and in range", title="metric edge cases")
    for name, r in edges:
        t2.add_row(name, r.status.value, f"{r.score:g}", " ".join(r.flags), "yes" if stress_mod.finite_and_meaningful(r) else "[red]NO[/red]")
    console.print(t2)
    bad = [r.case for r in rows if not r.finite] + [n for n, r in edges if not stress_mod.finite_and_meaningful(r)]
    if stability:
        st = stress_mod.stability(a, assets)
        t3 = Table("calibration shader", "score", "max |d|", "worst perturbation", "pose-free grade's change under noise",
                   "max |d| the grader adds", title="score stability (points)")
        for r in st:
            t3.add_row(r["file"], f"{r['baseline']:.2f}", f"{r['max_delta']:.2f}", r["worst"], f"{r['gold_moved']:+.2f}",
                       f"{r['max_excess']:.2f}")
        console.print(t3)
        worst = max(st, key=lambda r: r["max_delta"])
        console.print(f"worst change: {worst['max_delta']:.2f} points ({worst['file']}, {worst['worst']})")
        worst = max(st, key=lambda r: r["max_excess"])
        console.print(f"worst change the grader adds: {worst['max_excess']:.2f} points ({worst['file']}, {worst['worst_excess']})")
        if worst["max_excess"] > stress_mod.MAX_STABLE_DELTA:
            bad.append(f"stability {worst['file']}")
    if bad:
        err.print(f"[red]unstable:[/red] {', '.join(bad)}")
        raise typer.Exit(1)


@app.command()
def bench(assignment: AssignmentOpt = "ggsample09", assets: AssetsOpt = None,
          quick: Annotated[bool, typer.Option("--quick", help="fewer repetitions")] = False) -> None:
    """Measure cold vs warm latency, throughput, fast SSIM, and a hostile mix (prints a table)."""
    from grader.lab import bench as bench_mod

    _load(assignment, assets)
    n = bench_mod.QUICK if quick else {}
    out = bench_mod.run(assignment, assets, echo=console.print, **n)
    if out["mix_wrong"] or out["busy_mix_wrong"]:
        raise typer.Exit(1)


DataOpt = Annotated[Optional[Path], typer.Option("--data", help="data directory (default: $GRADER_DATA_DIR, else submissions/)")]

roster_app = typer.Typer(help="Student accounts.", no_args_is_help=True)
token_app = typer.Typer(help="Access tokens.", no_args_is_help=True)
app.add_typer(roster_app, name="roster")
app.add_typer(token_app, name="token")


def _store(data: Path | None):
    from grader.service.store import Store

    return Store(data)  # None: the settings' data_dir ($GRADER_DATA_DIR, else submissions/)


def _settings(**flags):
    """The ``GRADER_*`` settings with the flags that were given on top; a malformed variable is a
    usage error (exit 2), not a traceback."""
    from pydantic import ValidationError

    from grader.settings import Settings

    try:
        return Settings.with_overrides(**flags)
    except ValidationError as exc:
        names = (str(e["loc"][0]) if e["loc"] else "?" for e in exc.errors())
        problems = "; ".join(f"{n if n.startswith('GRADER_') else 'GRADER_' + n.upper()}: {e['msg']}"
                             for n, e in zip(names, exc.errors()))
        err.print(f"[red]error:[/red] invalid setting: {escape(problems)}")
        raise typer.Exit(2)


@roster_app.command("import")
def roster_import(csv_file: Path, data: DataOpt = None,
                  rotate: Annotated[bool, typer.Option("--rotate", help="new tokens for every row (the old ones stop working)")] = False) -> None:
    """Create or update students from a CSV (student_id, name, email).

    Prints student_id<TAB>token for the students who get a token: new ones (no token yet), or
    every row with --rotate. Everyone else keeps the token they have, so a late student can be
    added to the file without locking the class out. Empty name or email cells keep the stored
    value. One student's token: `grader token create --student ID --rotate`. A roster row never
    joins an account an LMS launch made: if one has the row's student id, it moves to
    ID@lms-host (said on stderr) and the row gets an account of its own (docs/LTI.md)."""
    import csv as csv_mod

    store = _store(data)
    with csv_file.open(newline="", encoding="utf-8-sig") as fh:
        rows = list(csv_mod.DictReader(fh))
    if not rows or "student_id" not in rows[0]:
        err.print("[red]error:[/red] the roster needs a header row with student_id, name, email")
        raise typer.Exit(2)
    issued = kept = 0
    for row in rows:
        sid = (row.get("student_id") or "").strip()
        if not sid:
            continue
        user, moved = store.roster_user(sid, (row.get("name") or "").strip(), (row.get("email") or "").strip())
        _say_moved(sid, moved)
        if rotate or not store.has_token(user):
            print(f"{sid}\t{store.issue_token(user)}")
            issued += 1
        else:
            kept += 1
    print(f"{issued} token(s) issued, {kept} student(s) kept their token"
          + ("" if rotate or not kept else " (--rotate replaces them)"), file=sys.stderr)


def _say_moved(student_id: str, moved) -> None:
    """Tell the operator that a launched account had to give up a roster student's id."""
    if moved is not None:
        print(f"{student_id}: an account made by an LMS launch had this student id; it is now {moved.student_id} "
              f"({moved.name or 'no name'}; its submissions and LMS links stay with it), and {student_id} is a roster "
              "account of its own: the two never share a token or submissions", file=sys.stderr)


@token_app.command("create")
def token_create(instructor: Annotated[bool, typer.Option("--instructor", help="an instructor token")] = False,
                 student: Annotated[Optional[str], typer.Option("--student", help="a token for this student id")] = None,
                 name: Annotated[str, typer.Option("--name", help="set the name (default: keep the stored one)")] = "",
                 rotate: Annotated[bool, typer.Option("--rotate", help="replace the user's token (the old one and its page sessions stop working)")] = False,
                 data: DataOpt = None) -> None:
    """Issue a token; the token alone is printed on the last line. A user who already has one
    needs --rotate: issuing a token revokes the previous one. An account an LMS launch made never
    gets one: a student id it has is given to a roster account of its own (as roster import does)."""
    import secrets

    store = _store(data)
    if not instructor and not student:
        err.print("[red]error:[/red] say --instructor or --student ID")
        raise typer.Exit(2)
    existing = store.user(student) if student else None
    if existing is not None and existing.origin != "roster":  # a launched account: the roster's is made beside it
        existing = None
    if existing is not None and store.has_token(existing) and not rotate:  # refused before anything changes
        err.print(f"[red]error:[/red] {existing.student_id} already has a token; --rotate replaces it (the old one stops working)")
        raise typer.Exit(2)
    if instructor:
        user, moved = store.roster_user(student or f"instructor-{secrets.token_hex(3)}",
                                        name or ("" if existing else "Instructor"), role="instructor")
    else:
        user, moved = store.roster_user(student, name)  # type: ignore[arg-type]
    _say_moved(user.student_id, moved)
    print(f"token for {user.student_id} ({user.role}):", file=sys.stderr)
    print(store.issue_token(user))


lti_app = typer.Typer(help="LTI 1.3: launches from Moodle/Canvas/Blackboard, scores back to their gradebook (docs/LTI.md).",
                      no_args_is_help=True)
app.add_typer(lti_app, name="lti")


@lti_app.command("add-platform")
def lti_add_platform(issuer: Annotated[str, typer.Option("--issuer", help="the LMS's issuer (Moodle: Platform ID)")],
                     client_id: Annotated[str, typer.Option("--client-id", help="the client id the LMS gave this tool")],
                     deployment_id: Annotated[list[str], typer.Option("--deployment-id", help="a deployment id (repeatable)")],
                     auth_url: Annotated[str, typer.Option("--auth-url", help="OIDC authentication request URL")],
                     token_url: Annotated[str, typer.Option("--token-url", help="OAuth2 access token URL")],
                     jwks_url: Annotated[str, typer.Option("--jwks-url", help="the LMS's public keyset URL")],
                     audience: Annotated[str, typer.Option("--audience", help="the token URL's audience, if not the token URL")] = "",
                     data: DataOpt = None) -> None:
    """Register an LMS (a platform) in the data directory; again with the same issuer and client
    id, it updates the URLs and adds the deployment ids."""
    from grader.service.lti.config import Platform, add_platform, tool_keys

    settings = _settings(data_dir=data)
    for label, url in (("--issuer", issuer), ("--auth-url", auth_url), ("--token-url", token_url), ("--jwks-url", jwks_url)):
        if not url.startswith(("https://", "http://")):
            err.print(f"[red]error:[/red] {label} must be an http(s) URL, not {url!r}")
            raise typer.Exit(2)
    tool_keys(settings.data_dir)  # the tool's key pair exists from here on
    platform, created = add_platform(settings.data_dir, Platform(
        issuer=issuer, client_id=client_id,
        auth_url=auth_url, token_url=token_url, jwks_url=jwks_url, deployment_ids=list(deployment_id), audience=audience))
    console.print(f"{'registered' if created else 'updated'} {escape(platform.issuer)} (client id "
                  f"{escape(platform.client_id)}, deployments {', '.join(platform.deployment_ids)}); "
                  f"`grader lti show` prints what to paste into the LMS")


@lti_app.command("show")
def lti_show(url: Annotated[Optional[str], typer.Option("--url", help="the grader's public URL (default: $GRADER_PUBLIC_URL)")] = None,
             data: DataOpt = None) -> None:
    """The tool's URLs and public key to paste into the LMS (Moodle: Site administration ->
    Plugins -> External tool -> Manage tools), and the registered platforms."""
    import json

    from grader.service.lti.config import load_platforms, public_jwk, tool_keys

    settings = _settings(data_dir=data, public_url=url)
    base = (settings.public_url or "http://127.0.0.1:8000").rstrip("/")
    _, public_pem = tool_keys(settings.data_dir)
    if not settings.public_url:
        err.print("[yellow]note:[/yellow] no --url or GRADER_PUBLIC_URL: showing http://127.0.0.1:8000; the LMS needs "
                  "the address its users' browsers reach (HTTPS)")
    rows = [("Tool URL", f"{base}/lti/launch"), ("Initiate login URL", f"{base}/lti/login"),
            ("Redirection URI(s)", f"{base}/lti/launch"), ("Public key type", "Keyset URL"),
            ("Public keyset", f"{base}/lti/jwks.json"), ("Content Selection URL (deep linking)", f"{base}/lti/launch")]
    for label, value in rows:
        print(f"{label}: {value}")
    print(f"Key id (kid): {public_jwk(public_pem)['kid']}")
    print("Public key (PEM, for an LMS that wants the key itself):")
    print(public_pem.rstrip())
    platforms = load_platforms(settings.data_dir)
    print(f"Registered platforms: {len(platforms)}")
    for p in platforms:
        print(json.dumps({"issuer": p.issuer, "client_id": p.client_id, "deployment_ids": p.deployment_ids,
                          "auth_url": p.auth_url, "token_url": p.token_url, "jwks_url": p.jwks_url}))
    store = _store(settings.data_dir)
    pending = store.lti_open_scores()
    if pending:
        print(f"Score posts the LMS does not have yet: {len(pending)} "
              f"({sum(p.state == 'failed' for p in pending)} failed); see the instructor page")
    store.close()


@lti_app.command("allow-instructor")
def lti_allow_instructor(issuer: Annotated[str, typer.Option("--issuer", help="the LMS's issuer (as in add-platform)")],
                         sub: Annotated[str, typer.Option("--sub", help="the LMS user's id there (the id_token's sub)")],
                         data: DataOpt = None) -> None:
    """Let one LMS user become an instructor of this grader (the class page, every student's
    submissions) when they launch with the Instructor role. No LTI launch grants it otherwise:
    an Instructor or TeachingAssistant of any course on the LMS is a student here until allowed."""
    settings = _settings(data_dir=data)
    store = _store(settings.data_dir)
    added = store.lti_allow_instructor(issuer, sub)
    user = store.lti_user(issuer, sub)
    store.close()
    console.print(f"{escape(issuer)} {escape(sub)}: {'allowed' if added else 'already allowed'} to be an instructor "
                  f"(from their next Instructor launch{'; now ' + escape(user.student_id) + ' is ' + user.role if user else ''})")


@lti_app.command("score-policy")
def lti_score_policy(assignment: Annotated[str, typer.Argument(help="assignment name")],
                     policy: Annotated[str, typer.Argument(help="latest or best")], data: DataOpt = None) -> None:
    """Which of a student's scores goes to the LMS for an assignment: the latest graded one
    (default) or the best (the instructor page has the same setting)."""
    if policy not in ("latest", "best"):
        err.print("[red]error:[/red] the policy is latest or best")
        raise typer.Exit(2)
    if assignment not in assignment_mod.available():
        err.print(f"[red]error:[/red] no assignment {escape(assignment)!r}")
        raise typer.Exit(2)
    store = _store(_settings(data_dir=data).data_dir)
    store.set_lti_policy(assignment, policy)
    store.close()
    console.print(f"{assignment}: the {policy} score goes to the LMS (a running service queues changed scores at its next "
                  "start, or when the instructor page sets it)")


@app.command()
def worker(concurrency: Annotated[int, typer.Option("--concurrency", "-c", help="grading processes on this machine")] = 2,
           loglevel: Annotated[str, typer.Option("--loglevel")] = "INFO",
           assets: AssetsOpt = None) -> None:
    """Run a Celery grading worker (broker: $GRADER_BROKER_URL); each process keeps a warm sandbox."""
    settings = _settings(assets=assets)
    try:
        resolve(settings.assets)
    except AssetError as exc:
        err.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(2)
    from grader.sandbox import celery as celery_mod

    celery_mod.configure(settings)  # Celery's prefork children are forked from here: they hold it too
    celery_mod.app.worker_main(["worker", "--concurrency", str(concurrency), "--loglevel", loglevel])


@app.command()
def serve(host: Annotated[str, typer.Option("--host")] = "127.0.0.1", port: Annotated[int, typer.Option("--port")] = 8000,
          data: DataOpt = None, assets: AssetsOpt = None,
          workers: Annotated[int, typer.Option("--workers", "-j", help="grading workers (0: one per core, plus one)")] = 0,
          demo: Annotated[bool, typer.Option("--demo", help="create a demo roster and print its tokens")] = False) -> None:
    """Run the grading service (FastAPI + uvicorn over the warm worker pool)."""
    import uvicorn

    from grader.service.app import create_app
    from grader.service.server import uvicorn_options

    settings = _settings(data_dir=data, assets=assets, workers=workers or None)  # -j 0: $GRADER_WORKERS, else per core
    try:
        resolve(settings.assets)
    except AssetError as exc:
        err.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(2)
    if demo:
        store = _store(settings.data_dir)
        student = store.upsert_user("demo-student", "Demo Student", "demo@example.org")
        teacher = store.upsert_user("demo-instructor", "Demo Instructor", role="instructor")
        console.print(f"demo student token:    [bold]{store.issue_token(student)}[/bold]")
        console.print(f"demo instructor token: [bold]{store.issue_token(teacher)}[/bold]")
        store.close()
    console.print(f"grading service on [bold]http://{host}:{port}/[/bold] (API docs at /docs; data in {settings.data_dir}; "
                  f"{resolve(settings.assets).kind} assets)")
    # a request head must arrive within GRADER_HEADER_TIMEOUT s; idle keep-alive ends after 5 s
    uvicorn.run(create_app(settings), host=host, port=port, log_level="warning", **uvicorn_options(settings))


assignment_app = typer.Typer(help="Installed assignments and new ones.", no_args_is_help=True)
app.add_typer(assignment_app, name="assignment")


@assignment_app.command("list")
def assignment_list() -> None:
    """List installed assignments (name, cases, calibration shaders, title)."""
    table = Table("name", "cases (hidden)", "calibration", "student file", "title")
    for name in assignment_mod.available():
        a = assignment_mod.load(name)
        hidden = sum(not c.visible for c in a.spec.cases)
        table.add_row(name, f"{len(a.spec.cases)} ({hidden})", str(len(a.calibration.shaders)), a.spec.assignment.student_file,
                      a.spec.assignment.title)
    console.print(table)


@assignment_app.command("new")
def assignment_new(name: str, template: Annotated[str, typer.Option("--from", help="assignment to start from")] = "ggsample09",
                   root: Annotated[Optional[Path], typer.Option("--root", help="assignments folder (default: $GRADER_ASSIGNMENTS or reference_shaders/)")] = None) -> None:
    """Scaffold reference_shaders/NAME/ (spec, vertex shader, starter, reference, empty calibration set)."""
    from grader.instructor import scaffold

    try:
        folder = scaffold.new(name, template, root)
    except (ValueError, FileExistsError, FileNotFoundError) as exc:
        err.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(2)
    console.print(f"created {folder}: edit assignment.toml, {', '.join(scaffold.EDIT_FIRST)}; "
                  f"add calibration shaders; then `grader refs update --assignment {name}`")


def main() -> None:
    app()


if __name__ == "__main__":
    main()
