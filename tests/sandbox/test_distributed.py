"""Scale-out on a real Redis and real Celery workers: nothing lost, nothing duplicated."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from grader.engine import assignment
from grader.lab import samples
from tests.conftest import ROOT, shader

REDIS = shutil.which("redis-server")
pytestmark = [pytest.mark.redis,
              pytest.mark.skipif(REDIS is None, reason="redis-server is not installed (.ci/run installs it)")]


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def redis_url(tmp_path_factory):
    port = _port()
    folder = tmp_path_factory.mktemp("redis")
    proc = subprocess.Popen([REDIS, "--port", str(port), "--bind", "127.0.0.1", "--save", "", "--appendonly", "no",
                             "--dir", str(folder)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 10
    while time.time() < deadline:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
            break
        except OSError:
            time.sleep(0.05)
    yield f"redis://127.0.0.1:{port}/0"
    proc.terminate()
    proc.wait(5)


def start_worker(url: str, name: str, log: Path) -> subprocess.Popen:
    env = {**os.environ, "GRADER_BROKER_URL": url, "GRADER_TIMEOUT": "3", "GRADER_VISIBILITY_TIMEOUT": "15"}
    env.pop("GRADER_ASSETS", None)
    return subprocess.Popen([sys.executable, "-m", "celery", "-A", "grader.sandbox.celery", "worker", "--concurrency", "1",
                             "--pool", "prefork", "-n", f"{name}@%h", "--without-gossip", "--without-mingle",
                             "--loglevel", "WARNING"], cwd=ROOT, env=env, stdout=log.open("w"), stderr=subprocess.STDOUT,
                            start_new_session=True)


def test_200_submissions_two_workers_one_killed(redis_url, tmp_path):
    from grader.sandbox.celery import CeleryPool
    from grader.service.store import Store

    a = assignment.load("ggsample09")
    good = samples.calibration_samples(a)
    hostile = [h for h in samples.hostile_samples(a) if h.name in ("endless-loop", "nan-factory", "binary-junk", "syntax-error")]
    items = []
    for i in range(200):
        if i % 20 == 7:
            h = hostile[(i // 20) % len(hostile)]
            items.append((f"h{i}", h.data, h.expect))
        else:
            s = good[i % len(good)]
            items.append((f"g{i}", s.data + f"\n// {i}\n".encode(), None))
    expected_score = {s.name: None for s in good}
    workers = [start_worker(redis_url, f"w{k}", tmp_path / f"w{k}.log") for k in range(2)]
    store = Store(tmp_path / "data")
    user = store.upsert_user("farm")
    subs = {key: store.create_submission(user, "ggsample09", data) for key, data, _ in items}
    pool = CeleryPool(redis_url, concurrency=24, timeout_s=3, wait_s=240)
    try:
        alone = []
        for s in good:  # reference scores, and warm workers
            t0 = time.monotonic()
            expected_score[s.name] = pool.grade(s.data).result.score
            alone.append(time.monotonic() - t0)
        # How long one submission may wait is a fact about this machine, not a constant: after the
        # kill one worker grades every submission one at a time, so the worst wait is every item in
        # turn (at the slowest alone time, three times over for a machine shared with other tests)
        # plus the visibility timeout and kombu's 10 s restore period before a killed worker's
        # messages come back. A fixed 240 s failed on CI's slower, busier machine.
        pool.wait_s = max(240.0, 15 + 10 + 3 * len(items) * max(alone[1:] or alone))
        killed = False
        done = 0
        from concurrent.futures import ThreadPoolExecutor, as_completed

        with ThreadPoolExecutor(24) as ex:
            futs = {ex.submit(pool.grade, data, task_id=f"{subs[key].id}"): (key, data, exp) for key, data, exp in items}
            for fut in as_completed(futs):
                key, data, exp = futs[fut]
                r = fut.result().result
                store.finish(subs[key].id, r.model_dump_json(), r.status.value, r.score, r.elapsed_s)
                store.finish(subs[key].id, r.model_dump_json(), r.status.value, -1.0, r.elapsed_s)  # a duplicate delivery
                done += 1
                if done == 40 and not killed:
                    os.killpg(workers[0].pid, signal.SIGKILL)  # worker 0 and its grading process, mid-run
                    killed = True
        assert killed
    finally:
        for w in workers:
            try:
                os.killpg(w.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    rows = {key: store.get(subs[key].id) for key, _, _ in items}
    assert all(r.state == "done" for r in rows.values())  # nothing lost
    assert store.unfinished() == []
    for key, _data, exp in items:
        r = rows[key]
        if exp is not None:
            assert r.status == exp.value, (key, r.status)
        else:
            src_name = good[int(key[1:]) % len(good)].name
            assert r.status == "graded" and r.score == expected_score[src_name], (key, r.score, r.result_json[:400])  # one result, the first
    counts = store._query("SELECT COUNT(*) AS n, COUNT(DISTINCT id) AS d FROM submissions")[0]
    assert counts["n"] == counts["d"] == 200  # nothing duplicated


def test_service_on_celery_gives_the_same_json(redis_url, tmp_path):
    from tests.service_helpers import Server, new_token

    worker = start_worker(redis_url, "svc", tmp_path / "svc.log")
    data = tmp_path / "data"
    token = new_token("--student", "c1", data=data)
    server = Server(data, GRADER_BROKER_URL=redis_url).start()
    try:
        with server.client(token) as c:
            r = c.post("/api/v1/assignments/ggsample09/submissions?wait=true", content=shader("calibration/bad/b02_no_remap.frag"))
            body = r.json()
            assert r.status_code == 200 and body["status"] == "graded"
            img = c.get(next(iter(body["images"].values()))["student"])
            assert img.status_code == 200 and img.content.startswith(b"\xff\xd8")
    finally:
        server.stop()
        os.killpg(worker.pid, signal.SIGKILL)
    from grader.sandbox import PoolConfig, WorkerPool

    with WorkerPool(PoolConfig(workers=1)) as p:
        local = p.grade(shader("calibration/bad/b02_no_remap.frag")).result
    assert body["result"]["score"] == local.score
    assert [c_["ssim"] for c_ in body["result"]["cases"] if c_["visible"]] == [c_.ssim for c_ in local.cases if c_.visible]


def test_bulk_fans_out_to_celery(redis_url, tmp_path):
    import csv as csv_mod

    worker = start_worker(redis_url, "bulk", tmp_path / "bulk.log")
    src = tmp_path / "class"
    src.mkdir()
    (src / "alice.frag").write_bytes(shader("reference.frag"))
    (src / "bob.frag").write_bytes(shader("calibration/bad/b02_no_remap.frag"))
    (src / "carl.frag").write_bytes(b"\x00binary")
    try:
        proc = subprocess.run([sys.executable, "-m", "grader.cli", "bulk", str(src), "--out", str(tmp_path / "out"),
                               "--broker", redis_url], cwd=ROOT, capture_output=True, text=True, timeout=300)
    finally:
        os.killpg(worker.pid, signal.SIGKILL)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    rows = {r["identifier"]: r for r in csv_mod.DictReader((tmp_path / "out" / "grades.csv").open(encoding="utf-8-sig"))}
    assert float(rows["alice"]["score"]) == 100 and rows["carl"]["status"] == "rejected"
    assert 10 < float(rows["bob"]["score"]) < 40


def test_a_task_whose_pool_shut_down_goes_back_to_the_queue(monkeypatch):
    """A Celery worker process whose sandbox has shut down gives no verdict: the task is rejected
    with requeue (late acknowledgement puts it back for another worker)."""
    import base64

    from celery.exceptions import Reject

    from grader.sandbox import PoolConfig, WorkerPool
    from grader.sandbox import celery as distributed

    closed = WorkerPool(PoolConfig(workers=1))
    closed.close()
    monkeypatch.setattr(distributed, "_pool", closed)
    with pytest.raises(Reject) as info:
        distributed.grade_task(base64.b64encode(shader("reference.frag")).decode(), "ggsample09", {})
    assert info.value.requeue
