"""``grader``: the command line. Each command is a few lines over the engine's public API."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console
from rich.table import Table

from grader.engine import assignment as assignment_mod
from grader.engine.assets import AssetError, resolve
from grader.engine.result import Result, Status
from grader.instructor import calibrate as calibrate_mod
from grader.sandbox import PoolConfig, WorkerPool

app = typer.Typer(add_completion=False, no_args_is_help=True, help="Autograder for GLSL shader homework.")
# in logs and pipes (CI), use a width that keeps tables whole
console = Console() if sys.stdout.isatty() else Console(width=160)
err = Console(stderr=True) if sys.stderr.isatty() else Console(stderr=True, width=160)

AssignmentOpt = Annotated[str, typer.Option("--assignment", "-a", help="assignment name or folder")]
AssetsOpt = Annotated[Optional[str], typer.Option("--assets", help="course assets folder (default: $GRADER_ASSETS, else built-in)")]
TimeoutOpt = Annotated[float, typer.Option("--timeout", help="budget per submission in CPU seconds of its worker (wall seconds on a GPU)")]


def _pool(assignment: str, assets: str | None, workers: int = 1, timeout: float = 10.0) -> WorkerPool:
    try:
        assignment_mod.load(assignment)
        resolve(assets)
    except (FileNotFoundError, AssetError) as exc:
        err.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(2)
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
          timeout: TimeoutOpt = 10.0) -> None:
    """Grade one fragment shader."""
    data = _read(file)
    with _pool(assignment, assets, timeout=timeout) as pool:
        outcome = pool.grade(data, images=images is not None, flip=flip or images is not None)
    result = outcome.result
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
        where = f"line {d.line}: " if d.line else ""
        console.print(f"  [red]{d.severity}[/red] {where}{d.message}")
    if r.cases:
        table = Table("case", "shown", "score", "SSIM", "SSIM p5", "relief", "FLIP", "NaN px")
        for c in r.cases:
            table.add_row(c.name, "yes" if c.visible else "hidden", f"{c.score:.2f}", f"{c.ssim:.4f}",
                          f"{c.ssim_low:.4f}", "-" if c.relief is None else f"{c.relief:.2f}",
                          "-" if c.flip is None else f"{c.flip:.4f}", str(c.nonfinite_pixels))
        console.print(table)
    for flag in r.flags:
        console.print(f"  [yellow]flag[/yellow] {flag}")
    for note in r.notes:
        console.print(f"  note: {note}")


@app.command()
def render(file: Path, t: Annotated[float, typer.Option("--t", help="animation phase in [0, 1)")] = 0.0,
           out: Annotated[Path, typer.Option("--out", help="PNG to write")] = Path("frame.png"),
           assignment: AssignmentOpt = "ggsample09", assets: AssetsOpt = None, timeout: TimeoutOpt = 10.0) -> None:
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
    spec = assignment_mod.load(assignment)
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
    kind = resolve(assets).kind
    for name in _assignments_arg(assignment):
        a = assignment_mod.load(name)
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

    kind = resolve(assets).kind
    for name in _assignments_arg(assignment):
        a = assignment_mod.load(name)
        with _pool(name, assets) as pool:
            arrays, info = pool.references(name)
        changes = refs.update(a, arrays, info, kind)
        console.print(f"{a.name} ({kind} assets): " + (", ".join(changes) if changes else "no change"))


@app.command()
def bulk(source: Annotated[Path, typer.Argument(help="folder of .frag files, unpacked Moodle folder, or Moodle ZIP")],
         out: Annotated[Path, typer.Option("--out", help="output folder")],
         assignment: AssignmentOpt = "ggsample09", assets: AssetsOpt = None,
         jobs: Annotated[int, typer.Option("--jobs", "-j", help="grading workers (0: one per core, plus one)")] = 0,
         worksheet: Annotated[Optional[Path], typer.Option("--worksheet", help="Moodle offline grading worksheet CSV to fill")] = None,
         resume: Annotated[bool, typer.Option("--resume", help="skip entries already graded with the same content")] = False,
         gradescope: Annotated[bool, typer.Option("--gradescope", help="also write Gradescope results.json files")] = False,
         timeout: Annotated[float, typer.Option("--timeout", help="budget per submission in CPU seconds of its worker (wall seconds on a GPU)")] = 5.0,
         broker: Annotated[Optional[str], typer.Option("--broker", help="Celery broker URL: grade on the worker farm")] = None) -> None:
    """Grade a whole class into grades.csv, per-student JSON, report.html (and a filled worksheet)."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    from grader.instructor import bulk as bulk_mod

    if not source.exists():
        err.print(f"[red]error:[/red] {source} does not exist")
        raise typer.Exit(2)
    try:
        assignment_mod.load(assignment)
        resolve(assets)
        if worksheet is not None:
            from grader.instructor.lms.moodle import read_worksheet

            read_worksheet(worksheet)
    except (FileNotFoundError, AssetError, ValueError) as exc:
        err.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(2)
    columns = (TextColumn("grading"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), TextColumn("eta"), TimeRemainingColumn())
    with Progress(*columns, console=err, transient=False) as bar:
        task = bar.add_task("grading", total=None)
        summary = bulk_mod.run(source, assignment, out, jobs=jobs, worksheet=worksheet, resume=resume,
                               gradescope_out=gradescope, assets=assets, timeout_s=timeout, broker=broker,
                               progress=lambda done, total: bar.update(task, completed=done, total=total))
    graded, errors = summary.graded(), summary.errors()
    median = summary.median()
    reused = sum(r.reused for r in summary.rows)
    console.print(f"{len(summary.rows)} entries: {len(graded)} graded, {len(errors)} with errors"
                  + (f", {reused} reused (--resume)" if reused else "")
                  + f"; median score {'-' if median is None else f'{median:g}'}; {summary.wall_s:.1f} s")
    for s in summary.skipped:
        console.print(f"  skipped {s}")
    if worksheet is not None:
        console.print(f"worksheet: {summary.worksheet_filled} rows filled, {len(summary.unmatched)} left unchanged"
                      + (f" ({', '.join(summary.unmatched[:10])})" if summary.unmatched else ""))
    console.print(f"wrote {out / 'grades.csv'}, {out / 'report.html'}, {out / 'json'}/")
    if summary.interrupted:
        err.print("[yellow]interrupted: the output holds what was graded; run again with --resume[/yellow]")
        raise typer.Exit(130)


@app.command()
def tradeoff(assignment: AssignmentOpt = "ggsample09", assets: AssetsOpt = None,
             plot: Annotated[Optional[Path], typer.Option("--plot", help="write the error-vs-time plot (PNG)")] = None) -> None:
    """Sweep render scale, MSAA, case set and metric; print time and score error against a gold configuration."""
    from grader.lab import tradeoff as tradeoff_mod

    a = assignment_mod.load(assignment)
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
        tradeoff_mod.plot(rows, plot)
        console.print(f"wrote {plot}")


@app.command()
def stress(shader: Annotated[Optional[Path], typer.Argument(help="shader to stress (default: the reference)")] = None,
           assignment: AssignmentOpt = "ggsample09", assets: AssetsOpt = None,
           stability: Annotated[bool, typer.Option("--stability/--no-stability", help="also grade the calibration set under jitter and noise")] = True) -> None:
    """Extreme cases (poles, grazing light, bump strength, shininess, sizes), metric edge cases, score stability."""
    from grader.lab import stress as stress_mod

    a = assignment_mod.load(assignment)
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
        t3 = Table("calibration shader", "score", "max |d|", "worst perturbation", title="score stability (points)")
        for r in st:
            t3.add_row(r["file"], f"{r['baseline']:.2f}", f"{r['max_delta']:.2f}", r["worst"])
        console.print(t3)
        worst = max(st, key=lambda r: r["max_delta"])
        console.print(f"worst change: {worst['max_delta']:.2f} points ({worst['file']}, {worst['worst']})")
        if worst["max_delta"] > 1.0:
            bad.append(f"stability {worst['file']}")
    if bad:
        err.print(f"[red]unstable:[/red] {', '.join(bad)}")
        raise typer.Exit(1)


@app.command()
def bench(assignment: AssignmentOpt = "ggsample09", assets: AssetsOpt = None,
          quick: Annotated[bool, typer.Option("--quick", help="fewer repetitions")] = False) -> None:
    """Measure cold vs warm latency, throughput, fast SSIM, and a hostile mix (prints a table)."""
    from grader.lab import bench as bench_mod

    n = dict(n_latency=20, n_throughput=40, n_cold=2) if quick else {}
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

    return Store(data)


@roster_app.command("import")
def roster_import(csv_file: Path, data: DataOpt = None,
                  rotate: Annotated[bool, typer.Option("--rotate", help="new tokens for every row (the old ones stop working)")] = False) -> None:
    """Create or update students from a CSV (student_id, name, email).

    Prints student_id<TAB>token for the students who get a token: new ones (no token yet), or
    every row with --rotate. Everyone else keeps the token they have, so a late student can be
    added to the file without locking the class out. Empty name or email cells keep the stored
    value. One student's token: `grader token create --student ID --rotate`."""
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
        user = store.upsert_user(sid, (row.get("name") or "").strip(), (row.get("email") or "").strip())
        if rotate or not store.has_token(user):
            print(f"{sid}\t{store.issue_token(user)}")
            issued += 1
        else:
            kept += 1
    print(f"{issued} token(s) issued, {kept} student(s) kept their token"
          + ("" if rotate or not kept else " (--rotate replaces them)"), file=sys.stderr)


@token_app.command("create")
def token_create(instructor: Annotated[bool, typer.Option("--instructor", help="an instructor token")] = False,
                 student: Annotated[Optional[str], typer.Option("--student", help="a token for this student id")] = None,
                 name: Annotated[str, typer.Option("--name", help="set the name (default: keep the stored one)")] = "",
                 rotate: Annotated[bool, typer.Option("--rotate", help="replace the user's token (the old one and its page sessions stop working)")] = False,
                 data: DataOpt = None) -> None:
    """Issue a token; the token alone is printed on the last line. A user who already has one
    needs --rotate: issuing a token revokes the previous one."""
    import secrets

    store = _store(data)
    if not instructor and not student:
        err.print("[red]error:[/red] say --instructor or --student ID")
        raise typer.Exit(2)
    existing = store.user(student) if student else None
    if existing is not None and store.has_token(existing) and not rotate:  # refused before anything changes
        err.print(f"[red]error:[/red] {existing.student_id} already has a token; --rotate replaces it (the old one stops working)")
        raise typer.Exit(2)
    if instructor:
        user = store.upsert_user(student or f"instructor-{secrets.token_hex(3)}",
                                 name or ("" if existing else "Instructor"), role="instructor")
    else:
        user = store.upsert_user(student, name)  # type: ignore[arg-type]
    print(f"token for {user.student_id} ({user.role}):", file=sys.stderr)
    print(store.issue_token(user))


@app.command()
def worker(concurrency: Annotated[int, typer.Option("--concurrency", "-c", help="grading processes on this machine")] = 2,
           loglevel: Annotated[str, typer.Option("--loglevel")] = "INFO",
           assets: AssetsOpt = None) -> None:
    """Run a Celery grading worker (broker: $GRADER_BROKER_URL); each process keeps a warm sandbox."""
    import os

    if assets is not None:
        os.environ["GRADER_ASSETS"] = assets
    try:
        resolve(os.environ.get("GRADER_ASSETS") or None)
    except AssetError as exc:
        err.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(2)
    from grader.sandbox.celery import app as celery_app

    celery_app.worker_main(["worker", "--concurrency", str(concurrency), "--loglevel", loglevel])


@app.command()
def serve(host: Annotated[str, typer.Option("--host")] = "127.0.0.1", port: Annotated[int, typer.Option("--port")] = 8000,
          data: DataOpt = None, assets: AssetsOpt = None,
          workers: Annotated[int, typer.Option("--workers", "-j", help="grading workers (0: one per core, plus one)")] = 0,
          demo: Annotated[bool, typer.Option("--demo", help="create a demo roster and print its tokens")] = False) -> None:
    """Run the grading service (FastAPI + uvicorn over the warm worker pool)."""
    import os

    import uvicorn

    from grader.service.app import create_app
    from grader.service.server import uvicorn_options
    from grader.service.settings import Settings

    if data is not None:
        os.environ["GRADER_DATA_DIR"] = str(data)
    if assets is not None:
        os.environ["GRADER_ASSETS"] = assets
    if workers:
        os.environ["GRADER_WORKERS"] = str(workers)
    settings = Settings()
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
