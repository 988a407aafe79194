# Two commands do all set-up on a fresh clone (only python3 with venv/pip needed):
#   make demo   - create .venv, install payload_id with its extras, run the demo
#   make test   - create .venv, install, run the whole test suite
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test test-humble test-jazzy test-newest test-stack test-humble-bare bench venv clean

venv: $(STAMP)

$(STAMP): setup.py setup.cfg
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dds,bag,plot,test]'
	touch $(STAMP)

# simulator + identifier as two processes over loopback DDS (~10 s); options: make demo
# DEMO_ARGS="--compare paper" (the paper's own method beside), see payload-id demo --help
DEMO_ARGS ?=
demo: $(STAMP)
	$(PY) -m payload_id.cli demo $(DEMO_ARGS)

test: $(STAMP)
	$(PY) -m pytest -q test

# the whole suite on a ROS 2 distribution's Python and numerical stack, in its own venv:
#   make test-humble  Python 3.10, numpy 1.21.5, scipy 1.8.0, matplotlib 3.5.3 (.ci/humble-constraints.txt)
#   make test-jazzy   Python 3.12, numpy 1.26.4, scipy 1.11.4, matplotlib 3.8.0 (.ci/jazzy-constraints.txt)
# and on the newest ones: make test-newest (Python 3.13, the newest releases the registry has)
HUMBLE_PYTHON ?= python3.10
JAZZY_PYTHON ?= python3.12
NEWEST_PYTHON ?= python3.13
test-humble:
	$(MAKE) test-stack STACK=humble STACK_PYTHON=$(HUMBLE_PYTHON)
test-jazzy:
	$(MAKE) test-stack STACK=jazzy STACK_PYTHON=$(JAZZY_PYTHON)
test-newest:
	$(MAKE) test-stack STACK=newest STACK_PYTHON=$(NEWEST_PYTHON)
test-stack:
	$(if $(filter humble jazzy newest,$(STACK)),,$(error STACK must be humble, jazzy or newest))
	$(STACK_PYTHON) -m venv --clear .venv-$(STACK)
	.venv-$(STACK)/bin/python -m pip install --quiet --upgrade pip
	.venv-$(STACK)/bin/python -m pip install --quiet -c .ci/$(STACK)-constraints.txt -e '.[dds,bag,plot,test]'
	.venv-$(STACK)/bin/python -m pytest -q test

# the suite as `colcon test` runs it on Humble: package.xml's Python dependencies only (no
# extras), Humble's numpy / scipy and Ubuntu 22.04's pytest 6.2.5; the tests that need an extra
# skip, each naming it (test/optional.py), and the rest must pass
test-humble-bare:
	$(HUMBLE_PYTHON) -m venv --clear .venv-humble-bare
	.venv-humble-bare/bin/python -m pip install --quiet --upgrade pip
	.venv-humble-bare/bin/python -m pip install --quiet -c .ci/humble-constraints.txt -e . 'pytest==6.2.5'
	.venv-humble-bare/bin/python -m pytest -q test

bench: $(STAMP)
	$(PY) -m pip install --quiet -e '.[bench]'
	$(PY) -m payload_id.cli bench

clean:
	rm -rf $(VENV) .venv-* build install log *.egg-info
