"""The measured findings' cost (issue 35): every submission graded with and without them, side
by side in one process, alternating, CPU time of the whole process (llvmpipe's threads included).

The submissions per assignment: the reference, every calibration shader, and the mistakes of
tests/engine/test_measured.py that no calibration set holds. Only those below full marks are measured;
the table gives the cost over all of them and over those below full marks.

    .venv/bin/python benchmarks/measure_cost.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from grader.engine import assets, assignment, grading, intake  # noqa: E402
from tests.test_measured import MEASURED, MISTAKES, rewritten  # noqa: E402


def submissions(name: str) -> list[bytes]:
    a = assignment.load(name)
    out = [(a.folder / a.spec.shaders.reference).read_bytes()]
    out += [(a.folder / "calibration" / b.file).read_bytes() for b in a.calibration.shaders]
    out += [rewritten(n, old, new) for n, _label, old, new, _tag, _params in MISTAKES if n == name]
    return out


def cpu(g: grading.Grader, data: bytes, measure: bool) -> tuple[float, float, bool]:
    src = intake.decode(data)
    t0 = time.process_time()
    r = g.grade(src, grading.Options(measure=measure)).result
    return time.process_time() - t0, g.finder.timings["measure"] if measure else 0.0, r.score < r.max_score


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    os.environ.pop("GRADER_ASSETS", None)
    print(f"{platform.node()} {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"{time.strftime('%Y-%m-%d')}, built-in textures, best of {args.repeats} per submission and setting")
    print("| assignment | submissions | below full | CPU s/submission without | with | more "
          "| below full: without | with | more | measurement alone (s) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name in MEASURED:
        g = grading.Grader(assignment.load(name), assets.resolve(None))
        rows = []
        for data in submissions(name):
            cpu(g, data, True)  # warm: the driver's compiled variants, as a warm worker has them
            off = min(cpu(g, data, False)[0] for _ in range(args.repeats))
            runs = [cpu(g, data, True) for _ in range(args.repeats)]
            rows.append((off, min(r[0] for r in runs), min(r[1] for r in runs), runs[0][2]))
        g.close()
        below = [r for r in rows if r[3]]

        def mean(xs: list[float]) -> float:
            return sum(xs) / max(len(xs), 1)
        off_all, on_all = mean([r[0] for r in rows]), mean([r[1] for r in rows])
        off_b, on_b = mean([r[0] for r in below]), mean([r[1] for r in below])
        print(f"| {name} | {len(rows)} | {len(below)} | {off_all:.3f} | {on_all:.3f} | {100 * (on_all / off_all - 1):+.1f} % "
              f"| {off_b:.3f} | {on_b:.3f} | {100 * (on_b / off_b - 1):+.1f} % | {mean([r[2] for r in below]):.4f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
