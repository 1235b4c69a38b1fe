# Two set-up-and-go targets for a fresh machine (see README):
#   make report  -> creates .venv, installs, runs the whole pipeline to reports/validation_report.pdf
#   make test    -> creates .venv, installs, runs the default test suite
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
CORES  ?= 2

.PHONY: report test test-slow lint dryrun bench clean-venv

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $(STAMP)

report: $(STAMP)
	$(BIN)/snakemake --cores $(CORES) --printshellcmds all

test: $(STAMP)
	$(BIN)/python -m pytest -q

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -m slow

lint: $(STAMP)
	$(BIN)/snakemake --lint
	$(BIN)/snakemake -n all

bench: $(STAMP)
	$(BIN)/python -m sim.benchmarks.passive

clean-venv:
	rm -rf $(VENV)
