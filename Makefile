# pywinch: `make demo` and `make test` do all the set-up they need on a fresh Debian 12
# machine (system packages, the SUNDIALS build, the .venv with the package), then run.
# Re-running with everything in place only checks, in seconds.

SHELL := /bin/bash
.DEFAULT_GOAL := help

PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
SUNDIALS_DEBIAN_VERSION := 7.1.1+dfsg1-10
SUNDIALS_PREFIX ?= $(HOME)/.cache/pywinch/sundials-$(SUNDIALS_DEBIAN_VERSION)-release
SUNDIALS_STAMP := $(SUNDIALS_PREFIX)/.complete
INSTALL_STAMP := $(VENV)/.pywinch-installed
BUILD_INPUTS := pyproject.toml CMakeLists.txt dbc/winch.dbc tools/gen_codec_table.py tools/gen_contract.py \
                $(shell find cpp -type f 2>/dev/null)
PYTEST_ARGS ?=

.PHONY: help demo test test-host test-vcan lint setup system clean calibration sensitivity feature-calibration

help:
	@echo "make demo   - set up everything, then run the HIL demo on the embedded virtual bus"
	@echo "make test   - set up everything, then lint, type-check and run all tests (host + vcan VM)"
	@echo "make setup  - only the set-up (system packages, SUNDIALS, .venv)"
	@echo "make calibration - regenerate the shipped CUSUM calibration from healthy simulations"
	@echo "make sensitivity - regenerate the shipped fault sensitivity table from paired plant runs"
	@echo "make feature-calibration - regenerate the shipped bearing-feature calibration"

demo: setup
	$(VENV)/bin/pywinch demo

test: setup lint test-host test-vcan

# The shipped diagnosis calibration, from the healthy scenarios of pywinch/scenarios/calibration.
calibration: setup
	$(PY) tools/make_calibration.py

# The shipped fault sensitivity table, from paired healthy/faulted plant runs (~10 min).
sensitivity: setup
	$(PY) tools/make_sensitivity.py
# The shipped bearing-feature calibration (healthy floors, per-hypothesis ratio bounds).
feature-calibration: setup
	$(PY) tools/make_feature_calibration.py

lint: setup
	$(PY) -m ruff check pywinch tests tools benchmarks
	$(PY) -m ruff format --check pywinch tests benchmarks
	$(PY) -m mypy

test-host: setup
	$(PY) -m pytest -m "not vcan" $(PYTEST_ARGS)

# The SocketCAN tests, inside the VM (a missing VM is a failure, not a skip).
test-vcan: setup
	tools/vcan-vm --timeout 2400 -- $(abspath $(PY)) -m pytest -m vcan -p no:cacheprovider $(PYTEST_ARGS)

setup: system $(INSTALL_STAMP)

system:
	@tools/setup-system.sh

# Keyed by the version in its path; delete the prefix to force a rebuild.
$(SUNDIALS_STAMP):
	tools/build-sundials.sh $(SUNDIALS_PREFIX)

$(INSTALL_STAMP): $(SUNDIALS_STAMP) $(BUILD_INPUTS)
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q $$($(PYTHON) -c 'import tomllib; print(" ".join(tomllib.load(open("pyproject.toml", "rb"))["build-system"]["requires"]))')
	$(PY) -m pip install -q --no-build-isolation \
	  -Ccmake.define.SUNDIALS_ROOT=$(SUNDIALS_PREFIX) -e '.[test]'
	touch $@

clean:
	rm -rf build $(VENV) .pytest_cache .mypy_cache .ruff_cache
