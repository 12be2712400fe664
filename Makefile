# Two commands on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test test-quick bench venv clean

$(STAMP): pyproject.toml setup.py teleop/sim_hw/_substep.c teleop/sim_hw/contact_models.c teleop/sim_hw/contact_models.h
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/teleop demo

test: $(STAMP)
	$(PY) -m pytest -q

test-quick: $(STAMP)  # everything but the tests marked slow
	$(PY) -m pytest -q -m "not slow"

bench: $(STAMP)
	$(VENV)/bin/teleop bench control

clean:
	rm -rf $(VENV) runs .pytest_cache
