"""The grader as a user installs it: a wheel built from this checkout, installed (not editable)
into a fresh virtual environment, run from a folder that is not the checkout.

This is the install path of the Docker image and of any site that runs ``pip install``. The
checkout's own environment is editable, so it would hide a module or data file the wheel lacks.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from grader.engine import assignment
from tests.conftest import ROOT, SHADERS

pytestmark = pytest.mark.install


def _run(*args, cwd: Path, env: dict | None = None, timeout: float = 600) -> subprocess.CompletedProcess:
    proc = subprocess.run([str(a) for a in args], cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)
    assert proc.returncode == 0, f"{args}\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    base = tmp_path_factory.mktemp("wheel")
    wheels = base / "dist"
    venv = base / "venv"
    # the fresh environment is made while the wheel is built (two processes, two cores)
    making_venv = subprocess.Popen([sys.executable, "-m", "venv", venv], cwd=base, stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT, text=True)
    try:
        _run(sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", ROOT, "-w", wheels, cwd=base)
    finally:
        venv_out = making_venv.communicate(timeout=600)[0]
    assert making_venv.returncode == 0, venv_out[-3000:]
    (wheel,) = wheels.glob("glsl_grader-*.whl")
    env = {k: v for k, v in os.environ.items() if not k.startswith("GRADER_") and k != "PYTHONPATH"}
    # without PYTHONPATH: a checkout on it (with the glsl_grader.egg-info the wheel build leaves
    # there) is "already installed" to pip, which then installs every dependency but the grader
    # --no-compile: pip's byte-compiling of every module of every dependency (scipy, OpenCV, ...)
    # was 13 of the install's 31 CPU seconds, and nothing a test here checks; a module of the
    # grader's own that does not compile still fails, on import (test_every_subpackage_and_template_ships)
    _run(venv / "bin" / "pip", "install", "-q", "--no-compile", f"{wheel}[distributed]", cwd=base, env=env)
    elsewhere = base / "elsewhere"
    elsewhere.mkdir()
    env["GRADER_CACHE"] = str(base / "cache")
    return venv / "bin", elsewhere, env


def test_the_installed_grader_lists_every_assignment(installed):
    bin_dir, elsewhere, env = installed
    proc = _run(bin_dir / "python", "-c", "import json, grader.engine.assignment as a; print(json.dumps(a.available()))",
                cwd=elsewhere, env=env)
    assert json.loads(proc.stdout) == assignment.available()
    assert len(assignment.available()) == 10
    listed = _run(bin_dir / "grader", "assignment", "list", cwd=elsewhere, env=env).stdout
    assert all(name in listed for name in assignment.available())


def test_the_installed_grader_grades_the_reference_100(installed):
    bin_dir, elsewhere, env = installed
    student = elsewhere / "ggsample09.frag"
    student.write_bytes((SHADERS / "reference.frag").read_bytes())
    result = json.loads(_run(bin_dir / "grader", "grade", student, "--json", cwd=elsewhere, env=env).stdout)
    assert (result["status"], result["score"], result["assets"]) == ("graded", 100.0, "builtin")
    where = _run(bin_dir / "python", "-c", "import grader.engine.assignment as a; print(a.load('ggsample09').folder)",
                 cwd=elsewhere, env=env).stdout.strip()
    assert "site-packages" in where and not where.startswith(str(ROOT))


def test_every_subpackage_and_template_ships(installed):
    bin_dir, elsewhere, env = installed
    code = ("import importlib, json, pkgutil, grader\n"
            "mods = sorted(m.name for m in pkgutil.walk_packages(grader.__path__, 'grader.'))\n"
            "for m in mods: importlib.import_module(m)\n"
            "from pathlib import Path\n"
            "root = Path(grader.__file__).parent\n"
            "print(json.dumps({'modules': mods, 'data': sorted(str(p.relative_to(root)) for p in root.rglob('*.html'))}))")
    shipped = json.loads(_run(bin_dir / "python", "-c", code, cwd=elsewhere, env=env).stdout)
    here = sorted("grader." + ".".join(p.relative_to(ROOT / "grader").with_suffix("").parts)
                  for p in (ROOT / "grader").rglob("*.py") if p.name != "__init__.py")
    assert set(here) <= set(shipped["modules"]), set(here) - set(shipped["modules"])
    assert shipped["data"] == sorted(str(p.relative_to(ROOT / "grader")) for p in (ROOT / "grader").rglob("*.html"))


def test_grader_assignments_adds_and_overrides(installed, tmp_path):
    """``GRADER_ASSIGNMENTS`` adds a folder of assignments before the installed set: a new name is
    added, an installed name is overridden, and the others stay."""
    bin_dir, elsewhere, env = installed
    extra = tmp_path / "extra"
    for name in ("toon", "phong"):
        (extra / name).mkdir(parents=True)
        (extra / name / "assignment.toml").write_text((SHADERS / "assignment.toml").read_text())
    code = "import json, grader.engine.assignment as a; print(json.dumps([a.available(), str(a.load('phong').folder)]))"
    names, phong = json.loads(_run(bin_dir / "python", "-c", code, cwd=elsewhere,
                                   env={**env, "GRADER_ASSIGNMENTS": str(extra)}).stdout)
    assert names == sorted({*assignment.available(), "toon"})
    assert phong == str(extra / "phong")


def test_the_installed_grader_ships_its_translations(installed):
    """grader/locale/*/LC_MESSAGES/messages.po travel in the wheel (read at run time)."""
    bin_dir, elsewhere, env = installed
    code = "from grader import i18n; print(i18n.gettext('Grade it', 'ja'), i18n.LOCALE_DIR)"
    out = _run(bin_dir / "python", "-c", code, cwd=elsewhere, env=env).stdout
    assert out.startswith("採点する ") and "site-packages" in out
