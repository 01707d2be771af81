"""README's settings table names every variable the project reads, and the engine reads its own
in one module (issue 25: one place for each shared decision)."""

from __future__ import annotations

import re

from grader.settings import Settings

from .conftest import ROOT

VARIABLE = re.compile(r"\b(?:GRADER_[A-Z_]+[A-Z]|AUTOGRADER_ROOT)\b")


def _settings_table() -> str:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    return readme.split("\n## Settings\n", 1)[1].split("\n## ", 1)[0]


def test_every_variable_the_project_reads_is_in_the_readme_table():
    table = _settings_table()
    files = [*(ROOT / "grader").rglob("*.py"), *(ROOT / "tests").rglob("*.py"), *(ROOT / "docker").rglob("*"),
             ROOT / "docker-compose.yml", ROOT / "Makefile"]
    used = {v for f in files if f.is_file() for v in VARIABLE.findall(f.read_text(encoding="utf-8", errors="replace"))}
    listed = set(VARIABLE.findall(table))
    assert used - listed == set(), "add these to README's settings table"


def test_every_settings_field_is_in_the_readme_table():
    table = _settings_table()
    for name, field in Settings.model_fields.items():
        env = field.validation_alias if isinstance(field.validation_alias, str) else f"GRADER_{name.upper()}"
        assert f"`{env}`" in table, env


def test_the_engine_reads_the_environment_only_in_its_config_module():
    for path in (ROOT / "grader" / "engine").rglob("*.py"):
        if path.name != "config.py":
            assert not re.search(r"os\.environ|getenv", path.read_text(encoding="utf-8")), path.name
    for path in (ROOT / "grader" / "sandbox").rglob("*.py"):  # the sandbox sets driver variables, reads no setting
        assert not re.search(r"(?:environ\.get|getenv|environ\[)\(?\s*[\"']GRADER_", path.read_text(encoding="utf-8")), path.name


def test_the_default_assignment_is_written_once():
    hits = [p.relative_to(ROOT) for p in (ROOT / "grader").rglob("*.py")
            if re.search(r"=\s*\"ggsample09\"", p.read_text(encoding="utf-8"))]
    assert [str(h) for h in hits] == ["grader/settings.py"]
