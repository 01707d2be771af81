"""Gradescope's autograder, end to end: `grader gradescope package` writes autograder.zip, and its
run_autograder grades a submission in a temporary AUTOGRADER_ROOT laid out as Gradescope lays out
/autograder (gradescope/autograder_samples docs/specs.md): the zip's files in source/, the
student's in submission/, results/results.json written."""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
import zipfile

import pytest

from grader.engine.assignment import load as load_assignment
from tests import moodle_fixtures as mf
from tests.conftest import ROOT, shader, variant

VISIBILITY = {"hidden", "after_due_date", "after_published", "visible"}
TOP_KEYS = {"score", "execution_time", "output", "output_format", "test_output_format", "test_name_format",
            "visibility", "stdout_visibility", "extra_data", "tests", "leaderboard"}
TEST_KEYS = {"score", "max_score", "status", "name", "name_format", "number", "output", "output_format", "tags",
             "visibility", "extra_data"}
HIDDEN = tuple(c.name for c in load_assignment("ggsample09").spec.cases if not c.visible)  # never named to a student


def check_spec(body: dict) -> None:
    """results.json against the specification's fields and their types."""
    assert set(body) <= TOP_KEYS, set(body) - TOP_KEYS
    assert isinstance(body["score"], (int, float)) and isinstance(body["output"], str)
    assert isinstance(body.get("execution_time", 0), (int, float))
    assert body.get("visibility", "visible") in VISIBILITY and body.get("stdout_visibility", "hidden") in VISIBILITY
    for t in body["tests"]:
        assert set(t) <= TEST_KEYS, set(t) - TEST_KEYS
        assert {"name", "score", "max_score", "status", "output", "visibility"} <= set(t)
        assert isinstance(t["score"], (int, float)) and isinstance(t["max_score"], (int, float))
        assert t["status"] in ("passed", "failed") and t["visibility"] in VISIBILITY and isinstance(t["output"], str)


@pytest.fixture(scope="module")
def autograder(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("gradescope")
    proc = subprocess.run([sys.executable, "-m", "grader.cli", "gradescope", "package", "--assignment", "ggsample09",
                           "--out", str(tmp / "autograder.zip")], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return tmp / "autograder.zip"


def run_autograder(zip_path, root, files: dict[str, bytes]) -> dict:
    """Lay out a Gradescope root, run /autograder/run_autograder as Gradescope does, read results.json."""
    with zipfile.ZipFile(zip_path) as zf:
        zf.extractall(root / "source")
        for info in zf.infolist():  # zipfile does not restore modes
            os.chmod(root / "source" / info.filename, (info.external_attr >> 16) & 0o777 or 0o644)
    shutil.copy2(root / "source" / "run_autograder", root / "run_autograder")  # the image build copies it there
    (root / "submission").mkdir()
    for name, data in files.items():
        (root / "submission" / name).write_bytes(data)
    env = {**os.environ, "AUTOGRADER_ROOT": str(root), "GRADER_PYTHON": sys.executable}
    env.pop("PYTHONPATH", None)
    proc = subprocess.run([str(root / "run_autograder")], cwd=root, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return json.loads((root / "results" / "results.json").read_text(encoding="utf-8"))


@pytest.mark.cli  # runs the grader command line in processes of its own
def test_the_zip_has_gradescopes_two_scripts_at_its_root(autograder):
    with zipfile.ZipFile(autograder) as zf:
        names = zf.namelist()
        modes = {i.filename: (i.external_attr >> 16) & 0o777 for i in zf.infolist()}
        setup = zf.read("setup.sh").decode()
        run = zf.read("run_autograder").decode()
    assert "setup.sh" in names and "run_autograder" in names and "requirements.txt" in names
    assert modes["setup.sh"] & 0o111 and modes["run_autograder"] & 0o111
    # run_autograder runs `python -m grader.cli`: the package and its __main__ must be in the zip
    assert {"grader/cli/__init__.py", "grader/cli/__main__.py", "reference_shaders/ggsample09/assignment.toml"} <= set(names)
    assert setup.startswith("#!/usr/bin/env bash") and "libegl" in setup and "requirements.txt" in setup
    assert "gradescope run --assignment ggsample09" in run and "AUTOGRADER_ROOT:-/autograder" in run


@pytest.mark.egl
def test_run_autograder_grades_the_shader_not_the_readme(autograder, tmp_path):
    body = run_autograder(autograder, tmp_path, {"ggsample09.frag": shader("reference.frag"),
                                                  "README.txt": b"void main() { my notes }"})
    check_spec(body)
    assert body["score"] == 100 and body["extra_data"]["status"] == "graded"
    cases = [t for t in body["tests"] if t["name"] != "Compiles and links"]
    # a case's points are its weight's share: five poses of the course's light at 0.6, four other cases at 0.5
    assert [t["max_score"] for t in cases] == [12.0] * 5 + [10.0] * 4
    assert sorted(t["visibility"] for t in cases) == ["hidden"] * 6 + ["visible"] * 3
    assert all(t["status"] == "passed" for t in body["tests"])
    assert not any(h in json.dumps(body) for h in HIDDEN)  # hidden cases are never named
    assert "README" not in body["output"]


@pytest.mark.egl
def test_a_partial_grade_is_the_sum_of_its_tests(autograder, tmp_path):
    """Each case is ramped on its own (``grading.ramp = "case"``), so the per-case tests a
    student sees add up to the grade: the diffuse-only bump loses its points in the hidden glossy
    cases, not spread over cases it gets right."""
    body = run_autograder(autograder, tmp_path, {"ggsample09.frag": shader("calibration/bad/b04_diffuse_only_bump.frag")})
    check_spec(body)
    cases = [t for t in body["tests"] if t["name"] != "Compiles and links"]
    assert 80 <= body["score"] < 95 and len(cases) == 9
    assert abs(sum(t["score"] for t in cases) - body["score"]) <= 0.005 * len(cases)  # each rounded to 0.01
    assert all(0 <= t["score"] <= t["max_score"] for t in cases)
    lost = [t for t in cases if t["score"] < t["max_score"] - 2]
    assert lost and all(t["visibility"] == "hidden" for t in lost)


@pytest.mark.egl
def test_run_autograder_reports_compile_errors_once_with_line_numbers(autograder, tmp_path):
    body = run_autograder(autograder, tmp_path, {"GGSample09.frag": variant("normalize(h);", "normalize(nm);")})
    check_spec(body)
    assert body["score"] == 0 and body["extra_data"]["status"] == "compile_error"
    compile_test = body["tests"][0]
    assert compile_test["status"] == "failed" and "line 31: 'nm' undeclared" in compile_test["output"]
    assert json.dumps(body).count("'nm' undeclared") == 2  # the compile test and the summary, never per case
    assert "GGSample09.frag" in body["output"]  # the name was not the assignment's: said so


@pytest.mark.cli  # runs the grader command line in processes of its own
def test_run_with_nothing_to_grade_says_why(tmp_path):
    (tmp_path / "submission").mkdir()
    (tmp_path / "submission" / "notes.pdf").write_bytes(b"%PDF-1.4")
    proc = subprocess.run([sys.executable, "-m", "grader.cli", "gradescope", "run", "--root", str(tmp_path)],
                          cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    body = json.loads((tmp_path / "results" / "results.json").read_text())
    check_spec(body)
    assert body["score"] == 0 and "notes.pdf" in body["output"] and "ggsample09.frag" in body["output"]
    assert stat.S_ISREG((tmp_path / "results" / "results.json").stat().st_mode)


@pytest.mark.egl
def test_run_with_names_that_are_not_utf8_writes_results(tmp_path):
    """A student's ZIP made on Japanese Windows, unpacked into submission/ with its cp932 bytes:
    the shader is graded and results.json written, its name decoded in the feedback."""
    files = {"課題9.frag": shader("reference.frag"), "メモ.txt": "シェーダの説明".encode("cp932")}
    mf.unpack_keeping_bytes(mf.explorer_zip(files), tmp_path / "submission")
    proc = subprocess.run([sys.executable, "-m", "grader.cli", "gradescope", "run", "--root", str(tmp_path)],
                          cwd=ROOT, capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    body = json.loads((tmp_path / "results" / "results.json").read_text(encoding="utf-8"))
    check_spec(body)
    assert body["score"] == 100 and body["extra_data"]["status"] == "graded"
    assert "graded 課題9.frag: the only shader file (the assignment's file is ggsample09.frag)" in body["output"]
