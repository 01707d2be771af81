"""The numbers ``grader refs check`` compares for a frame (:func:`grader.instructor.refs.stats`),
from each channel's histogram in integers: the same numbers numpy's float64 mean and std give,
for every golden frame the assignments ship. No GL."""

from __future__ import annotations

import math

import numpy as np
import pytest
from PIL import Image

from grader.engine import assignment
from grader.instructor import refs

GOLDENS = sorted(p for name in assignment.available()
                 for p in (assignment.load(name).folder / "goldens" / "builtin").glob("*.png"))


def _numpy_stats(rgb8: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rgb = rgb8.reshape(-1, 3).astype(np.float64)
    return rgb.mean(axis=0), rgb.std(axis=0)


def test_every_assignment_ships_golden_frames():
    assert len(GOLDENS) >= 100


@pytest.mark.parametrize("png", GOLDENS[::9], ids=lambda p: f"{p.parent.parent.parent.name}/{p.stem}")
def test_a_golden_frames_numbers_are_numpys(png):
    rgb8 = np.asarray(Image.open(png).convert("RGB"))
    st = refs.stats(rgb8, rgb8.any(axis=-1))
    mean, std = _numpy_stats(rgb8)
    exact = [refs._channel_moments(np.ascontiguousarray(rgb8[..., c]).ravel()) for c in range(3)]
    assert [m for m, _ in exact] == [float(v) for v in mean]  # integer sums: numpy's mean to the bit
    assert np.allclose([s for _, s in exact], std, rtol=0, atol=1e-9)
    assert st["mean"] == [round(float(v), 4) for v in mean] and st["std"] == [round(float(v), 4) for v in std]


def test_flat_and_two_level_channels_have_their_exact_moments():
    assert refs._channel_moments(np.full(10, 7, np.uint8)) == (7.0, 0.0)
    assert refs._channel_moments(np.array([0, 255] * 500, np.uint8)) == (127.5, 127.5)
    assert refs._channel_moments(np.array([0, 0, 0, 255], np.uint8)) == (63.75, math.sqrt(3 * 255**2 / 16))  # var 3/16 of 255²
