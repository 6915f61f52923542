# The two commands: `make demo` (the main job) and `make test`. Both create .venv on first use.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.rover_control-installed

.PHONY: demo test test-loaded bench venv clean

$(STAMP): requirements.txt setup.py setup.cfg package.xml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	@echo "installing dependencies into $(VENV) (first run takes a minute or two)"
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.txt
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	@touch $@

venv: $(STAMP)

demo: $(STAMP)
	$(PY) -m rover_control.tools.demo

# Two phases (markers in pytest.ini): on two workers (pytest-xdist), the `realtime` tests on
# one and the rest on the other as a background process (SCHED_IDLE, test/conftest.py); then
# the `exclusive` ones alone. Both phases always run; the target fails if either did.
TEST_RUN = $(PY) -m pytest -n 2 --dist loadgroup -m 'not exclusive'; a=$$?; \
	$(PY) -m pytest -m exclusive; b=$$?; test $$a -eq 0 -a $$b -eq 0

test: $(STAMP)
	@$(TEST_RUN)

# The suite with two CPU-bound processes beside it (a busy 2-core machine); they are stopped
# by PID when it ends, pass or fail.
test-loaded: $(STAMP)
	@pids=""; for i in 1 2; do $(PY) -c 'while True: pass' & pids="$$pids $$!"; done; \
	trap 'kill $$pids' EXIT; echo "two CPU-bound processes beside the suite: pids$$pids"; \
	$(TEST_RUN)

bench: $(STAMP)
	$(PY) -m rover_control.tools.bench all

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
