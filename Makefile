# The two commands of the README: `make demo` and `make test` (both set everything up first); `make test-fast`
# for the edit-test loop.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp

.PHONY: setup demo test test-fast clean

$(STAMP): pyproject.toml scripts/setup.sh
	bash scripts/setup.sh "$(PYTHON)" "$(VENV)"
	touch $(STAMP)

setup: $(STAMP)

demo: setup
	$(PY) scripts/demo.py

test: setup
	$(VENV)/bin/pytest -q

# The edit-test loop: no ROS graph runs, nothing slow (under 2 min on 2 cores); CI runs `make test`.
test-fast: setup
	$(VENV)/bin/pytest -q -m "not ros and not slow"

clean:
	rm -rf $(VENV) out .pytest_cache
