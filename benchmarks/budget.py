"""What the budget's unit costs: the reference's grading against a slow correct shader's, idle and
beside neighbours that slow the machine down (issue 37).

A one-worker pool (one rasterizer thread) grades the assignment's reference (a fresh source each
time, so Mesa's shader cache cannot skip the compile) and a correct shader with a long loop per
fragment, first with the machine otherwise idle, then beside CPU-bound and memory-bound
neighbours, the worker pinned to one core. CPU seconds come from ``/proc/<pid>/stat`` (10 ms
ticks). One table: CPU seconds of each, and their ratio, which is what a budget in references
(``GRADER_BUDGET``) holds fixed. Numbers go in docs/PERFORMANCE.md ("A budget in references").

    .venv/bin/python benchmarks/budget.py [--iterations 2500] [--runs 3]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from grader.sandbox import PoolConfig, WorkerPool  # noqa: E402
from grader.sandbox.pool import cpu_seconds  # noqa: E402

REFERENCE = (ROOT / "reference_shaders" / "ggsample09" / "reference.frag").read_text()
CPU_HOG = "while True: pass"
MEMORY_HOG = ("import numpy as np\na = np.ones(32_000_000, dtype=np.float32); b = np.empty_like(a)\n"
              "while True:\n    np.copyto(b, a); a, b = b, a")
STATES = (("idle", None, 0), ("six CPU-bound neighbours", CPU_HOG, 6), ("two memory-bound neighbours", MEMORY_HOG, 2))


def slow(iterations: int) -> bytes:
    return REFERENCE.replace("  fc = texture(color, tc)",
                             f"  float x = tc.x;\n  for (int i = 0; i < {iterations}; ++i) x = fract(x * 1.0001 + 0.1);\n"
                             "  fc = (1.0 + 1e-6 * x) * texture(color, tc)", 1).encode()


def cost(pool: WorkerPool, data: bytes) -> float:
    (worker,) = pool._workers
    before = cpu_seconds(worker.proc.pid) or 0.0
    result = pool.grade(data).result
    assert result.status.value == "graded", result.message
    return (cpu_seconds(worker.proc.pid) or 0.0) - before


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--iterations", type=int, default=2500)
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    rows = []
    with WorkerPool(PoolConfig(workers=1, lp_threads=1, timeout_s=120, demote_after_s=0)) as pool:
        (worker,) = pool._workers
        for tid in os.listdir(f"/proc/{worker.proc.pid}/task"):  # every thread of the worker on core 0
            os.sched_setaffinity(int(tid), {0})
        for label, hog, n in STATES:
            hogs = [subprocess.Popen([sys.executable, "-c", hog]) for _ in range(n)] if hog else []
            try:
                time.sleep(1 if hogs else 0)
                refs = [cost(pool, REFERENCE.encode() + f"\n// {label} {k} {time.time_ns()}\n".encode()) for k in range(args.runs)]
                loop = cost(pool, slow(args.iterations) + f"\n// {label} {time.time_ns()}\n".encode())
            finally:
                for h in hogs:
                    h.kill()
                    h.wait()
            rows.append((label, min(refs), max(refs), loop))
    print(f"{'machine':<30} {'reference CPU s (min-max)':>26} {'slow CPU s':>11} {'slow / reference':>17}")
    for label, lo, hi, loop in rows:
        print(f"{label:<30} {f'{lo:.2f}-{hi:.2f}':>26} {loop:>11.2f} {loop / lo:>17.1f}")


if __name__ == "__main__":
    main()
