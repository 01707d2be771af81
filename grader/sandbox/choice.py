"""Which pool grades: the one place that chooses between the local pool and Celery workers.

The service's dispatcher, ``grader bulk`` and the CLI's single-shader commands all open their
pool here, so the choice (and what each pool is given) cannot drift apart between them.
"""

from __future__ import annotations

from grader.sandbox.pool import WorkerPool
from grader.sandbox.protocol import GradingPool, PoolConfig
from grader.settings import Settings


def open_pool(settings: Settings) -> GradingPool:
    """A pool for ``settings``: a :class:`~grader.sandbox.celery.CeleryPool` on
    ``settings.broker_url`` (keeping ``settings.inflight`` tasks in flight) when one is set, else
    a local :class:`~grader.sandbox.WorkerPool` of ``settings.workers`` processes (0: one per
    core, plus one). Both start on ``settings.default_assignment`` and grade with
    ``settings.budget_refs`` (or ``settings.timeout_s``); the local one also takes ``assets`` and ``max_bytes`` (Celery workers
    bring their own). The caller closes it (it is a context manager)."""
    if settings.broker_url:
        # imported only here: Celery is the ``distributed`` extra, and a local pool needs none of it
        from grader.sandbox.celery import CeleryPool

        return CeleryPool(settings.broker_url, assignment=settings.default_assignment, concurrency=settings.inflight,
                          timeout_s=settings.timeout_s, budget_refs=settings.budget_refs, result_url=settings.result_url,
                          settings=settings)
    return WorkerPool(PoolConfig(assignment=settings.default_assignment, assets=settings.assets, workers=settings.workers,
                                 timeout_s=settings.timeout_s, budget_refs=settings.budget_refs, max_bytes=settings.max_bytes))
