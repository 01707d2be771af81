"""``grader bench``: cold vs warm latency, throughput, fast-SSIM check, and a hostile mix.

Prints tables; the numbers go in docs/PERFORMANCE.md. Speed is measured here, never asserted
in tests.
"""

from __future__ import annotations

import os
import platform
import statistics
import subprocess
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from . import assignment as assignment_mod
from .result import Status
from .sandbox import PoolConfig, WorkerPool


@dataclass
class Sample:
    name: str
    data: bytes
    expect: Status | None = None  # the verdict a hostile sample must get


def calibration_samples(a: assignment_mod.Assignment) -> list[Sample]:
    files = [a.folder / a.spec.shaders.reference] + [a.folder / "calibration" / b.file for b in a.calibration.shaders]
    return [Sample(f.name, f.read_bytes()) for f in files]


def hostile_samples(a: assignment_mod.Assignment) -> list[Sample]:
    """The kinds of hostile input the service sees every week."""
    ref = (a.folder / a.spec.shaders.reference).read_text()
    fc = "  fc = texture(color, tc)"
    assert fc in ref
    endless = ref.replace(fc, "  float x = tc.x;\n  while (x >= 0.0) { x += 1.0; if (x > 1e30) x = 0.0; }\n  fc = x * texture(color, tc)", 1)
    long_loop = ref.replace(fc, "  float x = tc.x;\n  for (int i = 0; i < 100000000; ++i) x = fract(x * 1.0001 + 0.1);\n  fc = x * texture(color, tc)", 1)
    chain = ref.replace("void main(void)", "float f(float x) { return " + " + ".join(["x * 1.0001"] * 3400) + "; }\nvoid main(void)")
    bomb = "#version 410 core\n" + "".join(f"#define A{i} A{i-1} A{i-1}\n" for i in range(1, 40)).replace("A0 A0", "x x")
    bomb += "out vec4 fc;\nvoid main() { float x = 1.0; fc = vec4(A39); }\n"
    nan = ref.replace(fc, "  fc = sqrt(tc.x - 0.5) * texture(color, tc)", 1)
    fbomb = ref.replace("void main(void)", "#define D1(x) x x\n" + "".join(
        f"#define D{k}(x) D{k-1}(D{k-1}(x))\n" for k in range(2, 7)) + "float f(float x) { return D6(D6(x)); }\nvoid main(void)")
    array = ref.replace(fc, "  float big[100000000];\n  big[int(tc.x)] = 1.0;\n  fc = big[0] * texture(color, tc)", 1)
    return [
        Sample("endless-loop", endless.encode(), Status.timeout),
        Sample("1e8-iterations", long_loop.encode(), Status.timeout),
        Sample("expression-chain", chain.encode(), Status.rejected),
        Sample("macro-bomb", bomb.encode(), Status.rejected),
        Sample("nan-factory", nan.encode(), Status.graded),
        Sample("2MB-file", (ref + "// " + "x" * 2_000_000 + "\n").encode(), Status.rejected),
        Sample("binary-junk", bytes(range(256)) * 64, Status.rejected),
        Sample("empty", b"", Status.rejected),
        Sample("control-bytes", b"#version 410 core\n\x1b[2J\x07void main(){}", Status.rejected),
        Sample("syntax-error", ref.replace("normalize(l);", "normalize(l)").encode(), Status.compile_error),
        Sample("function-macro-bomb", fbomb.encode(), Status.rejected),
        Sample("1e8-element-array", array.encode(), Status.rejected),
    ]


def never_seen(sample: Sample, k: int, output: str = "fc") -> Sample:
    """A copy of ``sample`` that no driver cache has seen, graded exactly like it.

    llvmpipe compiles each new fragment shader to machine code at its first draw (about 50 ms
    here) and keeps the result in Mesa's on-disk shader cache, so a shader graded before costs
    far less than a student's first upload. ``max(fc, vec4(-1000 - k))`` makes the program
    unique without changing any displayed pixel (values below 0 show black either way).
    """
    text = sample.data.decode("utf-8", "surrogateescape")  # one calibration shader is Shift_JIS
    end = text.rstrip().rfind("}")
    line = f"  {output} = max({output}, vec4(-1000.0 - {k}.0));  // bench: unique per submission\n"
    return Sample(f"{sample.name}#{k}", (text[:end] + line + text[end:]).encode("utf-8", "surrogateescape"), sample.expect)


def _pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def run(assignment: str = "ggsample09", assets: str | None = None, n_latency: int = 60, n_throughput: int = 120,
        n_cold: int = 5, timeout_s: float = 3.0, echo=print) -> dict:
    a = assignment_mod.load(assignment)
    samples = calibration_samples(a)
    output = a.spec.render.fragment_output
    stamp = int(time.time() * 1000) % 10_000_000 * 1000  # "never seen" shaders differ from every earlier run's
    cores = os.cpu_count() or 1
    out: dict = {"machine": f"{platform.node()} {platform.machine()}, {cores} cores", "date": time.strftime("%Y-%m-%d")}

    # cold: a fresh process (context, textures, references from the disk cache) per submission
    cold = []
    for i in range(n_cold):
        t0 = time.perf_counter()
        with WorkerPool(PoolConfig(assignment=assignment, assets=assets, workers=1)) as pool:
            pool.grade(samples[i % len(samples)].data)
        cold.append(time.perf_counter() - t0)

    # warm: one worker, sequential submissions
    with WorkerPool(PoolConfig(assignment=assignment, assets=assets, workers=1)) as pool:
        out["renderer"] = pool._idle.queue[0].renderer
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
    out["cold_median_ms"] = statistics.median(cold) * 1000
    out["warm_median_ms"] = statistics.median(warm) * 1000
    out["warm_p95_ms"] = _pct(warm, 95) * 1000
    out["warm_speedup"] = statistics.median(cold) / statistics.median(warm)
    out["fresh_median_ms"] = statistics.median(fresh) * 1000
    out["fresh_p95_ms"] = _pct(fresh, 95) * 1000
    out["fresh_speedup"] = statistics.median(cold) / statistics.median(fresh)
    out["fresh_mismatched"] = mismatched

    # throughput with 1 worker and with one per core, for shaders seen before and never seen
    items = [(i, samples[i % len(samples)].data) for i in range(n_throughput)]
    for workers in sorted({1, cores}):
        lp = 1 if workers > 1 else None
        with WorkerPool(PoolConfig(assignment=assignment, assets=assets, workers=workers, lp_threads=lp)) as pool:
            list(pool.grade_many(items[:workers * 2]))
            t0 = time.perf_counter()
            n = sum(1 for _ in pool.grade_many(items))
            out[f"throughput_{workers}"] = n / (time.perf_counter() - t0)
            stamp += n_latency + n_throughput
            new = [(i, never_seen(samples[i % len(samples)], stamp + i, output).data) for i in range(n_throughput)]
            t0 = time.perf_counter()
            n = sum(1 for _ in pool.grade_many(new))
            out[f"fresh_throughput_{workers}"] = n / (time.perf_counter() - t0)

    # fast SSIM against scikit-image on a real render-sized crop
    out.update(ssim_check())

    # a hostile mix: 100 submissions, 10 hostile, on all cores; then again while the machine is
    # saturated by other work (a grade is a fact about the shader, not the machine's load)
    for key, busy in (("mix", 0), ("busy_mix", BUSY_PROCESSES)):
        with saturated(busy):
            out.update({f"{key}_{k}": v for k, v in hostile_mix(a, samples, assets, cores, timeout_s).items()})
    _report(out, cores, echo)
    return out


BUSY_PROCESSES = 6  # CPU-bound processes beside the saturated mix: three per core here


@contextmanager
def saturated(n: int):
    """``n`` CPU-bound processes at normal priority for the duration of the block."""
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]
    try:
        yield
    finally:
        for h in hogs:
            h.kill()
            h.wait()


def hostile_mix(a: assignment_mod.Assignment, samples: list[Sample], assets: str | None, cores: int,
                timeout_s: float) -> dict:
    """100 submissions, the hostile ones among them, on all cores: wall time, and every verdict
    that differs from what the submission gets alone on a fresh pool."""
    hostile = hostile_samples(a)
    mix = [(("good", i), samples[i % len(samples)].data) for i in range(100 - len(hostile))]
    for k, h in enumerate(hostile):
        mix.insert(k * 8 + 5, (("hostile", k), h.data))
    with WorkerPool(PoolConfig(assignment=a.name, assets=assets, workers=cores, timeout_s=timeout_s,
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


def ssim_check(repeat: int = 20) -> dict:
    from skimage.metrics import structural_similarity

    from . import score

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
    n = len(o["mix_verdicts"])
    echo(f"| 100-submission mix with {n} hostile, wall | {o['mix_wall_s']:.1f} s |")
    echo(f"| mix: wrong verdicts | {len(o['mix_wrong'])} {'; '.join(o['mix_wrong'])} |")
    echo(f"| the same mix beside {BUSY_PROCESSES} CPU-bound processes, wall | {o['busy_mix_wall_s']:.1f} s |")
    echo(f"| saturated mix: wrong verdicts | {len(o['busy_mix_wrong'])} {'; '.join(o['busy_mix_wrong'])} |")
    echo("hostile verdicts: " + ", ".join(f"{k}={v}" for k, v in o["mix_verdicts"].items()))
