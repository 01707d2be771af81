"""The worker process's main loop: one EGL context, warm graders, tasks from a pipe.

Runs only in processes spawned by :class:`~grader.sandbox.pool.WorkerPool`; this is the one
place outside the engine that imports the GL side of it.
"""

from __future__ import annotations

import ctypes
import json
import os
import signal
import time
import traceback

from grader.sandbox.protocol import PoolConfig, Task


def _limit_memory(mb: int) -> None:
    try:
        import resource

        limit = mb * 1024 * 1024
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    except (ImportError, ValueError, OSError):
        pass


_PR_SET_PDEATHSIG = 1


def _die_with_parent(parent_pid: int) -> None:
    """Ask the kernel to SIGKILL this process when the thread that started it ends (Linux
    ``prctl(PR_SET_PDEATHSIG)``); the pool starts every worker from one long-lived thread (see
    :class:`_Starter`), so that is when the pool's process ends, ``kill -9`` included. A parent
    that died before the call is caught by the ``getppid`` check."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):  # not Linux: the pipe's EOF still ends an idle worker
        return
    if os.getppid() != parent_pid:
        os._exit(0)


def main(conn, config: PoolConfig, parent_pid: int = 0) -> None:
    """The worker: limits, then warm state for the pool's assignment ("ready"), then tasks until
    ``None``, a closed pipe or ``max_tasks``."""
    if parent_pid:
        _die_with_parent(parent_pid)
    threads = _configure(config)
    try:
        graders = _Graders(config, threads)
        first = graders.key(config.assignment)
        renderer = graders.get(first).renderer.renderer_string
        graders.cost(first, counted=False)  # the unit (or the warm-up) before any submission waits on it
        conn.send(("ready", renderer))
    except Exception as exc:  # report start-up failure to the parent instead of dying silently
        conn.send(("failed", f"{type(exc).__name__}: {exc}"))
        return
    try:
        _serve(conn, config, graders)
    finally:
        graders.close()


def _configure(config: PoolConfig) -> int | None:
    """Environment and limits, before numpy, OpenCV or the GL driver load; the llvmpipe thread
    count (None: the driver's default)."""
    threads = config.lp_threads if config.lp_threads is not None else (1 if config.worker_count() > 1 else None)
    if threads is not None and "LP_NUM_THREADS" not in os.environ:
        os.environ["LP_NUM_THREADS"] = str(threads)
    os.environ.setdefault("EGL_PLATFORM", "surfaceless")
    if threads == 1:  # one worker per core: OpenMP must not spin threads of its own (OpenBLAS: grader/__init__.py)
        os.environ.setdefault("OMP_NUM_THREADS", "1")
    _limit_memory(config.memory_mb)
    return threads


REMEASURE_EVERY = 50  # a worker measures an assignment's reference cost again after this many of its submissions
PROBE_RUNS = 2  # the reference is graded this often for one measurement; the least cost counts


def reference_cost(grader, runs: int = PROBE_RUNS) -> dict[str, float]:
    """CPU and wall seconds this worker spends grading the assignment's own reference now: the
    unit of a relative budget (:attr:`PoolConfig.budget_refs`). Each run grades a source of its
    own (a unique comment), so Mesa's shader cache cannot skip the compile that a new submission
    pays; the least of ``runs`` counts, since a first run may pay one-time costs. The same work
    costs more on a slower or busier machine, and so does every submission: the ratio is what
    is a fact about the shader."""
    from grader.engine import grading, intake

    text = grader.assignment.read(grader.spec.shaders.reference)
    cpu = wall = float("inf")
    for k in range(runs):
        src = intake.decode(f"{text.rstrip()}\n// budget probe {os.getpid()} {time.time_ns()} {k}\n".encode())
        c0, w0 = time.process_time(), time.perf_counter()
        grader.grade(src, grading.Options(), "")
        cpu, wall = min(cpu, time.process_time() - c0), min(wall, time.perf_counter() - w0)
    return {"cpu": cpu, "wall": wall}


class _Graders:
    """One EGL context for the worker, and one warm grader per assignment, built on first use,
    each with its reference cost (measured when built, every :data:`REMEASURE_EVERY`
    submissions, and when a task asks: a timeout's confirmation)."""

    def __init__(self, config: PoolConfig, threads: int | None):
        from grader.engine import assets

        if threads == 1:  # workers share the cores: OpenCV's filters stay on the worker's own thread too
            import cv2

            cv2.setNumThreads(1)
        self.config = config
        self.asset_set = assets.resolve(config.assets)
        self.ctx = None
        self.graders: dict = {}
        self.costs: dict[tuple, dict[str, float]] = {}
        self.served: dict[tuple, int] = {}
        self.warm: set[tuple] = set()  # graders warmed by one untimed grade (budgets in plain seconds)

    def key(self, name: str, overrides: str = "", size: tuple[int, int] | None = None) -> tuple:
        """Which warm grader a task needs: its assignment, with the task's spec overrides and
        frame size where it gives them, else the pool's."""
        return (name, overrides or self.config.overrides, tuple(size) if size else self.config.size)

    def get(self, key: tuple):
        from grader.engine import assignment, grading

        if key not in self.graders:
            name, overrides, size = key
            g = grading.Grader(assignment.load(name, json.loads(overrides) if overrides else None), self.asset_set,
                               size=size, samples=self.config.samples, ctx=self.ctx)
            self.ctx = g.renderer.ctx
            self.graders[key] = g
        return self.graders[key]

    def cost(self, key: tuple, fresh: bool = False, counted: bool = True) -> dict[str, float] | None:
        """The reference cost of grader ``key`` on this worker (measured now when ``fresh`` or due);
        ``counted``: a submission is about to be graded with it.

        None where the pool's budget is in plain seconds (``timeout_s``), which no measurement
        changes: such a grader grades its reference once when it is built, untimed, and no more
        (a lab sweep of 120 cases per grade paid two probes for every worker). That one grade
        is the warm-up the probes also were: a first grade pays one-time costs (the driver's first
        compile and draws) that no submission's fixed budget should."""
        grader = self.get(key)
        if self.config.timeout_s is not None:
            if key not in self.warm:
                reference_cost(grader, runs=1)
                self.warm.add(key)
            return None
        served = self.served.get(key, 0)
        if fresh or key not in self.costs or (served and served % REMEASURE_EVERY == 0):
            self.costs[key] = reference_cost(grader)
        if counted:
            self.served[key] = served + 1
        return self.costs[key]

    def close(self) -> None:
        for g in self.graders.values():
            g.close()


def _serve(conn, config: PoolConfig, graders: _Graders) -> None:
    """Answer tasks from the pipe, one message each, until told to stop."""
    done = 0
    while done < config.max_tasks:
        try:
            task: Task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            break
        try:
            # Untrusted work starts here: the pool counts the budget from this message on, so
            # building another assignment's grader (its references) is never charged to a student.
            key = graders.key(task.assignment, task.overrides, task.size)
            # trusted reference renders run on their own floor and need no measured unit (None)
            conn.send(("begin", graders.cost(key, fresh=task.remeasure) if task.kind != "references" else None))
            conn.send(_handle(task, graders.get(key), precheck=config.precheck))
        except Exception as exc:  # a build error of trusted render input, or a bug: report, keep serving
            conn.send(("error", f"{type(exc).__name__}: {exc}", traceback.format_exc(limit=3)))
        done += 1


def _handle(task: Task, grader, *, precheck: bool = True) -> tuple:
    """The answer to one task: ``("ok", result or info, pictures)``, or ``("rejected", why,
    None)`` when the submission is over a limit of :mod:`grader.engine.precheck`.

    The complexity pre-check runs here, in the worker, within the submission's budget, and not
    where the pool decoded the bytes: it is the one part of intake whose cost grows with what a
    student wrote (tokens, macro expansion, inlined calls), and in the service the pool lives in
    the web process, whose every CPU millisecond each upload and page waits for."""
    from grader.engine import grading
    from grader.engine.precheck import Rejected, check

    if precheck and task.kind in ("grade", "render"):
        try:
            check(task.source.text)
        except Rejected as why:
            return ("rejected", why.text, None)
    if task.kind == "render":
        graded = grader.render_student(task.source, task.t, task.sha256)
        return ("ok", graded.result.model_dump(mode="json"), graded.png)
    if task.kind == "references":  # fresh renders of reference and starter, no cache
        import io

        import numpy as np

        buf = io.BytesIO()
        np.savez_compressed(buf, **grader._render_references())
        return ("ok", {"renderer": grader.renderer.renderer_string, "assets": grader.asset_set.kind}, buf.getvalue())
    options = grading.Options(images=task.images, image_format=task.image_format,
                              thumbnail=task.thumbnail, flip=task.flip, range_check=task.range_check)
    graded = grader.grade(task.source, options, task.sha256)
    return ("ok", graded.result.model_dump(mode="json"), graded.images)
