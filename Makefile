# Two entry points: `make run` (set up, then plan the default bundled workpiece)
# and `make test` (set up, then run the test suite). A second run skips what is installed.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.vpdrake-installed
SYSTEM_PACKAGES := libusb-1.0-0 libegl1 libgl1 libgomp1 chromium
MAIN_JOB ?= plan

.PHONY: run test

run: $(STAMP)
	$(VENV)/bin/vpdrake $(MAIN_JOB)

test: $(STAMP)
	$(PY) -m pytest -q -n 2 --dist loadfile

$(STAMP): pyproject.toml
	@missing=$$(for p in $(SYSTEM_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing; \
	  else \
	    echo "vpdrake needs system packages; run: sudo apt-get install -y $$missing"; exit 1; \
	  fi; \
	fi
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e ".[all,test]"
	touch $(STAMP)
