# Set-up is two commands: `make demo` and `make test`. Each creates .venv when missing and
# installs the project into it (again only when pyproject.toml changed).
SHELL  := /bin/bash
.SHELLFLAGS := -eo pipefail -c
PYTHON ?= python3
VENV   ?= .venv
PY      = $(VENV)/bin/python
STAMP   = $(VENV)/.installed
export JUPYTER_PLATFORM_DIRS ?= 1

.PHONY: demo test verify bench lint clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -e ".[dev]" 2>&1 | { grep -v "is ignored: it is neither a file nor a directory" || true; }
	$(PY) -c "import models, inference, robots, pgm_snake, torch, pyro, mujoco, networkx"
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/pgm-snake verify --failing --markdown runs/demo/derivations.md
	$(VENV)/bin/pgm-snake simulate --robot acm-r5 --scene peg-array --seconds 20 --seed 0 --out runs/demo/peg-array

test: $(STAMP)
	$(PY) -m pytest

verify: $(STAMP)
	$(VENV)/bin/pgm-snake verify

bench: $(STAMP)
	$(PY) bench/separation.py
	$(PY) bench/sim.py

lint: $(STAMP)
	$(VENV)/bin/ruff check .

clean:
	rm -rf $(VENV) runs bench/results
