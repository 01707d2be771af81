"""The service's assignment catalogue (grader/service/catalogue.py): every spec is loaded once,
not per request, and loaded again as soon as a spec file changes, so a broken edit is seen by
the next request (tests/service/test_api.py checks what the routes answer then)."""

from __future__ import annotations

import os
import shutil

import pytest

from grader.engine import assignment
from grader.service.catalogue import CatalogueCache


@pytest.fixture
def counted(monkeypatch):
    """How often the engine's loader ran."""
    calls = []
    real = assignment.load

    def load(name, *args, **kwargs):
        calls.append(name)
        return real(name, *args, **kwargs)

    monkeypatch.setattr(assignment, "load", load)
    return calls


def test_specs_are_loaded_once_until_a_file_changes(counted, tmp_path, monkeypatch):
    root = tmp_path / "override"
    shutil.copytree(assignment.load("ggsample09").folder, root / "ggsample09")
    counted.clear()
    monkeypatch.setenv("GRADER_ASSIGNMENTS", str(root))
    cache = CatalogueCache()
    first = cache.current()
    assert counted and sorted(counted) == first.names() == assignment.available()
    assert [a.loaded_as for a in first.loaded()] == first.names()
    counted.clear()
    assert cache.current() is first and not counted  # nothing changed: nothing read again

    spec = root / "ggsample09" / "assignment.toml"
    text = spec.read_text()
    spec.write_text(text.replace("[assignment]", "[assignment\n", 1))
    broken = cache.current()
    assert broken is not first and "ggsample09" in broken and "ggsample09" not in [a.name for a in broken.loaded()]
    with pytest.raises(assignment.SpecError) as one:
        broken.load("ggsample09")
    with pytest.raises(assignment.SpecError) as two:
        broken.load("ggsample09")
    assert one.value is not two.value and str(spec) in str(one.value)  # a new exception each time

    spec.write_text(text)
    os.utime(spec, ns=(1, 1))  # mended (a different mtime even on a coarse clock)
    assert cache.current().load("ggsample09").folder == (root / "ggsample09").resolve()
    monkeypatch.delenv("GRADER_ASSIGNMENTS")
    assert cache.current().load("ggsample09").folder == assignment.load("ggsample09").folder  # the roots count too


def test_an_unknown_name_is_unknown():
    catalogue = CatalogueCache().current()
    assert "nope" not in catalogue and None not in catalogue
    with pytest.raises(assignment.UnknownAssignment, match="no assignment 'nope'"):
        catalogue.load("nope")
