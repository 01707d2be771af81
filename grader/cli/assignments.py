"""An assignment's own checks and its folder: ``grader calibrate``, ``grader refs check|update``,
``grader assignment list|new``."""

from __future__ import annotations

import os
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from grader.cli.common import (
    ASSIGNMENT,
    AssetsOpt,
    AssignmentOpt,
    DataOpt,
    console,
    course,
    default,
    err,
    load,
    local_pool,
    usage_error,
)
from grader.engine import assignment as assignment_mod
from grader.engine.assets import resolve
from grader.instructor import calibrate as calibrate_mod
from grader.instructor import refs, scaffold
from grader.sandbox import PoolConfig

app = typer.Typer()
refs_app = typer.Typer(help="Golden renders of the references and drift checks.", no_args_is_help=True)
assignment_app = typer.Typer(help="Installed assignments and new ones.", no_args_is_help=True)
app.add_typer(refs_app, name="refs")
app.add_typer(assignment_app, name="assignment")


@app.command()
def calibrate(assignment: AssignmentOpt = ASSIGNMENT, assets: AssetsOpt = None,
              check: Annotated[bool, typer.Option("--check", help="exit 1 when a band or the margin fails")] = False,
              workers: Annotated[int, typer.Option("--workers", "-j")] = default(PoolConfig, "workers"),
              data: DataOpt = None) -> None:
    """Grade the calibration set and compare every shader with its expected band (the course's textures)."""
    assets = course(data, assets=assets)[0].assets
    spec = load(assignment, assets)
    gradings = len(spec.calibration.shaders)
    with local_pool(assignment, assets, workers=PoolConfig(workers=workers).workers_for(gradings)) as pool:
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


def _loaded(assignment: str | None, assets: str | None) -> dict[str, assignment_mod.Assignment]:
    """The assignments a refs command covers (one, or every installed one), each checked (exit 2)."""
    return {name: load(name, assets) for name in ([assignment] if assignment else assignment_mod.available())}


def _references(names: list[str], assets: str | None) -> Iterator[tuple[dict, dict]]:
    """Each assignment's references and starters rendered now, with the renderer's description, in
    the order named: one pool for all of them, a worker per core rendering one assignment each."""
    with local_pool(names[0], assets, workers=max(1, min(len(names), os.cpu_count() or 1))) as pool, \
            ThreadPoolExecutor(pool.size) as ex:
        yield from ex.map(pool.references, names)


@refs_app.command("check")
def refs_check(assignment: Annotated[str | None, typer.Option("--assignment", "-a", help="default: every installed one")] = None,
               assets: AssetsOpt = None,
               out: Annotated[Path, typer.Option("--out", help="where new and difference images go on failure")] = Path("refs-failures"),
               data: DataOpt = None) -> None:
    """Re-render every reference and starter and compare with the goldens; exit 1 on drift."""
    assets = course(data, assets=assets)[0].assets
    failed = False
    loaded = _loaded(assignment, assets)
    kind = resolve(assets).kind
    for a, (arrays, info) in zip(loaded.values(), _references(list(loaded), assets)):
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
def refs_update(assignment: Annotated[str | None, typer.Option("--assignment", "-a")] = None, assets: AssetsOpt = None,
                data: DataOpt = None) -> None:
    """Regenerate goldens and manifest (built-in: PNGs and numbers; course assets: numbers only)."""
    assets = course(data, assets=assets)[0].assets
    loaded = _loaded(assignment, assets)
    kind = resolve(assets).kind
    for a, (arrays, info) in zip(loaded.values(), _references(list(loaded), assets)):
        changes = refs.update(a, arrays, info, kind)
        console.print(f"{a.name} ({kind} assets): " + (", ".join(changes) if changes else "no change"))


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
def assignment_new(name: str, template: Annotated[str, typer.Option("--from", help="assignment to start from")] = default(scaffold.new, "template"),
                   root: Annotated[Path | None, typer.Option("--root",
                                                             help="assignments folder (default: $GRADER_ASSIGNMENTS or "
                                                                  "reference_shaders/)")] = None) -> None:
    """Scaffold reference_shaders/NAME/ (spec, vertex shader, starter, reference, empty calibration set)."""
    try:
        folder = scaffold.new(name, template, root)
    except (ValueError, FileExistsError, FileNotFoundError) as exc:
        raise usage_error(str(exc)) from None
    console.print(f"created {folder}: edit assignment.toml, {', '.join(scaffold.EDIT_FIRST)}; "
                  f"add calibration shaders; then `grader refs update --assignment {name}`")
