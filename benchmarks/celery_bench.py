"""Celery scale-out benchmark on loopback: throughput with 1 and 2 workers, broker overhead.

Starts its own redis-server and Celery workers (one prefork process each) on 127.0.0.1, grades
the calibration set round-robin, and compares with the local pool.

    .venv/bin/python benchmarks/celery_bench.py [--n 120]
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from grader.engine import assignment  # noqa: E402
from grader.lab import samples as bench_samples
from grader.sandbox import PoolConfig, WorkerPool  # noqa: E402


def port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=120)
    args = ap.parse_args()
    a = assignment.load("ggsample09")
    samples = [s.data for s in bench_samples.calibration_samples(a)]
    items = [(i, samples[i % len(samples)] + f"// {i}\n".encode()) for i in range(args.n)]
    p = port()
    url = f"redis://127.0.0.1:{p}/0"
    tmp = tempfile.mkdtemp()
    redis = subprocess.Popen([shutil.which("redis-server"), "--port", str(p), "--bind", "127.0.0.1", "--save", "",
                              "--dir", tmp], stdout=subprocess.DEVNULL)
    time.sleep(0.5)
    os.environ["GRADER_BROKER_URL"] = url
    from grader.sandbox.celery import CeleryPool

    def seq_latency(pool, n=30):
        pool.grade(samples[0])
        times = []
        for i in range(n):
            t0 = time.perf_counter()
            pool.grade(samples[i % len(samples)])
            times.append(time.perf_counter() - t0)
        return statistics.median(times) * 1000

    rows = []
    with WorkerPool(PoolConfig(workers=1)) as local:
        local_lat = seq_latency(local)
    with WorkerPool(PoolConfig(workers=2)) as local2:
        list(local2.grade_many(items[:4]))
        t0 = time.perf_counter()
        n = sum(1 for _ in local2.grade_many(items))
        local_tp = n / (time.perf_counter() - t0)
    workers = []
    try:
        for k in (1, 2):
            while len(workers) < k:
                env = {**os.environ, "LP_NUM_THREADS": "1"}
                workers.append(subprocess.Popen([sys.executable, "-m", "celery", "-A", "grader.sandbox.celery", "worker",
                                                 "--concurrency", "1", "-n", f"b{len(workers)}@%h", "--without-gossip",
                                                 "--without-mingle", "--loglevel", "WARNING"], cwd=ROOT, env=env,
                                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True))
            time.sleep(6)
            pool = CeleryPool(url, concurrency=8)
            lat = seq_latency(pool)
            list(pool.grade_many(items[:8]))
            t0 = time.perf_counter()
            n = sum(1 for _ in pool.grade_many(items))
            rows.append((k, n / (time.perf_counter() - t0), lat))
    finally:
        for w in workers:
            os.killpg(w.pid, signal.SIGKILL)
        redis.terminate()
    print("| setup | throughput /s | sequential median latency ms |")
    print("|---|---|---|")
    print(f"| local pool, 1 worker | - | {local_lat:.1f} |")
    print(f"| local pool, 2 workers | {local_tp:.1f} | - |")
    for k, tp, lat in rows:
        print(f"| Celery, {k} worker(s) | {tp:.1f} | {lat:.1f} |")
    print(f"scaling 1 -> 2 Celery workers: {rows[1][1] / rows[0][1]:.2f}x; broker overhead per task: {rows[0][2] - local_lat:.1f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
