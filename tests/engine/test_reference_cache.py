"""The reference cache under a pool's start: the first worker renders, the others read.

A pool starts its workers at once, and each needs the assignment's references before its first
submission. Rendering them is the costliest step of a worker's start; with the cache's lock
(:func:`grader.fileio.one_at_a_time`) one process renders a key while the others wait and then
read what it wrote, so three workers on a cold cache render once, not three times, and all three
hold the same arrays.
"""

from __future__ import annotations

import hashlib
import multiprocessing
import os

import numpy as np
import pytest

pytestmark = pytest.mark.egl


def _build(cache: str, start, out) -> None:
    """In a fresh process: wait for the others, build a grader, say where its references came from."""
    os.environ["GRADER_CACHE"] = cache
    os.environ.pop("GRADER_ASSETS", None)
    from grader.engine import assets, assignment, grading

    a = assignment.load("ggsample09")
    start.wait(60)
    g = grading.Grader(a, assets.resolve(None))
    digest = hashlib.sha256()
    for r in g.references:  # what each case's reference is: its region and the object's pixels
        digest.update(f"{r.case.name}{r.region}".encode() + np.packbits(r.geometry).tobytes())
    out.put((g.references_source, digest.hexdigest()))


def test_three_workers_on_a_cold_cache_render_the_references_once(tmp_path):
    ctx = multiprocessing.get_context("spawn")
    start, out = ctx.Barrier(3), ctx.Queue()
    procs = [ctx.Process(target=_build, args=(str(tmp_path), start, out)) for _ in range(3)]
    for p in procs:
        p.start()
    got = [out.get(timeout=300) for _ in procs]
    for p in procs:
        p.join(60)
        assert p.exitcode == 0
    assert sorted(source for source, *_ in got) == ["cache", "cache", "rendered"]
    assert len({digest for _, digest in got}) == 1  # the same references in every worker
    assert len(list(tmp_path.glob("ggsample09-*.npz"))) == 1
