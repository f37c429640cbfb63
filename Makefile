# laqbl_rl: every target that needs Python depends on `setup`, so each works on a fresh clone.
PY      := .venv/bin/python
STAMP   := .venv/.installed
ARGS    ?=

.PHONY: setup test lint bench
setup: $(STAMP)

# Re-installs only when pyproject.toml changed (the stamp is newer otherwise).
$(STAMP): pyproject.toml
	test -x $(PY) || python3 -m venv .venv
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

test: setup
	$(PY) -m pytest -q $(ARGS)

lint: setup
	$(PY) -m ruff check src tests recipes benchmarks

bench: setup
	$(PY) benchmarks/bench_ltl.py
