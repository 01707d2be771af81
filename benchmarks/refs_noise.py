"""Noise of reference renders across llvmpipe settings, against the committed goldens.

For each LP_NUM_THREADS x LP_NATIVE_VECTOR_WIDTH setting, re-render every reference and starter
frame in a fresh worker and compare with reference_shaders/<a>/goldens/builtin/*.png. The
tolerances in goldens/manifest.json are chosen from this table (docs/REFERENCES.md).

    .venv/bin/python benchmarks/refs_noise.py [--assignment ggsample09]
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from grader.engine import assignment as assignment_mod  # noqa: E402
from grader.instructor import refs
from grader.sandbox import PoolConfig, WorkerPool  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--assignment", default="ggsample09")
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    a = assignment_mod.load(args.assignment)
    os.environ.pop("GRADER_ASSETS", None)
    print("| LP_NUM_THREADS | LP_NATIVE_VECTOR_WIDTH | run | frames | bit-identical | max abs LSB | max share >1 LSB | min SSIM |")
    print("|---|---|---|---|---|---|---|---|")
    for threads in ("1", "2", "4", "8"):
        for width in ("256", "128"):
            for run in range(args.repeats):
                os.environ["LP_NUM_THREADS"], os.environ["LP_NATIVE_VECTOR_WIDTH"] = threads, width
                with WorkerPool(PoolConfig(assignment=args.assignment, workers=1)) as pool:
                    arrays, info = pool.references(args.assignment)
                checks = refs.check(a, arrays, info, "builtin")
                same = sum(c.max_abs == 0 for c in checks)
                print(f"| {threads} | {width} | {run + 1} | {len(checks)} | {same} | {max(c.max_abs or 0 for c in checks)} | "
                      f"{max(c.share_over_1 or 0 for c in checks):.4%} | {min(c.ssim or 1 for c in checks):.6f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
