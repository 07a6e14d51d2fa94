# Quick start: `make demo` (node + pose player for ~20 s, writes wethair.rrd) and `make test`.
PYTHON ?= python3.11
VENV   ?= .venv
PY      = $(VENV)/bin/python
STAMP   = $(VENV)/.installed

# Isolate DDS traffic of tests and demos from anything else on the network.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export ROS_DOMAIN_ID ?= 42

.PHONY: venv test test-all demo bench bench-quick lint docs clean

venv: $(STAMP)

# Re-installs only when the package definition changes; otherwise a no-op.
$(STAMP): setup.py setup.cfg package.xml
	@command -v $(PYTHON) >/dev/null || { echo "needs $(PYTHON) on PATH"; exit 1; }
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[ros,test]'
	@touch $@

test: venv
	$(PY) -m pytest -q

test-all: venv
	$(PY) -m pytest -q -m ""

demo: venv
	$(PY) -m wethair_ros.tools.demo

bench: venv
	$(PY) -m wethair_ros.tools.bench

bench-quick: venv
	$(PY) -m wethair_ros.tools.bench --quick

lint: venv
	$(PY) -m flake8 wethair_ros test docs/scripts docs/experiments setup.py
	$(PY) -m pydocstyle wethair_ros docs/scripts docs/experiments setup.py

clean:
	rm -rf build install log *.egg-info wethair.rrd
