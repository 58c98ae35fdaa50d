# Every target creates the virtual environment when it is missing and installs the project into it.
VENV ?= .venv
PY := $(VENV)/bin/python
SEED ?= 7

.PHONY: run demo lint test test-all benchmarks data checkpoints results clean

EGL_PACKAGES := libegl1 libegl-mesa0 libgl1-mesa-dri
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

$(VENV)/.installed: pyproject.toml constraints.txt
	@# MuJoCo's offscreen EGL rendering (Mesa's llvmpipe without a GPU): Debian packages, installed when missing
	@if command -v dpkg >/dev/null && ! dpkg -s $(EGL_PACKAGES) >/dev/null 2>&1; then \
	  echo "installing $(EGL_PACKAGES)"; \
	  $(SUDO) apt-get update -qq && $(SUDO) apt-get install -y -qq $(EGL_PACKAGES); fi
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	@# constraints.txt: the exact versions the results are measured with (pyproject.toml has the ranges)
	$(PY) -m pip install -q -c constraints.txt -e '.[dev,cluster]'
	@# numba compiles data generation's placement loop once and caches it beside the source (sim/__pycache__)
	$(PY) -c "import sim.placement_kernel"
	touch $@

# The main job: ObjNav on habit 2 with the shipped FlowMaps checkpoint (625 episodes, MCAP logs).
run: $(VENV)/.installed
	$(PY) eval/objnav.py --habit 2 --method flowmaps

# The homes demo: a labelled plan of one procedural home beside MuJoCo's offscreen render.
demo: $(VENV)/.installed
	$(PY) -m sim.homes --seed $(SEED) --png outputs/home_$(SEED).png

# ruff's lint rules and formatting (pyproject.toml), both as CI checks them.
lint: $(VENV)/.installed
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

test: $(VENV)/.installed
	$(PY) -m pytest -q

test-all: $(VENV)/.installed
	$(PY) -m pytest -q -m ''

benchmarks: $(VENV)/.installed
	$(PY) benchmarks/homes.py --seeds 500

HABITS ?= 1 2 3
WORKERS ?= 2
SPLIT ?= test

# The paper-scale data sets (about 4 min a habit on 2 idle cores).
data: $(VENV)/.installed
	for h in $(HABITS); do $(PY) -m sim.dataset --habit $$h --workers $(WORKERS) || exit 1; done

# Train the cpu configuration for every habit and export the shipped checkpoints (about 70 min a habit on 2 cores).
checkpoints: data
	for h in $(HABITS); do \
	  $(PY) -m flowmaps.train_vae --habit $$h --config cpu && $(PY) -m flowmaps.train --habit $$h --config cpu \
	  && $(PY) -m flowmaps.export --habit $$h && $(PY) -m eval.methods.homer train --habit $$h --out checkpoints \
	  && $(PY) -m eval.methods.sgm train --habit $$h --out checkpoints || exit 1; done

# The README's tables on SPLIT (test: the reported tables; minival: the development split), table by table:
# every run without its result yet (python -m eval.results.make --list), each run's wall and CPU time in
# benchmarks/results/make_results_$(SPLIT).json; then the tables are written into README.md and docs/results.md.
results: data
	$(PY) -m eval.results.make --split $(SPLIT) --habits $(HABITS) --workers $(WORKERS)
	$(PY) benchmarks/tables.py --readme

clean:
	rm -rf $(VENV) outputs
