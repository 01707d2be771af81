"""Untrusted work in spawned worker processes: limits, timeouts, crash recovery, warm state.

Each worker is a ``spawn``-started process that creates its EGL context once, renders the
assignment's references once, and then grades submissions sent over a pipe. The parent never
imports moderngl. A submission that exceeds the wall-clock limit gets ``timeout`` and its worker
is killed and replaced; a worker that dies is replaced and the submission graded once more on
another worker (a second death gives ``crashed``); workers retire after ``max_tasks`` submissions
so nothing a driver leaks can accumulate.
"""

from __future__ import annotations

import hashlib
import json
import logging
import multiprocessing as mp
import os
import queue
import threading
import time
import traceback
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field
from typing import Iterable, Iterator

from . import intake
from .result import Result, Status

_CTX = mp.get_context("spawn")
log = logging.getLogger("grader.sandbox")


@dataclass(frozen=True)
class PoolConfig:
    assignment: str = "ggsample09"
    assets: str | None = None  # assets folder; None: $GRADER_ASSETS or built-in
    workers: int = 0  # 0: one per core, plus one (see worker_count)
    timeout_s: float = 10.0  # wall clock per submission, from when the worker receives it
    demote_after_s: float = 1.0  # a submission still running after this yields the CPU (nice 19) until its timeout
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

    def worker_count(self) -> int:
        """``workers``, or one per core plus one: a worker whose submission runs past
        ``demote_after_s`` yields its core (nice 19), and the spare keeps every core grading
        meanwhile (300-student bulk run on 2 cores: 15.2 s with 2 workers, 14.2 s with 3)."""
        return self.workers or (os.cpu_count() or 1) + 1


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


@dataclass
class Outcome:
    """What came back for one task: a result and, when asked for, PNG bytes."""

    result: Result
    images: dict[str, dict[str, bytes]] = field(default_factory=dict)
    png: bytes | None = None
    abandoned: bool = False  # the pool shut down before a verdict: nothing about the shader; grade it later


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


# --- the worker process --------------------------------------------------------------------


def _limit_memory(mb: int) -> None:
    try:
        import resource

        limit = mb * 1024 * 1024
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    except (ImportError, ValueError, OSError):
        pass


def _worker_main(conn, config: PoolConfig) -> None:
    threads = config.lp_threads if config.lp_threads is not None else (1 if config.worker_count() > 1 else None)
    if threads is not None and "LP_NUM_THREADS" not in os.environ:
        os.environ["LP_NUM_THREADS"] = str(threads)
    os.environ.setdefault("EGL_PLATFORM", "surfaceless")
    if threads == 1:  # one worker per core: BLAS must not spin threads of its own (set before numpy loads)
        for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
            os.environ.setdefault(var, "1")
    _limit_memory(config.memory_mb)
    try:
        from . import assets, assignment, grading

        if threads == 1:  # workers share the cores: OpenCV's filters stay on the worker's own thread too
            import cv2

            cv2.setNumThreads(1)

        asset_set = assets.resolve(config.assets)
        ctx = None
        graders: dict[str, grading.Grader] = {}

        def grader_for(name: str) -> grading.Grader:
            nonlocal ctx
            if name not in graders:  # one context per worker; each assignment's state built once
                over = json.loads(config.overrides) if config.overrides else None
                g = grading.Grader(assignment.load(name, over), asset_set, size=config.size, samples=config.samples, ctx=ctx)
                ctx = g.renderer.ctx
                graders[name] = g
            return graders[name]

        first = grader_for(config.assignment)
        conn.send(("ready", first.renderer.renderer_string))
    except Exception as exc:  # report start-up failure to the parent instead of dying silently
        conn.send(("failed", f"{type(exc).__name__}: {exc}"))
        return
    done = 0
    while done < config.max_tasks:
        try:
            task: Task = conn.recv()
        except (EOFError, OSError):
            return
        if task is None:
            break
        try:
            grader = grader_for(task.assignment)
            if task.kind == "render":
                graded = grader.render_student(task.source, task.t, task.sha256)
                conn.send(("ok", graded.result.model_dump(mode="json"), graded.png))
            elif task.kind == "references":  # fresh renders of reference and starter, no cache
                import io

                import numpy as np

                buf = io.BytesIO()
                np.savez_compressed(buf, **grader._render_references())
                info = {"renderer": grader.renderer.renderer_string, "assets": grader.asset_set.kind}
                conn.send(("ok", info, buf.getvalue()))
            else:
                options = grading.Options(images=task.images, image_format=task.image_format,
                                          thumbnail=task.thumbnail, flip=task.flip, range_check=task.range_check)
                graded = grader.grade(task.source, options, task.sha256)
                conn.send(("ok", graded.result.model_dump(mode="json"), graded.images))
        except Exception as exc:  # a build error of trusted render input, or a bug: report, keep serving
            conn.send(("error", f"{type(exc).__name__}: {exc}", traceback.format_exc(limit=3)))
        done += 1
    for g in graders.values():
        g.close()
    conn.send(("retired", done))


class _Worker:
    def __init__(self, config: PoolConfig):
        self.config = config
        self.conn, child = _CTX.Pipe()
        self.proc = _CTX.Process(target=_worker_main, args=(child, config), daemon=True)
        self.proc.start()
        child.close()
        self.tasks = 0
        self.renderer = ""
        self.demoted = False
        if not self.conn.poll(config.startup_timeout_s):
            self.kill()
            raise RuntimeError("grading worker did not start in time")
        try:
            msg = self.conn.recv()
        except EOFError:
            raise RuntimeError(f"grading worker died while starting (exit code {self.proc.exitcode})") from None
        if msg[0] != "ready":
            self.kill()
            raise RuntimeError(f"grading worker failed to start: {msg[1]}")
        self.renderer = msg[1]

    def alive(self) -> bool:
        return self.proc.is_alive() and self.tasks < self.config.max_tasks and not self.demoted

    def _renice(self, value: int) -> bool:
        """Set the niceness of every thread of the worker (Linux niceness is per thread, and a
        shader loop spins in llvmpipe's rasterizer threads, not the main one)."""
        try:
            tids = [int(t) for t in os.listdir(f"/proc/{self.proc.pid}/task")]
        except (OSError, ValueError):
            return False
        try:
            for tid in tids:
                os.setpriority(os.PRIO_PROCESS, tid, value)
        except (OSError, ProcessLookupError):
            return False
        return True

    def kill(self) -> None:
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join(5)
        self.conn.close()

    def run(self, task: Task, timeout_s: float) -> tuple[str, object, object]:
        """("ok", result, extra) or ("timeout"|"crashed"|"error", message, None)."""
        self.tasks += 1
        try:
            self.conn.send(task)
            first = min(self.config.demote_after_s, timeout_s) if self.config.demote_after_s > 0 else timeout_s
            if not self.conn.poll(first):
                # Far slower than any sound shader: let the other workers have the CPU while this
                # one runs out its time. After its task a demoted worker gets its priority back,
                # or is replaced where raising priority is not permitted.
                self.demoted = self._renice(19)
                if not self.conn.poll(timeout_s - first):
                    self.kill()
                    return "timeout", f"grading took longer than {timeout_s:g} s (an endless or very long loop?)", None
            msg = self.conn.recv()
            if self.demoted and self._renice(0):  # back to normal priority where allowed (root or
                self.demoted = False               # CAP_SYS_NICE); otherwise alive() retires it
        except (EOFError, OSError, BrokenPipeError):
            self.proc.join(2)
            code = self.proc.exitcode
            why = f"signal {-code}" if code is not None and code < 0 else f"exit code {code}"
            self.kill()
            return "crashed", f"the shader compiler or driver crashed ({why})", None
        if msg[0] == "retired":  # should not happen: we count tasks, but stay safe
            return "crashed", "worker retired unexpectedly", None
        return msg  # type: ignore[return-value]


class WorkerPool:
    """A fixed number of warm workers; thread-safe :meth:`grade` and streaming :meth:`grade_many`."""

    def __init__(self, config: PoolConfig | None = None):
        self.config = config or PoolConfig()
        self._idle: queue.Queue[_Worker | None] = queue.Queue()
        self._lock = threading.Lock()
        self._closed = False
        self._workers: set[_Worker] = set()
        self._specs: dict = {}
        n = self.config.worker_count()
        with ThreadPoolExecutor(n) as ex:
            for w in ex.map(lambda _: self._new_worker(), range(n)):
                self._idle.put(w)
        self.size = n
        self.renderer = ""

    # --- public API ----------------------------------------------------------------------------

    def grade(self, data: bytes, *, assignment: str | None = None, images: bool = False, image_format: str = "png",
              thumbnail: int = 0, flip: bool = False, range_check: bool = False) -> Outcome:
        """Grade one submission's bytes. Always returns a verdict; never raises for bad input."""
        return self._submit("grade", data, assignment, images=images, image_format=image_format,
                            thumbnail=thumbnail, flip=flip, range_check=range_check)

    def render(self, data: bytes, t: float, *, assignment: str | None = None) -> Outcome:
        """Render one frame of a (possibly untrusted) shader at animation phase ``t``."""
        return self._submit("render", data, assignment, t=t)

    def references(self, assignment: str | None = None) -> tuple[dict, dict]:
        """Fresh (uncached) renders of an assignment's reference and starter for every case:
        ``({"<case>/<role>/<rgb|cov|nonfinite>": array}, {"renderer": ..., "assets": ...})``."""
        import io

        import numpy as np

        name = assignment or self.config.assignment
        src = intake.decode(b"// references\n")
        kind, info, data, _ = self._attempt(Task("references", src, "", name), max(self.config.timeout_s, 120))
        if kind != "ok":
            raise RuntimeError(f"rendering the references failed: {info}")
        with np.load(io.BytesIO(data)) as z:  # type: ignore[arg-type]
            return {k: z[k] for k in z.files}, info  # type: ignore[return-value]

    def _submit(self, kind: str, data: bytes, assignment: str | None, **options) -> Outcome:
        start = time.perf_counter()
        name = assignment or self.config.assignment
        sha = hashlib.sha256(data).hexdigest()
        if self._closed:  # never start workers again after close(); answer at once instead of waiting
            return Outcome(self._verdict(Status.crashed, "the grading pool is shut down", sha, start, name), abandoned=True)
        try:
            src = intake.decode(data, self.config.max_bytes, precheck=self.config.precheck)
        except intake.Rejected as why:
            return Outcome(self._verdict(Status.rejected, str(why), sha, start, name))
        return self._run(Task(kind, src, sha, name, **options), start)

    def grade_many(self, items: Iterable[tuple[object, bytes]], *, assignment: str | None = None,
                   **options) -> Iterator[tuple[object, Outcome]]:
        """Grade ``(key, bytes)`` pairs on all workers, yielding ``(key, outcome)`` as each finishes."""
        return stream(self.grade, items, self.size, assignment=assignment, **options)

    def close(self) -> None:
        """Retire idle workers politely and kill busy ones (their submissions are abandoned)."""
        self._closed = True
        while True:
            try:
                w = self._idle.get_nowait()
            except queue.Empty:
                break
            if w is not None:
                try:
                    w.conn.send(None)
                    w.proc.join(2)
                except (OSError, BrokenPipeError):
                    pass
                w.kill()
        with self._lock:
            busy = list(self._workers)
        for w in busy:
            if w.proc.is_alive():
                w.proc.kill()
                w.proc.join(5)

    def __enter__(self) -> "WorkerPool":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- internals ---------------------------------------------------------------------------

    def _new_worker(self) -> _Worker:
        w = _Worker(self.config)
        with self._lock:
            self._workers.add(w)
        return w

    def _verdict(self, status: Status, message: str, sha: str, start: float, assignment: str | None = None) -> Result:
        spec = self._spec(assignment or self.config.assignment)
        return Result(assignment=spec.assignment.name, status=status, max_score=spec.assignment.max_score,
                      message=message, assets=self._asset_kind(), source_sha256=sha, renderer=self.renderer,
                      elapsed_s=round(time.perf_counter() - start, 4))

    def _spec(self, name: str):
        """An assignment's spec, read once per pool (verdicts that never reach a worker need it)."""
        if name not in self._specs:
            from .assignment import load

            self._specs[name] = load(name).spec
        return self._specs[name]

    def _asset_kind(self) -> str:
        from .assets import resolve

        return resolve(self.config.assets).kind

    def _dispatch(self, task: Task, timeout_s: float) -> tuple[str, object, object]:
        """Run ``task`` on an idle worker; a worker that died, timed out, was demoted for good or
        is due for recycling leaves its slot empty, and the next task starts its replacement."""
        worker = self._idle.get()
        try:
            if worker is not None and not worker.proc.is_alive():  # died while idle: not this task's doing
                log.warning("a grading worker died while idle (exit code %s); replacing it", worker.proc.exitcode)
                self._retire(worker)
                worker = None
            if worker is None:  # a slot whose worker died earlier: start its replacement now
                if self._closed:  # ... unless the pool is shutting down
                    return "crashed", "the grading pool is shut down", None
                worker = self._new_worker()
            return worker.run(task, timeout_s)
        finally:
            if worker is not None and not worker.alive():
                self._retire(worker)
                worker = None
            self._idle.put(worker)

    def _retire(self, worker: _Worker) -> None:
        worker.kill()
        with self._lock:
            self._workers.discard(worker)

    def _attempt(self, task: Task, timeout_s: float) -> tuple[str, object, object, int]:
        """:meth:`_dispatch`, again on another worker when the worker died under the task (up to
        ``crash_retries`` times): a death may be passing (the kernel's OOM killer, a rare driver
        race), while a shader that crashes the driver crashes it every time. Returns the last
        answer and how many retries it took."""
        kind, payload, extra = self._dispatch(task, timeout_s)
        retries = 0
        while kind == "crashed" and not self._closed and retries < self.config.crash_retries:
            retries += 1
            log.warning("a grading worker died under task %s %s (%s); running it again", task.kind,
                        task.sha256[:12] or task.assignment, payload)
            kind, payload, extra = self._dispatch(task, timeout_s)
        return kind, payload, extra, retries

    def _run(self, task: Task, start: float) -> Outcome:
        kind, payload, extra, retries = self._attempt(task, self.config.timeout_s)
        if kind == "crashed" and self._closed:  # close() killed its worker: not the shader's doing
            return Outcome(self._verdict(Status.crashed, "the grading pool was shut down while this submission was grading",
                                         task.sha256, start, task.assignment), abandoned=True)
        if kind == "crashed" and retries:
            payload = f"{payload}, on {retries + 1} workers"
        if kind == "ok":
            result = Result.model_validate(payload)
            result.elapsed_s = round(time.perf_counter() - start, 4)
            if retries:
                result.flags = sorted({*result.flags, "retried_after_crash"})
            if task.kind == "render":
                return Outcome(result, png=extra)  # type: ignore[arg-type]
            return Outcome(result, images=extra or {})  # type: ignore[arg-type]
        if kind == "error":  # a bug in the grader, not the student's fault: say so plainly
            return Outcome(self._verdict(Status.crashed, f"internal grader error: {payload}", task.sha256, start, task.assignment))
        status = Status.timeout if kind == "timeout" else Status.crashed
        return Outcome(self._verdict(status, str(payload), task.sha256, start, task.assignment))
