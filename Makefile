# Two commands set everything up on a fresh machine: `make demo` and `make test`.
# Both create and fill a local virtual environment (.venv) on first use.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo demo-offline test lint bench docker clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

# the case study over UDP: wpt-sim and wpt run as two processes, in lockstep
demo: $(STAMP)
	$(BIN)/python -m wpt_service.demo

# the same mission in one process, no sockets
demo-offline: $(STAMP)
	$(BIN)/wpt simulate missions/case_study.plan --disturbance 100,100,100,0,0,0 \
		--json out/case_study.json --plot out/case_study_offline.png

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/python -m pytest -q

# the container image (docker/build.sh: offline wheels, a bootstrapped base if needed)
docker: $(STAMP)
	PYTHON=$(BIN)/python docker/build.sh

bench: $(STAMP)
	$(BIN)/python -m benchmarks

clean:
	rm -rf $(VENV) out .pytest_cache
