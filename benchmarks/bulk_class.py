"""Bulk-grading benchmark: a generated class of 300 in a Moodle ZIP, graded by `grader bulk`.

Mix: correct rewrites, partial solutions (the calibration set's one-feature-broken shaders),
compile errors, and 5 hostile files (endless loop, 10^8-iteration loop, binary junk, 2 MB file,
macro bomb). Every file is distinct (students' comments and spacing differ), so nothing is
shared between entries. Prints one table row; numbers go in docs/PERFORMANCE.md.

    .venv/bin/python benchmarks/bulk_class.py [--n 300] [--timeout 3] [--jobs N] [--unique]
"""

from __future__ import annotations

import argparse
import csv
import random
import subprocess
import sys
import tempfile
import time
import zipfile
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from grader.engine import assignment  # noqa: E402
from grader.lab import samples as bench_samples


def generate(n: int, seed: int = 9, unique: int | None = None) -> list[tuple[str, bytes]]:
    """The class. With ``unique`` (a stamp), every correct or partial entry is also a program the
    driver has never compiled (see ``grader.lab.samples.never_seen``), as in a real class on its first
    run; without it the programs repeat (only comments and spacing differ), so after one run
    Mesa's shader cache holds them all."""
    a = assignment.load("ggsample09")
    rng = random.Random(seed)
    cal = a.folder / "calibration"
    good = [a.folder / "reference.frag"] + sorted((cal / "good").glob("*.frag"))
    bad = sorted((cal / "bad").glob("*.frag"))
    ref = (a.folder / "reference.frag").read_text()
    broken = [ref.replace("normalize(l);", "normalize(l)"), ref.replace("normalize(h)", "normalize(nm)"),
              ref.replace("in vec3 l;", "in vec3 light;")]
    hostile = {h.name: h.data for h in bench_samples.hostile_samples(a)}
    picks = [hostile[k] for k in ("endless-loop", "1e8-iterations", "binary-junk", "2MB-file", "macro-bomb")]
    out = []
    for i in range(n - len(picks)):
        r = rng.random()
        if r < 0.55:
            text = rng.choice(good).read_bytes()
        elif r < 0.9:
            text = rng.choice(bad).read_bytes()
        else:
            text = rng.choice(broken).encode()
        if unique is not None and r < 0.9:
            text = bench_samples.never_seen(bench_samples.Sample("", text), unique + i).data
        # a student's own touch: a comment and some spacing
        text = text + f"\n// student {i}: {'tabs' if rng.random() < .5 else 'spaces'}{' ' * rng.randint(0, 5)}\n".encode()
        out.append((f"Student {i:03d}_{10000 + i}_assignsubmission_file/ggsample09.frag", text))
    for k, data in enumerate(picks):
        out.append((f"Hostile {k}_{20000 + k}_assignsubmission_file/ggsample09.frag", data))
    rng.shuffle(out)
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=300)
    ap.add_argument("--timeout", type=float, default=3.0)
    ap.add_argument("--jobs", type=int, default=0)
    ap.add_argument("--unique", action="store_true", help="every program new to the driver (a class's first run)")
    args = ap.parse_args()
    stamp = int(time.time() * 1000) % 10_000_000 * 1000 if args.unique else None
    with tempfile.TemporaryDirectory() as tmp:
        zpath = Path(tmp) / "class.zip"
        with zipfile.ZipFile(zpath, "w", zipfile.ZIP_DEFLATED) as zf:
            for name, data in generate(args.n, unique=stamp):
                zf.writestr(name, data)
        out = Path(tmp) / "out"
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "grader.cli", "bulk", str(zpath), "--out", str(out),
                               "--timeout", str(args.timeout), "--jobs", str(args.jobs)], cwd=ROOT,
                              capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            print(proc.stdout, proc.stderr)
            return 1
        rows = list(csv.DictReader((out / "grades.csv").open(encoding="utf-8")))
        statuses = Counter(r["status"] for r in rows)
        print("| submissions | programs | jobs | wall s (whole command) | per-entry timeout | verdicts |")
        print("|---|---|---|---|---|---|")
        print(f"| {len(rows)} | {'all new to the driver' if args.unique else 'repeating'} | {args.jobs or 'default'} | "
              f"{wall:.1f} | {args.timeout:g} s | " + ", ".join(f"{k} {v}" for k, v in sorted(statuses.items())) + " |")
        print(proc.stdout.strip().splitlines()[0])
    return 0


if __name__ == "__main__":
    sys.exit(main())
