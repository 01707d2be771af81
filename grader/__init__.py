"""Autograder for GLSL shader homework (ggsample09 and friends).

The public face: :func:`grade` one submission's bytes and :func:`grade_many` stream a class,
both through spawned sandbox workers (:mod:`grader.sandbox`); pass a running pool (a
:class:`~grader.sandbox.WorkerPool`, or a :class:`~grader.sandbox.celery.CeleryPool`: any
:class:`~grader.sandbox.GradingPool`) to reuse warm workers across calls.

The package is grouped by role, data flowing one way:

- :mod:`grader.engine`: assignment spec, assets, scene, intake, render (GL), metrics, grading, result
- :mod:`grader.sandbox`: spawned workers with CPU-time and memory limits; the Celery pool
- :mod:`grader.service`: the FastAPI service and its store (never GL)
- :mod:`grader.instructor`: bulk grading, reports, LMS formats, reference and calibration checks
- :mod:`grader.lab`: bench, stress and tradeoff measurements

:mod:`grader.settings` holds every ``GRADER_*`` setting in one typed object, a leaf that every
layer may import.
"""

from __future__ import annotations

import os

# Before anything imports numpy (every grader process, its grading workers included, imports
# this package first): one BLAS thread unless the environment says otherwise. OpenBLAS starts a
# thread per core when it loads, each spinning for a while, 0.1-0.15 CPU s of every process's
# start on two cores (a grading worker's start is about 1 s), and the grader does no linear
# algebra large enough to gain from them. One thread also keeps a BLAS reduction's order the
# same on every machine, whatever its number of cores.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from collections.abc import Iterable, Iterator  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import TYPE_CHECKING  # noqa: E402

from grader.engine.result import Result, Status  # noqa: E402
from grader.settings import DEFAULT_ASSIGNMENT  # noqa: E402
from grader.version import __version__  # noqa: E402

if TYPE_CHECKING:
    from grader.sandbox import GradingPool


def grade(source: bytes, assignment: str = DEFAULT_ASSIGNMENT, *, assets: str | None = None,
          pool: GradingPool | None = None) -> Result:
    """Grade one fragment shader's bytes; always returns a :class:`Result` with a verdict."""
    from grader.sandbox import PoolConfig, WorkerPool

    if pool is not None:
        return pool.grade(source, assignment=assignment).result
    with WorkerPool(PoolConfig(assignment=assignment, assets=assets, workers=1)) as own:
        return own.grade(source).result


def grade_many(paths: Iterable[str | Path], assignment: str = DEFAULT_ASSIGNMENT, *, assets: str | None = None,
               pool: GradingPool | None = None, workers: int = 0) -> Iterator[tuple[Path, Result]]:
    """Grade files on all workers, yielding ``(path, result)`` as each one finishes."""
    from grader.sandbox import PoolConfig, WorkerPool

    items = ((Path(p), Path(p).read_bytes()) for p in paths)
    if pool is not None:
        for key, outcome in pool.grade_many(items, assignment=assignment):
            yield key, outcome.result  # type: ignore[misc]
        return
    with WorkerPool(PoolConfig(assignment=assignment, assets=assets, workers=workers)) as own:
        for key, outcome in own.grade_many(items):
            yield key, outcome.result  # type: ignore[misc]


__all__ = ["grade", "grade_many", "Result", "Status", "__version__"]
