# The two commands of the README: `make demo` (the main job) and `make test` (the tests).
# Each creates the virtual environment and installs everything on first use.
VENV ?= .venv
PYTHON ?= python3
OUT ?= out
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# The real ros2 CLI and launch (upstream Jazzy), as an offline bundle beside the project: the
# tests of the ROS user's paths use it (test/ros2_tools.py); without it they fail, saying so.
# make demo takes composition_interfaces from it (not on PyPI) for its graph's containers;
# without it the demo runs one set of processes per graph run, saying so.
ROS2TOOLS ?= $(wildcard ../shared/ros2tools/install.sh)
ROS2TOOLS_ENV := $(if $(ROS2TOOLS),$(abspath $(VENV))/ros2tools.env)

.PHONY: demo test test-fast test-tier bench bench-graph bench-bag bench-batch bench-flood \
	bench-identify bench-hosts bench-session lint clean

# test/mcap_js: Foxglove's MCAP and CDR readers under Node, an independent reader of the bags
# (npm ci from its lock file; without npm the tests that use it fail, saying so).
$(STAMP): requirements.txt requirements-test.txt setup.py test/mcap_js/package-lock.json
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet -r requirements-test.txt
	$(PY) -m pip install --quiet --no-deps -e .
	if command -v npm > /dev/null; then \
	  npm ci --prefix test/mcap_js --no-audit --no-fund --loglevel=error; fi
	touch $(STAMP)

demo: $(STAMP) $(ROS2TOOLS_ENV)
	$(VENV)/bin/furuta-ros experiment paper --graph lockstep realtime --out $(OUT)/paper
	$(VENV)/bin/furuta-ros experiment swingup --out $(OUT)/swingup
	$(VENV)/bin/furuta-ros experiment qube --out $(OUT)/qube
	$(VENV)/bin/furuta-ros experiment robustness --out $(OUT)/robustness

$(abspath $(VENV))/ros2tools.env: $(STAMP) $(ROS2TOOLS)
	bash $(ROS2TOOLS) $(VENV)

# Every tier (what CI runs). The tiers (test/conftest.py, setup.cfg): unit, simulation, graph,
# realtime, package; `make test-fast` is the unit tier (under a minute), `make test-tier
# TIER=graph` one. Two phases: the tests that may share the CPU, on TEST_WORKERS pytest-xdist
# workers (auto: one per CPU), then the realtime tier and the tests marked alone, one at a
# time; the exit status is the first failing phase's.
TEST_WORKERS ?= auto
test: $(STAMP) $(ROS2TOOLS_ENV)
	status=0; \
	FURUTA_ROS2_ENV=$(ROS2TOOLS_ENV) $(PY) -m pytest -q --durations=15 -n $(TEST_WORKERS) --dist loadgroup \
	  --phase shared test || status=$$?; \
	FURUTA_ROS2_ENV=$(ROS2TOOLS_ENV) $(PY) -m pytest -q --durations=15 --phase alone test \
	  || { code=$$?; [ $$status -ne 0 ] || status=$$code; }; \
	exit $$status

test-fast: $(STAMP)
	$(PY) -m pytest -q --tier unit test

test-tier: $(STAMP) $(ROS2TOOLS_ENV)
	FURUTA_ROS2_ENV=$(ROS2TOOLS_ENV) $(PY) -m pytest -q --tier $(TIER) test

bench: $(STAMP)
	$(PY) bench/bench_sim.py

bench-graph: $(STAMP)
	$(PY) bench/bench_graph.py --seconds 10 --steps 5000 --repeats 3

bench-hosts: $(STAMP)
	$(PY) bench/bench_hosts.py --seconds 10 --steps 5000

bench-session: $(STAMP)
	$(PY) bench/bench_session.py --seconds 10 --repeats 3

bench-bag: $(STAMP)
	$(PY) bench/bench_bag.py

bench-batch: $(STAMP)
	$(PY) bench/bench_batch.py

bench-identify: $(STAMP)
	$(PY) bench/bench_identify.py

bench-flood: $(STAMP)
	$(PY) bench/bench_flood.py

lint: $(STAMP)
	$(PY) -m pytest -q test/test_lint.py

clean:
	rm -rf $(VENV) $(OUT) build *.egg-info
