"""The engine's public face: ``grade`` one submission, ``grade_many`` stream a class.

Both run the untrusted work in :mod:`grader.sandbox` workers; pass a running
:class:`~grader.sandbox.WorkerPool` to reuse warm workers across calls.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Iterator

from .result import Result
from .sandbox import Outcome, PoolConfig, WorkerPool


def grade(source: bytes, assignment: str = "ggsample09", *, assets: str | None = None,
          pool: WorkerPool | None = None) -> Result:
    """Grade one fragment shader's bytes; always returns a :class:`Result` with a verdict."""
    if pool is not None:
        return pool.grade(source).result
    with WorkerPool(PoolConfig(assignment=assignment, assets=assets, workers=1)) as own:
        return own.grade(source).result


def grade_many(paths: Iterable[str | Path], assignment: str = "ggsample09", *, assets: str | None = None,
               pool: WorkerPool | None = None, workers: int = 0) -> Iterator[tuple[Path, Result]]:
    """Grade files on all workers, yielding ``(path, result)`` as each one finishes."""
    items = ((Path(p), Path(p).read_bytes()) for p in paths)
    if pool is not None:
        for key, outcome in pool.grade_many(items):
            yield key, outcome.result  # type: ignore[misc]
        return
    with WorkerPool(PoolConfig(assignment=assignment, assets=assets, workers=workers)) as own:
        for key, outcome in own.grade_many(items):
            yield key, outcome.result  # type: ignore[misc]


__all__ = ["grade", "grade_many", "Outcome", "PoolConfig", "WorkerPool", "Result"]
