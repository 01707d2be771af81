"""Issue 34 (3): the course's own assignments. ``grader course set --assignments`` stores them in
course.json, every Settings() of the data directory reads them (grader.settings.CourseFileSource),
a student's upload form offers only them, titled in the page's language from the spec, and an
upload to another is refused (404); an instructor still sees every installed one. Every shipped
spec has a Japanese title and its cases titles in both languages. In process: Typer's runner,
FastAPI's TestClient, no grading."""

from __future__ import annotations

import json
import re

import pytest
from fastapi.testclient import TestClient
from typer.testing import CliRunner

from grader.cli import app as cli_app
from grader.engine import assignment
from grader.service.app import create_app
from grader.service.deps import get_service, get_settings, get_store
from grader.service.dispatcher import GradingService
from grader.service.store import Store
from grader.settings import Settings
from tests.conftest import shader


def test_every_shipped_spec_titles_itself_and_its_cases_in_both_languages():
    names = assignment.available()
    assert len(names) == 10
    for name in names:
        spec = assignment.load(name).spec
        assert spec.assignment.title and re.search(r"[\u3040-\u30ff\u4e00-\u9fff]", spec.assignment.title_ja), name
        for case in spec.cases:
            assert case.title and case.title != case.name and case.title_ja, (name, case.name)
    cases = {c.name: (c.title, c.title_ja) for c in assignment.load("ggsample09").spec.cases}
    assert cases["front-right"] == ("Front, lit from the right", "正面（右からの光）")


def test_the_spec_refuses_an_unknown_title_field(tmp_path):
    with pytest.raises(Exception, match="title_jp"):
        assignment.Info(name="x", title="X", title_jp="エックス", student_file="x.frag")


@pytest.fixture
def course(tmp_path):
    data = tmp_path / "data"
    runner = CliRunner()
    done = runner.invoke(cli_app, ["course", "set", "--assignments", "ggsample09", "--data", str(data)])
    assert done.exit_code == 0, done.output
    assert "assignments\tggsample09" in done.output
    refused = runner.invoke(cli_app, ["course", "set", "--assignments", "ggsample09,nosuch", "--data", str(data)])
    assert refused.exit_code == 2 and "no assignment 'nosuch'" in refused.output
    assert json.loads((data / "course.json").read_text())["assignments"] == "ggsample09"
    settings = Settings(data_dir=data)
    assert settings.course_assignments == ("ggsample09",)
    store = Store(data)
    app = create_app(settings)
    app.dependency_overrides.update({get_settings: lambda: settings, get_store: lambda: store,
                                     get_service: lambda: GradingService(settings, store)})
    tokens = {sid: store.issue_token(store.upsert_user(sid, sid, role=role))
              for sid, role in (("s1", "student"), ("teacher", "instructor"))}
    yield TestClient(app), tokens
    store.close()


def _signed_in(client: TestClient, token: str, lang: str) -> str:
    client.cookies.clear()
    client.post("/login", data={"token": token}, follow_redirects=False)
    return client.get("/", headers={"Accept-Language": lang}).text


@pytest.mark.parametrize("lang, title", [("ja", "ggsample09 — テクスチャマッピング 2: 接空間法線マッピング"),
                                         ("en", "ggsample09 — Texture mapping 2: tangent-space normal mapping")])
def test_a_student_sees_only_the_courses_assignments_in_their_language(course, lang, title):
    client, tokens = course
    page = _signed_in(client, tokens["s1"], lang)
    options = re.findall(r"<option value=\"([^\"]+)\"[^>]*>([^<]+)</option>", page)
    assert options == [("ggsample09", title)]
    teacher = _signed_in(client, tokens["teacher"], lang)
    assert len(re.findall(r"<option value=", teacher.split("</select>")[0])) == 10


def test_an_upload_to_an_assignment_the_course_does_not_use_is_refused(course):
    client, tokens = course
    r = client.post("/api/v1/assignments/phong/submissions", content=shader("starter.frag"),
                    headers={"Authorization": f"Bearer {tokens['s1']}"})
    assert r.status_code == 404 and r.json() == {"detail": "no assignment 'phong'"}
