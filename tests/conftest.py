"""Shared fixtures. Everything renders for real through EGL (llvmpipe on CPU machines)."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from grader.engine import assignment
from grader.lab import samples
from grader.sandbox import PoolConfig, WorkerPool

ROOT = Path(__file__).resolve().parent.parent
SHADERS = ROOT / "reference_shaders" / "ggsample09"


def course_assets() -> Path | None:
    """The course textures: $GRADER_TEST_ASSETS, else ../shared/ggsample09 beside the checkout."""
    for cand in (os.environ.get("GRADER_TEST_ASSETS"), ROOT.parent / "shared" / "ggsample09"):
        if cand and (Path(cand) / "color.tga").is_file():
            return Path(cand).resolve()
    return None


requires_course = pytest.mark.skipif(course_assets() is None, reason="course assets not available")


@pytest.fixture(autouse=True, scope="session")
def _isolated_cache(tmp_path_factory):
    """A fresh reference cache and the built-in textures for the whole run (restored afterwards)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("GRADER_CACHE", str(tmp_path_factory.mktemp("cache")))
        mp.delenv("GRADER_ASSETS", raising=False)
        yield


@pytest.fixture(scope="session")
def pool():
    with WorkerPool(PoolConfig(workers=2, timeout_s=5.0)) as p:
        yield p


@pytest.fixture(scope="session")
def course_pool():
    folder = course_assets()
    if folder is None:
        pytest.skip("course assets not available")
    with WorkerPool(PoolConfig(assets=str(folder), workers=2, timeout_s=5.0)) as p:
        yield p


def shader(name: str) -> bytes:
    return (SHADERS / name).read_bytes()


def variant(old: str, new: str, base: str = "reference.frag") -> bytes:
    text = (SHADERS / base).read_text()
    assert old in text, old
    return text.replace(old, new, 1).encode()


# The endless loop every test uses (a timeout on any pool): the lab's own hostile sample.
ENDLESS = next(s.data for s in samples.hostile_samples(assignment.load("ggsample09")) if s.name == "endless-loop")


# Debian's Chromium, driven by Playwright, for the page tests (tests marked `browser`).
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]


@pytest.fixture(scope="session")
def _chromium():
    """One Chromium for the whole run, as Playwright intends: each test or module opens its own
    context (``browser.new_page()`` or ``new_context()``), which shares nothing with another."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        yield b
        b.close()


@pytest.fixture(scope="module")
def browser(_chromium):
    """The session's Chromium; the contexts a module opened are closed when it ends (what a
    browser per module did), so no module sees another's cookies or pages."""
    before = set(_chromium.contexts)
    yield _chromium
    for context in set(_chromium.contexts) - before:
        context.close()
