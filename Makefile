# Every target creates and uses the project venv, so a bare machine needs only python3.
PY      ?= python3
VENV    ?= .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed

.PHONY: all venv generate lint test test-fast demo bench docs reports reports-check mutation clean

all: test

$(STAMP): pyproject.toml setup.py
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e ".[test,fe,sweep,control,docs,gym,view]"
	touch $(STAMP)

venv: $(STAMP)

generate: $(STAMP)
	$(BIN)/flexlink generate

# ruff's rules and formatting, and mypy over every module once under its installed name (flexlink.*;
# flexlink/runtime and flexlink/codegen are links to the top-level folders); config in pyproject.toml
lint: $(STAMP)
	$(BIN)/ruff check codegen runtime flexlink
	$(BIN)/ruff format --check codegen runtime flexlink
	$(BIN)/mypy -p flexlink

# the tests spread over the machine's cores (pytest-xdist, one worker per core): they share nothing but
# the compiled-model cache, which is safe for concurrent builds (tests/test_compiled.py checks it)
test: $(STAMP) lint
	$(BIN)/python -m pytest -q -n auto

# the quick tests (everything not marked slow); the whole suite stays in `make test` and CI
test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -n auto -m "not slow"

demo: $(STAMP)
	$(BIN)/flexlink simulate scenarios/ch2_ex3.toml --out out/ch2_ex3

# every report and its figures, regenerated from its script (tests/test_reports.py checks the
# committed markdown is what the scripts write, as reports/_report.py compares); a report or figure
# that says the same as the committed one is left as it is, so an unchanged tree stays clean
REPORTS := $(wildcard reports/reproduce_*.py)
reports: $(STAMP)
	@for s in $(REPORTS); do echo "== $$s"; $(BIN)/python $$s > /dev/null || exit 1; done
	@$(BIN)/python reports/_settle_figures.py

# the byte-for-byte check of every report, the heavy studies included
reports-check: $(STAMP)
	FLEXLINK_ALL_REPORTS=1 $(BIN)/python -m pytest -q tests/test_reports.py

# the tool-driven mutation run (cosmic-ray, ~1 h on 2 cores): its section of tests/MUTATION.md
mutation: $(STAMP)
	$(BIN)/pip install --quiet -e ".[mutation]"
	nice -n 10 $(BIN)/python tests/mutation/run_tool.py
	$(BIN)/python tests/mutation/run_tool.py --recheck

bench: $(STAMP)
	$(BIN)/pip install --quiet -e ".[bench]"  # mujoco, for bench/mujoco_arm.py; pin, for bench/recursive.py
	$(BIN)/python bench/run.py
	$(BIN)/python bench/recursive.py  # its own section of bench/RESULTS.md

docs: $(STAMP)
	$(BIN)/mkdocs build --strict --site-dir site

clean:
	rm -rf out .cache build site *.egg-info .mypy_cache .ruff_cache
