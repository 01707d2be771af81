"""``grader bench``: cold vs warm latency, throughput, fast-SSIM check, and a hostile mix.

Prints tables; the numbers go in docs/PERFORMANCE.md. Speed is measured here, never asserted
in tests.
"""

from __future__ import annotations

import os
import platform
import statistics
import time

import numpy as np

from grader.engine import assignment as assignment_mod
from grader.engine.result import Status
from grader.lab.samples import (
    BUSY_PROCESSES,
    Sample,
    calibration_samples,
    hostile_samples,
    never_seen,
    saturated,
)
from grader.sandbox import PoolConfig, WorkerPool
from grader.settings import DEFAULT_ASSIGNMENT

MIX_SIZE = 100  # submissions in the hostile mix, the hostile ones among them
MIX_SPACING = 8  # a hostile submission every this many, from the MIX_OFFSET-th on
MIX_OFFSET = 5
QUICK = dict(n_latency=20, n_throughput=40, n_cold=2)  # ``grader bench --quick``


def _pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def run(assignment: str = DEFAULT_ASSIGNMENT, assets: str | None = None, n_latency: int = 60, n_throughput: int = 120,
        n_cold: int = 5, timeout_s: float = 3.0, echo=print) -> dict:
    a = assignment_mod.load(assignment)
    samples = calibration_samples(a)
    stamp = int(time.time() * 1000) % 10_000_000 * 1000  # "never seen" shaders differ from every earlier run's
    cores = os.cpu_count() or 1
    out: dict = {"machine": f"{platform.node()} {platform.machine()}, {cores} cores", "date": time.strftime("%Y-%m-%d")}
    cold = _cold(a, assets, samples, n_cold)
    out.update(_warm(a, assets, samples, n_latency, stamp, cold))
    stamp += n_latency
    out.update(_throughput(a, assets, samples, n_throughput, cores, stamp))
    out.update(ssim_check())  # fast SSIM against scikit-image on a real render-sized crop
    out.update(findings_cost(a, assets, samples))  # what the findings add to a warm grade
    # a hostile mix: MIX_SIZE submissions, some hostile, on all cores; then again while the machine
    # is saturated by other work (a grade is a fact about the shader, not the machine's load)
    for key, busy in (("mix", 0), ("busy_mix", BUSY_PROCESSES)):
        with saturated(busy):
            out.update({f"{key}_{k}": v for k, v in hostile_mix(a, samples, assets, cores, timeout_s).items()})
    _report(out, cores, echo)
    return out


def _cold(a: assignment_mod.Assignment, assets: str | None, samples: list[Sample], n_cold: int) -> list[float]:
    """Seconds per submission with a fresh process (context, textures, references from the disk cache) each."""
    cold = []
    for i in range(n_cold):
        t0 = time.perf_counter()
        with WorkerPool(PoolConfig(assignment=a.loaded_as, assets=assets, workers=1)) as pool:
            pool.grade(samples[i % len(samples)].data)
        cold.append(time.perf_counter() - t0)
    return cold


def _warm(a: assignment_mod.Assignment, assets: str | None, samples: list[Sample], n_latency: int, stamp: int,
          cold: list[float]) -> dict:
    """One warm worker, sequential submissions: shaders seen before, and never-seen copies of them."""
    output = a.spec.render.fragment_output
    with WorkerPool(PoolConfig(assignment=a.loaded_as, assets=assets, workers=1)) as pool:
        renderer = pool.renderer
        for s in samples:  # every calibration shader once: the "seen before" rows hit the driver's cache
            pool.grade(s.data)
        warm, fresh, mismatched = [], [], []
        for i in range(n_latency):
            t0 = time.perf_counter()
            seen = pool.grade(samples[i % len(samples)].data).result
            warm.append(time.perf_counter() - t0)
            new = never_seen(samples[i % len(samples)], stamp + i, output)
            t0 = time.perf_counter()
            r = pool.grade(new.data).result
            fresh.append(time.perf_counter() - t0)
            if (r.status, r.score) != (seen.status, seen.score):
                mismatched.append(new.name)
    c = statistics.median(cold)
    return {"renderer": renderer, "cold_median_ms": c * 1000,
            "warm_median_ms": statistics.median(warm) * 1000, "warm_p95_ms": _pct(warm, 95) * 1000,
            "warm_speedup": c / statistics.median(warm),
            "fresh_median_ms": statistics.median(fresh) * 1000, "fresh_p95_ms": _pct(fresh, 95) * 1000,
            "fresh_speedup": c / statistics.median(fresh), "fresh_mismatched": mismatched}


def _throughput(a: assignment_mod.Assignment, assets: str | None, samples: list[Sample], n_throughput: int,
                cores: int, stamp: int) -> dict:
    """Submissions a second with 1 worker and with one per core, for shaders seen before and never seen."""
    output = a.spec.render.fragment_output
    out = {}
    items = [(i, samples[i % len(samples)].data) for i in range(n_throughput)]
    for workers in sorted({1, cores}):
        lp = 1 if workers > 1 else None
        with WorkerPool(PoolConfig(assignment=a.loaded_as, assets=assets, workers=workers, lp_threads=lp)) as pool:
            list(pool.grade_many(items[:workers * 2]))
            t0 = time.perf_counter()
            n = sum(1 for _ in pool.grade_many(items))
            out[f"throughput_{workers}"] = n / (time.perf_counter() - t0)
            stamp += n_throughput
            new = [(i, never_seen(samples[i % len(samples)], stamp + i, output).data) for i in range(n_throughput)]
            t0 = time.perf_counter()
            n = sum(1 for _ in pool.grade_many(new))
            out[f"fresh_throughput_{workers}"] = n / (time.perf_counter() - t0)
    return out


def hostile_mix(a: assignment_mod.Assignment, samples: list[Sample], assets: str | None, cores: int,
                timeout_s: float) -> dict:
    """:data:`MIX_SIZE` submissions, the hostile ones among them, on all cores: wall time, and every
    verdict that differs from what the submission gets alone on a fresh pool."""
    hostile = hostile_samples(a)
    mix = [(("good", i), samples[i % len(samples)].data) for i in range(MIX_SIZE - len(hostile))]
    for k, h in enumerate(hostile):
        mix.insert(k * MIX_SPACING + MIX_OFFSET, (("hostile", k), h.data))
    with WorkerPool(PoolConfig(assignment=a.loaded_as, assets=assets, workers=cores, timeout_s=timeout_s,
                               lp_threads=1 if cores > 1 else None)) as pool:
        expected = {s.name: pool.grade(s.data).result.score for s in samples}  # verdicts alone on a fresh pool
        t0 = time.perf_counter()
        results = dict(pool.grade_many(mix))
        wall = time.perf_counter() - t0
    wrong = []
    for (kind, i), outcome in results.items():
        r = outcome.result
        if kind == "hostile":
            if r.status != hostile[i].expect:
                wrong.append(f"{hostile[i].name}: {r.status.value} (expected {hostile[i].expect.value})")
        elif r.status != Status.graded or abs(r.score - expected[samples[i % len(samples)].name]) > 1e-6:
            wrong.append(f"{samples[i % len(samples)].name}: {r.status.value} {r.score}")
    return {"wall_s": wall, "wrong": wrong,
            "verdicts": {hostile[i].name: results[("hostile", i)].result.status.value for i in range(len(hostile))}}


def findings_cost(a: assignment_mod.Assignment, assets: str | None, samples: list[Sample], repeat: int = 3) -> dict:
    """Milliseconds a warm grader spends on findings per submission (one grader in this process,
    every calibration shader ``repeat`` times): matching the renders against the known mistakes,
    reading the linked program (one probe link), and the unlit probe's extra draws; medians over
    the submissions below full marks (the others skip them) and over all."""
    from grader.engine import assets as assets_mod
    from grader.engine import grading, intake

    g = grading.Grader(a, assets_mod.resolve(assets))
    try:
        sources = [intake.decode(s.data) for s in samples]
        for src in sources:  # the driver's shader cache, as in the warm rows
            g.grade(src)
        below: dict[str, list[float]] = {"match": [], "program": [], "probe": [], "total": []}
        every, grade_ms = [], []
        for _ in range(repeat):
            for src in sources:
                t0 = time.perf_counter()
                r = g.grade(src).result
                grade_ms.append((time.perf_counter() - t0) * 1000)
                t = {k: v * 1000 for k, v in g.timings.items()}
                every.append(sum(t.values()))
                if r.score < r.max_score:
                    for k in ("match", "program", "probe"):
                        below[k].append(t[k])
                    below["total"].append(sum(t.values()))
    finally:
        g.close()
    return {"findings_" + k: statistics.median(v) if v else 0.0 for k, v in below.items()} | {
        "findings_all_median_ms": statistics.median(every), "findings_grade_median_ms": statistics.median(grade_ms),
        "findings_below_full": len(below["total"]) // repeat, "findings_samples": len(sources)}


def ssim_check(repeat: int = 20) -> dict:
    from skimage.metrics import structural_similarity

    from grader.engine import metrics as score

    rng = np.random.RandomState(0)
    ref = rng.random_sample((400, 400)).astype(np.float32)
    ref = score._blur(ref, score.gaussian_kernel(3.0))
    stu = np.clip(ref + rng.normal(0, 0.02, ref.shape).astype(np.float32), 0, 1)

    def fast():
        return score.ssim_map(ref, stu)

    def slow():
        return structural_similarity(ref, stu, gaussian_weights=True, sigma=1.5, use_sample_covariance=False,
                                     data_range=1.0, full=True)

    def timed(fn):
        fn()
        t0 = time.perf_counter()
        for _ in range(repeat):
            fn()
        return (time.perf_counter() - t0) / repeat

    t_fast, t_slow = timed(fast), timed(slow)
    m_fast = fast()
    m_slow_mean, m_slow = slow()
    return {"ssim_fast_ms": t_fast * 1000, "ssim_skimage_ms": t_slow * 1000, "ssim_speedup": t_slow / t_fast,
            "ssim_max_pixel_diff": float(np.abs(m_fast - m_slow).max()),
            "ssim_mean_diff": abs(float(m_fast[5:-5, 5:-5].mean(dtype=np.float64)) - m_slow_mean)}


def _report(o: dict, cores: int, echo) -> None:
    echo(f"machine: {o['machine']}; renderer: {o['renderer']}; date: {o['date']}")
    echo(f"cold (fresh process per submission), median: {o['cold_median_ms']:.0f} ms")
    echo("| warm pool | shader seen before | never-seen shader |")
    echo("|---|---|---|")
    echo(f"| median latency | {o['warm_median_ms']:.1f} ms | {o['fresh_median_ms']:.1f} ms |")
    echo(f"| p95 latency | {o['warm_p95_ms']:.1f} ms | {o['fresh_p95_ms']:.1f} ms |")
    echo(f"| speed-up over cold | {o['warm_speedup']:.1f}x | {o['fresh_speedup']:.1f}x |")
    echo(f"| throughput, 1 worker | {o['throughput_1']:.1f} /s | {o['fresh_throughput_1']:.1f} /s |")
    if cores > 1:
        echo(f"| throughput, {cores} workers | {o[f'throughput_{cores}']:.1f} /s | {o[f'fresh_throughput_{cores}']:.1f} /s |")
    echo(f"never-seen copies graded differently from their originals: {len(o['fresh_mismatched'])}")
    echo("| measure | value |")
    echo("|---|---|")
    echo(f"| SSIM 400x400: OpenCV / scikit-image | {o['ssim_fast_ms']:.2f} ms / {o['ssim_skimage_ms']:.2f} ms ({o['ssim_speedup']:.1f}x) |")
    echo(f"| SSIM max pixel difference / mean difference | {o['ssim_max_pixel_diff']:.1e} / {o['ssim_mean_diff']:.1e} |")
    echo(f"| findings, median over the {o['findings_below_full']} of {o['findings_samples']} calibration shaders below "
         f"full marks: known-mistake matching / program facts / unlit probe / all | {o['findings_match']:.2f} / "
         f"{o['findings_program']:.2f} / {o['findings_probe']:.2f} / {o['findings_total']:.2f} ms |")
    echo(f"| findings, median over every submission (in-process warm grade {o['findings_grade_median_ms']:.1f} ms) | "
         f"{o['findings_all_median_ms']:.2f} ms |")
    n = len(o["mix_verdicts"])
    echo(f"| 100-submission mix with {n} hostile, wall | {o['mix_wall_s']:.1f} s |")
    echo(f"| mix: wrong verdicts | {len(o['mix_wrong'])} {'; '.join(o['mix_wrong'])} |")
    echo(f"| the same mix beside {BUSY_PROCESSES} CPU-bound processes, wall | {o['busy_mix_wall_s']:.1f} s |")
    echo(f"| saturated mix: wrong verdicts | {len(o['busy_mix_wrong'])} {'; '.join(o['busy_mix_wrong'])} |")
    echo("hostile verdicts: " + ", ".join(f"{k}={v}" for k, v in o["mix_verdicts"].items()))
