# Set-up is two commands: `make demo` and `make test`. Each creates .venv when missing and
# installs the project into it (again only when pyproject.toml changed).
SHELL  := /bin/bash
.SHELLFLAGS := -eo pipefail -c
PYTHON ?= python3
VENV   ?= .venv
PY      = $(VENV)/bin/python
STAMP   = $(VENV)/.installed
export JUPYTER_PLATFORM_DIRS ?= 1

.PHONY: demo test verify bench reproduce lint clean

$(STAMP): pyproject.toml setup.py inference/kernels/sis_step.c
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -e ".[dev]" 2>&1 | { grep -v "is ignored: it is neither a file nor a directory" || true; }
	$(PY) -c "import models, inference, robots, pgm_snake, torch, pyro, mujoco, networkx"
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/pgm-snake verify --failing --markdown runs/demo/derivations.md
	$(VENV)/bin/pgm-snake run --controller decbc --robot acm-r5 --scene peg-array --particles 300 --seed 2 --out runs/demo/decbc-peg-array
	@echo "plots and metrics: runs/demo/decbc-peg-array/ (top_view.png, joints.png, shape.png, factor_spread.png, metrics.json)"

test: $(STAMP)
	$(PY) -m pytest

verify: $(STAMP)
	$(VENV)/bin/pgm-snake verify

bench: $(STAMP)
	$(PY) bench/separation.py
	$(PY) bench/sim.py
	$(PY) bench/filters.py
	$(PY) bench/messages.py
	$(PY) bench/controllers.py
	$(PY) bench/jaw_i_faults.py
	$(PY) bench/derivation.py
	$(PY) bench/coach_step.py
	$(PY) bench/learned_densities.py

reproduce: $(STAMP)
	for e in table-4.2 table-5.1 fig-3.4 fig-8.2; do $(VENV)/bin/pgm-snake reproduce $$e --jobs 2 || exit 1; done
	$(VENV)/bin/pgm-snake reproduce table-6.1 --jobs 2

lint: $(STAMP)
	$(VENV)/bin/ruff check .

clean:
	rm -rf $(VENV) runs bench/results
