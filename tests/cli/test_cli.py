"""The `grader` command as a user runs it."""

import json
import subprocess
import sys

import pytest

from tests.conftest import ROOT, SHADERS

pytestmark = pytest.mark.egl


def run(*args, **kw):
    return subprocess.run([sys.executable, "-m", "grader.cli", *args], cwd=ROOT, capture_output=True, text=True, **kw)


def test_grade_json_is_one_object_with_the_contract_fields(tmp_path):
    proc = run("grade", str(SHADERS / "calibration/bad/b02_no_remap.frag"), "--json", "--images", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    obj = json.loads(proc.stdout)
    for key in ("assignment", "status", "score", "max_score", "flags", "diagnostics", "cases", "assets", "elapsed_s"):
        assert key in obj
    assert obj["status"] == "graded" and 0 < obj["score"] < obj["max_score"]
    case = obj["cases"][0]
    for key in ("name", "visible", "score", "ssim", "nonfinite_pixels"):
        assert key in case
    assert len(list(tmp_path.glob("*-diff.png"))) == sum(c["visible"] for c in obj["cases"])


def test_compile_error_exit_code_zero_and_human_output(tmp_path):
    bad = tmp_path / "ggsample09.frag"
    bad.write_text((SHADERS / "reference.frag").read_text().replace("normalize(h)", "normalize(nm)"))
    proc = run("grade", str(bad))
    assert proc.returncode == 0
    assert "compile_error" in proc.stdout and "'nm' undeclared" in proc.stdout


def test_unknown_assignment_is_a_clear_error():
    proc = run("grade", str(SHADERS / "reference.frag"), "--assignment", "nope")
    assert proc.returncode == 2 and "no assignment 'nope'" in proc.stderr


def test_calibrate_check_passes():
    proc = run("calibrate", "--check")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "gap between worst known-good" in proc.stdout


@pytest.mark.parametrize("command", [["calibrate"], ["tradeoff"], ["stress"], ["bench", "--quick"], ["refs", "check"]])
def test_unknown_assignment_is_a_clear_error_for_every_command(command):
    proc = run(*command, "-a", "nope")
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "error: no assignment 'nope' (installed: " in proc.stderr and "Traceback" not in proc.stderr
