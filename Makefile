# setup, demo, test, bench: each bootstraps .venv and the colcon workspace when missing or stale.
SHELL := /bin/bash
PYTHON ?= python3.11
VENV ?= $(CURDIR)/.venv
export VENV
STAMP := $(VENV)/.requirements-installed
BUILT := ros2_ws/install/.built
PKG_FILES := $(wildcard src/*/package.xml src/*/setup.py src/*/setup.cfg src/*/resource/*)
ENV := source scripts/env.sh &&

.PHONY: setup build demo test lint bench clean
setup: $(BUILT)

$(STAMP): requirements.txt
	@test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	$(VENV)/bin/python -m pip install --quiet -r requirements.txt
	@touch $@

$(BUILT): $(STAMP) $(PKG_FILES)
	$(ENV) scripts/build
	@touch $@

build: $(BUILT)

demo: $(BUILT)
	$(ENV) scripts/demo

test: $(BUILT)
	$(ENV) scripts/run_tests $(ARGS)

lint: $(STAMP)
	$(ENV) ruff check .

bench: $(BUILT)
	$(ENV) scripts/run_benchmarks $(ARGS)

clean:
	rm -rf ros2_ws/build ros2_ws/install ros2_ws/log
