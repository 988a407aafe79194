# Two commands do all set-up on a fresh clone (only python3 with venv/pip needed):
#   make demo   - create .venv, install payload_id with its extras, run the demo
#   make test   - create .venv, install, run the whole test suite
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test test-humble bench venv clean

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

# the whole suite on ROS 2 Humble's Python and numerical stack (Python 3.10, numpy 1.21.5,
# scipy 1.8.0, matplotlib 3.5: .ci/humble-constraints.txt), in its own venv
HUMBLE_PYTHON ?= python3.10
HUMBLE_VENV ?= .venv-humble
test-humble:
	$(HUMBLE_PYTHON) -m venv $(HUMBLE_VENV)
	$(HUMBLE_VENV)/bin/python -m pip install --quiet --upgrade pip
	$(HUMBLE_VENV)/bin/python -m pip install --quiet -c .ci/humble-constraints.txt -e '.[dds,bag,plot,test]'
	$(HUMBLE_VENV)/bin/python -m pytest -q test

bench: $(STAMP)
	$(PY) -m pip install --quiet -e '.[bench]'
	$(PY) -m payload_id.cli bench

clean:
	rm -rf $(VENV) $(HUMBLE_VENV) build install log *.egg-info
