# Two commands for a newcomer on a fresh machine (see README.md):
#   make demo   - set up, then fly the seed's mission in software-in-the-loop (no ROS)
#   make test   - set up, lint, type-check and run the test suite
# make test-pinned runs the suite again against Ubuntu 24.04's numpy 1.26 / scipy 1.11.

PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
# A Python 3.12 that runs (a pyenv shim may exist without the version being active), else python3.
PINNED_PYTHON ?= $(shell for p in python3.12 $$HOME/.pyenv/versions/3.12*/bin/python3.12 /usr/bin/python3.12; do \
	$$p -c 'import sys' >/dev/null 2>&1 && { echo $$p; break; }; done)
ifeq ($(strip $(PINNED_PYTHON)),)
PINNED_PYTHON := python3
endif
PINNED_VENV ?= .venv-pinned
PINNED_PY := $(PINNED_VENV)/bin/python
DEMO_OUT ?= out/seed

.PHONY: setup demo test lint typecheck pytest test-pinned bench clean

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[all,dev]'
	touch $@

setup: $(VENV)/.installed

demo: $(VENV)/.installed
	$(VENV)/bin/quadsafe demo seed_5m --out $(DEMO_OUT) --force

lint: $(VENV)/.installed
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

typecheck: $(VENV)/.installed
	$(VENV)/bin/mypy quadsafe_ros planner_node sim_node controller_node monitor_node mocap_bridge crazyflie_link benchmarks tests/test_layers.py

pytest: $(VENV)/.installed
	$(PY) -m pytest -q

test: lint typecheck pytest

$(PINNED_VENV)/.installed: pyproject.toml
	$(PINNED_PYTHON) -m venv $(PINNED_VENV)
	$(PINNED_PY) -m pip install -q --upgrade pip
	$(PINNED_PY) -m pip install -q 'numpy==1.26.4' 'scipy==1.11.4'
	# No [hardware]: cflib >= 0.1.28 cannot be installed beside numpy 1.26 / scipy 1.11 (its tests skip here).
	$(PINNED_PY) -m pip install -q -e '.[dds,plot,dev]' 'numpy==1.26.4' 'scipy==1.11.4'
	touch $@

test-pinned: $(PINNED_VENV)/.installed
	$(PINNED_PY) -c 'import numpy, scipy, sys; print("pinned env:", sys.version.split()[0], "numpy", numpy.__version__, "scipy", scipy.__version__)'
	$(PINNED_PY) -m pytest -q

bench: $(VENV)/.installed
	$(PY) -m pip install -q -e '.[bench]'
	$(PY) -m benchmarks

clean:
	rm -rf $(VENV) $(PINNED_VENV) out
