"""The service's engine room: accept durably, queue, grade on the warm pool, store results.

Runs in the web process but never touches GL: grading happens in the pool's spawned workers.
Every accepted submission is a row in the store before anyone is told its id; at start-up, rows
a crash left ``queued`` or ``running`` are queued again, so nothing accepted is lost.
"""

from __future__ import annotations

import logging
import queue
import threading
import time

from ..result import Result
from ..sandbox import PoolConfig, WorkerPool
from ..store import Store, Submission, User
from .settings import Settings

log = logging.getLogger("grader.service")


class GradingService:
    def __init__(self, settings: Settings, store: Store):
        self.settings = settings
        self.store = store
        self.pool = None  # a WorkerPool, or a CeleryPool when a broker is configured
        self.ready = threading.Event()
        self.error: str | None = None
        self._queue: queue.Queue[str | None] = queue.Queue()
        self._events: dict[str, threading.Event] = {}
        self._events_lock = threading.Lock()
        self._threads: list[threading.Thread] = []
        self._stopping = False

    # --- life cycle ----------------------------------------------------------------------------

    def start(self) -> None:
        """Start workers in the background; the web server answers (and says 'not ready') meanwhile."""
        threading.Thread(target=self._boot, name="grader-boot", daemon=True).start()

    def _boot(self) -> None:
        s = self.settings
        try:
            if s.broker_url:  # scale-out: the same grading on Celery workers
                from ..distributed import CeleryPool

                self.pool = CeleryPool(s.broker_url, assignment=s.default_assignment, concurrency=s.inflight,
                                       timeout_s=s.timeout_s)
            else:
                self.pool = WorkerPool(PoolConfig(assignment=s.default_assignment, assets=s.assets, workers=s.workers,
                                                  timeout_s=s.timeout_s, max_bytes=s.max_bytes))
        except Exception as exc:  # the probe reports it; nothing was accepted yet that could be lost
            self.error = f"workers failed to start: {exc}"
            log.error(self.error)
            return
        for sub in self.store.unfinished():
            self._queue.put(sub.id)
        for i in range(self.pool.size):
            t = threading.Thread(target=self._dispatch, name=f"grader-dispatch-{i}", daemon=True)
            t.start()
            self._threads.append(t)
        self.ready.set()

    def stop(self) -> None:
        self._stopping = True
        for _ in self._threads:
            self._queue.put(None)
        for t in self._threads:
            t.join(timeout=self.settings.timeout_s + 5)
        if self.pool is not None:
            self.pool.close()

    # --- work ----------------------------------------------------------------------------------

    def submit(self, user: User, assignment: str, data: bytes, filename: str = "") -> Submission:
        sub = self.store.create_submission(user, assignment, data, filename)  # durable before we answer
        self._event(sub.id)
        self._queue.put(sub.id)
        return sub

    def regrade(self, sid: str) -> None:
        self.store.requeue(sid)
        with self._events_lock:
            self._events[sid] = threading.Event()
        self._queue.put(sid)

    def wait(self, sid: str, timeout: float) -> bool:
        """Block until ``sid`` is graded (True) or ``timeout`` seconds pass (False)."""
        ev = self._event(sid)  # take the event before looking, so a finish in between is not missed
        try:
            sub = self.store.get(sid)
            if sub is None or sub.state == "done":
                return sub is not None
            return ev.wait(timeout)
        finally:
            if ev.is_set():
                with self._events_lock:
                    if self._events.get(sid) is ev:
                        del self._events[sid]

    def queue_length(self) -> int:
        return self._queue.qsize()

    def _event(self, sid: str) -> threading.Event:
        with self._events_lock:
            return self._events.setdefault(sid, threading.Event())

    def _dispatch(self) -> None:
        assert self.pool is not None
        while not self._stopping:
            sid = self._queue.get()
            if sid is None:
                return
            sub = self.store.get(sid)
            if sub is None or sub.state == "done":
                continue
            try:
                self.store.mark_running(sid)
                data = self.store.read_source(sub.sha256)
                started = time.perf_counter()
                outcome = self.pool.grade(data, assignment=sub.assignment, images=True, image_format="jpeg",
                                          **({"task_id": f"{sid}-{sub.attempts + 1}"} if self.settings.broker_url else {}))
                if outcome.abandoned:  # shutting down mid-grading: the row stays queued for the next start
                    log.warning("grading %s abandoned at shutdown; it is graded at the next start", sid)
                    continue
                r: Result = outcome.result
                self.store.finish(sid, r.model_dump_json(), r.status.value, r.score, time.perf_counter() - started,
                                  outcome.images)
            except Exception:  # keep serving; the row stays unfinished and is retried at the next start
                log.exception("grading %s failed", sid)
                continue
            with self._events_lock:
                ev = self._events.pop(sid, None)
            if ev is not None:
                ev.set()
