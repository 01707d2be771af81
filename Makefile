# Two commands do everything on a fresh machine: `make run` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
ASSETS ?= $(wildcard ../shared/ggsample09)

.PHONY: run test test-fast lint bench calibrate clean system-deps runtime-deps messages screenshots

# Debian packages (Mesa EGL; Chromium, Redis, docker-compose, docker.io and debootstrap for the tests), installed when missing.
system-deps:
	@scripts/system-deps.sh
runtime-deps:
	@scripts/system-deps.sh runtime

$(BIN)/grader: pyproject.toml setup.py
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[test]'
	touch $@

# The grading service on the embedded default: SQLite in submissions/, local warm pool,
# built-in textures unless GRADER_ASSETS names the course's, and a demo roster (tokens printed).
run: runtime-deps $(BIN)/grader
	$(BIN)/grader serve --demo

# Bytecode is written even where the environment says not to (PYTHONDONTWRITEBYTECODE): without
# it, pytest rewrites every test module's asserts and every CLI call and spawned worker compiles
# the grader again on every run (collection alone: 7.7 s the first time, 2.2 s after, here).
NOBC := env -u PYTHONDONTWRITEBYTECODE

# The whole suite in two passes. First every test that may share the machine, on two pytest-xdist
# workers, a file to a worker (a module's server, Docker image or wheel venv is built once); then
# the tests marked `alone` (they saturate or measure the whole machine), one at a time. Both
# passes run; either failing fails `make test`. GRADER_TEST_CPU_LOG=FILE (one pytest process)
# writes each test's wall and CPU seconds: where the suite's time goes. Both passes share one
# fresh reference cache (GRADER_TEST_CACHE, tests/conftest.py): a reference is rendered once a run.
# Modules are handed out heaviest kind first, the fast gate's last (tests/conftest.py, MODULE_ORDER),
# so the pass ends on small modules; --no-loadscope-reorder keeps xdist from reordering them by
# their number of tests instead (pytest-xdist 3.8).
# On the 2-core VM of the thirteenth and fourteenth sessions: 12.3-14.8 min as the VM's speed
# varies (the shared pass 10-12, the alone pass 2.3-2.8; a fresh machine adds about 2 for the
# Docker test's debootstrap and the image's dependency layer, which later runs reuse), against 19.9
# in one process; both cores stay 95-99 % busy, so what is left to cut is CPU work, half of it fixed
# cost per process (docs/PERFORMANCE.md "Test-suite time, fourteenth session").
PYTEST := $(NOBC) GRADER_TEST_ASSETS=$(ASSETS) $(BIN)/python -m pytest -q
test: system-deps $(BIN)/grader lint
	@cache=$$(mktemp -d); trap 'rm -rf "$$cache"' EXIT; export GRADER_TEST_CACHE=$$cache; \
	$(PYTEST) -n 2 --dist loadfile --no-loadscope-reorder -m "not alone" --durations=15; shared=$$?; \
	$(PYTEST) -m alone --durations=5; alone=$$?; \
	echo "make test: the shared pass exited $$shared, the alone pass $$alone"; \
	[ $$shared -eq 0 ] && [ $$alone -eq 0 ]

# The gates before any test: ruff over the package and the tests, mypy over the engine
# ([tool.ruff] and [tool.mypy] in pyproject.toml).
lint: $(BIN)/grader
	$(BIN)/ruff check grader tests
	$(BIN)/mypy

# The tests that need no GL, server, browser, Redis, wheel install, Docker or grader process of
# their own (conftest.py fails a test that starts a pool or a grader process without its marker):
# 426 tests in 30-35 s on the 2-core VM (the fourteenth session's), on two pytest-xdist workers, plus lint.
FAST := not egl and not server and not browser and not redis and not install and not docker and not cli
test-fast: $(BIN)/grader lint
	$(NOBC) $(BIN)/python -m pytest -q -n 2 -m "$(FAST)"

bench: $(BIN)/grader
	$(BIN)/grader bench

calibrate: $(BIN)/grader
	$(BIN)/grader calibrate --check
	$(if $(ASSETS),$(BIN)/grader calibrate --check --assets $(ASSETS))

# The translations: extract every marked string (babel.cfg) into grader/locale/messages.pot and
# merge it into each language's messages.po (new strings arrive empty; tests/test_i18n.py fails
# until they are translated). The .po files are read at run time: there is nothing to compile.
LOCALE := grader/locale
messages: $(BIN)/grader
	$(BIN)/pybabel extract -F babel.cfg -o $(LOCALE)/messages.pot --project glsl-grader --no-wrap --sort-by-file .
	$(BIN)/pybabel update -i $(LOCALE)/messages.pot -d $(LOCALE) --no-wrap --no-fuzzy-matching --ignore-obsolete

# Every page at 1280 and 390 px, in Japanese and English, into docs/screenshots/ (a real server
# with a demo roster and term; Chromium and a Japanese font from system-deps).
screenshots: system-deps $(BIN)/grader
	$(BIN)/python scripts/screenshots.py

clean:
	rm -rf $(VENV) .pytest_cache
