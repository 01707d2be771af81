"""Load test of the grading service on loopback: upload-to-result latency and throughput.

Starts its own `grader serve` on 127.0.0.1 with a fresh data directory, creates one student per
client, then runs N concurrent clients, each uploading shaders with ?wait=true. Bounded in count
and time; talks to nothing but 127.0.0.1.

    .venv/bin/python benchmarks/load.py [--clients 1 16] [--requests 60] [--max-seconds 120] [--unique]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from grader.sandbox import proc_stat  # noqa: E402
from tests.service_helpers import Server, cli  # noqa: E402


def shaders() -> list[bytes]:
    folder = ROOT / "reference_shaders" / "ggsample09"
    files = [folder / "reference.frag"] + sorted((folder / "calibration").glob("*/*.frag"))
    return [f.read_bytes() for f in files]


def _cpu_s(pgid: int) -> dict[str, float]:
    """CPU seconds (user + system) of the server's process group: the web process and its workers."""
    tick = os.sysconf("SC_CLK_TCK")
    out = {"web": 0.0, "workers": 0.0}
    for d in Path("/proc").iterdir():
        f = proc_stat(d / "stat") if d.name.isdigit() else None
        if f is None or int(f[2]) != pgid:
            continue
        out["web" if int(d.name) == pgid else "workers"] += (int(f[11]) + int(f[12])) / tick
    return out


def run(server: Server, tokens: list[str], n_clients: int, n_requests: int, max_seconds: float,
        unique: int | None = None) -> dict:
    payloads = shaders()
    if unique is not None:  # every upload a program the driver has never compiled (a student's first upload)
        from grader.lab import samples as bench_samples

        payloads = [bench_samples.never_seen(bench_samples.Sample("", payloads[i % len(payloads)]), unique + i).data
                    for i in range(n_requests)]
    latencies: list[float] = []
    errors: list[str] = []
    lock = threading.Lock()
    counter = iter(range(n_requests))
    deadline = time.perf_counter() + max_seconds

    def client(token: str) -> None:
        with httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {token}"}, timeout=60) as c:
            while time.perf_counter() < deadline:
                with lock:
                    i = next(counter, None)
                if i is None:
                    return
                t0 = time.perf_counter()
                r = c.post("/api/v1/assignments/ggsample09/submissions?wait=true", content=payloads[i % len(payloads)])
                dt = time.perf_counter() - t0
                with lock:
                    if r.status_code == 200 and r.json()["state"] == "done":
                        latencies.append(dt)
                    else:
                        errors.append(f"{r.status_code} {r.text[:100]}")

    threads = [threading.Thread(target=client, args=(tokens[k % len(tokens)],)) for k in range(n_clients)]
    cpu0, own0 = _cpu_s(server.proc.pid), time.process_time()
    t0 = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wall = time.perf_counter() - t0
    cpu1, own1 = _cpu_s(server.proc.pid), time.process_time()
    per = max(len(latencies), 1) / 1000  # -> ms per graded submission
    cpu_ms = {k: (cpu1[k] - cpu0[k]) / per for k in cpu0} | {"clients": (own1 - own0) / per}
    lat = sorted(latencies)
    pct = lambda q: lat[min(int(q / 100 * len(lat)), len(lat) - 1)] * 1000 if lat else float("nan")  # noqa: E731
    return {"clients": n_clients, "done": len(lat), "errors": len(errors), "wall_s": wall,
            "throughput": len(lat) / wall, "p50": statistics.median(lat) * 1000 if lat else float("nan"),
            "p90": pct(90), "p99": pct(99), "max": lat[-1] * 1000 if lat else float("nan"), "first_errors": errors[:3],
            "cpu_ms": cpu_ms}


def _term(data: Path, n: int) -> None:
    """A term in force through the one door's CLI: opened yesterday, due in a week with 10 % a day
    late, an extension for every other student and an override for every fourth."""
    from datetime import UTC, datetime, timedelta

    now = datetime.now(UTC).replace(microsecond=0)
    iso = lambda d: d.isoformat()  # noqa: E731
    cli("schedule", "set", "ggsample09", "--opens", iso(now - timedelta(days=1)), "--due", iso(now + timedelta(days=7)),
        "--close", iso(now + timedelta(days=14)), "--late-penalty", "10", "--per", "day", "--reason", "load test", data=data)
    for i in range(0, n, 2):
        cli("extension", "grant", "--student", f"load{i}", "--assignment", "ggsample09", "--due", iso(now + timedelta(days=9)),
            "--close", iso(now + timedelta(days=14)), "--reason", "load test", data=data)
    for i in range(0, n, 4):
        cli("override", "set", "--student", f"load{i}", "--assignment", "ggsample09", "--score", "90", "--reason", "load test",
            data=data)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clients", type=int, nargs="+", default=[1, 16])
    ap.add_argument("--requests", type=int, default=120, help="submissions per client count")
    ap.add_argument("--max-seconds", type=float, default=120.0, help="stop each run after this long")
    ap.add_argument("--workers", type=int, default=0, help="0: the service default (one per core, plus one)")
    ap.add_argument("--unique", action="store_true", help="every upload a program new to the driver")
    ap.add_argument("--term", action="store_true",
                    help="the course term active: a schedule with a late policy, an extension for every other student "
                         "and an override for every fourth (issue 36, item 13)")
    args = ap.parse_args()
    stamp = int(time.time() * 1000) % 10_000_000 * 1000 if args.unique else None
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "data"
        roster = Path(tmp) / "roster.csv"
        n = max(args.clients)
        roster.write_text("student_id,name,email\n" + "".join(f"load{i},Load {i},\n" for i in range(n)))
        tokens = [line.split("\t")[1] for line in cli("roster", "import", str(roster), data=data).strip().splitlines()]
        if args.term:
            _term(data, n)
        env = {"GRADER_RATE_LIMIT": "100000", "GRADER_WORKERS": str(args.workers)}  # 0: the service default
        server = Server(data, **env).start()
        try:
            with httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {tokens[0]}"}) as c:
                for p in shaders()[:4]:  # warm every worker
                    c.post("/api/v1/assignments/ggsample09/submissions?wait=true", content=p, timeout=60)
            print("| clients | graded | errors | wall s | graded/s | p50 ms | p90 ms | p99 ms | max ms "
                  "| CPU ms per submission: web / workers / load clients |")
            print("|---|---|---|---|---|---|---|---|---|---|")
            failed = False
            for k in args.clients:
                r = run(server, tokens, k, args.requests, args.max_seconds, None if stamp is None else stamp + 100_000 * k)
                failed |= bool(r["errors"])
                print(f"| {k} | {r['done']} | {r['errors']} | {r['wall_s']:.1f} | {r['throughput']:.1f} | {r['p50']:.0f} | "
                      f"{r['p90']:.0f} | {r['p99']:.0f} | {r['max']:.0f} | "
                      f"{r['cpu_ms']['web']:.1f} / {r['cpu_ms']['workers']:.0f} / {r['cpu_ms']['clients']:.0f} |")
                for e in r["first_errors"]:
                    print("   error:", e)
        finally:
            server.stop()
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
