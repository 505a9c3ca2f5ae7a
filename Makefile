# usdanim — two commands for a newcomer: `make demo` and `make test`.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
# Blender (bpy 5.0.1) needs numpy < 2: it gets a virtual environment of its own, for the Blender import check.
BLENDER_VENV  ?= .venv-blender
BLENDER_STAMP := $(BLENDER_VENV)/.installed
# Seconds the slow-marked tests may take after the default suite (make test SLOW_BUDGET=0 skips them); running past
# it fails the run, naming the test that was running. The whole .ci/run on a fresh clone stays well inside 90 min.
SLOW_BUDGET ?= 2400
SHELL := /bin/bash

.PHONY: install browser demo test test-fast test-slow check bench golden lock fuzz clean

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test,video]" -c constraints.txt
	@echo "compiling usdanim's numba loops (once per install, about 20 s)"
	$(PY) -m usdanim.compiled
	touch $(STAMP)

# make install CUDA=1: the same install (the PyPI open3d wheel for Linux x86_64 is built with CUDA), then a check
# that Open3D sees the GPU, so that `usdanim build --device CUDA:0` can use it
install: $(STAMP)
ifeq ($(CUDA),1)
	$(PY) -c "from usdanim.open3d_lib import open3d; o = open3d(); n = o.core.cuda.device_count(); \
	print(f'open3d {o.__version__}: {n} CUDA device(s)'); raise SystemExit(0 if n else \
	'open3d sees no CUDA device: an NVIDIA GPU and its driver (nvidia-smi) are needed; CPU:0 works without')"
endif

$(BLENDER_STAMP):
	@($(PYTHON) -m venv $(BLENDER_VENV) && $(BLENDER_VENV)/bin/python -m pip install --quiet "bpy==5.0.1" "numpy<2" \
		&& touch $(BLENDER_STAMP)) || echo "bpy==5.0.1 could not be installed here: the Blender check will be skipped"

# The browser tests (usdanim draw) drive Debian's chromium + chromedriver; installed here where we are root.
browser:
	@if [ -x /usr/bin/chromium ] && [ -x /usr/bin/chromedriver ]; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
		echo "installing Debian's chromium and chromium-driver for the browser tests (about 2 minutes)"; \
		(apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver) >/dev/null \
			|| echo "chromium could not be installed: the browser tests will skip (and fail under CI)"; \
	else echo "chromium and chromedriver are absent and we are not root: the browser tests will skip"; fi

demo: $(STAMP)
	$(VENV)/bin/usdanim demo demo

test: $(STAMP) $(BLENDER_STAMP) browser
	$(PY) -m pytest -q -m "not slow"
	@if [ "$(SLOW_BUDGET)" -gt 0 ]; then \
		log=$$(mktemp); \
		USDANIM_BLENDER_VENV=$(BLENDER_VENV) timeout $(SLOW_BUDGET) $(PY) -u -m pytest -v -m slow 2>&1 | tee $$log; \
		rc=$${PIPESTATUS[0]}; \
		if [ $$rc -eq 124 ]; then \
			running=$$(grep -E '^tests/.*::' $$log | grep -vE ' (PASSED|FAILED|SKIPPED|ERROR|XFAIL|XPASS)' | tail -1); \
			echo "FAILED: the slow tests ran past their budget of $(SLOW_BUDGET) s; running then: $${running:-unknown}"; \
			rm -f $$log; exit 1; \
		fi; \
		rm -f $$log; \
		if [ $$rc -eq 5 ]; then exit 0; fi; exit $$rc; \
	fi

# A longer fuzzing campaign than make test's (5000 examples per reader; about 10 minutes).
fuzz: $(STAMP)
	USDANIM_FUZZ_EXAMPLES=5000 $(PY) -m pytest -q tests/test_fuzz.py

test-fast: $(STAMP)
	$(PY) -m pytest -q -m "not slow"

check: $(STAMP)
	$(VENV)/bin/ruff check usdanim tests bench
	$(VENV)/bin/ruff format --check usdanim tests bench

# The golden reference stages in stages/ (tests/test_golden.py diffs a rebuild against them): regenerate when a
# change of output is meant, and commit them with it.
golden: $(STAMP)
	$(PY) tests/golden_stages.py stages

# constraints.txt: the newest versions within pyproject.toml's ranges, from a scratch environment (then make install,
# make golden and make test: the golden stages move with the libraries)
lock:
	rm -rf $(VENV)-lock && $(PYTHON) -m venv $(VENV)-lock && $(VENV)-lock/bin/python -m pip install --quiet -e ".[test,video]"
	(grep '^#' constraints.txt && $(VENV)-lock/bin/python -m pip freeze --exclude-editable) > constraints.new
	mv constraints.new constraints.txt && rm -rf $(VENV)-lock

bench: $(STAMP)
	for b in bench/bench_*.py; do $(PY) $$b || exit 1; done

clean:
	rm -rf $(VENV) $(BLENDER_VENV) .pytest_cache .ruff_cache
