"""The pixels the grader uploads, kept once per process (:func:`grader.engine.assets.texture_pixels`),
and the one BLAS thread every grader process starts with (``grader/__init__.py``). No GL."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from grader.engine import assets, assignment
from grader.engine.assignment import TextureOverride
from tests.conftest import ROOT, course_assets


def _sets() -> list[assets.AssetSet]:
    folder = course_assets()
    return [assets.AssetSet("builtin")] + ([assets.resolve(folder)] if folder else [])


@pytest.mark.parametrize("asset_set", _sets(), ids=lambda s: s.kind)
def test_the_kept_pixels_are_what_a_fresh_build_gives_and_nobody_can_change_them(asset_set):
    a = assignment.load("ggsample09")
    for tex in a.spec.textures:
        first = assets.texture_pixels(asset_set, tex)
        assert assets.texture_pixels(asset_set, tex) is first  # built once per process
        fresh = assets._build_pixels(asset_set, tex, None)
        assert first.dtype == np.uint8 and np.array_equal(first, fresh)
        assert not first.flags.writeable
        with pytest.raises(ValueError):
            first[0, 0, 0] = 0
    # the decoded image a colour map is kept as stays as it was (its own cache, its own flags)
    color = a.texture("color")
    assert assets.load_image(asset_set, color).flags.writeable == assets._build_pixels(asset_set, color, None).flags.writeable


def test_an_override_is_its_own_entry_and_the_same_override_the_same_pixels():
    asset_set = assets.AssetSet("builtin")
    normal = assignment.load("ggsample09").texture("normal")
    plain = assets.texture_pixels(asset_set, normal)
    steeper = assets.texture_pixels(asset_set, normal, TextureOverride(nz=normal.nz / 2))
    assert not np.array_equal(plain, steeper)
    assert np.array_equal(steeper, assets.normal_map(assets.load_image(asset_set, normal), normal.nz / 2))
    again = assets.texture_pixels(asset_set, normal, TextureOverride(nz=normal.nz / 2))  # an equal override, a new object
    assert again is steeper
    opaque = assets.texture_pixels(asset_set, normal, TextureOverride(alpha=1.0))
    assert (opaque[..., 3] == 255).all() and np.array_equal(opaque[..., :3], plain[..., :3])


def _threads(code: str, env: dict[str, str]) -> int:
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, check=True)
    return int(proc.stdout)


@pytest.mark.cli  # a process of its own, as every command and grading worker is
@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="counts threads in /proc")
def test_a_grader_process_starts_one_blas_thread_unless_told_otherwise():
    """``import grader`` before numpy: OpenBLAS starts no thread of its own (each one spun for
    about a tenth of a CPU second at every process's start); an explicit setting still wins."""
    code = "import grader, numpy, os; print(len(os.listdir('/proc/self/task')))"
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    assert _threads(code, env) == 1
    assert _threads(code, {**env, "OPENBLAS_NUM_THREADS": "2"}) == 2
