# The two commands of the README: `make demo` (set up, then the main job on the built-in
# synthetic data) and `make test`. Everything installs into .venv.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
DATA := data/synthetic

.PHONY: setup demo test bench

setup: $(VENV)/.installed

# torch first, as the CPU wheel: a bare torch requirement would pull a multi-GB CUDA build.
# gsplat (the reference implementation in tests, the CUDA backend on a GPU) goes in without
# its dependencies for the same reason; the ones its pure-PyTorch code needs are ours.
$(VENV)/.installed: pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -e '.[test]'
	$(BIN)/pip install -q --no-deps gsplat==1.5.3
	touch $@

SCENES := playroom bedroom primary_bedroom living_room studio
METHODS := lighthousegs 3dgs
DEMO_RUNS := runs/demo

# The main job on the built-in data: the five rooms, both methods under the smoke profile,
# ending in a per-scene table (runs/demo/summary.md). `--profile cpu` gives the real comparison.
demo: setup
	$(BIN)/lhgs synth all --out $(DATA)
	$(BIN)/lhgs validate $(DATA)/*
	for s in $(SCENES); do for m in $(METHODS); do \
	  $(BIN)/lhgs train $(DATA)/$$s --method $$m --profile smoke --out $(DEMO_RUNS)/$$m/$$s || exit 1; \
	done; done
	$(BIN)/lhgs summary $(DEMO_RUNS) --out $(DEMO_RUNS)/summary.md

test: setup
	$(BIN)/python -m pytest -q

bench: setup
	$(BIN)/python -m pytest -q benchmarks --benchmark-only
