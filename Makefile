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

# The tests on TEST_WORKERS processes (pytest-xdist; each test claims its own ROS domain), then
# those marked `alone` (judged on real-time timing) one at a time; the status is the first failure's.
TEST_WORKERS ?= 2
test: $(STAMP)
	status=0; \
	$(VPY) -m pytest -q -n $(TEST_WORKERS) --dist worksteal -m "not alone" test || status=1; \
	$(VPY) -m pytest -q -m alone test || status=1; \
	exit $$status

lint: $(STAMP)
	$(VENV)/bin/ruff check src test

typecheck: $(STAMP)
	$(VENV)/bin/mypy

clean:
	rm -rf $(VENV) build install log

bench: $(STAMP)
	$(VPY) -m gaze_control.tools.bench

# The fault-injection suite: every case, its table written into the README, in one go under the
# machine's real-time lock (it waits for another holder; run it as `make faults`, not under that
# lock already). The real-time recorder tests and the suite both run whatever fails; the exit
# status is the first failure's.
RT_LOCK ?= /tmp/gaze_rt_run.lock
faults: $(STAMP)
	flock $(RT_LOCK) sh -c 'status=0; \
	  GAZE_REALTIME_TESTS=1 $(VPY) -m pytest -q test/integration/test_fault_recording.py \
	    test/integration/test_fault_recording_ends.py || status=1; \
	  $(VPY) -m gaze_control.tools.faults --readme README.md || status=1; \
	  exit $$status'
