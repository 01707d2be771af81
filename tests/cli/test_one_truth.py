"""One course, one truth (issue 27): the course is set once in the data directory (its textures
and language), and the same submission graded by every channel gets the same score and the same
findings: the page and the API of a real `grader serve --data D` (started without
`GRADER_ASSETS`), `grader grade --data D`, `grader bulk --data D`, and Gradescope's
run_autograder from a package made with `grader gradescope package --data D`.

Why these shaders: they are the two the issue measured, whose grades on the course's textures
(25.67 and 35.01) differ from those on the built-in ones (30.34 and 40.29); a channel that
fell back to the built-in textures would show at once."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
import zipfile
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest

from tests.conftest import ROOT, SHADERS, course_assets, requires_course
from tests.service_helpers import LiveApp, student_token

pytestmark = [pytest.mark.egl, pytest.mark.server, requires_course]

# the two submissions and their grades with the course's textures, then the built-in ones
CASES = {"flipped-y": ("calibration/bad/b05_flipped_y.frag", 25.67, 30.34),
         "swapped-lh": ("calibration/bad/b13_swapped_light_half.frag", 35.01, 40.29)}


def grader(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, "-m", "grader.cli", *args], cwd=ROOT, capture_output=True, text=True,
                          env={**os.environ, **(env or {})}, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc


@pytest.fixture(scope="module")
def course(tmp_path_factory, course_pool):
    """A data directory whose course has the course's textures and Japanese, a student and a
    running service over it."""
    data = tmp_path_factory.mktemp("course") / "data"
    grader("course", "set", "--assets", str(course_assets()), "--language", "ja", "--data", str(data))
    student = student_token(data, "s1", "Student One")
    server = LiveApp(data, course_pool).start()
    yield data, server, student
    server.stop()


def by_page(server: LiveApp, token: str, name: str, source: bytes) -> dict:
    """Log in on the page with the token, upload with the page's form, read the result page."""
    with httpx.Client(base_url=server.url, headers={"Accept-Language": "ja"}, timeout=60) as c:
        assert c.post("/login", data={"token": token}).status_code == 303
        r = c.post("/submit", files={"file": (f"{name}.frag", source)}, data={"assignment": "ggsample09"})
        assert r.status_code == 303, r.text
        for _ in range(600):  # 60 s, as before
            page = c.get(r.headers["location"]).text
            if 'id="score"' in page:
                break
            time.sleep(0.1)
    score = re.search(r'id="score">(?:<a [^>]*>)?([\d.]+) / 100<', page)
    assert score, page
    findings = [m or k for k, m in re.findall(r'class="finding" data-kind="(\w+)"(?: data-mistake="([\w-]+)")?', page)]
    return {"score": float(score.group(1)), "findings": findings, "textures": "授業のテクスチャ" in page}


def by_api(server: LiveApp, token: str, name: str, source: bytes) -> dict:
    with server.client(token) as c:
        r = c.post("/api/v1/assignments/ggsample09/submissions?wait=true", files={"file": (f"{name}.frag", source)})
        assert r.status_code == 200, r.text
        res = r.json()["result"]
    return {"score": res["score"], "findings": [f["mistake"] or f["kind"] for f in res["findings"]],
            "textures": res["textures"], "assets": res["assets"]}


def by_grade(data, path) -> dict:
    res = json.loads(grader("grade", str(path), "--json", "--data", str(data)).stdout)
    return {"score": res["score"], "findings": [f["mistake"] or f["kind"] for f in res["findings"]],
            "textures": res["textures"], "assets": res["assets"]}


def by_gradescope(package, root, name: str, source: bytes) -> dict:
    """run_autograder as Gradescope runs it (as tests/instructor/test_gradescope.py lays the root out)."""
    with zipfile.ZipFile(package) as zf:
        zf.extractall(root / "source")
        for info in zf.infolist():
            os.chmod(root / "source" / info.filename, (info.external_attr >> 16) & 0o777 or 0o644)
    shutil.copy2(root / "source" / "run_autograder", root / "run_autograder")
    (root / "submission").mkdir()
    (root / "submission" / "ggsample09.frag").write_bytes(source)
    env = {**os.environ, "AUTOGRADER_ROOT": str(root), "GRADER_PYTHON": sys.executable}
    env.pop("PYTHONPATH", None)
    env.pop("GRADER_ASSETS", None)
    proc = subprocess.run([str(root / "run_autograder")], cwd=root, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    body = json.loads((root / "results" / "results.json").read_text(encoding="utf-8"))
    extra = body["extra_data"]
    return {"score": body["score"], "findings": [f["mistake"] or f["kind"] for f in extra["findings"]],
            "textures": extra["textures"], "assets": extra["assets"], "output": body["output"]}


def test_five_channels_give_one_score_and_one_set_of_findings(course, tmp_path):
    data, server, student = course
    folder = tmp_path / "class"
    folder.mkdir()
    for name, (path, _, _) in CASES.items():
        shutil.copy2(SHADERS / path, folder / f"{name}.frag")
    # the channels are independent processes (the CLI ones) and the server: two at a time, one per core
    with ThreadPoolExecutor(2) as ex:
        bulk_job = ex.submit(grader, "bulk", str(folder), "--out", str(tmp_path / "out"), "--data", str(data), "-j", "2")
        package = ex.submit(grader, "gradescope", "package", "--data", str(data), "--out", str(tmp_path / "autograder.zip"))
        grades = {name: ex.submit(by_grade, data, SHADERS / path) for name, (path, _, _) in CASES.items()}
        served = {name: {"page": by_page(server, student, name, (SHADERS / path).read_bytes()),
                         "api": by_api(server, student, name, (SHADERS / path).read_bytes())} for name, (path, _, _) in CASES.items()}
        package.result()
        scopes = {name: ex.submit(by_gradescope, tmp_path / "autograder.zip", tmp_path / f"gs-{name}", name, (SHADERS / path).read_bytes())
                  for name, (path, _, _) in CASES.items()}
        bulk = bulk_job.result()
    table = {}
    for name, (_, course_score, _) in CASES.items():
        b = json.loads((tmp_path / "out" / "json" / f"{name}.json").read_text(encoding="utf-8"))
        table[name] = {
            **served[name],
            "grade": grades[name].result(),
            "bulk": {"score": b["score"], "findings": [f["mistake"] or f["kind"] for f in b["findings"]],
                     "textures": b["textures"], "assets": b["assets"]},
            "gradescope": scopes[name].result(),
        }
        print(name, {k: (v["score"], v["findings"]) for k, v in table[name].items()})  # the side-by-side table, for -s
        row = table[name]
        assert {round(v["score"], 2) for v in row.values()} == {course_score}, row  # all five, the course's grade
        assert len({tuple(v["findings"]) for v in row.values()}) == 1 and row["api"]["findings"], row
        assert row["page"]["textures"]  # the page says "course textures" (in Japanese)
        sets = {v["textures"] for k, v in row.items() if k != "page"}
        assert len(sets) == 1 and {v["assets"] for k, v in row.items() if k != "page"} == {"course"}, row
        assert "点中" in row["gradescope"]["output"]  # the package carries the course's language
    assert f"graded 2 with course textures {table['flipped-y']['api']['textures']}" in bulk.stdout
    csv = (tmp_path / "out" / "grades.csv").read_text(encoding="utf-8-sig")
    assert "参照画像と異なるケース" in csv  # grades.csv's feedback in the course's language


def test_an_override_is_loud_and_no_course_is_the_builtin_grade(course, tmp_path):
    """``GRADER_ASSETS`` still overrides the course, and says so on stderr (here with a copy of
    the same files: the same texture set, the same grade); a data directory with no course
    grades with the built-in textures, and the summary line says so."""
    data, _, _ = course
    shown = grader("course", "show", "--data", str(data)).stdout
    assert "course textures" in shown and "language\tja\t[course]" in shown
    copy = tmp_path / "elsewhere"
    shutil.copytree(course_assets(), copy)
    path = SHADERS / CASES["flipped-y"][0]
    proc = grader("grade", str(path), "--json", "--data", str(data), env={"GRADER_ASSETS": str(copy)})
    assert "GRADER_ASSETS" in proc.stderr and "overrides the course's assets" in proc.stderr
    res = json.loads(proc.stdout)
    assert round(res["score"], 2) == CASES["flipped-y"][1] and res["textures"] == by_grade(data, path)["textures"]
    plain = grader("grade", str(path), "--data", str(tmp_path / "no-course")).stdout
    assert "score 30.34 / 100" in plain and "built-in textures" in plain  # the built-in grade


def test_resume_refuses_to_mix_texture_sets_and_says_how_many(course, tmp_path):
    """A class graded first without the course (built-in textures), then continued with
    ``--resume`` after the course's textures were set: refused before anything is graded, with
    the count of each set; ``--allow-mixed`` exports them, and the report marks the mix."""
    data, _, _ = course
    folder = tmp_path / "class"
    folder.mkdir()
    for name, (path, _, _) in CASES.items():
        shutil.copy2(SHADERS / path, folder / f"{name}.frag")
    out = tmp_path / "out"
    first = grader("bulk", str(folder), "--out", str(out), "--data", str(tmp_path / "no-course"), "-j", "2")
    assert "graded 2 with built-in textures" in first.stdout
    shutil.copy2(SHADERS / "reference.frag", folder / "late.frag")
    args = [sys.executable, "-m", "grader.cli", "bulk", str(folder), "--out", str(out), "--data", str(data), "--resume", "-j", "2"]
    refused = subprocess.run(args, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert refused.returncode == 1, refused.stdout + refused.stderr
    err = " ".join(refused.stderr.split())
    assert "2 with built-in textures" in err and "1 with course textures" in err and "--allow-mixed" in err
    mixed = subprocess.run([*args, "--allow-mixed"], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert mixed.returncode == 0, mixed.stdout + mixed.stderr
    assert "1 with course textures" in mixed.stdout and "2 with built-in textures" in mixed.stdout
    assert 'id="mixed"' in (out / "report.html").read_text(encoding="utf-8")
