"""Untrusted work in spawned worker processes: limits, timeouts, crash recovery, warm state.

Each worker is a ``spawn``-started process that creates its EGL context once, renders the
assignment's references once, and then grades submissions sent over a pipe. The parent never
imports moderngl. A submission is budgeted by the CPU time its worker spends (every thread,
llvmpipe's rasterizer threads included), so its verdict does not depend on what else the machine
is doing: one that spends more than its budget gets ``timeout`` and its worker is killed and
replaced. A worker that the machine stops scheduling (past a backstop several times the budget),
or that is still short of its budget at a wall-clock limit many times longer, is given up;
that says nothing about the shader, so it gives no verdict (the outcome is ``abandoned`` and
the caller grades it again later). A worker that dies is replaced and the submission graded once
more on another worker (a second death gives ``crashed``); workers retire after ``max_tasks``
submissions so nothing a driver leaks can accumulate. Workers die with the process that started
them (``PR_SET_PDEATHSIG``), so a ``kill -9`` of a server leaves no looping shader behind.
"""

from __future__ import annotations

import hashlib
import logging
import multiprocessing as mp
import os
import queue
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import replace

from grader.engine import intake
from grader.engine.result import Result, Status
from grader.i18n import N_, Text
from grader.sandbox import worker as worker_process
from grader.sandbox.protocol import Outcome, PoolConfig, Task, stream
from grader.version import __version__

_CTX = mp.get_context("spawn")
log = logging.getLogger("grader.sandbox")


class _Starter:
    """The one thread that starts every worker process of a pool.

    ``PR_SET_PDEATHSIG`` fires when the *thread* that forked the child ends, not the process: a
    worker started from a short-lived thread (the pool's start-up executor, a dispatcher that
    replaces a dead worker) would be killed when that thread finished. Starting them all here,
    on a thread that lives as long as the pool, makes the signal mean "the pool's process died"."""

    def __init__(self) -> None:
        self._jobs: queue.Queue = queue.Queue()
        self._thread = threading.Thread(target=self._loop, name="grader-worker-starter", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while True:
            job = self._jobs.get()
            if job is None:
                return
            proc, done = job
            try:
                proc.start()
            except BaseException as exc:  # report to the caller, keep serving
                done.error = exc
            done.set()

    def start(self, proc) -> None:
        done = threading.Event()
        done.error = None  # type: ignore[attr-defined]
        self._jobs.put((proc, done))
        done.wait()
        if done.error is not None:  # type: ignore[attr-defined]
            raise done.error  # type: ignore[attr-defined]

    def stop(self) -> None:
        self._jobs.put(None)


class _Gate:
    """Ordinary grading holds the gate shared; a timeout's confirmation holds it alone: it waits
    for the tries in flight to end and holds new ones back until it is done."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._active = 0
        self._entered = 0  # tries begun so far: whether another began during one
        self._alone = False
        self._waiting = 0

    @contextmanager
    def shared(self) -> Iterator[Callable[[], bool]]:
        """Hold the gate with others; yields a function telling whether any other try ran at
        some moment while this one held it."""
        with self._cond:
            while self._alone or self._waiting:
                self._cond.wait()
            self._active += 1
            self._entered += 1
            others_at_start, entered = self._active > 1, self._entered
        try:
            yield lambda: others_at_start or self._entered > entered
        finally:
            with self._cond:
                self._active -= 1
                self._cond.notify_all()

    @contextmanager
    def exclusive(self) -> Iterator[None]:
        with self._cond:
            self._waiting += 1
            while self._alone or self._active:
                self._cond.wait()
            self._waiting -= 1
            self._alone = True
        try:
            yield
        finally:
            with self._cond:
                self._alone = False
                self._cond.notify_all()


_CLK_TCK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
DEMOTED_NICE = 10  # yields to every normal-priority process; raised back to 0 well before the backstop


def proc_stat(path: str | os.PathLike) -> list[str] | None:
    """The fields of a ``/proc/<pid>/stat`` (or ``/proc/<pid>/task/<tid>/stat``) file after the
    command name, so index 0 is field 3 (state), 1 field 4 (ppid), 11 and 12 fields 14 and 15
    (utime, stime), 16 field 19 (nice); None when it cannot be read (gone, or no ``/proc``). The
    command name is skipped by its last ``)``, since a name may hold spaces and parentheses."""
    try:
        with open(path, "rb") as fh:
            stat = fh.read().decode("ascii", "replace")
    except OSError:
        return None
    return stat[stat.rindex(")") + 2:].split()


def cpu_seconds(pid: int) -> float | None:
    """User plus system CPU time of process ``pid``, all its threads together (``/proc/<pid>/stat``
    fields 14 and 15), or None where there is no ``/proc``."""
    fields = proc_stat(f"/proc/{pid}/stat")
    return None if fields is None else (int(fields[11]) + int(fields[12])) / _CLK_TCK


def machine_busy_seconds() -> float | None:
    """CPU seconds every core of the machine has spent busy since boot (``/proc/stat``'s first
    line: all but idle and iowait), or None where there is no ``/proc``."""
    try:
        with open("/proc/stat", "rb") as fh:
            fields = fh.readline().split()[1:]
    except OSError:
        return None
    ticks = [int(f) for f in fields[:8]]
    return (sum(ticks) - ticks[3] - ticks[4]) / _CLK_TCK


def _may_raise_priority() -> bool:
    """Whether this process may set a thread's niceness back to 0 (root, CAP_SYS_NICE or an
    RLIMIT_NICE of 20). Without it a demotion could not be undone, so the pool does not demote."""
    if os.geteuid() == 0:
        return True
    try:
        import resource

        return resource.getrlimit(resource.RLIMIT_NICE)[0] >= 20
    except (ImportError, AttributeError, OSError, ValueError):
        return False


def _uses_cpu_clock(config: PoolConfig, renderer: str) -> bool:
    """Budget by CPU time on a software rasterizer (the shader runs on this machine's cores, so
    CPU time is what it costs, however busy the machine); by wall clock on a GPU, whose time
    does not show in the worker's CPU time."""
    if config.clock != "auto":
        return config.clock == "cpu"
    return any(name in renderer.lower() for name in ("llvmpipe", "softpipe", "swrast", "lavapipe"))


class _Worker:
    def __init__(self, config: PoolConfig, starter: _Starter | None = None):
        self.config = config
        self.conn, child = _CTX.Pipe()
        self.proc = _CTX.Process(target=worker_process.main, args=(child, config, os.getpid() if starter else 0), daemon=True)
        if starter is not None:
            starter.start(self.proc)
        else:
            self.proc.start()
        child.close()
        self.tasks = 0
        self.renderer = ""
        self.demoted = False
        self._nice: dict[int, int] = {}
        self.cpu_clock = False
        self.reference: dict[str, float] = {}  # the reference cost the worker last measured (graded tasks)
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
        self.cpu_clock = _uses_cpu_clock(config, self.renderer) and cpu_seconds(self.proc.pid) is not None

    def alive(self) -> bool:
        return self.proc.is_alive() and self.tasks < self.config.max_tasks and not self.demoted

    def _demote(self) -> bool:
        """Lower every thread of the worker to :data:`DEMOTED_NICE` (Linux niceness is per
        thread, and a shader loop spins in llvmpipe's rasterizer threads, not the main one),
        remembering each thread's own value: Mesa runs its shader-cache thread at 19 already."""
        try:
            tids = [int(t) for t in os.listdir(f"/proc/{self.proc.pid}/task")]
            self._nice = {tid: os.getpriority(os.PRIO_PROCESS, tid) for tid in tids}
            for tid, own in self._nice.items():
                os.setpriority(os.PRIO_PROCESS, tid, max(own, DEMOTED_NICE))
        except (OSError, ValueError):
            return False
        return True

    def _restore(self) -> bool:
        """Give every demoted thread its own niceness back."""
        try:
            for tid, own in self._nice.items():
                try:
                    os.setpriority(os.PRIO_PROCESS, tid, own)
                except ProcessLookupError:  # a thread that ended meanwhile
                    pass
        except OSError:
            return False
        return True

    def kill(self) -> None:
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join(5)
        self.conn.close()

    def _used(self, cpu0: float, t0: float) -> float:
        """What the running task has spent of its budget: CPU or wall seconds."""
        if self.cpu_clock:
            now = cpu_seconds(self.proc.pid)
            return (now - cpu0) if now is not None else time.monotonic() - t0
        return time.monotonic() - t0

    def run(self, task: Task, floor_s: float = 0.0) -> tuple[str, object, object]:
        """("ok", result, extra) or ("rejected"|"timeout"|"starved"|"crashed"|"error", message, extra).

        The worker first says it begins (``("begin", reference cost)``, after building what the
        task's assignment needs); the budget counts from then, and is the config's
        (:meth:`PoolConfig.budget_s` of the measured cost, at least ``floor_s``), in CPU seconds
        (wall seconds on a GPU, see :func:`_uses_cpu_clock`). The pipe is first watched for up
        to 0.2 s with no other work, so a sound submission costs one ``/proc`` read; after that
        the budget is checked every 50 ms. A submission that has used ``demote_after_s`` of it
        yields the CPU (nice :data:`DEMOTED_NICE`) so the rest of the class goes on grading, and
        gets normal priority back at a quarter of the backstop, so it has its fair share of the
        machine for the rest: demotion slows a verdict, it never changes it.

        A worker is given up ("starved", no verdict) only when the machine, not the shader, is
        why it has no verdict yet: past the backstop (``backstop_factor`` times the budget) when
        it got less than ``min_share`` of one core over the last quarter of the backstop (it is
        not being scheduled: stopped, or a machine overloaded past use), and in any case at
        ``giveup_factor`` times the budget. A worker that is merely slowed by its neighbours
        keeps going. A timeout's ``extra`` says whether other work used the machine meanwhile
        (``{"shared": bool}``), which is when the pool confirms it."""
        self.tasks += 1
        try:
            self.conn.send(task)
            outcome = self._watch(None, absolute=True)  # setting up (the grader's own work): only the machine can stop it
            if outcome is not None:
                return outcome
            msg = self.conn.recv()
            if msg[0] == "begin":
                self.reference = msg[1] or self.reference
                measured = msg[1]["cpu" if self.cpu_clock else "wall"] if msg[1] is not None else None
                budget = task.timeout_s if task.timeout_s is not None else max(self.config.budget_s(measured), floor_s)
                outcome = self._watch(budget, absolute=task.timeout_s is not None or self.config.timeout_s is not None)
                if outcome is not None:
                    return outcome
                msg = self.conn.recv()
            if self.demoted and self._restore():  # back to normal priority (permitted: see _may_raise_priority)
                self.demoted = False               # otherwise alive() retires it
        except (EOFError, OSError, BrokenPipeError):
            return self._crashed()
        if msg[0] == "retired":  # should not happen: we count tasks, but stay safe
            return "crashed", "worker retired unexpectedly", None
        return msg  # type: ignore[return-value]

    def _crashed(self) -> tuple[str, object, object]:
        self.proc.join(2)
        code = self.proc.exitcode
        why = f"signal {-code}" if code is not None and code < 0 else f"exit code {code}"
        self.kill()
        return "crashed", Text(N_("the shader compiler or driver crashed (%(why)s)"), {"why": why}), None

    def _watch(self, budget: float | None, absolute: bool) -> tuple[str, object, object] | None:
        """Watch the running task until its next message is there (None), its budget is spent
        ("timeout") or the machine starved it ("starved"). ``budget`` None: the worker is still
        setting up (no budget of the submission's is spent, nothing is demoted), and the
        machine's bounds are those of the largest budget. ``absolute``: the budget is in plain
        seconds (its timeout says so), not in references."""
        cfg = self.config
        limit = budget if budget is not None else cfg.budget_bound_s
        backstop, giveup = limit * cfg.backstop_factor, limit * max(cfg.giveup_factor, cfg.backstop_factor)
        window = backstop / 4  # the last quarter before the backstop: after any demotion was undone
        can_demote = budget is not None and cfg.demote_after_s > 0 and _may_raise_priority()
        t0 = time.monotonic()
        # While the worker sets up, only a starved machine ends the watch (after the backstop, tens
        # of seconds), so what it used is first read once the first poll found no answer: the
        # usual warm set-up answers within that poll and costs the web process no /proc read.
        cpu0: float | None = None
        if budget is not None:
            cpu0 = (cpu_seconds(self.proc.pid) or 0.0) if self.cpu_clock else 0.0
        busy0 = machine_busy_seconds() if budget is not None else None  # only a timeout asks it
        step = min(0.2, limit, cfg.demote_after_s if can_demote else 0.2)
        trail: deque[tuple[float, float]] = deque()  # (wall, used), reaching back one window
        while not self.conn.poll(step):
            if cpu0 is None:
                cpu0 = (cpu_seconds(self.proc.pid) or 0.0) if self.cpu_clock else 0.0
            used, wall = self._used(cpu0, t0), time.monotonic() - t0
            if budget is not None and used >= budget:
                busy = machine_busy_seconds()
                self.kill()
                # others used at least a quarter of a core meanwhile (other grading, other programs)
                shared = busy is None or busy0 is None or (busy - busy0) - used > 0.25 * wall
                return "timeout", self._timeout_text(budget, absolute), {"shared": shared}
            trail.append((wall, used))
            while len(trail) > 1 and trail[1][0] <= wall - window:
                trail.popleft()
            stalled = wall >= backstop and used - trail[0][1] < cfg.min_share * (wall - trail[0][0])
            if stalled or wall >= giveup:
                self.kill()
                return "starved", (f"the grading machine was too busy to grade this submission in {wall:.0f} s "
                                   f"(it had used {used:.1f} of its {limit:.3g} s); it will be graded again"), None
            if can_demote and not self.demoted and used >= cfg.demote_after_s and wall < backstop / 4:
                self.demoted = self._demote()
            elif self.demoted and wall >= backstop / 4 and self._restore():
                self.demoted = False
            step = min(0.05, max(giveup - wall, 0.001))
        return None

    def _timeout_text(self, budget: float, absolute: bool) -> Text:
        if absolute:  # a budget in plain seconds
            key = (N_("grading used more than %(limit)s CPU seconds (an endless or very long loop?)")
                   if self.cpu_clock else N_("grading used more than %(limit)s seconds (an endless or very long loop?)"))
            return Text(key, {"limit": f"{budget:g}"})
        key = (N_("grading used more than %(n)s times the CPU time the reference shader takes (%(limit)s CPU seconds "
                  "here): an endless or very long loop?") if self.cpu_clock else
               N_("grading used more than %(n)s times the time the reference shader takes (%(limit)s seconds here): "
                  "an endless or very long loop?"))
        return Text(key, {"n": f"{self.config.budget_refs:g}", "limit": f"{budget:.2g}"})


class WorkerPool:
    """A fixed number of warm workers; thread-safe :meth:`grade` and streaming :meth:`grade_many`."""

    def __init__(self, config: PoolConfig | None = None):
        self.config = config or PoolConfig()
        self._idle: queue.Queue[_Worker | None] = queue.Queue()
        self._lock = threading.Lock()
        self._closed = False
        self._workers: set[_Worker] = set()
        self._specs: dict = {}
        self._texture_sets: dict[str, str] = {}
        self._starter = _Starter()
        self._gate = _Gate()
        n = self.config.worker_count()
        try:
            with ThreadPoolExecutor(n) as ex:
                for w in ex.map(lambda _: self._new_worker(), range(n)):
                    self._idle.put(w)
        except BaseException:
            self.close()
            raise
        self.size = n
        self.renderer = next(iter(self._workers)).renderer

    # --- public API ----------------------------------------------------------------------------

    def grade(self, data: bytes, *, assignment: str | None = None, images: bool = False, image_format: str = "png",
              thumbnail: int = 0, flip: bool = False, range_check: bool = False,
              task_id: str | None = None, timeout_s: float | None = None, overrides: str = "",
              size: tuple[int, int] | None = None) -> Outcome:
        """Grade one submission's bytes. Always returns a verdict; never raises for bad input.
        ``task_id`` names the grading for pools that deliver tasks more than once (Celery); a
        local pool runs each call exactly once and needs none. For this call only (lab runs and
        tests, which then need no pool of their own): ``timeout_s``, a budget in plain seconds;
        ``overrides``, JSON merged into the spec; ``size``, the frame size (None or "": the
        pool's). A worker keeps a warm grader for each assignment, overrides and size it has seen."""
        return self._submit("grade", data, assignment, images=images, image_format=image_format,
                            thumbnail=thumbnail, flip=flip, range_check=range_check, timeout_s=timeout_s,
                            overrides=overrides, size=size)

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
        with self._gate.shared():
            kind, info, data, _ = self._attempt(Task("references", src, "", name), floor_s=120)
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
            src = intake.decode(data, self.config.max_bytes, precheck=False)  # the worker pre-checks (worker._handle)
        except intake.Rejected as why:
            return Outcome(self._verdict(Status.rejected, why.text, sha, start, name))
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
        self._starter.stop()

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- internals ---------------------------------------------------------------------------

    def _new_worker(self) -> _Worker:
        w = _Worker(self.config, self._starter)
        with self._lock:
            self._workers.add(w)
        return w

    def _verdict(self, status: Status, message: str | Text, sha: str, start: float, assignment: str | None = None) -> Result:
        spec = self._spec(assignment or self.config.assignment)
        return Result(assignment=spec.assignment.name, status=status, max_score=spec.assignment.max_score,
                      message=message, assets=self._asset_kind(), textures=self._textures(assignment or self.config.assignment),
                      grader_version=__version__, source_sha256=sha, renderer=self.renderer,
                      elapsed_s=round(time.perf_counter() - start, 4))

    def _spec(self, name: str):
        """An assignment's spec, read once per pool (verdicts that never reach a worker need it)."""
        if name not in self._specs:
            from grader.engine.assignment import load

            self._specs[name] = load(name).spec
        return self._specs[name]

    def _textures(self, name: str) -> str:
        """The texture set of a verdict given here (no worker result to take it from), once per assignment."""
        if name not in self._texture_sets:
            from grader.engine.assets import resolve, texture_set
            from grader.engine.assignment import load

            self._texture_sets[name] = texture_set(resolve(self.config.assets), load(name))
        return self._texture_sets[name]

    def _asset_kind(self) -> str:
        from grader.engine.assets import resolve

        return resolve(self.config.assets).kind

    def _dispatch(self, task: Task, floor_s: float = 0.0) -> tuple[str, object, object]:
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
            return worker.run(task, floor_s)
        finally:
            if worker is not None and not worker.alive():
                self._retire(worker)
                worker = None
            self._idle.put(worker)

    def _retire(self, worker: _Worker) -> None:
        worker.kill()
        with self._lock:
            self._workers.discard(worker)

    def _attempt(self, task: Task, floor_s: float = 0.0) -> tuple[str, object, object, int]:
        """:meth:`_dispatch`, again on another worker when the worker died under the task (up to
        ``crash_retries`` times): a death may be passing (the kernel's OOM killer, a rare driver
        race), while a shader that crashes the driver crashes it every time. Returns the last
        answer and how many retries it took."""
        kind, payload, extra = self._dispatch(task, floor_s)
        retries = 0
        while kind == "crashed" and not self._closed and retries < self.config.crash_retries:
            retries += 1
            log.warning("a grading worker died under task %s %s (%s); running it again", task.kind,
                        task.sha256[:12] or task.assignment, payload)
            kind, payload, extra = self._dispatch(task, floor_s)
        return kind, payload, extra, retries

    def _graded_once_or_twice(self, task: Task) -> tuple[str, object, object, int, bool]:
        """:meth:`_attempt`, and a timeout confirmed before it becomes a verdict.

        A budget is a multiple of the reference's cost, but grading that shares the machine
        (this pool's other workers, other programs) slows a long shader more than the short
        reference the budget was measured with: memory-bound neighbours doubled the reference's
        CPU time here and raised a loop's by a sixth, and on a slower CI machine a correct shader
        graded alone at half its budget came back ``timeout`` in a rush. So a timeout while
        others used the machine is tried once more with this pool otherwise quiet (other grading
        waits, :class:`_Gate`) on a worker that measures the reference again first; only a second
        timeout is the verdict. A hostile shader costs at most two budgets."""
        with self._gate.shared() as shared_pool:
            kind, payload, extra, retries = self._attempt(task)
        shared = shared_pool() or (isinstance(extra, dict) and extra.get("shared", False))
        if kind != "timeout" or not shared or not self.config.confirm_timeouts or self._closed:
            return kind, payload, extra, retries, False
        log.info("grading %s timed out beside other work; confirming it with the pool quiet", task.sha256[:12])
        with self._gate.exclusive():
            kind, payload, extra, more = self._attempt(replace(task, remeasure=True))
        return kind, payload, extra, retries + more, True

    def _run(self, task: Task, start: float) -> Outcome:
        kind, payload, extra, retries, confirmed = self._graded_once_or_twice(task)
        if kind == "crashed" and self._closed:  # close() killed its worker: not the shader's doing
            return Outcome(self._verdict(Status.crashed, "the grading pool was shut down while this submission was grading",
                                         task.sha256, start, task.assignment), abandoned=True)
        if kind == "starved":  # the machine, not the shader: no verdict; the caller grades it again later
            log.warning("grading %s starved: %s", task.sha256[:12], payload)
            return Outcome(self._verdict(Status.crashed, str(payload), task.sha256, start, task.assignment), abandoned=True)
        if kind == "crashed" and retries:
            payload = Text(N_("%(message)s, on %(n)s workers"), {"message": payload, "n": retries + 1})
        if kind == "ok":
            result = Result.model_validate(payload)
            result.elapsed_s = round(time.perf_counter() - start, 4)
            if retries:
                result.flags = sorted({*result.flags, "retried_after_crash"})
            if task.kind == "render":
                return Outcome(result, png=extra)  # type: ignore[arg-type]
            return Outcome(result, images=extra or {})  # type: ignore[arg-type]
        if kind == "rejected":  # over a limit of the complexity pre-check, which the worker ran
            return Outcome(self._verdict(Status.rejected, payload, task.sha256, start, task.assignment))  # type: ignore[arg-type]
        if kind == "error":  # a bug in the grader, not the student's fault: say so plainly
            return Outcome(self._verdict(Status.crashed, f"internal grader error: {payload}", task.sha256, start, task.assignment))
        status = Status.timeout if kind == "timeout" else Status.crashed
        result = self._verdict(status, payload, task.sha256, start, task.assignment)
        if confirmed and kind == "timeout":
            result.flags = ["timeout_confirmed"]
        return Outcome(result)
