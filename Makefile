# minjerk_ros: `make demo` and `make test` work on a fresh machine (README).
#
# Everything is installed into .venv from the pinned requirements files; a stamp
# file makes re-runs fast. `make build` is a regular colcon build into
# build/ install/ log/, exactly what a user's ROS 2 workspace would do, and the
# demo runs the installed minjerk_node found through the ament index.

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
VENV_STAMP := $(VENV)/.minjerk-requirements.stamp
BUILD_STAMP := install/.minjerk-build.stamp
SOURCES := package.xml setup.py setup.cfg resource/minjerk_ros \
	$(wildcard config/*.yaml) $(wildcard minjerk_ros/*.py) $(wildcard minjerk_ros/*/*.py)
PYTEST_ARGS ?=

.PHONY: all venv build demo loop test bench lint clean

all: test

venv: $(VENV_STAMP)

$(VENV_STAMP): requirements.txt requirements-dev.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --disable-pip-version-check --quiet -r requirements-dev.txt
	touch $(VENV)/COLCON_IGNORE
	touch $@

build: $(BUILD_STAMP)

$(BUILD_STAMP): $(VENV_STAMP) $(SOURCES)
	$(BIN)/colcon build --paths . --event-handlers console_cohesion-
	touch $@

# The node plus a scripted client on the default config (config/minjerk.yaml).
demo: $(BUILD_STAMP)
	. install/setup.sh && $(BIN)/python -m minjerk_ros.tools.demo

# The closed loop: the node, two virtual admittance robots (fixed and adaptive damping),
# a recorder beside each, then out/loop/loop.png and the metrics of both trials.
loop: $(BUILD_STAMP)
	. install/setup.sh && $(BIN)/python -m minjerk_ros.tools.loop --output out/loop

# The whole suite; the tests build their own colcon workspace in a temporary directory.
# TEST_WORKERS pytest-xdist processes (one per core of the two the suite is sized for),
# a test file per worker at a time; each worker has a DDS domain of its own (conftest).
# pytest exit status 5 (no tests collected) fails like any other.
TEST_WORKERS ?= 2
test: $(VENV_STAMP)
	@status=0; $(BIN)/python -m pytest -n $(TEST_WORKERS) --dist loadfile $(PYTEST_ARGS) \
		|| status=$$?; \
	if [ $$status -eq 5 ]; then echo 'make test: pytest collected no tests' >&2; fi; \
	exit $$status

# Timing, never in `make test`: the planning and evaluation tables, then the 500 Hz
# burst beside a bare publisher (benchmarks/test_burst.py: real-time canaries and
# recorders, minutes; it uses the suite's fixtures). Figures go to BENCHMARKS.md.
bench: $(VENV_STAMP)
	$(BIN)/python benchmarks/bench_plan.py
	$(BIN)/python benchmarks/bench_eval.py
	PYTHONPATH=test $(BIN)/python -m pytest -p conftest -p no:cacheprovider -s benchmarks/test_burst.py

lint: $(VENV_STAMP)
	$(BIN)/python -m pytest -m linter $(PYTEST_ARGS)

clean:
	rm -rf build install log out .pytest_cache
