"""Untrusted work in spawned worker processes: CPU-time and memory limits, crash recovery,
warm state (:mod:`.pool`, :mod:`.worker`), what passes between them (:mod:`.protocol`), the
same grading on Celery workers (:mod:`.celery`, imported on demand: it needs the
``distributed`` extra), and :func:`open_pool`, the one choice between the two (:mod:`.choice`)."""

from grader.sandbox.choice import open_pool
from grader.sandbox.pool import DEMOTED_NICE, WorkerPool, cpu_seconds, proc_stat
from grader.sandbox.protocol import GradingPool, Outcome, PoolConfig, Task, stream

__all__ = ["DEMOTED_NICE", "GradingPool", "Outcome", "PoolConfig", "Task", "WorkerPool", "cpu_seconds", "open_pool", "proc_stat", "stream"]
