# Every target creates .venv/ when it is missing and installs the project into it, exactly as
# locked: requirements-dev.lock (runtime + dev + bench) here and in CI, requirements.lock (runtime)
# in the Docker image. pyproject.toml keeps the ranges; `make lock` re-resolves them into the
# locks (after changing dependencies in pyproject.toml; README "Dependencies and the lock").
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
LOCK := requirements.lock
DEV_LOCK := requirements-dev.lock
EXTRAS := dev bench
UV := $(BIN)/uv
# One resolution for every platform and Python >= 3.11 (the image may use another Python).
COMPILE = $(UV) pip compile --quiet --universal --python-version 3.11 --generate-hashes \
	--custom-compile-command "make lock" $(if $(UPGRADE),--upgrade) pyproject.toml

.PHONY: setup loadgen lock test bench demo docs lint docker-check clean

# Strict: only what the lock lists, with its hashes; check_install then fails, naming it, when
# pyproject.toml requires something the lock lacks (run `make lock`).
$(STAMP): pyproject.toml $(DEV_LOCK)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet --require-hashes --no-deps -r $(DEV_LOCK)
	$(BIN)/python -m pip install --quiet --no-deps -e .
	$(BIN)/python scripts/check_install.py $(EXTRAS)
	$(BIN)/python -m pip check
	$(BIN)/python -m service.warmup  # numba's cache: the CLI's first plan loads, not compiles
	touch $(STAMP)

setup: $(STAMP) loadgen
	@echo "fusionnav is installed in $(VENV)/: run '. $(VENV)/bin/activate' to put fusionnav on PATH (or call $(BIN)/fusionnav)"

# bench http's compiled HTTP load generator (Debian package hey): installed with apt when run as
# root, else the command to run; the bench skips its rows with a message while it is missing
# (a failed install does not fail the setup).
loadgen:
	@command -v hey >/dev/null || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    apt-get install -y -q hey || { apt-get update -q && apt-get install -y -q hey; } \
	      || echo "could not install hey: bench http skips its load-generator rows"; \
	  else echo "bench http needs the load generator hey: sudo apt-get install hey"; fi; }

# Resolve pyproject.toml's ranges, keeping the versions already locked where they still fit
# (`make lock UPGRADE=1`: the newest releases instead): the runtime lock first, then
# the dev lock constrained to it (the image and CI get the same versions of what they share).
lock:
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	test -x $(UV) || $(BIN)/python -m pip install --quiet 'uv>=0.9,<1'
	$(COMPILE) -o $(LOCK)
	$(COMPILE) $(addprefix --extra ,$(EXTRAS)) -c $(LOCK) -o $(DEV_LOCK)
	rm -f $(STAMP)

# The generated parts of the docs (docs/errors.md's error table from schemas.ErrorCode, the key
# and field tables of docs/robots.md from link/messages.py and the wire models).
docs: $(STAMP)
	$(BIN)/python scripts/docs.py

test: $(STAMP)
	$(BIN)/ruff check schemas link service client tests bench scripts
	$(BIN)/mypy  # [tool.mypy] in pyproject.toml; incremental, cached in .mypy_cache/
	$(BIN)/hadolint Dockerfile
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/python -m bench

demo: $(STAMP)
	$(BIN)/python -m service.demo

docker-check: $(STAMP)
	bash scripts/docker-check.sh

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache build dist *.egg-info
