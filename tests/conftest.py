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
    """A fresh reference cache and the built-in textures for the whole run (restored afterwards).

    Fresh for the run, shared within it: ``$GRADER_TEST_CACHE`` when set (``make test`` gives
    both of its passes one new folder), else one folder beside the xdist workers' own temporary
    folders, so a reference one worker rendered is read by the other (the cache's keys are the
    render's inputs, and its lock lets one process render a key while the others wait). A
    ``$GRADER_TEST_CACHE`` a developer keeps is reused, not emptied: its keys keep it correct."""
    given = os.environ.get("GRADER_TEST_CACHE")
    if given:
        cache = Path(given)
    else:
        base = tmp_path_factory.getbasetemp()
        cache = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "reference-cache"
    cache.mkdir(parents=True, exist_ok=True)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("GRADER_CACHE", str(cache))
        mp.delenv("GRADER_ASSETS", raising=False)
        yield


def _machine_busy_s() -> float | None:
    """CPU seconds every core of the machine has spent busy so far (``/proc/stat``'s first line)."""
    try:
        with open("/proc/stat") as fh:
            fields = fh.readline().split()[1:]
    except OSError:
        return None
    ticks = [int(f) for f in fields]
    return (sum(ticks[:8]) - ticks[3] - ticks[4]) / os.sysconf("SC_CLK_TCK")  # all but idle and iowait


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """With ``GRADER_TEST_CPU_LOG`` set (and one pytest process: a run on several xdist workers
    would charge each test its neighbours' work), each test's wall seconds and the machine's
    busy CPU seconds while it ran, set-up and teardown included, go to that file as
    tab-separated lines: where the suite's time goes (docs/PERFORMANCE.md "Test-suite time")."""
    log = os.environ.get("GRADER_TEST_CPU_LOG")
    if not log or os.environ.get("PYTEST_XDIST_WORKER"):
        yield
        return
    import time

    t0, busy0 = time.monotonic(), _machine_busy_s()
    yield
    busy1 = _machine_busy_s()
    with open(log, "a") as fh:
        fh.write(f"{item.nodeid}\t{time.monotonic() - t0:.2f}\t{(busy1 or 0) - (busy0 or 0):.2f}\n")


# What a test may start is what its markers say: the fast gate (the unmarked tests) needs no GL.
GL_MARKERS = ("egl", "server", "redis", "install", "docker")

# The order modules are handed out in, by the heaviest thing a module's tests start (its markers):
# the image, a wheel's venv, Redis, a server or Chromium, GL, the CLI, then the fast gate's.
MODULE_ORDER = ("docker", "install", "redis", "server", "browser", "egl", "cli")


def pytest_collection_modifyitems(config, items):
    """Modules that start heavy things first, the fast gate's modules (no marker) last. With
    ``--dist loadfile --no-loadscope-reorder`` (the Makefile's shared pass; without the second
    option xdist reorders modules by their number of tests) pytest-xdist hands a worker that is
    free the next module in collection order, so a run in this order ends on small modules that
    even the two workers out, not on a module of a minute or more that leaves the other core idle
    (the shared pass's two workers ended 25 s apart before, docs/PERFORMANCE.md). The sort is
    stable and by module: each module's tests keep their order and stay together, and every
    xdist worker computes the same order from the same collection (it must, or xdist refuses
    the run)."""
    rank = {name: i for i, name in enumerate(MODULE_ORDER)}
    module_rank: dict[str, int] = {}
    for item in items:
        module = item.nodeid.split("::", 1)[0]
        mine = min((rank[m.name] for m in item.iter_markers() if m.name in rank), default=len(rank))
        module_rank[module] = min(module_rank.get(module, len(rank)), mine)
    items.sort(key=lambda item: module_rank[item.nodeid.split("::", 1)[0]])


_running: list[pytest.Item] = []


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_setup(item):
    _running[:] = [item]
    yield


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_teardown(item):
    yield
    _running.clear()


@pytest.fixture(autouse=True, scope="session")
def _pools_only_where_marked():
    """A grading pool (spawned GL workers) started by a test, or by a fixture it uses, that has
    none of :data:`GL_MARKERS` fails that test: ``make test-fast`` would start GL without it."""
    original = WorkerPool.__init__

    def guarded(self, *args, **kwargs):
        item = _running[0] if _running else None
        if item is not None and not any(item.get_closest_marker(m) for m in GL_MARKERS):
            raise RuntimeError(f"{item.nodeid} starts a grading pool (GL) but has none of the markers {', '.join(GL_MARKERS)}")
        original(self, *args, **kwargs)

    WorkerPool.__init__ = guarded  # type: ignore[method-assign]
    yield
    WorkerPool.__init__ = original  # type: ignore[method-assign]


CLI_MARKERS = ("cli", *GL_MARKERS)


def _is_grader_process(args) -> bool:
    """Whether a subprocess is the ``grader`` CLI: ``python -m grader.cli ...``, ``grader ...``,
    or a ``python -c`` that imports the grader."""
    argv = [str(a) for a in (args if isinstance(args, (list, tuple)) else [args])]
    return (any(a == "grader.cli" or Path(a).name == "grader" for a in argv)
            or any(a == "-c" for a in argv) and any("grader" in a for a in argv))


@pytest.fixture(autouse=True, scope="session")
def _processes_only_where_marked():
    """A ``grader`` process started by a test without any of :data:`CLI_MARKERS` fails it: each
    costs a second of start-up, so the fast gate (the unmarked tests) runs in process."""
    import subprocess

    original = subprocess.Popen.__init__

    def guarded(self, args, *rest, **kwargs):
        item = _running[0] if _running else None
        if item is not None and _is_grader_process(args) and not any(item.get_closest_marker(m) for m in CLI_MARKERS):
            raise RuntimeError(f"{item.nodeid} starts a grader process but has none of the markers {', '.join(CLI_MARKERS)}")
        original(self, args, *rest, **kwargs)

    subprocess.Popen.__init__ = guarded  # type: ignore[method-assign]
    yield
    subprocess.Popen.__init__ = original  # type: ignore[method-assign]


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
