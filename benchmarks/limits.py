"""What a shader at each pre-check limit costs to grade: CPU seconds against the reference.

Grades the assignment's reference, the shaders at each limit and one step over it
(:func:`grader.lab.samples.limit_samples`) and the hostile shaders the limits exist for, each
with `grader grade --json` in a fresh process (so no warm worker or driver state is shared),
and prints one table: verdict, CPU seconds of the process and its workers, and the CPU
seconds over the reference's. Numbers go in docs/PERFORMANCE.md ("Limits for untrusted shaders").

    .venv/bin/python benchmarks/limits.py [--assignment ggsample09] [--timeout 10]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from grader.engine import assignment  # noqa: E402
from grader.lab import samples  # noqa: E402

HOSTILE = ("call-bomb", "1500-case-switch", "4x4096-constant-arrays")


def cpu_of_grading(path: Path, name: str, timeout: float) -> tuple[str, float]:
    """(status, CPU seconds) of one `grader grade` run, workers included (they are reaped)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    run = subprocess.run([sys.executable, "-c", "import sys; from grader.cli import main; sys.argv[0] = 'grader'; sys.exit(main())", "grade", str(path), "--assignment", name, "--json",
                          "--timeout", str(timeout)], capture_output=True, text=True, env={**os.environ})
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    try:
        status = json.loads(run.stdout)["status"]
    except (ValueError, KeyError):
        status = f"exit {run.returncode}"
    return status, cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--assignment", default="ggsample09")
    ap.add_argument("--timeout", type=float, default=10.0)
    args = ap.parse_args()
    a = assignment.load(args.assignment)
    rows = [samples.Sample("reference", (a.folder / a.spec.shaders.reference).read_bytes())]
    rows += samples.limit_samples(a)
    rows += [h for h in samples.hostile_samples(a) if h.name in HOSTILE]
    print(f"| shader | bytes | expected | verdict | CPU s | over the reference |")
    print("|---|---:|---|---|---:|---:|")
    base = None
    with tempfile.TemporaryDirectory() as tmp:
        for s in rows:
            path = Path(tmp) / f"{s.name}.frag"
            path.write_bytes(s.data)
            status, cpu = cpu_of_grading(path, args.assignment, args.timeout)
            base = cpu if base is None else base
            expect = s.expect.value if s.expect else "graded"
            print(f"| {s.name} | {len(s.data):,} | {expect} | {status} | {cpu:.2f} | {cpu - base:+.2f} |", flush=True)


if __name__ == "__main__":
    main()
