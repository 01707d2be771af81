"""How many workers a run of known size starts: as many as its gradings pay for (no GL here)."""

from __future__ import annotations

from grader.sandbox import PoolConfig
from grader.sandbox.protocol import GRADINGS_PER_WORKER


def test_a_run_starts_one_worker_per_sixteen_gradings_up_to_the_pools_default():
    assert GRADINGS_PER_WORKER == 16
    most = PoolConfig().worker_count()  # one per core, plus one: at least 2
    assert most >= 2
    got = [PoolConfig().workers_for(n) for n in (0, 1, 4, 16, 17, 32, 33, 10_000)]
    assert got == [1, 1, 1, 1, 2, 2, min(3, most), most]
    assert [PoolConfig(workers=w).workers_for(4) for w in (1, 2, 5)] == [1, 2, 5]  # a count given is taken as given
