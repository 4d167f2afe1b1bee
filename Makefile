# Two entry points (see README): `make demo` and `make test`. Both set up .venv on first use.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]'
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
