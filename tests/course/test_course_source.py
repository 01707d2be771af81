"""``course.json`` is a settings source: every ``Settings()`` of a data directory carries the
course's textures, language and time zone (a bare ``celery -A grader.sandbox.celery worker``
too), the environment overrides it, and a course.json that cannot be used stops every process
at start with the file named (exit 2 for every command), never a 500 later."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from grader.settings import CourseFileError, Settings

PRINT = ("import json; from grader.sandbox import celery as c; c.app; s = c._current(); "
         "print(json.dumps([s.assets, s.timezone, s.language]))")


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("GRADER_")}
    return {**env, **extra}


def _course(tmp_path: Path, **values: str) -> Path:
    data = tmp_path / "data"
    data.mkdir(exist_ok=True)
    (data / "course.json").write_text(json.dumps(values), encoding="utf-8")
    return data


@pytest.mark.cli  # runs the grader command line in processes of its own
def test_the_celery_app_built_from_the_environment_alone_carries_the_course(tmp_path):
    (tmp_path / "data" / "tex").mkdir(parents=True)
    data = _course(tmp_path, assets="tex", timezone="Europe/Paris", language="ja")  # assets relative to data
    out = subprocess.run([sys.executable, "-c", PRINT], env=_env(GRADER_DATA_DIR=str(data)),
                         capture_output=True, text=True, check=True, timeout=60).stdout
    assert json.loads(out) == [str((data / "tex").resolve()), "Europe/Paris", "ja"]


def test_the_environment_and_keywords_override_the_course(tmp_path, monkeypatch):
    (tmp_path / "tex").mkdir()
    data = _course(tmp_path, assets=str(tmp_path / "tex"), timezone="Europe/Paris", language="ja")
    for name in [k for k in os.environ if k.startswith("GRADER_")]:
        monkeypatch.delenv(name)
    monkeypatch.setenv("GRADER_TIMEZONE", "UTC")
    s = Settings(data_dir=data, language="en")
    assert (s.assets, s.timezone, s.language) == (str(tmp_path / "tex"), "UTC", "en")
    assert Settings(data_dir=tmp_path / "elsewhere").timezone == "UTC"  # no course.json there
    monkeypatch.delenv("GRADER_TIMEZONE")
    assert (Settings(data_dir=tmp_path / "elsewhere").timezone, Settings(data_dir=data).timezone) == ("Asia/Tokyo", "Europe/Paris")


@pytest.mark.parametrize(("values", "message"), [
    ({"timezone": "Mars/Olympus"}, "course.json: unknown time zone 'Mars/Olympus' (use an IANA name such as Asia/Tokyo)"),
    ({"assets": "missing"}, "course.json: the course's texture folder {data}/missing does not exist"),
    ({"language": "xx"}, "course.json: unknown language 'xx': use one of ja, en"),
])
def test_a_course_json_that_cannot_be_used_refuses_every_settings(tmp_path, values, message):
    data = _course(tmp_path, **values)
    with pytest.raises(CourseFileError) as caught:
        Settings(data_dir=data)
    assert str(caught.value) == str(data / message.format(data=data))


@pytest.mark.server  # starts grader serve (which refuses to start) and six more CLI processes
def test_grader_serve_and_every_command_exit_2_naming_the_file(tmp_path):
    data = _course(tmp_path, timezone="Mars/Olympus")
    said = f"error: {data / 'course.json'}: unknown time zone 'Mars/Olympus'"
    serve = subprocess.run([sys.executable, "-m", "grader.cli", "serve", "--data", str(data), "--port", "0"],
                           env=_env(), capture_output=True, text=True, timeout=60)
    assert serve.returncode == 2 and said in " ".join(serve.stderr.split())
    starter = Path(__file__).parents[2] / "reference_shaders" / "ggsample09" / "starter.frag"
    for args in (["course", "show"], ["audit"], ["schedule", "show"], ["extension", "list"], ["grade", str(starter)]):
        proc = subprocess.run([sys.executable, "-m", "grader.cli", *args], env=_env(GRADER_DATA_DIR=str(data)),
                              capture_output=True, text=True, timeout=60)
        assert (proc.returncode, said in " ".join(proc.stderr.split())) == (2, True), args
    worker = subprocess.run([sys.executable, "-c", PRINT], env=_env(GRADER_DATA_DIR=str(data)),
                            capture_output=True, text=True, timeout=60)
    assert worker.returncode == 1 and "CourseFileError: " + said.removeprefix("error: ") in worker.stderr
