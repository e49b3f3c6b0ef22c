# Every target installs what it needs into .venv first, so `make demo` / `make test`
# work on a fresh machine.  The CPU torch wheel goes in *before* anything else:
# an unpinned resolve would pull a multi-GB CUDA build.
VENV ?= .venv
PY := $(VENV)/bin/python
TORCH ?= torch==2.13.0

$(VENV)/.installed: setup.cfg pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet $(TORCH)
	$(PY) -m pip install --quiet -e ".[test,lint,deploy,docs,ray]"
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

demo: install
	$(PY) examples/train.py --scenario 2v3 --timesteps 300000

test: install install-benchmarl
	$(PY) -m ruff check sb3_mprs tests examples benchmarks
	$(PY) -m mypy sb3_mprs
	$(PY) -m pytest -q

lint: install
	$(PY) -m ruff check sb3_mprs tests examples benchmarks

doc: install
	$(PY) -m sphinx -W --keep-going -b html docs docs/_build/html

type: install
	$(PY) -m mypy sb3_mprs

bench: install
	$(PY) benchmarks/env_throughput.py

.PHONY: install install-benchmarl demo test lint doc type bench
