"""The service's engine room: accept durably, queue, grade on the warm pool, store results.

Runs in the web process but never touches GL: grading happens in the pool's spawned workers.
Every accepted submission is a row in the store before anyone is told its id; at start-up, rows
a crash left ``queued`` or ``running`` are queued again, so nothing accepted is lost.

Each queued submission is graded once: an id is in the queue at most once, and a dispatcher
grades only after winning the row's ``queued -> running`` update. A result the disk will not
take (it is full) is not lost and not left ``running``: the submission goes back to the queue
with a note the student reads, and is tried again after 1, 5, 30 s, then every minute
(``GRADER_STORE_RETRY``) until it is stored.

Requests that wait for a verdict (``?wait=true``, the page's upload) hold no thread: they await
a future that the dispatcher thread resolves through the event loop.
"""

from __future__ import annotations

import asyncio
import itertools
import logging
import queue
import sqlite3
import threading
import time
from collections.abc import Callable
from datetime import datetime

import anyio

from grader.course import changes
from grader.course.term import closed_reason
from grader.engine import intake
from grader.engine.assignment import Assignment
from grader.engine.result import Result
from grader.i18n import N_
from grader.sandbox import GradingPool, open_pool
from grader.service import hints
from grader.service.catalogue import CatalogueCache
from grader.service.store import DiskFull, Store, Submission, User, is_disk_full
from grader.settings import Settings

log = logging.getLogger("grader.service")

STORE_RETRY = N_("the grader could not store the result; it will be retried")
BUSY_RETRY = N_("the grading machine was too busy to grade it; it will be graded again shortly")
GRADE_RETRY = N_("the grader could not grade it this time; it will be retried")


class Starved(Exception):
    """The pool gave no verdict: its worker was not scheduled enough to use its CPU budget."""


STOP, URGENT, BACKGROUND = -1, 0, 1  # queue priorities: a stop, an upload or single regrade, a class regrade
DISK_CHECK_S = 1.0  # how long a readiness look at the data directory is reused


class GradingService:
    def __init__(self, settings: Settings, store: Store, pool: GradingPool | None = None,
                 catalogue: CatalogueCache | None = None):
        """``pool``: a warm pool to grade on (the caller owns and closes it: tests share one
        session pool across in-process apps); None: :func:`open_pool` of ``settings`` at start.
        ``catalogue``: the installed assignments as the app sees them (the app's, so the hint
        reads the specs the routes read, loaded once; None: one of its own)."""
        self.settings = settings
        self.store = store
        self.catalogue = catalogue if catalogue is not None else CatalogueCache()
        self._given_pool = pool
        self.pool: GradingPool | None = None  # a WorkerPool, or a CeleryPool when a broker is configured
        self.ready = threading.Event()
        self.error: str | None = None
        # (priority, order, id): uploads (and one submission's regrade) before a class's regrades,
        # first come first served within each; None stops a dispatcher
        self._queue: queue.PriorityQueue[tuple[int, int, str | None]] = queue.PriorityQueue()
        self._order = itertools.count()
        self._lock = threading.Lock()  # guards the four below
        self._queued: set[str] = set()  # ids in _queue, so that none is in it twice
        self._waiters: dict[str, list[asyncio.Future]] = {}  # requests waiting for a verdict
        self._failures: dict[str, int] = {}  # sid -> tries its result could not be stored
        self._timers: dict[str, threading.Timer] = {}  # sid -> its next try
        self._disk: tuple[float, str] = (-DISK_CHECK_S, "")  # (when looked, what is wrong)
        self._disk_lock = threading.Lock()
        self._threads: list[threading.Thread] = []
        self._stopping = False
        # called with a submission's id after its result is stored (the LMS score poster's queue);
        # on the dispatcher thread, so each must be quick and must not raise
        self.finished_hooks: list[Callable[[str], None]] = []

    # --- life cycle ----------------------------------------------------------------------------

    def start(self) -> None:
        """Start workers in the background; the web server answers (and says 'not ready') meanwhile."""
        threading.Thread(target=self._boot, name="grader-boot", daemon=True).start()

    def _boot(self) -> None:
        try:
            # Celery workers when a broker is configured, else the local pool
            self.pool = self._given_pool if self._given_pool is not None else open_pool(self.settings)
        except Exception as exc:  # the probe reports it; nothing was accepted yet that could be lost
            self.error = f"workers failed to start: {exc}"
            log.error(self.error)
            return
        try:
            self.store.recover()  # nothing grades yet: what says running was cut off by a stop
        except Exception:  # a full disk: such rows are claimed all the same once it has room
            log.exception("could not queue the submissions a previous run left running")
        for sub in self.store.unfinished():
            self._enqueue(sub.id)  # uploads taken while the workers started are queued already
        for i in range(self.pool.size):
            t = threading.Thread(target=self._dispatch, name=f"grader-dispatch-{i}", daemon=True)
            t.start()
            self._threads.append(t)
        self.ready.set()

    def stop(self) -> None:
        self._stopping = True
        with self._lock:
            timers, self._timers = list(self._timers.values()), {}
        for timer in timers:
            timer.cancel()
        for _ in self._threads:
            self._queue.put((STOP, next(self._order), None))
        for t in self._threads:
            t.join(timeout=self.settings.budget_bound_s + 5)
        if self.pool is not None and self.pool is not self._given_pool:
            self.pool.close()

    # --- work ----------------------------------------------------------------------------------

    def submit(self, user: User, assignment: str, data: bytes, filename: str = "", at: datetime | None = None) -> Submission:
        """Accept a submission, or raise store.RateLimited: the hourly caps are counted in the
        same transaction as the INSERT (students only; instructors have no cap). Raises
        store.DiskFull (HTTP 507) when the data directory cannot take it. ``at``: its time (the
        one the open check used; default now)."""
        s = self.settings
        caps = {} if user.is_instructor else {"limit": s.rate_limit, "total_limit": s.rate_limit_total,
                                               "window_s": s.rate_window_s, "zone": s.timezone}
        try:
            sub = self.store.create_submission(user, assignment, data, filename, at=at, **caps)  # durable before we answer
        except Exception as exc:
            if is_disk_full(exc):
                log.error("upload refused: the data directory is full (%s)", exc)
                raise DiskFull() from exc
            raise
        self._enqueue(sub.id)
        return sub

    def regrade(self, sid: str) -> bool:
        """Grade a finished submission again (True). One still queued or being graded is left
        alone (False): it is graded once, as it would be anew (two quick regrades are one grading)."""
        if self.store.requeue(sid):
            self._enqueue(sid)
            return True
        return False

    def regrade_assignment(self, assignment: str, who: str = "service") -> int:
        """Grade every finished submission of ``assignment`` again, oldest first: how many. They
        wait behind every upload, so that a student who submits during a class regrade is
        answered as fast as without it. The audit log records who asked and how many. (Lateness
        is kept: it is computed from each submission's own time, which a regrade never moves.)"""
        sids = self.store.requeue_assignment(assignment)
        changes.record_regrade(self.store.course, assignment, who, len(sids))
        for sid in sids:
            self._enqueue(sid, BACKGROUND)
        return len(sids)

    async def wait_verdict(self, sid: str, timeout: float) -> bool:
        """Wait (without holding a thread) until ``sid`` is graded (True), or ``timeout`` seconds
        pass, or its result could not be stored and it waits for another try (False)."""
        fut = asyncio.get_running_loop().create_future()
        with self._lock:  # listen before looking, so a finish in between is not missed
            self._waiters.setdefault(sid, []).append(fut)
        try:
            sub = await anyio.to_thread.run_sync(self.store.get, sid)
            if sub is None or sub.state == "done" or (sub.state == "queued" and sub.detail):
                return sub is not None and sub.state == "done"
            try:
                await asyncio.wait_for(fut, timeout)
            except TimeoutError:
                return False
            sub = await anyio.to_thread.run_sync(self.store.get, sid)
            return sub is not None and sub.state == "done"
        finally:
            with self._lock:
                futs = self._waiters.get(sid, [])
                if fut in futs:
                    futs.remove(fut)
                if not futs:
                    self._waiters.pop(sid, None)

    def queue_length(self) -> int:
        return self._queue.qsize()

    def disk_problem(self) -> str:
        """What keeps the data directory from taking results ("" if nothing): less free space
        than GRADER_MIN_FREE_MB, or a small write fails. Looked at once a second at most."""
        with self._disk_lock:
            looked, problem = self._disk
            if time.monotonic() - looked >= DISK_CHECK_S:
                problem = self.store.disk_problem(self.settings.min_free_mb * 2**20)
                self._disk = (time.monotonic(), problem)
            return problem

    def _enqueue(self, sid: str, priority: int = URGENT) -> None:
        with self._lock:
            if sid in self._queued:
                return
            self._queued.add(sid)
        self._queue.put((priority, next(self._order), sid))

    def _settle(self, sid: str) -> None:
        """Answer the requests waiting for ``sid`` (from a dispatcher thread)."""
        with self._lock:
            futs = self._waiters.pop(sid, [])
        for fut in futs:
            try:
                fut.get_loop().call_soon_threadsafe(_resolve, fut)
            except RuntimeError:  # its loop is closed: the server is stopping
                pass

    def _dispatch(self) -> None:
        assert self.pool is not None
        while not self._stopping:
            _, _, sid = self._queue.get()
            if sid is None:
                return
            with self._lock:
                self._queued.discard(sid)
            try:
                attempt = self.store.mark_running(sid)  # conditional: one dispatcher wins a queued row
                if attempt is None:  # finished, or being graded already
                    continue
                sub = self.store.get(sid)
                assert sub is not None
                data = self.store.read_source(sub.sha256)
                started = time.perf_counter()
                outcome = self.pool.grade(data, assignment=sub.assignment, images=True, image_format="jpeg",
                                          task_id=f"{sid}-{attempt}")
                if outcome.abandoned and self._stopping:  # shutting down: queued again at the next start
                    log.warning("grading %s abandoned at shutdown; it is graded at the next start", sid)
                    continue
                if outcome.abandoned:  # no verdict (the machine starved its worker): grade it again shortly
                    self._retry_later(sid, Starved(outcome.result.message))
                    continue
                r: Result = self._hinted(sub, data, outcome.result, attempt)
                stored = self.store.finish(sid, r.model_dump_json(), r.status.value, r.score,
                                           time.perf_counter() - started, outcome.images, attempt=attempt)
            except Exception as exc:  # keep serving; the submission is tried again shortly
                self._retry_later(sid, exc)
                continue
            with self._lock:
                self._failures.pop(sid, None)
            self._settle(sid)
            for hook in self.finished_hooks if stored else ():
                try:
                    hook(sid)
                except Exception:  # grading goes on whatever a hook does
                    log.exception("a finished-submission hook failed for %s", sid)

    def _hinted(self, sub: Submission, data: bytes, r: Result, attempt: int) -> Result:
        """``r``, with the wrong-assignment hint when the submission is plainly another
        assignment's or a vertex shader (grader/service/hints.py: at most one more grading,
        and none for an ordinary submission). A hint that fails is no reason to lose the verdict."""
        assert self.pool is not None
        pool = self.pool
        if r.status.value == "graded" and not hints.plainly_wrong(r):
            return r  # the ordinary case (a vertex shader never compiles as a fragment shader): nothing read
        try:
            text = intake.decode(data, max_bytes=len(data) + 1, precheck=False).text
            vertex = hints.is_vertex_shader(text)
            if not vertex and not hints.plainly_wrong(r):
                return r  # nothing loaded, nothing graded
            catalogue = self.catalogue.current()
            current = catalogue.load(sub.assignment)

            def grade_as(name: str) -> Result:
                return pool.grade(data, assignment=name, task_id=f"{sub.id}-{attempt}-as-{name}").result
            # the term is asked only about the assignments the shader fits, tightest first
            return hints.add_hint(r, hints.hint(text, r, current, catalogue.loaded(), grade_as, self._may_suggest(sub),
                                                vertex=vertex))
        except Exception:
            log.exception("the wrong-assignment hint for %s failed; the verdict is stored without it", sub.id)
            return r

    def hint_targets(self, sub: Submission) -> list[Assignment]:
        """The other assignments the wrong-assignment hint may grade for, name and send the
        student to: those that load and take an upload from this student now (an assignment
        not yet open, or closed for them, is never suggested). The specs are the catalogue's,
        loaded once, not parsed again for every low score (that parsing was a quarter of the
        web process's CPU in an exam rush of mostly wrong shaders, issue 36)."""
        may_suggest = self._may_suggest(sub)
        return [a for a in self.catalogue.current().loaded() if a.name != sub.assignment and may_suggest(a.name)]

    def _may_suggest(self, sub: Submission) -> Callable[[str], bool]:
        """Whether the hint may name an assignment to ``sub``'s student: it takes an upload from
        them now."""
        now = self.store.clock.now()
        return lambda name: closed_reason(self.store.course, sub.student_id, name, now, self.settings.timezone) is None

    def _retry_later(self, sid: str, exc: Exception) -> None:
        """The submission goes back to the queue, with a note for the student, and is tried
        again after the next back-off delay; whoever waits for it is answered now."""
        stored = is_disk_full(exc) or isinstance(exc, (OSError, sqlite3.Error))  # the disk, not the shader
        delays = self.settings.store_retry_s
        with self._lock:
            n = self._failures.get(sid, 0)
            self._failures[sid] = n + 1
        delay = delays[min(n, len(delays) - 1)]
        log.error("grading %s: %s (%s); trying again in %g s", sid, "the result could not be stored" if stored
                  else "it failed", exc, delay, exc_info=not stored and not isinstance(exc, Starved))
        busy = isinstance(exc, Starved)
        self.store.set_retrying(sid, STORE_RETRY if stored else BUSY_RETRY if busy else GRADE_RETRY)
        if not self._stopping:
            timer = threading.Timer(delay, self._retry, (sid,))
            timer.daemon = True
            with self._lock:
                self._timers[sid] = timer
            timer.start()
        self._settle(sid)

    def _retry(self, sid: str) -> None:
        with self._lock:
            self._timers.pop(sid, None)
        if not self._stopping:
            self._enqueue(sid)


def _resolve(fut: asyncio.Future) -> None:
    if not fut.done():
        fut.set_result(None)
