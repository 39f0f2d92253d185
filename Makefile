# The two commands of the README: `make demo` (set up, then the main job on the built-in
# synthetic data) and `make test`. Everything installs into .venv.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: setup demo lint test bench

setup: $(VENV)/.installed

# torch first, as the CPU wheel: a bare torch requirement would pull a multi-GB CUDA build.
# gsplat (the reference implementation in tests, the CUDA backend on a GPU) goes in without
# its dependencies for the same reason; the ones its pure-PyTorch code needs are ours. So does the
# lpips package (the LPIPS parity test; its torchvision cannot load beside this torch, and the test
# stands a stand-in for it).
$(VENV)/.installed: pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -e '.[test]'
	$(BIN)/pip install -q --no-deps gsplat==1.5.3
	$(BIN)/pip install -q --no-deps lpips==0.1.4
	touch $@

DEMO := runs/demo

# The main job on the built-in data: a sweep of LighthouseGS and 3DGS† over the five rooms
# (smoke profile; ablations/demo.toml), ending in its table (runs/demo/report/summary.md).
demo: setup
	$(BIN)/lhgs sweep ablations/demo.toml --out $(DEMO)
	$(BIN)/lhgs report $(DEMO) --out $(DEMO)/report
	@cat $(DEMO)/report/psnr_ttr.md

# ruff, configured in pyproject.toml: pyflakes' checks (undefined and unused names), import
# order, line length and a few bug patterns. It reports and never rewrites (no --fix here).
lint: setup
	$(BIN)/ruff check lhgs tests benchmarks

test: setup
	$(BIN)/python -m pytest -q

bench: setup
	$(BIN)/python -m pytest -q benchmarks --benchmark-only
