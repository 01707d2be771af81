"""Reference regression: goldens hold, and deliberate breakage is caught with a diff image."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import pytest

from tests.conftest import ROOT, SHADERS, course_assets, requires_course


def grader(*args, env=None):
    return subprocess.run([sys.executable, "-m", "grader.cli", *map(str, args)], cwd=ROOT, capture_output=True,
                          text=True, env={**os.environ, **(env or {})})


@pytest.mark.egl
def test_refs_check_passes_on_builtin_assets(tmp_path):
    proc = grader("refs", "check", "--out", tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "identical" in proc.stdout
    assert not any(tmp_path.rglob("*.png"))


@pytest.mark.egl
@requires_course
def test_refs_check_passes_on_course_assets(tmp_path):
    proc = grader("refs", "check", "--assets", course_assets(), "--out", tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr


@pytest.fixture()
def copy(tmp_path):
    root = tmp_path / "shaders"
    shutil.copytree(SHADERS, root / "ggsample09")
    return root


@pytest.mark.egl
@pytest.mark.parametrize("breakage", ["drop remap", "flip texture rows"])
def test_deliberate_breakage_fails_with_a_diff_image(copy, tmp_path, breakage):
    folder = copy / "ggsample09"
    if breakage == "drop remap":
        ref = folder / "reference.frag"
        ref.write_text(ref.read_text().replace("texture(normal, tc).xyz * 2.0 - 1.0", "texture(normal, tc).xyz"))
    else:
        spec = folder / "assignment.toml"
        text = spec.read_text()
        spec.write_text(text.replace('wrap = "clamp_to_edge"', 'wrap = "clamp_to_edge"\nrows = "flipped"', 1))
    out = tmp_path / "failures"
    proc = grader("refs", "check", "-a", "ggsample09", "--out", out, env={"GRADER_ASSIGNMENTS": str(copy)})
    assert proc.returncode == 1, proc.stdout
    assert "drifted" in proc.stderr and "FAIL" in proc.stdout and "LSB" in proc.stdout
    diffs = sorted(p.name for p in (out / "ggsample09").glob("*-diff.png"))
    assert diffs, "no difference image written"
    if breakage == "drop remap":  # only the reference changed; the starter never reads the normal map's xyz
        assert all("-reference-" in d for d in diffs)
    else:  # every frame samples the colour map
        assert any("-starter-" in d for d in diffs)


@pytest.mark.egl
def test_calibration_gate_fails_when_a_band_is_left(copy):
    cal = copy / "ggsample09" / "calibration" / "calibration.toml"
    text = cal.read_text()
    cal.write_text(text.replace('file = "bad/b05_flipped_y.frag"\nlow = 15\nhigh = 45', 'file = "bad/b05_flipped_y.frag"\nlow = 60\nhigh = 70'))
    proc = grader("calibrate", "--check", env={"GRADER_ASSIGNMENTS": str(copy)})
    assert proc.returncode == 1 and "OUT" in proc.stdout and "calibration check failed" in proc.stderr


@pytest.mark.egl
def test_calibration_gate_fails_when_the_margin_is_too_small(copy):
    cal = copy / "ggsample09" / "calibration" / "calibration.toml"
    cal.write_text(cal.read_text().replace("margin = 10.0", "margin = 40.0"))
    proc = grader("calibrate", "--check", env={"GRADER_ASSIGNMENTS": str(copy)})
    assert proc.returncode == 1 and "margin 40" in proc.stdout


def _golden_arrays(noise: int, seed: int = 0):
    import numpy as np
    from PIL import Image

    from grader.engine import assignment

    a = assignment.load("ggsample09")
    rng = np.random.RandomState(seed)
    arrays = {}
    for case in a.spec.cases:
        for role, key in (("reference", "ref"), ("starter", "starter")):
            rgb = np.asarray(Image.open(a.folder / "goldens" / "builtin" / f"{case.name}-{role}.png").convert("RGB")).astype(int)
            cov = (rgb != 255).any(axis=-1)
            if noise:  # another Mesa build: a few pixels off by up to `noise` LSB on the object
                hit = cov & (rng.random_sample(cov.shape) < 0.0005)
                rgb[hit] = np.clip(rgb[hit] + noise, 0, 255)
            arrays[f"{case.name}/{key}/rgb"] = rgb.astype(np.uint8)
            arrays[f"{case.name}/{key}/cov"] = cov
    return a, arrays


@pytest.mark.parametrize("noise,renderer,ok", [
    (0, "same", True), (1, "same", False), (2, "other", True), (3, "other", False)])
def test_tolerance_applies_across_renderers_only(noise, renderer, ok):
    from grader.instructor import refs

    a, arrays = _golden_arrays(noise)
    golden_renderer = refs.load_manifest(a)["sets"]["builtin"]["renderer"]
    info = {"renderer": golden_renderer if renderer == "same" else "NVIDIA H100/PCIe/SSE2 | 4.6.0 NVIDIA 550"}
    checks = refs.check(a, arrays, info, "builtin", flip=False)  # FLIP is reported, never part of a verdict
    assert all(c.ok for c in checks) == ok, [(c.case, c.role, c.reason) for c in checks if not c.ok]
