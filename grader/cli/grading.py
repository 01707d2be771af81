"""``grader grade`` and ``grader render``: one shader through a local pool, as the service grades it."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape
from rich.table import Table

from grader import i18n
from grader.cli.common import ASSIGNMENT, TIMEOUT, AssetsOpt, AssignmentOpt, TimeoutOpt, console, err, local_pool, read
from grader.engine.result import Result, Status

app = typer.Typer()


@app.command()
def grade(file: Path, assignment: AssignmentOpt = ASSIGNMENT, assets: AssetsOpt = None,
          as_json: Annotated[bool, typer.Option("--json", help="print exactly one JSON object")] = False,
          images: Annotated[Path | None, typer.Option("--images", help="write student/reference/diff PNGs of visible cases here")] = None,
          flip: Annotated[bool, typer.Option("--flip", help="also compute NVIDIA FLIP (slower)")] = False,
          timeout: TimeoutOpt = TIMEOUT,
          lang: Annotated[str, typer.Option("--lang", help="language of the messages: en (default) or ja")] = "en") -> None:
    """Grade one fragment shader."""
    if i18n.normalize(lang) is None:
        err.print(f"[red]unknown language {lang!r}[/red]: use one of {', '.join(i18n.LANGUAGES)}")
        raise typer.Exit(2)
    data = read(file)
    with local_pool(assignment, assets, timeout=timeout) as pool:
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
        print_result(file, result)


def print_result(file: Path, r: Result) -> None:
    """A result for a person: status and score, the compiler's diagnostics, a table of cases, flags, findings, notes."""
    colour = {"graded": "green" if r.score >= 0.95 * r.max_score else "yellow"}.get(r.status.value, "red")
    console.print(f"[bold]{file.name}[/bold]  [{colour}]{r.status.value}[/{colour}]  "
                  f"score [bold]{r.score:g}[/bold] / {r.max_score:g}   ({r.assets} assets, {r.elapsed_s:.2f} s)")
    if r.message and r.status != Status.graded:
        console.print(f"  {r.message}")
    for d in r.diagnostics:
        console.print(f"  [red]{d.severity}[/red] {escape(d.located())}")
        if d.explanation:  # ours, beside the compiler's words
            console.print(f"      [dim]{escape(d.explanation)}[/dim]")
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
           assignment: AssignmentOpt = ASSIGNMENT, assets: AssetsOpt = None, timeout: TimeoutOpt = TIMEOUT) -> None:
    """Render one frame exactly as the course's program shows it at phase t."""
    data = read(file)
    with local_pool(assignment, assets, timeout=timeout) as pool:
        outcome = pool.render(data, t)
    if outcome.png is None:
        print_result(file, outcome.result)
        raise typer.Exit(1)
    out.write_bytes(outcome.png)
    flags = f" (flags: {', '.join(outcome.result.flags)})" if outcome.result.flags else ""
    console.print(f"wrote {out} at t = {t:g} with {outcome.result.assets} assets{flags}")
