# The two commands of the README: `make demo` and `make test`. Both build their own venv.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
STAMP := $(VENV)/.installed
# Test processes (pytest-xdist); tests sharing a module fixture run on one of them, longest first (tests/conftest.py).
TEST_WORKERS ?= 2

.PHONY: venv demo test test-fast bench clean

$(STAMP): setup.cfg setup.py pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PIP) install --upgrade pip
	# CPU build of PyTorch first: a bare `torch` requirement would pull a multi-GB CUDA build.
	$(PIP) install torch==2.13.0
	$(PIP) install -e '.[test,rl,ray,video]'
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(PY) -m benchmarks.demo --out out/demo
	$(PY) -m benchmarks.cli bench run --protocol quick --methods random+antipodal --out out/quick

test: $(STAMP)
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadgroup --no-loadscope-reorder --durations=15

test-fast: $(STAMP)
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadgroup --no-loadscope-reorder -m "not slow"

clean:
	rm -rf $(VENV) out .cache
