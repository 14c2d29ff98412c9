# The Python client's checks. Run from anywhere: `make -C clients/python test`.
# Needs only python3 (with venv and pip) and, unless SKYHOLD_BIN names a
# server binary, cargo to build the project's server.

CLIENT := $(abspath $(dir $(lastword $(MAKEFILE_LIST))))
REPO := $(abspath $(CLIENT)/../..)
VENV ?= $(REPO)/.venv
PYTHON := $(VENV)/bin/python
PYTEST_ARGS ?=

.PHONY: test venv deps stubs check-stubs unit compliance cluster server lint sweep sweep-test

# The cluster tests need nginx and run apart (`cluster`, `make test-cluster`).
test: deps check-stubs server
	cd $(CLIENT) && $(PYTHON) -m pytest tests --ignore=tests/cluster -ra $(PYTEST_ARGS)

$(PYTHON):
	python3 -m venv $(VENV)

venv: $(PYTHON)

# pip reinstalls a local directory every time, so the tests see the current source.
deps: $(PYTHON)
	$(PYTHON) -m pip install --quiet -r $(CLIENT)/requirements-dev.txt
	@if [ -f $(CLIENT)/examples/requirements.txt ]; then \
		$(PYTHON) -m pip install --quiet -r $(CLIENT)/examples/requirements.txt; fi
	$(PYTHON) -m pip install --quiet $(CLIENT)

# Regenerate the shipped stubs after a change in proto/.
stubs: deps
	$(PYTHON) $(CLIENT)/scripts/generate.py

check-stubs: deps
	$(PYTHON) $(CLIENT)/scripts/generate.py --check

# The server the tests start (skipped when SKYHOLD_BIN or SKYHOLD_ADDRESS is set).
server:
	@if [ -z "$$SKYHOLD_BIN" ] && [ -z "$$SKYHOLD_ADDRESS" ]; then \
		cd $(REPO) && cargo build --release; fi

unit: deps
	cd $(CLIENT) && $(PYTHON) -m pytest tests/unit -ra $(PYTEST_ARGS)

compliance: deps server
	cd $(CLIENT) && $(PYTHON) -m pytest tests/compliance -ra $(PYTEST_ARGS)

# Three replicas behind nginx (tests/cluster/; needs nginx). -s shows the
# outage pauses it measures.
cluster: deps server
	cd $(CLIENT) && $(PYTHON) -m pytest tests/cluster -ra -s $(PYTEST_ARGS)

# Lint and strictly type-check the package source; the settings, and the
# generated stubs ruff leaves out, are in pyproject.toml.
lint: deps
	cd $(CLIENT) && $(PYTHON) -m ruff check src
	cd $(CLIENT) && $(PYTHON) -m mypy src

# Every JSBSim model of the wheel and the MuJoCo Aerosonde in the acceptance
# scenario (docs/closed_loops.md, "Every JSBSim model"): prints the table and
# writes it with every result to $(SWEEP_OUT). About 15 min on 2 cores.
SWEEP_OUT ?= $(REPO)/target/sweep
sweep: deps server
	mkdir -p $(SWEEP_OUT)
	cd $(REPO) && $(PYTHON) $(CLIENT)/examples/jsbsim_sweep.py \
		--json $(SWEEP_OUT)/sweep.json --markdown $(SWEEP_OUT)/sweep.md 2>$(SWEEP_OUT)/jsbsim.log

# The same as the test of every model (CI flies a subset, see tests/test_jsbsim_sweep.py).
sweep-test: deps server
	cd $(CLIENT) && SKYHOLD_FULL_SWEEP=1 $(PYTHON) -m pytest tests/test_jsbsim_sweep.py -ra $(PYTEST_ARGS)
