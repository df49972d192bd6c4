# m4m: the two commands of the README are `make demo` and `make test`; both set up first.
SHELL := /bin/bash
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.m4m-installed
PIP_VERSION := 26.3

ROS_STAMP := $(VENV)/.m4m-ros-installed

.PHONY: setup ros msgs demo test lint typecheck unit bench-ik bench-sim bench-cbs bench-paper clean

$(STAMP): pyproject.toml
	@test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install --quiet pip==$(PIP_VERSION)
	$(PY) -m pip install --quiet -e '.[dev]'
	@touch $(STAMP)

$(ROS_STAMP): requirements-ros.txt $(STAMP)
	$(PY) -m pip install --quiet -r requirements-ros.txt
	@touch $(ROS_STAMP)

ros: $(ROS_STAMP)

# Builds the m4m_msgs interfaces, and the subsets of tf2_msgs and control_msgs that PyPI lacks
# (third_party_msgs/), into the virtualenv (each a no-op when its sources are unchanged).
msgs: ros
	$(PY) m4m_msgs_py/build_interfaces.py --package third_party_msgs/tf2_msgs
	$(PY) m4m_msgs_py/build_interfaces.py --package third_party_msgs/control_msgs
	$(PY) m4m_msgs_py/build_interfaces.py

# The ament index layout (marker, lib/m4m_ros launchers, share/m4m_ros) so `ros2 run` finds us.
setup: msgs
	$(PY) -m m4m_ros.install_layout --prefix $(VENV)

demo: setup
	$(PY) -m m4m_ros.demo --out out/demo

lint: setup
	$(VENV)/bin/codespell
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

typecheck: setup
	$(VENV)/bin/mypy

unit: setup
	$(PY) -m pytest -n 2 --dist loadfile -q

test: lint typecheck unit

bench-ik: setup
	$(PY) -m m4m_core.cli.main bench-ik --out bench/results/ik.md

bench-sim: setup
	$(PY) -m m4m_core.cli.main bench-sim --coordinates reduced maximal --fast-forward off on --out bench/results/sim_speed.md

bench-cbs: setup
	$(PY) -m m4m_core.cli.main bench-cbs --level 15 --output bench/results/cbs_level3.md

# Table I at the paper's scale (about 13 h on 2 cores); resumes where the results file ends.
# bench/results/paper/ holds the runs made with the objects as multibodies; this target writes
# the series with the validator's default physics (rigid bodies) into bench/results/paper_rigid/.
bench-paper: setup
	$(PY) -m m4m_core.cli.main bench run --preset paper --workers 2 --results bench/results/paper_rigid/results.jsonl
	$(PY) -m m4m_core.cli.main bench summary bench/results/paper_rigid/results.jsonl --out bench/results/paper_rigid

clean:
	rm -rf build out .pytest_cache .mypy_cache .ruff_cache
