"""Scale-out on Celery + Redis: the same grading, the same JSON, on as many machines as needed.

A Celery worker process (prefork child) starts a warm one-worker :class:`~grader.sandbox.WorkerPool`
in ``worker_process_init``: GL is set up once per worker process, in a process spawned from it,
never in Celery's parent. Hostile shaders therefore get the same verdicts as on the local pool
(``timeout``, ``crashed``) and the Celery task itself always returns a result; the task's hard
``time_limit`` is only a backstop. Tasks are acknowledged late, so a killed worker's tasks are
delivered again; a redelivered task computes the same result for the same task id, and the store
keeps one result per submission.

Run a worker::

    GRADER_BROKER_URL=redis://127.0.0.1:6379/0 grader worker --concurrency 2   (or: celery -A grader.sandbox.celery worker ...)

Settings: importing this module configures nothing. :func:`configure` points the app at a
:class:`grader.settings.Settings` and makes it the settings this process's sandbox starts with;
``grader worker`` calls it with a Settings built from its flags before it starts Celery (the
prefork children are forked from that process, so they hold the same object; no environment
variable is written), and :class:`CeleryPool` calls it with the client's. ``celery -A
grader.sandbox.celery worker`` has only the environment: asking this module for ``app`` (as
``celery -A`` does) configures it from ``Settings()`` once, if nothing configured it before.
"""

from __future__ import annotations

import base64
import os
import time
from collections.abc import Iterable, Iterator

from celery import Celery, signals

from grader.engine.result import Result, Status
from grader.sandbox.pool import WorkerPool
from grader.sandbox.protocol import Outcome, PoolConfig, stream
from grader.settings import DEFAULT_ASSIGNMENT, DEFAULT_BROKER_URL, DEFAULT_BUDGET_REFS, DEFAULT_TIMEOUT_S, Settings

_app = Celery("grader")  # tasks register on it here; its settings come from configure()
_settings: Settings | None = None  # what this process grades with (configure)


def __getattr__(name: str):
    """``app``: the Celery app, configured from the environment the first time it is asked for
    unless :func:`configure` ran before. This is the entry of ``celery -A grader.sandbox.celery``,
    which looks the app up by that name and has nothing but the environment."""
    if name == "app":
        _current()
        return _app
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def task_time_limit(timeout_s: float | None, budget_refs: float = DEFAULT_BUDGET_REFS) -> float:
    """Backstop per task: the sandbox answers `timeout` (its budget) or gives the task back (its
    own wall-clock limit, PoolConfig.giveup_s, once per try: a worker that dies is replaced and the
    submission graded once more, and a timeout beside other work is confirmed once) before this."""
    cfg = PoolConfig(timeout_s=timeout_s, budget_refs=budget_refs)
    return cfg.giveup_s * (1 + cfg.crash_retries) * 2 + 30


def configure(settings: Settings) -> Celery:
    """Point the Celery app at ``settings`` (broker, result backend, limits), make it the settings
    this process's sandbox starts with, and return the app."""
    global _settings
    _settings = settings
    broker = settings.broker_url or DEFAULT_BROKER_URL
    time_limit = task_time_limit(settings.timeout_s, settings.budget_refs)
    # A task a dead worker had taken is handed out again once it has been unacknowledged this
    # long: more than a reserved task's wait behind a running one plus its own run (two time
    # limits), so a live worker's task is never delivered twice.
    visibility = settings.visibility_timeout if settings.visibility_timeout is not None else int(2 * time_limit + 30)
    _app.conf.update(
        task_serializer="json", result_serializer="json", accept_content=["json"],
        task_acks_late=True,  # a task is removed from the queue only after it finished
        task_reject_on_worker_lost=True,  # ... and put back when its worker process died under it
        worker_prefetch_multiplier=1,
        result_expires=24 * 3600,
        broker_connection_retry_on_startup=True,
        broker_url=broker,
        result_backend=settings.result_url or broker,
        worker_max_tasks_per_child=settings.max_tasks_per_child,
        task_time_limit=time_limit,
        broker_transport_options={
            "visibility_timeout": visibility,
            # Every worker looks for such tasks every 5 s (kombu's default looks every 10th sweep of
            # 10 s: a dead worker's tasks waited up to 100 s more), and a worker killed during that
            # look holds its Redis lock 30 s at most (default 300 s, during which nobody looks).
            "unacked_restore_interval": 5,
            "unacked_restore_throttle": 1,
            "unacked_mutex_expire": 30,
        },
    )
    return _app


def _current() -> Settings:
    """This process's settings: those :func:`configure` was given, else (configured now) the
    environment's."""
    if _settings is None:
        configure(Settings())
    assert _settings is not None
    return _settings


_pool: WorkerPool | None = None


@signals.worker_process_init.connect
def _start_pool(**_) -> None:
    """Warm state for this Celery worker process: context, textures, prepared references."""
    global _pool
    import multiprocessing

    # billiard marks its pool processes daemonic, and multiprocessing refuses children to those;
    # our grading process exits on its own when this process (its pipe's other end) goes away
    me = multiprocessing.current_process()
    me._config["daemon"] = False  # type: ignore[attr-defined]
    # billiard's own key type cannot be pickled by the stdlib's spawn: give it a stdlib one
    me._config["authkey"] = multiprocessing.process.AuthenticationString(os.urandom(32))  # type: ignore[attr-defined]
    s = _current()
    _pool = WorkerPool(PoolConfig(assignment=s.default_assignment, assets=s.assets, workers=1, timeout_s=s.timeout_s,
                                  budget_refs=s.budget_refs))


@signals.worker_process_shutdown.connect
def _stop_pool(**_) -> None:
    if _pool is not None:
        _pool.close()


@_app.task(name="grader.grade", bind=True)
def grade_task(self, source_b64: str, assignment: str, options: dict) -> dict:
    """Grade one submission; returns ``{"result": <Result JSON>, "images": {...base64...}}``."""
    if _pool is None:  # a solo or threads pool never ran worker_process_init
        _start_pool()
    outcome = _pool.grade(base64.b64decode(source_b64), assignment=assignment, **options)  # type: ignore[union-attr]
    if outcome.abandoned:  # this worker is shutting down: hand the task back to the queue, give no verdict
        from celery.exceptions import Reject

        raise Reject("grading pool shut down", requeue=True)
    images = {case: {k: base64.b64encode(v).decode() for k, v in pics.items()} for case, pics in outcome.images.items()}
    return {"result": outcome.result.model_dump(mode="json"), "images": images, "worker": self.request.hostname}


class CeleryPool:
    """The :class:`~grader.sandbox.WorkerPool` interface over Celery: same results, same JSON."""

    def __init__(self, broker_url: str, *, assignment: str = DEFAULT_ASSIGNMENT, concurrency: int = 16,
                 timeout_s: float | None = DEFAULT_TIMEOUT_S, budget_refs: float = DEFAULT_BUDGET_REFS,
                 wait_s: float | None = None, result_url: str | None = None,
                 settings: Settings | None = None):
        """``settings``: the rest of the Celery configuration (limits; the result backend when
        ``result_url`` is None); None: the environment's. ``result_url``: Celery's result
        backend; None: the settings', else the broker. ``wait_s``: how long :meth:`grade` waits
        for a result; None: a task's time limit plus ten minutes in the queue, so a client never
        gives up on a task its worker still runs."""
        base = settings if settings is not None else Settings()
        configure(base.model_copy(update={"broker_url": broker_url, "result_url": result_url or base.result_url}))
        self.assignment = assignment
        self.size = concurrency  # how many tasks this client keeps in flight
        self.timeout_s = timeout_s
        self.wait_s = wait_s if wait_s is not None else task_time_limit(timeout_s, budget_refs) + 600

    def grade(self, data: bytes, *, assignment: str | None = None, task_id: str | None = None, **options) -> Outcome:
        start = time.perf_counter()
        name = assignment or self.assignment
        async_result = grade_task.apply_async((base64.b64encode(data).decode(), name, options), task_id=task_id)
        try:
            # poll rather than block in get(): the Redis result consumer is not shared safely by threads
            deadline = time.monotonic() + self.wait_s
            while not async_result.ready():
                if time.monotonic() > deadline:
                    raise TimeoutError(f"no result in {self.wait_s:g} s")
                time.sleep(0.005)
            payload = async_result.get(timeout=5, propagate=True)
        except Exception as exc:  # the backstop time limit, or the broker gone
            from grader.engine.assignment import load

            spec = load(name).spec
            # No verdict: the sandbox answers `timeout` itself well before Celery's time limit, so
            # reaching it (or the broker going away, or no result in time) says nothing about the
            # shader; the caller grades it again, as for a starved local worker.
            return Outcome(Result(assignment=name, status=Status.crashed, max_score=spec.assignment.max_score,
                                  message=f"grading failed in the worker farm: {type(exc).__name__}",
                                  elapsed_s=round(time.perf_counter() - start, 4)), abandoned=True)
        finally:
            async_result.forget() if hasattr(async_result, "forget") else None
        result = Result.model_validate(payload["result"])
        images = {case: {k: base64.b64decode(v) for k, v in pics.items()} for case, pics in payload["images"].items()}
        return Outcome(result, images=images)

    def grade_many(self, items: Iterable[tuple[object, bytes]], *, assignment: str | None = None,
                   **options) -> Iterator[tuple[object, Outcome]]:
        return stream(self.grade, items, self.size, assignment=assignment, **options)

    def close(self) -> None:
        pass

    def __enter__(self) -> CeleryPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
