"""Grading workers live exactly as long as the process that started them: a ``kill -9`` of the
server takes its workers along (no looping shader keeps a core busy afterwards), while a worker
started from a short-lived thread outlives that thread."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import pytest

from grader.engine.result import Status
from grader.sandbox import PoolConfig, WorkerPool, proc_stat
from tests.conftest import ENDLESS, shader
from tests.service_helpers import Server, new_token

SUBMIT = "/api/v1/assignments/ggsample09/submissions"


def _children(pid: int) -> set[int]:
    out = set()
    for entry in Path("/proc").iterdir():
        fields = proc_stat(entry / "stat") if entry.name.isdigit() else None
        if fields is not None and int(fields[1]) == pid:  # field 4: ppid
            out.add(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    fields = proc_stat(f"/proc/{pid}/stat")
    return fields is not None and fields[0] != "Z"


@pytest.mark.server
def test_kill_9_of_the_server_alone_ends_its_workers(tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    token = new_token("--instructor", data=data)
    server = Server(data, GRADER_TIMEOUT="30").start()
    try:
        workers = _children(server.proc.pid)
        assert len(workers) >= 2
        with server.client(token) as c:
            for _ in range(2):  # both workers spin in an endless loop with a 30 s budget
                assert c.post(SUBMIT, content=ENDLESS).status_code == 202
        time.sleep(1.0)
        os.kill(server.proc.pid, signal.SIGKILL)  # the server only, not its process group
        server.proc.wait(10)
        deadline = time.time() + 5
        while time.time() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.1)
        assert [w for w in workers if _alive(w)] == []
    finally:
        for w in _children(server.proc.pid) if server.proc.poll() is None else ():
            os.kill(w, signal.SIGKILL)
        server.stop()


@pytest.mark.egl
def test_a_worker_started_from_a_thread_that_ends_keeps_serving():
    """``PR_SET_PDEATHSIG`` fires when the forking *thread* ends: the pool starts every worker
    from its own long-lived thread, so a replacement made by a passing thread is not killed."""
    with WorkerPool(PoolConfig(workers=1, timeout_s=5.0)) as pool:
        (first,) = pool._workers
        os.kill(first.proc.pid, signal.SIGKILL)
        first.proc.join(5)
        results = []
        t = threading.Thread(target=lambda: results.append(pool.grade(shader("reference.frag")).result))
        t.start()
        t.join()  # the thread that asked for the replacement has ended
        (second,) = pool._workers
        assert second is not first and results[0].score == 100
        time.sleep(0.5)
        assert second.proc.is_alive()
        r = pool.grade(shader("reference.frag")).result
        assert r.status == Status.graded and r.score == 100 and "retried_after_crash" not in r.flags
        assert next(iter(pool._workers)) is second
