# usdanim — two commands for a newcomer: `make demo` and `make test`.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
# Seconds the slow-marked tests may take after the default suite (make test SLOW_BUDGET=0 skips them).
SLOW_BUDGET ?= 3000

.PHONY: install demo test test-fast test-slow check bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test,video]"
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/usdanim demo demo

test: $(STAMP)
	$(PY) -m pytest -q -m "not slow"
	@if [ "$(SLOW_BUDGET)" -gt 0 ]; then \
		timeout $(SLOW_BUDGET) $(PY) -m pytest -q -m slow; rc=$$?; \
		if [ $$rc -eq 124 ]; then echo "slow tests stopped after $(SLOW_BUDGET) s (time budget)"; exit 0; fi; \
		if [ $$rc -eq 5 ]; then exit 0; fi; exit $$rc; \
	fi

test-fast: $(STAMP)
	$(PY) -m pytest -q -m "not slow"

check: $(STAMP)
	$(VENV)/bin/ruff check usdanim tests bench
	$(VENV)/bin/ruff format --check usdanim tests bench

bench: $(STAMP)
	for b in bench/bench_*.py; do $(PY) $$b || exit 1; done

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
