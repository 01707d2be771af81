"""The service in an exam rush: 16 students upload at once while other work saturates the
machine. Every accepted submission is graded exactly once, with the verdict it gets alone.
A real `grader serve` on loopback, real workers and GL, real SQLite, real CPU-bound neighbours.

The budget is the product's kind, a multiple of the reference's cost, and the slow correct
shader needs half of it on this machine with nothing else running; in the rush the server's
workers share one core with CPU-bound neighbours (the machine, for them, several times slower):
the shader keeps its verdict, and the endless loop still gets ``timeout``. With a budget of
plain CPU seconds a shader graded alone at half its budget came back ``timeout`` on a slower CI
machine (issue 37)."""

from __future__ import annotations

import sqlite3
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import pytest

from grader.lab.samples import BUSY_PROCESSES, saturated
from grader.sandbox import PoolConfig, WorkerPool
from tests.conftest import shader, variant
from tests.sandbox.test_load import ENDLESS, half_budget_shader
from tests.service_helpers import Server, cli

pytestmark = [pytest.mark.server, pytest.mark.alone]

SUBMIT = "/api/v1/assignments/ggsample09/submissions"
CLIENTS = 16
PAYLOADS = {
    "reference": shader("reference.frag"),
    "starter": shader("starter.frag"),
    "flipped_y": shader("calibration/bad/b05_flipped_y.frag"),
    "no_remap": shader("calibration/bad/b02_no_remap.frag"),
    "helper": shader("calibration/good/g03_helper.frag"),
    "slow_correct": b"",  # half the budget on this machine, made by _alone
    "endless": ENDLESS,
    "syntax": variant("vec3 nl = normalize(l);", "vec3 nl = normalize(l)"),
}
BUDGET_REFS = 20.0  # the service's budget here, in references (the default's quarter: the endless loop costs less)


def _alone() -> tuple[dict[str, tuple[str, float]], float]:
    """The half-budget shader for this machine, then each payload's verdict graded alone (no
    rush, no busy neighbours) on a fresh pool with the service's budget, and how long grading
    them all once took (wall seconds, two workers on the whole machine)."""
    PAYLOADS["slow_correct"] = half_budget_shader(BUDGET_REFS)
    with WorkerPool(PoolConfig(workers=2, budget_refs=BUDGET_REFS)) as pool:
        t0 = time.monotonic()
        verdicts = {name: (o.result.status.value, o.result.score) for name, o in pool.grade_many(PAYLOADS.items())}
        return verdicts, time.monotonic() - t0


def _rush_bound(once_s: float) -> float:
    """How long the rush may take, from what grading every payload once took alone on this
    machine (so a slower CI machine gets a longer bound, issue 37's CI failure had 240 s): the
    rush grades each payload ``CLIENTS * 3 / len(PAYLOADS)`` times, a hostile or slow one up to
    twice (a timeout beside other work is confirmed with the pool quiet, one at a time), on one
    core that its two workers share with three of the busy neighbours (2/5 of a core, against
    the two cores alone): at most 6 x 2 x 5 = 60 times ``once_s``; the bound is twice that."""
    repeats = CLIENTS * 3 / len(PAYLOADS)
    slowdown = 2 / (2 / (2 + BUSY_PROCESSES / 2))  # two cores alone, against 2/5 of one
    return max(240.0, 2 * repeats * 2 * slowdown * once_s)


def test_16_clients_on_a_saturated_machine_get_their_alone_verdicts_once(tmp_path):
    alone, once_s = _alone()  # first, with the machine otherwise quiet: "half the budget" is measured there
    data = tmp_path / "data"
    data.mkdir()
    roster = tmp_path / "roster.csv"
    roster.write_text("student_id,name,email\n" + "".join(f"r{i},Rush {i},r{i}@example.org\n" for i in range(CLIENTS)))
    tokens = dict(line.split("\t") for line in cli("roster", "import", str(roster), data=data).strip().splitlines())
    # the server and its workers on one core; the budget in references, as the product's
    server = Server(data, cpus={0}, GRADER_TIMEOUT="", GRADER_BUDGET=str(BUDGET_REFS)).start()
    names = list(PAYLOADS)
    plan = {f"r{i}": [names[(i + k) % len(names)] for k in range(3)] for i in range(CLIENTS)}
    accepted: dict[str, str] = {}  # submission id -> payload name
    lock = threading.Lock()

    def student(sid: str) -> None:
        with server.client(tokens[sid]) as c:
            for name in plan[sid]:
                r = c.post(SUBMIT, content=PAYLOADS[name])
                assert r.status_code == 202, r.text
                with lock:
                    accepted[r.json()["id"]] = name

    try:
        with saturated(BUSY_PROCESSES):
            with ThreadPoolExecutor(CLIENTS) as ex:
                list(ex.map(student, plan))
            bound = _rush_bound(once_s)
            deadline = time.time() + bound
            with server.client(tokens["r0"]) as c:
                while time.time() < deadline and c.get("/readyz").json()["queued"]:
                    time.sleep(0.1)
            db = sqlite3.connect(f"file:{data / 'grader.db'}?mode=ro", uri=True)
            while time.time() < deadline:
                left = db.execute("SELECT COUNT(*) FROM submissions WHERE state != 'done'").fetchone()[0]
                if not left:
                    break
                time.sleep(0.1)
        rows = {sid: (state, status, score, attempts) for sid, state, status, score, attempts in
                db.execute("SELECT id, state, status, score, attempts FROM submissions")}
        db.close()
    finally:
        server.stop()
    assert len(accepted) == CLIENTS * 3 and set(rows) == set(accepted)
    unfinished = sorted(accepted[sid] for sid, row in rows.items() if row[0] != "done")
    assert not unfinished, (f"not graded within {bound:.0f} s ({once_s:.1f} s for all payloads once, alone): "
                            f"{unfinished}\n{server.log_tail()}")
    got = {sid: (rows[sid][1], rows[sid][2]) for sid in accepted}
    want = {sid: alone[name] for sid, name in accepted.items()}
    assert got == want
    again = {sid: (accepted[sid], *row) for sid, row in rows.items() if row[0] != "done" or row[3] != 1}
    assert not again, f"not graded exactly once: {again}\n{server.log_tail()}"
