# Every target installs what it needs into .venv first, so `make demo` / `make test`
# work on a fresh machine.  The CPU torch wheel goes in *before* anything else:
# an unpinned resolve would pull a multi-GB CUDA build.
VENV ?= .venv
PY := $(VENV)/bin/python
TORCH ?= torch==2.13.0

# `make demo` needs the package and TensorBoard only (the "demo" extra); `make test` adds the rest.
$(VENV)/.demo: setup.cfg pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet $(TORCH)
	$(PY) -m pip install --quiet -e ".[demo]"
	touch $@

$(VENV)/.installed: $(VENV)/.demo
	$(PY) -m pip install --quiet -e ".[demo,test,lint,deploy,docs,ray,tune,stats]"
	touch $@

# The BenchMARL extra (QMIX, MASAC).  torchvision==0.28.0 is the release built for torch 2.13:
# unpinned, the resolver would replace the CPU torch.  torchvision and av do not load beside the
# CPU torch and BenchMARL does not need them (video logging only), so they are removed again.
$(VENV)/.benchmarl: $(VENV)/.installed
	$(PY) -m pip install --quiet -e ".[benchmarl]" torchvision==0.28.0
	$(PY) -m pip uninstall --quiet -y torchvision av
	touch $@

install-benchmarl: $(VENV)/.benchmarl

install: $(VENV)/.installed

# 4v6 at 800k agent-steps: under 2 min of training on one core, and a team that finds targets clearly more
# often than a random one in the calibrated world (measured: docs/quickstart.md).  The GIF is the first
# evaluation episode in which the team found one.
DEMO_ARGS ?= --scenario 4v6 --timesteps 800000 --no-log-stdout

demo: $(VENV)/.demo
	OMP_NUM_THREADS=1 $(PY) examples/train.py $(DEMO_ARGS)

# pytest-xdist over every core; --dist loadgroup keeps the tests sharing a module's expensive fixture on
# one worker (tests/conftest.py).  One torch/BLAS thread per worker: the workers already fill the cores.
# PYTEST_ARGS=-n0 runs in one process (e.g. to debug).
PYTEST_ARGS ?= -n auto --dist loadgroup --durations=20

test: install install-benchmarl
	$(PY) -m ruff check sb3_mprs tests examples benchmarks _sb3_mprs_launcher.py
	$(PY) -m ruff format --check sb3_mprs tests examples benchmarks _sb3_mprs_launcher.py
	$(PY) -m mypy sb3_mprs _sb3_mprs_launcher.py
	OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 $(PY) -m pytest -q $(PYTEST_ARGS)

# Part of `test` too: `ruff format sb3_mprs tests examples benchmarks` fixes what it reports.
format-check: install
	$(PY) -m ruff format --check sb3_mprs tests examples benchmarks _sb3_mprs_launcher.py

lint: install
	$(PY) -m ruff check sb3_mprs tests examples benchmarks _sb3_mprs_launcher.py

doc: install
	$(PY) -m sphinx -W --keep-going -b html docs docs/_build/html

type: install
	$(PY) -m mypy sb3_mprs _sb3_mprs_launcher.py

bench: install
	$(PY) benchmarks/env_throughput.py

.PHONY: install install-benchmarl demo test format-check lint doc type bench
