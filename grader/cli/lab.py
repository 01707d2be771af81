"""The lab's measurements as tables: ``grader tradeoff``, ``grader stress``, ``grader bench``
(:mod:`grader.lab`). They measure; only ``stress`` and ``bench`` fail (exit 1), on a result
that is not finite or a hostile mix graded wrong."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from grader.cli.common import ASSIGNMENT, AssetsOpt, AssignmentOpt, console, default, err, load, read
from grader.engine.assets import resolve
from grader.engine.assignment import Assignment
from grader.lab import bench as bench_mod
from grader.lab import poses as poses_mod
from grader.lab import stress as stress_mod
from grader.lab import tradeoff as tradeoff_mod

app = typer.Typer()


@app.command()
def tradeoff(assignment: AssignmentOpt = ASSIGNMENT, assets: AssetsOpt = None,
             plot: Annotated[Path | None, typer.Option("--plot", help="write the error-vs-time plot (PNG)")] = None,
             poses: Annotated[bool, typer.Option("--poses", help="instead: the pose study (grades over the whole spin, pose search)")] = False,
             golds: Annotated[bool, typer.Option("--golds", help="instead: the spin gold at 2x and 0.5x against the 1x one")] = False,
             spin: Annotated[int, typer.Option("--spin", help="--poses, --golds: spin angles per condition")] = default(poses_mod.study, "n"),
             shown_between: Annotated[tuple[float, float] | None, typer.Option(
                 "--shown-between", help="--poses: one shown pose of the first condition within these degrees")] = None) -> None:
    """Sweep render scale, MSAA, case set and metric; print time and score error against a gold configuration."""
    a = load(assignment, assets)
    if golds and poses:
        raise typer.BadParameter("--golds and --poses are two studies: run one at a time")
    asset_sets = [None] + ([assets] if assets else [])
    if golds:
        _golds(a, asset_sets, spin)
    elif poses:
        _poses(a, asset_sets, spin, shown_between)
    else:
        _sweep(a, assignment, assets, plot)


def _golds(a: Assignment, asset_sets: list[str | None], spin: int) -> None:
    t = Table("assets", "spin gold", "mean |d| vs 1x", "max |d|", "worst", "Spearman",
              title=f"{a.name}: spin golds at other resolutions against the 1x one ({spin} angles)")
    for r in poses_mod.golds(a, asset_sets, spin, echo=console.print):
        t.add_row(r["assets"], f"{r['scale']:g}x, {r['angles']} angles", f"{r['mean_err']:.2f}", f"{r['max_err']:.2f}",
                  r["worst"], f"{r['spearman']:.4f}")
    console.print(t)


def _poses(a: Assignment, asset_sets: list[str | None], spin: int, shown_between: tuple[float, float] | None) -> None:
    study = poses_mod.study(a, asset_sets, spin, echo=console.print, shown_between=shown_between)
    t = Table("assets", "cases", "median ms", "mean |d| vs spin gold", "max |d|", "worst",
              title=f"{a.name}: grades against each condition over the whole spin ({spin} angles)")
    for kind, s in study["sets"].items():
        d, p = s["default_err"], s["pick_err"]
        t.add_row(kind, "the spec's", f"{s['default']['median_ms']:.1f}", f"{d['mean_err']:.2f}", f"{d['max_err']:.2f}", d["worst"])
        t.add_row(kind, "searched", "", f"{p['mean_err']:.2f}", f"{p['max_err']:.2f}", p["worst"])
    console.print(t)
    console.print("searched poses (degrees of spin, at scale): " + "; ".join(
        f"{k}: {', '.join(f'{ang:g}' + ('' if sc == 1.0 else f' at {sc:g}') for ang, sc in vs)}" for k, vs in study["pick"].items()))


def _sweep(a: Assignment, assignment: str, assets: str | None, plot: Path | None) -> None:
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
def stress(shader: Annotated[Path | None, typer.Argument(help="shader to stress (default: the reference)")] = None,
           assignment: AssignmentOpt = ASSIGNMENT, assets: AssetsOpt = None,
           stability: Annotated[bool, typer.Option("--stability/--no-stability",
                                                   help="also grade the calibration set under jitter and noise")] = True) -> None:
    """Extreme cases (poles, grazing light, bump strength, shininess, sizes), metric edge cases, score stability."""
    a = load(assignment, assets)
    data = read(shader) if shader else (a.folder / a.spec.shaders.reference).read_bytes()
    bad = _extremes(a, data, shader, assets) + _edges(a, assets)
    if stability:
        bad += _stability(a, assets)
    if bad:
        err.print(f"[red]unstable:[/red] {', '.join(bad)}")
        raise typer.Exit(1)


def _extremes(a: Assignment, data: bytes, shader: Path | None, assets: str | None) -> list[str]:
    """The extreme-case table; the cases whose render is not finite."""
    rows = stress_mod.extreme_cases(a, data, assets)
    table = Table("case", "status", "score", "NaN/Inf px", "out of [0,1] px", "reference NaN px (excluded)", "footprint px", "note",
                  title=f"{a.name}: {shader or 'reference'} on extreme cases ({resolve(assets).kind} assets)")
    for r in rows:
        table.add_row(r.case, r.status, f"{r.score:.1f}", str(r.nonfinite_px), str(r.out_of_range_px),
                      str(r.reference_nonfinite_px), str(r.footprint_px), r.note)
    console.print(table)
    return [r.case for r in rows if not r.finite]


def _edges(a: Assignment, assets: str | None) -> list[str]:
    """The metric edge-case table; the renders whose grade is not finite and meaningful."""
    edges = stress_mod.metric_edges(a, assets)
    t2 = Table("render", "status", "score", "flags", "finite and in range", title="metric edge cases")
    for name, r in edges:
        t2.add_row(name, r.status.value, f"{r.score:g}", " ".join(r.flags), "yes" if stress_mod.finite_and_meaningful(r) else "[red]NO[/red]")
    console.print(t2)
    return [n for n, r in edges if not stress_mod.finite_and_meaningful(r)]


def _stability(a: Assignment, assets: str | None) -> list[str]:
    """The score-stability table; the worst shader when the grader itself adds too much change."""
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
    return [f"stability {worst['file']}"] if worst["max_excess"] > stress_mod.MAX_STABLE_DELTA else []


@app.command()
def bench(assignment: AssignmentOpt = ASSIGNMENT, assets: AssetsOpt = None,
          quick: Annotated[bool, typer.Option("--quick", help="fewer repetitions")] = False) -> None:
    """Measure cold vs warm latency, throughput, fast SSIM, and a hostile mix (prints a table)."""
    load(assignment, assets)
    n = bench_mod.QUICK if quick else {}
    out = bench_mod.run(assignment, assets, echo=console.print, **n)
    if out["mix_wrong"] or out["busy_mix_wrong"]:
        raise typer.Exit(1)
