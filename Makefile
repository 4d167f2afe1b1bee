# Two entry points (see README): `make demo` and `make test`. Both set up .venv on first use.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp

# pip does not byte-compile all of torch, ray, ... (most of the install's time); Python writes the
# .pyc of what the commands import on first use instead, even where the environment sets
# PYTHONDONTWRITEBYTECODE (an empty value unsets it)
export PYTHONDONTWRITEBYTECODE :=

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --no-compile --upgrade pip
	$(PY) -m pip install -q --no-compile -e '.[dev]'
	touch $(STAMP)

.PHONY: setup test demo bench
setup: $(STAMP)

# two pytest workers (pytest-xdist), one per core of the CI machine; a test file stays on one
# worker, so its module-scoped toys are built once
test: $(STAMP)
	$(VENV)/bin/python -m pytest -q -n 2 --dist loadfile

demo: $(STAMP)
	$(VENV)/bin/mrtgn experiment scenarios/experiments/quickstart.toml --out out/default --workers 2

bench: $(STAMP)
	$(VENV)/bin/python -m bench.run_all
