# Every target creates the virtual environment when it is missing and installs the project into it.
VENV ?= .venv
PY := $(VENV)/bin/python
SEED ?= 7

.PHONY: run test test-all benchmarks clean

$(VENV)/.installed: pyproject.toml
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]'
	touch $@

run: $(VENV)/.installed
	$(PY) -m sim.homes --seed $(SEED) --png outputs/home_$(SEED).png

test: $(VENV)/.installed
	$(PY) -m pytest -q

test-all: $(VENV)/.installed
	$(PY) -m pytest -q -m ''

benchmarks: $(VENV)/.installed
	$(PY) benchmarks/homes.py --seeds 500

clean:
	rm -rf $(VENV) outputs
