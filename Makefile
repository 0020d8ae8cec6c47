# The two commands of the README: `make demo` and `make test` (both set everything up first); `make test-fast`
# for the edit-test loop; `make test-slow` for the tests of more than about 10 s of computing each (whole
# optimisations under other BLAS kernels, the README's every line, the cluster), which CI runs after `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp

.PHONY: setup demo test test-fast test-slow clean

$(STAMP): pyproject.toml scripts/setup.sh
	bash scripts/setup.sh "$(PYTHON)" "$(VENV)"
	touch $(STAMP)

setup: $(STAMP)

demo: setup
	$(PY) scripts/demo.py

test: setup
	$(VENV)/bin/pytest -q -m "not slow"

# The edit-test loop: no ROS graph runs, nothing slow, the paper's structure on one configuration (the other's
# cases are marked full: make test runs them); two workers (pytest-xdist), and the fits kept in
# .pytest_cache between runs (each entry keyed by exactly what its fit reads: offline_opt/plant/fit_cache.py).
test-fast: setup
	ETISO_TEST_KEEP_CACHE=1 ETISO_CACHE_DIR=$(CURDIR)/.pytest_cache/etiso-fits \
	  $(VENV)/bin/pytest -q -n 2 -m "not ros and not slow and not full"

# What `make test` leaves out: CI runs it too (.ci/run), so nothing that ran before is dropped.
test-slow: setup
	$(VENV)/bin/pytest -q -m slow

clean:
	rm -rf $(VENV) out .pytest_cache
