# Two commands set everything up on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test test-slow lint bench venv clean notebooks lab

# The editable install is in "compat" mode (a .pth entry for the checkout): the default mode's
# import hook runs after the path search, so a script run from the folder that holds the clone
# found the checkout folder (no __init__.py at its top) as a namespace package first.
EDITABLE := --config-settings editable_mode=compat

# The test environment includes the benchmark yardsticks (numba): tests/test_bench_autopilot.py
# checks the JAX autopilot against its NumPy and numba ports. The package itself never imports numba.
#
# The install step also registers the venv's interpreter as the Jupyter kernel "python3" inside the
# venv (--sys-prefix: nothing in ~/.local or /usr), so `jupyter lab` from the venv uses it.
# tests/test_notebooks.py does not depend on it: it runs its own kernelspec for sys.executable.
$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet $(EDITABLE) -e '.[dev,notebooks,tuning,bench]'
	$(PY) -m ipykernel install --sys-prefix --name python3 --display-name "Python 3 (mfacjax .venv)"
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/mfacjax demo --out results
	$(VENV)/bin/mfacjax reproduce scenario1 --out results
	$(VENV)/bin/mfacjax reproduce scenario2 --out results
	$(VENV)/bin/mfacjax reproduce observer --out results
	$(VENV)/bin/mfacjax reproduce mimo --out results

# One pytest worker per core (pytest-xdist): most tests are XLA compiles, which run on one
# thread, so two workers on two cores take about half the wall time of one. --dist loadscope
# keeps a module's tests (and its module-scoped fixtures) on one worker.
test: $(STAMP) lint
	$(PY) -m pytest -q -n logical --dist loadscope

# The linter (ruff, configured in pyproject.toml: pyflakes, pycodestyle, lines of at most 120).
lint: $(STAMP)
	$(VENV)/bin/ruff check mfacjax tuning tests benchmarks

test-slow: $(STAMP)
	$(PY) -m pytest -q -m slow -n logical --dist loadscope

bench: $(STAMP)
	$(PY) -m pip install --quiet $(EDITABLE) -e '.[dev,bench]'
	$(PY) benchmarks/closed_loop.py --out benchmarks/results/closed_loop.json

# Execute every notebook with JupyterLab's nbconvert into results/notebooks/ (installs the jupyter extra).
notebooks: $(STAMP)
	$(PY) -m pip install --quiet $(EDITABLE) -e '.[dev,notebooks,jupyter]'
	$(VENV)/bin/jupyter nbconvert --to notebook --execute notebooks/*.ipynb --output-dir results/notebooks

# JupyterLab on notebooks/ (installs the jupyter extra).
lab: $(STAMP)
	$(PY) -m pip install --quiet $(EDITABLE) -e '.[dev,notebooks,jupyter]'
	$(VENV)/bin/jupyter lab notebooks/

clean:
	rm -rf $(VENV) results .pytest_cache
