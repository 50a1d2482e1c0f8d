# Two commands on a fresh machine: `make reproduce` and `make test`.
VENV := .venv
PY := $(VENV)/bin/python
CORES ?= 2
CONFIG ?= config/paper.yaml

.PHONY: setup reproduce test test-fast lint bench clean

setup:
	@bash workflow/scripts/setup.sh

reproduce: setup
	$(VENV)/bin/snakemake --cores $(CORES) --configfile $(CONFIG) --workflow-profile workflow/profiles/default
	$(VENV)/bin/snakemake --cores 1 --configfile $(CONFIG) --report results/report.html

test: setup lint
	$(PY) -m pytest -q --durations=15 tests

lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

test-fast: setup
	$(PY) -m pytest -q -m "not slow" tests

bench: setup
	for f in benchmarks/bench_*.py; do echo "== $$f"; $(PY) $$f || exit 1; done

clean:
	rm -rf results .snakemake
