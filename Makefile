# fog_drift_compensator — the two README commands: `make demo` and `make test`.
# Both create .venv (Python 3.12: the ROS 2 Jazzy wheels are cp312 only) and install
# everything they need; nothing has to be installed by hand first.

SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# DDS discovery stays on loopback; each make run gets its own domain (tests override per test).
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_DOMAIN_ID ?= 42
export MPLBACKEND := Agg

PYTHON312 := $(shell for p in python3.12 $$HOME/.pyenv/versions/3.12*/bin/python3.12 /root/.pyenv/versions/3.12*/bin/python3.12 /usr/bin/python3.12 /usr/local/bin/python3.12; do \
  if command -v $$p >/dev/null 2>&1 && $$p -c 'import sys; sys.exit(sys.version_info[:2] != (3, 12))' 2>/dev/null; then echo $$p; break; fi; done)

.PHONY: all venv demo test soak bench lint clean

all: test

$(STAMP): pyproject.toml
	@if [ -z "$(PYTHON312)" ]; then \
	  echo "error: Python 3.12 not found (ROS 2 Jazzy wheels are cp312). Install it, e.g. 'pyenv install 3.12' or 'apt-get install python3.12-venv'." >&2; exit 1; fi
	@[ -x $(PY) ] || $(PYTHON312) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[ros,dev]'
	@touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/fogdc demo

# Fast suite (no `slow`); pytest exit code 5 (no tests collected) is a failure.
test: $(STAMP)
	$(PY) -m pytest -m 'not slow' -p no:cacheprovider -q; rc=$$?; \
	  if [ $$rc -eq 5 ]; then echo 'error: no tests were collected' >&2; exit 1; fi; exit $$rc

soak: $(STAMP)
	$(PY) -m pytest -m slow -p no:cacheprovider -q; rc=$$?; \
	  if [ $$rc -eq 5 ]; then echo 'error: no tests were collected' >&2; exit 1; fi; exit $$rc

bench: $(STAMP)
	$(PY) benchmarks/kernel.py

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks
	$(VENV)/bin/mypy  # the files listed in pyproject.toml [tool.mypy]

clean:
	rm -rf $(VENV) build ros_ws/build ros_ws/install ros_ws/log
