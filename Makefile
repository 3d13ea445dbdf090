# Two commands set everything up on a fresh machine: `make demo` and `make test`.
# Both create and fill a local virtual environment (.venv) on first use, then compile the
# numeric kernels into numba's cache (again whenever the sources change), so that no command
# compiles on its first run.
SHELL  := /bin/bash
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
KERNELS := $(VENV)/.compiled
# MAVProxy, a ground station we did not write, in its own environment as its users install it
# (pip), for the interoperability tests (tests/test_mavproxy.py)
MAVPROXY_VENV := .venv-mavproxy
MAVPROXY := $(MAVPROXY_VENV)/bin/mavproxy.py
# Installs are pinned: requirements/lock.txt holds every package and version (uv, universal: one
# file for every platform and Python >= 3.11), refreshed by `make lock` from pyproject.toml and
# requirements/*.in. `make test-latest` runs the suite against the newest releases instead.
LOCK := requirements/lock.txt
MAVPROXY_LOCK := requirements/mavproxy.txt
# LOCKED=0 (make test-latest): install the newest releases that pyproject.toml admits
LOCKED ?= 1
UV_COMPILE = $(BIN)/uv pip compile --quiet --universal --python-version 3.11

.PHONY: demo demo-offline test test-day test-long test-fast test-nojit test-latest lock lint bench docker clean compile docs figures

$(STAMP): pyproject.toml $(LOCK)
	@$(PYTHON) -c 'import sys; sys.exit(sys.version_info < (3, 11))' 2>/dev/null || \
		{ echo "make: wpt needs Python >= 3.11 ($(PYTHON) is older or missing); run e.g. make PYTHON=python3.11"; exit 1; }
	@echo "make: setting up $(VENV) (first run only: about a minute of pip, then ~10 s compiling)"
	$(PYTHON) -m venv $(VENV)
	@# a line per package as a sign of life; the whole log is kept, and shown if pip fails
ifeq ($(LOCKED),1)
	@echo "make: installing the versions pinned in $(LOCK)"
	$(BIN)/pip install --quiet --progress-bar off "$$(grep -E '^pip==' $(LOCK))"
	$(BIN)/pip install --progress-bar off -r $(LOCK) 2>&1 | tee $(VENV)/pip.log | grep -E '^(Collecting|Successfully)'; \
		test $${PIPESTATUS[0]} -eq 0 || { echo "make: pip install failed (log: $(VENV)/pip.log)"; tail -20 $(VENV)/pip.log; exit 1; }
	$(BIN)/pip install --quiet --progress-bar off --no-deps --no-build-isolation -e . >> $(VENV)/pip.log 2>&1 || \
		{ echo "make: installing wpt failed (log: $(VENV)/pip.log)"; tail -20 $(VENV)/pip.log; exit 1; }
else
	@echo "make: installing the NEWEST releases pyproject.toml admits (not the lock)"
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --progress-bar off --upgrade -e '.[dev]' 2>&1 | tee $(VENV)/pip.log | grep -E '^(Collecting|Successfully)'; \
		test $${PIPESTATUS[0]} -eq 0 || { echo "make: pip install failed (log: $(VENV)/pip.log)"; tail -20 $(VENV)/pip.log; exit 1; }
	$(BIN)/pip freeze --exclude-editable > $(VENV)/installed.txt
	@echo "make: the newest releases are in $(VENV)/installed.txt (diff it against $(LOCK))"
endif
	$(BIN)/pip check
	touch $(STAMP)

# Refresh the lock after editing pyproject.toml's dependencies or requirements/*.in: newest
# versions that satisfy them. tests/test_lock.py checks that the lock still covers pyproject.toml.
lock: $(STAMP)
	$(UV_COMPILE) pyproject.toml requirements/build.in --extra dev -o $(LOCK)
	$(UV_COMPILE) requirements/mavproxy.in -o $(MAVPROXY_LOCK)
	@echo "make: $(LOCK) and $(MAVPROXY_LOCK) refreshed; run make test, then commit them"

# numba's kernel cache, refilled when a kernel's source changes. numba checks only a kernel's
# own file, so `wpt compile` (every warm-up) recompiles them all when any core source changed
# (wpt_service/cmdline/warmup.py, forget_stale_kernels).
$(KERNELS): $(STAMP) $(wildcard wpt_service/core/*.py) wpt_service/cmdline/warmup.py
	$(BIN)/wpt compile
	@touch $(KERNELS)

compile: $(KERNELS)

$(MAVPROXY): $(MAVPROXY_LOCK)
	@echo "make: installing MAVProxy into $(MAVPROXY_VENV) from $(MAVPROXY_LOCK) (first run only, ~30 s)"
	$(PYTHON) -m venv $(MAVPROXY_VENV)
	$(MAVPROXY_VENV)/bin/pip install --quiet --progress-bar off -r $(MAVPROXY_LOCK) \
		> $(MAVPROXY_VENV)/pip.log 2>&1 || { echo "make: MAVProxy install failed (log: $(MAVPROXY_VENV)/pip.log)"; tail -20 $(MAVPROXY_VENV)/pip.log; exit 1; }
	@touch $(MAVPROXY)

# the case study over UDP: wpt-sim and wpt run as two processes, in lockstep
demo: $(KERNELS)
	$(BIN)/python -m wpt_service.cli.demo

# the same mission in one process, no sockets
demo-offline: $(KERNELS)
	@mkdir -p out
	$(BIN)/wpt simulate missions/case_study.plan --disturbance 100,100,100,0,0,0 \
		--json out/case_study.json --plot out/case_study_offline.png

# the whole suite, as CI runs it: lint, types, the documentation site, the tests (unit and
# integration), the pure core once
# more as plain Python (NUMBA_DISABLE_JIT=1: the kernels' Python is what numba compiles)
# Foxglove's own WebSocket client and schemas (npm), the live viewer's referee
# (tests/test_foxglove_live.py); without npm that test skips and says why
NODE_REFEREE := tests/node/node_modules/.package-lock.json
$(NODE_REFEREE): tests/node/package-lock.json
	@if command -v npm > /dev/null; then \
		echo "make: installing Foxglove's WebSocket client into tests/node (npm ci, first run only)"; \
		npm ci --prefix tests/node --no-audit --no-fund > tests/node/npm.log 2>&1 || \
			{ echo "make: npm ci failed (log: tests/node/npm.log)"; tail -20 tests/node/npm.log; exit 1; }; \
	else echo "make: no npm here: tests/test_foxglove_live.py will skip (install Node.js and npm to run it)"; fi

test: $(KERNELS) $(MAVPROXY) $(NODE_REFEREE)
	$(MAKE) --no-print-directory lint
	$(MAKE) --no-print-directory docs
	WPT_LOCKED=$(LOCKED) $(BIN)/python -m pytest -q --durations=25 -m "not day and not long"
	$(MAKE) --no-print-directory test-nojit

# the whole suite against the newest releases of every dependency, in its own environment
# (.venv-latest), so that drift shows here before a lock refresh brings it to everyone
# the day-long lockstep flights (tests/test_day_at_sea.py: UDP and Zenoh), after make test in CI
test-day: $(KERNELS)
	WPT_LOCKED=$(LOCKED) $(BIN)/python -m pytest -q --durations=10 -m day

# the tests of minutes each (restarts in flight, ...): CI runs them after make test
test-long: $(KERNELS) $(MAVPROXY) $(NODE_REFEREE)
	WPT_LOCKED=$(LOCKED) $(BIN)/python -m pytest -q --durations=15 -m "long and not day"

test-latest:
	$(MAKE) --no-print-directory test VENV=.venv-latest LOCKED=0

# lint, format and static types, as make test runs them first
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

# the inner loop (under a minute): no processes, no sockets
test-fast: $(KERNELS)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q -m "not integration and not slow"

CORE_TESTS := tests/test_model.py tests/test_plant.py tests/test_controller.py tests/test_layers.py
test-nojit: $(STAMP)
	NUMBA_DISABLE_JIT=1 $(BIN)/python -m pytest -q -p no:cacheprovider $(CORE_TESTS)

# the container image (docker/build.sh: offline wheels, a bootstrapped base if needed)
docker: $(STAMP)
	PYTHON=$(BIN)/python docker/build.sh

# the documentation site (docs/, Sphinx with MyST Markdown; docs/conf.py) into out/docs, from
# scratch and strictly: a warning, a broken link or a page in no table of contents fails it.
# The CLI reference is generated from the argument parsers, the API from the docstrings.
DOCS_OUT := out/docs
docs: $(STAMP)
	rm -rf $(DOCS_OUT)
	$(BIN)/sphinx-build -q -E -n -W --keep-going -b html docs $(DOCS_OUT)
	$(BIN)/python docs/check_site.py $(DOCS_OUT)  # offline, no raw TeX, nothing escaped twice
	$(BIN)/python docs/check_browser.py $(DOCS_OUT)  # each page in Chromium at 1280 px
	@echo "make: the documentation site is $(DOCS_OUT)/index.html"

# the documentation's figures into docs/images/ (docs/figures.py): the Mermaid diagrams
# (docs/figures/*.mmd, Mermaid from npm) drawn in headless Chromium, the LOS geometry from the
# guidance itself, the robustness sweep's picture (a few minutes); committed, so that `make
# docs` needs neither npm nor a browser. tests/test_docs.py tells a figure older than its source.
FIGURES_NPM := docs/figures/node_modules/.package-lock.json
$(FIGURES_NPM): docs/figures/package-lock.json
	npm ci --prefix docs/figures --no-audit --no-fund > docs/figures/npm.log 2>&1 || \
		{ echo "make: npm ci failed (log: docs/figures/npm.log)"; tail -20 docs/figures/npm.log; exit 1; }
figures: $(KERNELS) $(FIGURES_NPM)
	$(BIN)/python docs/figures.py

# every benchmark, one after another (each prints its table and how long it took; the
# machine should be otherwise idle): python -m benchmarks NAME runs one, --help lists them
bench: $(KERNELS)
	@echo "make bench: every benchmark in turn, each timed; python -m benchmarks --help lists them"
	$(BIN)/python -m benchmarks

clean:
	rm -rf $(VENV) .venv-latest $(MAVPROXY_VENV) out .pytest_cache tests/node/node_modules
