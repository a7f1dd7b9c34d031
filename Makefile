# All targets use a local virtual environment in .venv, created here from $(PYTHON) (Python 3.11).
SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := test

PYTHON ?= python3
VENV := .venv
VPY := $(VENV)/bin/python
STAMP := $(VENV)/.stamp
INSTALLED := $(VENV)/.installed
# What a regular install of the project copies into the venv: a change to any of them reinstalls it.
SOURCES := pyproject.toml package.xml $(wildcard resource/* exo_nodes/launchers/*) \
	$(shell find exo_core exo_nodes exo_cli -name __pycache__ -prune -o -type f \( -name '*.py' -o -name '*.yaml' \) -print)
PIP := $(VPY) -m pip

export PIP_DISABLE_PIP_VERSION_CHECK := 1
export PIP_ROOT_USER_ACTION := ignore
# rclpy.init() needs a logging directory, taken from HOME (or ROS_HOME / ROS_LOG_DIR).
ifeq ($(strip $(HOME)),)
HOME := $(CURDIR)/$(VENV)/home
endif
export HOME

# Exit 1 unless the given interpreter is CPython 3.11.
IS_PY311 = $(1) -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null

.PHONY: venv demo test quick lint

# Full dependency install: only when pyproject.toml changed (or the venv is new).
$(STAMP): pyproject.toml
	@$(call IS_PY311,$(PYTHON)) || { \
	  echo "error: '$(PYTHON)' is not Python 3.11 ($$($(PYTHON) --version 2>&1 || true))." \
	       "Run with PYTHON=/path/to/python3.11." >&2; exit 1; }
	@test -x $(VPY) || { echo "creating $(VENV) with $$($(PYTHON) --version)"; $(PYTHON) -m venv $(VENV); }
	@$(call IS_PY311,$(VPY)) || { \
	  echo "error: $(VENV) is not a Python 3.11 venv; remove it (rm -rf $(VENV)) and retry." >&2; exit 1; }
	@echo "installing dependencies into $(VENV) (pip install '.[test]')"
	$(PIP) install -q --upgrade pip setuptools wheel
	$(PIP) install -q ".[test]"
	@touch $@

# Regular (non-editable) reinstall of the project itself when its files changed, so the venv matches the
# tree; then the Numba cache of the installed copy (exo warmup: ~40 s on a fresh install, again for the
# kernels of an edited kernel module, ~1 s otherwise), so `exo solve` and `exo launch` start warm.
# Nothing to do when nothing changed.
$(INSTALLED): $(STAMP) $(SOURCES)
	@rm -rf build
	@echo "installing the project into $(VENV), then compiling its Numba kernels (exo warmup)"
	@$(PIP) install -q --no-deps --no-build-isolation --force-reinstall .
	$(VENV)/bin/exo warmup
	@touch $@

venv: $(INSTALLED)

# The realistic devices first (they fall: the paper's impulsive double support admits no brake delay,
# docs/devices.md), then the same graph with ideal devices, where the predictive policy walks the plan.
demo: venv
	@echo "== 200 Hz insoles and electromagnetic brakes (docs/devices.md): the walker falls =="
	-$(VENV)/bin/exo launch --steps 10 --sensors insole-200 --brakes em-brake --policy predictive
	@echo "== ideal sensors and brakes, the same predictive policy =="
	$(VENV)/bin/exo launch --steps 10 --policy predictive

# The tests import the source tree, which has a Numba cache of its own: warm it first (~1 s when warm).
test: venv
	@$(VPY) -m exo_cli.main warmup
	$(VPY) -m pytest

# The library's tests without the slow ones (tests/core -m 'not slow': no DDS, no node processes), for a
# quick local run; `make test` runs everything.
quick: venv
	@$(VPY) -m exo_cli.main warmup
	$(VPY) -m pytest tests/core -m 'not slow'

lint: venv
	@rc=0; \
	$(VENV)/bin/ruff check exo_core exo_cli exo_nodes tests bench || rc=1; \
	$(VENV)/bin/mypy exo_core || rc=1; \
	exit $$rc
