# Two set-up-and-go targets for a fresh machine (see README):
#   make report  -> creates .venv, installs, runs the whole pipeline to reports/validation_report.pdf
#   make test    -> creates .venv, installs, runs the default test suite
# and `make test-config`: the whole pipeline on the small test configuration, outputs under .test/.
# pytest exit code 5 (no test collected, e.g. all deselected) is not a failure.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
CORES  ?= 2
# single-threaded OpenBLAS: the numerics use small dense matrices, where BLAS threads cost far more than
# they give on a busy 2-core machine (workflow/rules/common.smk sets the same default for snakemake runs)
export OPENBLAS_NUM_THREADS ?= 1
# The workflow profile (rerun-incomplete, show-failed-logs: a rule's error reaches the console). Snakemake
# finds workflow/profiles/default by itself only when the Snakefile sits in workflow/; ours is at the top.
SMK    := $(BIN)/snakemake --workflow-profile workflow/profiles/default

.PHONY: report test test-slow test-config lint dryrun bench timing clean-venv

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $(STAMP)

report: $(STAMP)
	$(SMK) --cores $(CORES) all

test: $(STAMP)
	$(BIN)/python -m pytest -q || [ $$? -eq 5 ]

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -m slow || [ $$? -eq 5 ]

test-config: $(STAMP)
	$(SMK) --snakefile Snakefile --directory .test --configfile .test/config.yaml --cores $(CORES) all

lint: $(STAMP)
	$(SMK) --lint
	$(SMK) -n all

bench: $(STAMP)
	$(BIN)/python -m sim.benchmarks.passive
	$(BIN)/python -m sim.benchmarks.active

# where the time of the last pipeline run went (per rule, from the Snakemake benchmark files)
timing: $(STAMP)
	$(BIN)/python -m analysis.pipeline_time benchmarks --cores $(CORES)

clean-venv:
	rm -rf $(VENV)
