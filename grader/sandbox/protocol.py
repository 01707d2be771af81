"""What passes between a pool and its workers, and what a pool is: the configuration, a task,
an outcome, and the :class:`GradingPool` protocol that the local pool and the Celery pool share
(the service and the instructor tools use any of them the same way)."""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field
from typing import Protocol

from grader.engine import intake
from grader.engine.result import Result
from grader.settings import DEFAULT_ASSIGNMENT, DEFAULT_BUDGET_REFS, REFERENCE_COST_CAP_S

#: Gradings that pay for one more worker's start (:meth:`PoolConfig.workers_for`).
GRADINGS_PER_WORKER = 16


@dataclass(frozen=True)
class PoolConfig:
    assignment: str = DEFAULT_ASSIGNMENT
    assets: str | None = None  # assets folder; None: $GRADER_ASSETS or built-in
    workers: int = 0  # 0: one per core, plus one (see worker_count)
    # The budget per submission, from when its worker begins it: budget_refs times what grading
    # the assignment's own reference costs that worker (measured by the worker, see
    # grader.sandbox.worker.reference_cost), in CPU seconds of all its threads (wall seconds on a
    # GPU); timeout_s, when given, is a budget in plain seconds instead (lab runs and tests).
    budget_refs: float = DEFAULT_BUDGET_REFS
    timeout_s: float | None = None
    reference_cap_s: float = REFERENCE_COST_CAP_S  # a measured reference cost counts at most this much
    backstop_factor: float = 8.0  # past this many times the budget (wall), a worker the machine no longer schedules is given up
    min_share: float = 0.02  # "no longer scheduled": under this share of one core over the last quarter of the backstop
    giveup_factor: float = 16.0  # a worker still short of its budget at this many times the budget (wall) is given up
    confirm_timeouts: bool = True  # a timeout while other work shared the machine is tried once more, the pool quiet
    clock: str = "auto"  # "cpu", "wall", or "auto": CPU time for software rasterizers, wall clock for GPUs
    demote_after_s: float = 1.0  # CPU seconds after which a submission yields the CPU (nice DEMOTED_NICE) for a while
    startup_timeout_s: float = 120.0
    memory_mb: int = 2048  # RLIMIT_AS per worker (llvmpipe needs about 1 GB)
    max_tasks: int = 500  # recycle a worker after this many submissions
    crash_retries: int = 1  # a submission whose worker dies is graded again on another worker, this often
    max_bytes: int = intake.DEFAULT_MAX_BYTES
    precheck: bool = True  # complexity pre-check before the driver sees the text
    size: tuple[int, int] | None = None
    samples: int = 0
    lp_threads: int | None = None  # LP_NUM_THREADS for llvmpipe; None: 1 when several workers share the cores
    overrides: str = ""  # JSON merged into the spec (sweeps and stress runs); "" for none

    def budget_s(self, reference_s: float | None) -> float:
        """The budget of one try, given the worker's measured reference cost (None: not measured,
        the largest budget)."""
        if self.timeout_s is not None or reference_s is None:
            return self.budget_bound_s
        return self.budget_refs * min(reference_s, self.reference_cap_s)

    @property
    def budget_bound_s(self) -> float:
        """The largest budget a try can have, whatever a worker measures."""
        return self.timeout_s if self.timeout_s is not None else self.budget_refs * self.reference_cap_s

    @property
    def backstop_s(self) -> float:
        """From here on a worker that the machine does not schedule is given up (no verdict), at
        the largest budget (a try's own backstop is this factor times its own budget)."""
        return self.budget_bound_s * self.backstop_factor

    @property
    def giveup_s(self) -> float:
        """The longest one try can hold a worker, however the machine schedules it."""
        return self.budget_bound_s * max(self.giveup_factor, self.backstop_factor)

    def worker_count(self) -> int:
        """``workers``, or one per core plus one: a worker whose submission runs past
        ``demote_after_s`` yields its core (nice 19), and the spare keeps every core grading
        meanwhile (300-student bulk run on 2 cores: 15.2 s with 2 workers, 14.2 s with 3)."""
        return self.workers or (os.cpu_count() or 1) + 1

    def workers_for(self, gradings: int) -> int:
        """``workers`` when given, else as many as ``gradings`` pay for: one per
        :data:`GRADINGS_PER_WORKER`, at least one, at most :meth:`worker_count`'s default. A
        worker's start (imports, textures, EGL context, references) costs about as much CPU as
        15-20 gradings, so a pool of one per core plus one for a handful of files waits for
        workers it never uses (`grader bulk` of 3 files: 3.7 s and 6.0 CPU s on three workers,
        2.0 s and 2.5 CPU s on one; docs/PERFORMANCE.md "Bulk grading")."""
        if self.workers:
            return self.workers
        return max(1, min(self.worker_count(), -(-gradings // GRADINGS_PER_WORKER)))


@dataclass
class Task:
    kind: str  # "grade" or "render"
    source: intake.Source
    sha256: str
    assignment: str
    images: bool = False
    image_format: str = "png"
    thumbnail: int = 0
    flip: bool = False
    range_check: bool = False
    t: float = 0.0  # for "render"
    remeasure: bool = False  # the worker measures its reference cost again first (a timeout's confirmation)
    timeout_s: float | None = None  # a budget in plain seconds for this task only (None: the pool's)
    overrides: str = ""  # JSON merged into the spec for this task only ("": the pool's)
    size: tuple[int, int] | None = None  # the frame size for this task only (None: the pool's)


@dataclass
class Outcome:
    """What came back for one task: a result and, when asked for, PNG bytes."""

    result: Result
    images: dict[str, dict[str, bytes]] = field(default_factory=dict)
    png: bytes | None = None
    abandoned: bool = False  # no verdict (the pool shut down, or the machine starved the worker): grade it later


def stream(grade, items: Iterable[tuple[object, bytes]], width: int, **options) -> Iterator[tuple[object, Outcome]]:
    """Run ``grade(data, **options)`` for ``(key, data)`` pairs, ``width`` at a time, yielding
    ``(key, outcome)`` as each finishes; on Ctrl-C or an abandoned generator, drop what has not started."""
    ex = ThreadPoolExecutor(width)
    try:
        futures = {ex.submit(grade, data, **options): key for key, data in items}
        for fut in as_completed(futures):
            yield futures[fut], fut.result()
    finally:
        ex.shutdown(wait=False, cancel_futures=True)


class GradingPool(Protocol):
    """A pool of warm graders: :class:`~grader.sandbox.WorkerPool` (spawned processes on this
    machine) or :class:`~grader.sandbox.celery.CeleryPool` (Celery workers anywhere)."""

    size: int

    def grade(self, data: bytes, *, assignment: str | None = None, images: bool = False, image_format: str = "png",
              thumbnail: int = 0, flip: bool = False, range_check: bool = False,
              task_id: str | None = None, timeout_s: float | None = None, overrides: str = "",
              size: tuple[int, int] | None = None) -> Outcome:
        """Grade one submission's bytes; always a verdict (or an ``abandoned`` outcome), never an
        exception. For this call only: ``timeout_s``, a budget in plain seconds; ``overrides``,
        JSON merged into the spec (sweeps, stress runs); ``size``, the frame size (None or "":
        the pool's)."""

    def grade_many(self, items: Iterable[tuple[object, bytes]], *, assignment: str | None = None,
                   **options) -> Iterator[tuple[object, Outcome]]:
        """Grade ``(key, bytes)`` pairs, yielding ``(key, outcome)`` as each finishes."""

    def close(self) -> None:
        """Stop grading; what was running is abandoned."""
