# Two entry points (see README): `make serve` and `make test`. Each sets up what it needs on a
# fresh Debian machine and skips what is already done (stamps live inside .venv).
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip
APT_RUNTIME := libusb-1.0-0 libgomp1
APT_TEST := chromium
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
HOST ?= 127.0.0.1
PORT ?= 8080
PYTEST_ARGS ?=

.PHONY: setup setup-test serve test docs-shots lint bench clean

$(VENV)/.stamp-apt-runtime:
	@missing=""; for p in $(APT_RUNTIME); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then $(SUDO) apt-get update -qq && $(SUDO) apt-get install -y -qq $$missing; fi
	@mkdir -p $(VENV) && touch $@

$(VENV)/.stamp-apt-test: $(VENV)/.stamp-apt-runtime
	@missing=""; for p in $(APT_TEST); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then $(SUDO) apt-get update -qq && $(SUDO) apt-get install -y -qq $$missing; fi
	@touch $@

$(VENV)/bin/python:
	python3 -m venv $(VENV)

# torch first: the pinned CPU build lies on local disk; an open range would pull a CUDA build.
$(VENV)/.stamp-torch: | $(VENV)/bin/python
	$(PIP) install -q --upgrade pip
	$(PIP) install -q torch==2.13.0
	@touch $@

$(VENV)/.stamp-install: pyproject.toml $(VENV)/.stamp-torch $(VENV)/.stamp-apt-runtime
	$(PIP) install -q -e .
	@touch $@

$(VENV)/.stamp-dev: pyproject.toml $(VENV)/.stamp-install $(VENV)/.stamp-apt-test
	$(PIP) install -q -e '.[dev]'
	@touch $@

setup: $(VENV)/.stamp-install
setup-test: $(VENV)/.stamp-dev

serve: setup
	$(VENV)/bin/cmacf-viz serve --host $(HOST) --port $(PORT)

test: setup-test
	$(VENV)/bin/python -m pytest -q -ra $(PYTEST_ARGS)

# The docs' screenshots come from the browser tests: `make test` writes them to a temporary folder
# (the tree stays clean); this target runs the same tests with docs/img/ as their folder.
docs-shots: setup-test
	CMACF_DOCS_SHOTS=1 $(VENV)/bin/python -m pytest -q -ra -m browser $(PYTEST_ARGS)

lint: setup-test
	$(VENV)/bin/ruff check cmacf_viz tests bench

bench: setup
	@for b in bench/bench_*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

clean:
	rm -rf $(VENV) build *.egg-info
