# Two commands do everything on a fresh machine: `make run` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
ASSETS ?= $(wildcard ../shared/ggsample09)

.PHONY: run test bench calibrate clean

$(BIN)/grader: pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[test]'
	touch $@

# Grade the reference and the starter of the embedded default assignment (built-in assets).
run: $(BIN)/grader
	$(BIN)/grader grade reference_shaders/ggsample09/reference.frag
	$(BIN)/grader grade reference_shaders/ggsample09/starter.frag

test: $(BIN)/grader
	GRADER_TEST_ASSETS=$(ASSETS) $(BIN)/python -m pytest -q

bench: $(BIN)/grader
	$(BIN)/grader bench

calibrate: $(BIN)/grader
	$(BIN)/grader calibrate --check
	$(if $(ASSETS),$(BIN)/grader calibrate --check --assets $(ASSETS))

clean:
	rm -rf $(VENV) .pytest_cache
