# The README's two commands: `make demo` and `make test`. Each creates .venv/ when it is missing.
# `make lint` and `make typecheck` (config in pyproject.toml) run in CI before the tests.
PYTHON ?= python3.11
VENV := .venv
VPY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
PACKAGES := src/gaze_msgs_py src/gaze_sim src/gaze_control

# Discovery stays on this machine unless the caller chose otherwise.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

.PHONY: demo test lint typecheck bench faults clean

$(STAMP): requirements.txt $(foreach p,$(PACKAGES),$(p)/setup.py)
	test -x $(VPY) || $(PYTHON) -m venv $(VENV)
	$(VPY) -m pip install --quiet -r requirements.txt
	$(VPY) -m pip install --quiet --no-deps $(foreach p,$(PACKAGES),-e $(p))
	touch $(STAMP)

demo: $(STAMP)
	$(VPY) -m gaze_control.tools.demo

test: $(STAMP)
	$(VPY) -m pytest -q test

lint: $(STAMP)
	$(VENV)/bin/ruff check src test

typecheck: $(STAMP)
	$(VENV)/bin/mypy

clean:
	rm -rf $(VENV) build install log

bench: $(STAMP)
	$(VPY) -m gaze_control.tools.bench

# The fault-injection suite: every case, its table written into the README.
faults: $(STAMP)
	GAZE_REALTIME_TESTS=1 $(VPY) -m pytest -q test/integration/test_fault_recording.py
	$(VPY) -m gaze_control.tools.faults --readme README.md
