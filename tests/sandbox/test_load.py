"""A grade is a fact about the shader, not about the machine: the same source gets the same
verdict on an idle machine and on one saturated by other work.

The busy machine here is real: six processes that spin at normal priority on the two cores,
started beside a real ``grader grade`` (the command an instructor runs) or a real pool.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from grader.engine.result import Status
from grader.lab.samples import BUSY_PROCESSES, saturated
from grader.sandbox import PoolConfig, WorkerPool
from grader.sandbox.pool import cpu_seconds
from tests.conftest import ENDLESS, ROOT, variant

pytestmark = [pytest.mark.egl, pytest.mark.alone]

def slow_correct(iterations: int) -> bytes:
    """A correct shader with a loop of ``iterations`` per fragment: 1e-6 * x never shows in 8 bits."""
    return variant("  fc = texture(color, tc)",
                   f"  float x = tc.x;\n  for (int i = 0; i < {iterations}; ++i) x = fract(x * 1.0001 + 0.1);\n"
                   "  fc = (1.0 + 1e-6 * x) * texture(color, tc)")


# About 2 CPU seconds of shading on llvmpipe, and correct.
SLOW_CORRECT = slow_correct(2500)


def half_budget_shader(budget_refs: float) -> bytes:
    """A correct shader that needs about half of a ``budget_refs`` budget on this machine: the
    slow loop, its length scaled from one measured grading on a one-worker pool (the worker's own
    reference cost, and the loop's cost above it)."""
    with WorkerPool(PoolConfig(workers=1, budget_refs=budget_refs)) as pool:
        (worker,) = pool._workers
        cpu0 = cpu_seconds(worker.proc.pid)
        assert pool.grade(SLOW_CORRECT).result.score == 100
        used = (cpu_seconds(worker.proc.pid) or 0.0) - (cpu0 or 0.0)
        reference = worker.reference["cpu"]
        budget = pool.config.budget_s(reference)
    return slow_correct(max(round(2500 * (0.5 * budget - reference) / max(used - reference, 0.01)), 1))


def _grade_cli(path: Path, timeout: float) -> dict:
    proc = subprocess.run([sys.executable, "-m", "grader.cli", "grade", str(path), "--json", "--timeout", str(timeout)],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout)


def test_a_correct_slow_shader_keeps_its_grade_on_a_saturated_machine(tmp_path):
    """Reproduces the exam-rush failure: with a wall-clock limit this shader (about 2 CPU s,
    limit 4) got ``timeout`` and 0 points while six other processes shared the two cores."""
    path = tmp_path / "ggsample09.frag"
    path.write_bytes(SLOW_CORRECT)
    idle = _grade_cli(path, timeout=4)
    assert idle["status"] == "graded" and idle["score"] == 100, idle["message"]
    with saturated(BUSY_PROCESSES):
        t = time.perf_counter()
        busy = _grade_cli(path, timeout=4)
        busy_wall = time.perf_counter() - t
    assert (busy["status"], busy["score"], busy["cases"]) == (idle["status"], idle["score"], idle["cases"]), busy["message"]
    assert busy_wall > idle["elapsed_s"]  # it really was slowed down, and still kept its grade


def test_an_endless_loop_still_times_out_within_the_backstop_on_a_saturated_machine():
    """Beside busy neighbours a timeout is confirmed once with the pool quiet on a fresh worker
    (README, "Limits for untrusted shaders"): two tries, within the documented bound of two tries
    of 16 budgets each (the fresh worker starts on the saturated machine in between)."""
    config = PoolConfig(workers=1, timeout_s=2.0)
    with WorkerPool(config) as pool, saturated(BUSY_PROCESSES):
        t = time.perf_counter()
        r = pool.grade(ENDLESS).result
        wall = time.perf_counter() - t
    assert r.status == Status.timeout, r.message
    assert r.message == "grading used more than 2 CPU seconds (an endless or very long loop?)"
    assert r.flags == ["timeout_confirmed"]
    assert wall < 2 * config.giveup_s


def test_a_worker_the_machine_never_schedules_gives_no_verdict():
    """The backstop ends a worker that could not use its budget at all (here: stopped with
    SIGSTOP, as a machine would that never schedules it). That is not the shader's doing, so the
    outcome is ``abandoned`` (the service grades it again later) rather than a ``timeout``."""
    with WorkerPool(PoolConfig(workers=1, timeout_s=0.5, backstop_factor=4)) as pool:
        (worker,) = pool._workers
        os.kill(worker.proc.pid, signal.SIGSTOP)
        out = pool.grade(ENDLESS)
        assert out.abandoned and out.result.status == Status.crashed
        assert out.result.message.startswith("the grading machine was too busy to grade this submission in 2 s (it had used 0.0 of")
        assert not worker.proc.is_alive()
        r = pool.grade(variant("vec3 nl = normalize(l);", "vec3 nl = normalize(l)")).result  # a fresh worker
        assert r.status == Status.compile_error


def test_a_slowed_worker_is_not_given_up_at_the_backstop():
    """Reproduces the CI failure of the 8x wall rule: a worker that the machine schedules, only
    slowly, reached the backstop short of its budget and was given up (graded again later).
    Here the backstop is 2 s and the endless loop needs 1 CPU s, but beside six busy processes
    (one rasterizer thread) it gets about a third of a core: it must run on to its ``timeout``."""
    config = PoolConfig(workers=1, timeout_s=1.0, backstop_factor=2, demote_after_s=0, lp_threads=1)
    with WorkerPool(config) as pool, saturated(BUSY_PROCESSES):
        t = time.perf_counter()
        out = pool.grade(ENDLESS)
        wall = time.perf_counter() - t
    assert not out.abandoned and out.result.status == Status.timeout, out.result.message
    assert wall > config.backstop_s  # it really ran past the backstop, and still got its verdict


def test_a_worker_that_never_gets_its_budget_is_given_up_at_the_limit():
    """However little is taken as "scheduled", a submission holds its worker at most
    ``giveup_factor`` times its budget (here: a stopped worker, and no share counted as stalled)."""
    config = PoolConfig(workers=1, timeout_s=0.5, backstop_factor=2, min_share=0.0, giveup_factor=6)
    with WorkerPool(config) as pool:
        (worker,) = pool._workers
        os.kill(worker.proc.pid, signal.SIGSTOP)
        t = time.perf_counter()
        out = pool.grade(ENDLESS)
        wall = time.perf_counter() - t
    assert out.abandoned and re.match(r"the grading machine was too busy to grade this submission in [34] s", out.result.message)
    assert config.giveup_s <= wall < config.giveup_s + 2
