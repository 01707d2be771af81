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


@pytest.mark.parametrize("asset_set", _sets(), ids=lambda s: s.kind)
def test_a_colour_map_is_a_read_only_view_of_the_decoded_image_which_keeps_its_flags(asset_set):
    """A colour map's pixels are the decoded image itself (its own cache): the kept pixels are a
    read-only view of it, and making them read-only leaves the image's own flags as they were."""
    for cache in (assets._texture_pixels, assets._decode, assets._terrain):  # fresh objects, flags as built
        cache.cache_clear()
    color = assignment.load("ggsample09").texture("color")
    image = assets.load_image(asset_set, color)
    writeable = image.flags.writeable  # builtin: a computed array; course: numpy's view of a Pillow image
    pixels = assets.texture_pixels(asset_set, color)
    assert pixels.base is image and not pixels.flags.writeable
    assert assets.load_image(asset_set, color) is image and image.flags.writeable == writeable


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
    # OpenBLAS starts no more threads than the CPUs this process may run on
    assert _threads(code, {**env, "OPENBLAS_NUM_THREADS": "2"}) == min(2, len(os.sched_getaffinity(0)))
