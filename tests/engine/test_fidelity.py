"""Scene fidelity: `grader render` matches frames captured from the course's own program."""

import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from tests.conftest import ROOT, SHADERS, course_assets, requires_course

pytestmark = pytest.mark.egl


@requires_course
@pytest.mark.parametrize("frag,t,frame", [("starter.frag", 0.0, "starter_t0.0.png"), ("reference.frag", 0.1, "ref_t0.1.png")])
def test_render_matches_course_frames(tmp_path, frag, t, frame):
    assets = course_assets()
    out = tmp_path / "frame.png"
    subprocess.run([sys.executable, "-m", "grader.cli", "render", str(SHADERS / frag), "--t", str(t),
                    "--out", str(out), "--assets", str(assets)], check=True, cwd=ROOT, capture_output=True)
    ours = np.asarray(Image.open(out).convert("RGB"), dtype=int)
    theirs = np.asarray(Image.open(assets / "course_frames" / frame).convert("RGB"), dtype=int)
    assert ours.shape == theirs.shape == (480, 640, 3)
    diff = np.abs(ours - theirs)
    assert diff.max() <= 2, f"max difference {diff.max()} LSB at {np.unravel_index(diff.argmax(), diff.shape)}"
    # the object is really there: a blank frame would also be 'close' to the white background
    assert (ours.sum(axis=-1) < 600).mean() > 0.3


def test_render_without_assets_uses_builtin_textures(tmp_path):
    out = tmp_path / "frame.png"
    proc = subprocess.run([sys.executable, "-m", "grader.cli", "render", str(SHADERS / "reference.frag"),
                           "--t", "0.25", "--out", str(out)], check=True, cwd=ROOT, capture_output=True, text=True,
                          env={**__import__("os").environ, "GRADER_ASSETS": ""})
    assert proc.stdout.rstrip().endswith("with built-in textures")  # said to people, not the JSON name
    img = np.asarray(Image.open(out).convert("RGB"))
    assert img.shape == (480, 640, 3)
    assert (img[0, 0] == 255).all() and (img[240, 320] < 250).any()
