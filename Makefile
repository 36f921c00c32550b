# Two set-up commands: `make demo` and `make test`. Both create .venv on first use.
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
MPIEXEC := $(VENV)/bin/mpiexec
NP ?= 2
PYTEST_ARGS ?=

.PHONY: demo test test-serial test-mpi bench lint clean

$(VENV)/.installed: pyproject.toml
	@test -x $(PY) || "$$(sh tools/find-python.sh)" -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q -e '.[test]'
	@touch $@

$(VENV)/.bench: $(VENV)/.installed
	$(PIP) install -q -e '.[test,bench]'
	@touch $@

demo: $(VENV)/.installed
	$(VENV)/bin/fem-lb demo --out out/demo

test: test-serial test-mpi

test-serial: $(VENV)/.installed
	$(PY) -m pytest -q $(PYTEST_ARGS)

test-mpi: $(VENV)/.installed
	$(MPIEXEC) -n $(NP) $(PY) -m pytest -q -p no:cacheprovider $(PYTEST_ARGS)

bench: $(VENV)/.bench
	$(PY) bench/spectra.py
	$(PY) bench/rates.py
	$(PY) bench/interp.py
	$(PY) bench/step.py
	$(PY) bench/scale.py
	$(PY) bench/fig14.py
	$(PY) bench/mesh.py
	$(PY) bench/table1.py

lint: $(VENV)/.installed
	$(VENV)/bin/ruff check fem_lb forms meshes tests bench

clean:
	rm -rf out .pytest_cache
