# Every target creates and uses the project venv, so a bare machine needs only python3.
PY      ?= python3
VENV    ?= .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed

.PHONY: all venv generate test demo bench docs clean

all: test

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e ".[test,fe,sweep,control,docs]"
	touch $(STAMP)

venv: $(STAMP)

generate: $(STAMP)
	$(BIN)/flexlink generate

test: $(STAMP)
	$(BIN)/python -m pytest -q

demo: $(STAMP)
	$(BIN)/flexlink simulate scenarios/ch2_ex3.toml --out out/ch2_ex3

bench: $(STAMP)
	$(BIN)/python bench/run.py

docs: $(STAMP)
	$(BIN)/mkdocs build --strict --site-dir site

clean:
	rm -rf out .cache build site *.egg-info
