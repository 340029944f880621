# splatbridge — `make demo`, `make test`, `make bench`; each creates .venv from the lock if missing.
#
# The lock (requirements/lock.txt: every transitive pin with sha256 hashes, CPython 3.11, Linux x86-64,
# CPU torch) is what these targets install, so a fresh machine next year gets today's versions.
# `make lock` regenerates it from pyproject's ranges; `make test-latest` is the upgrade canary: a second
# venv with the newest versions the ranges allow, running the same suite.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
LOCK   := requirements/lock.txt
BENCH_LOCK := requirements/bench.txt
LATEST ?= .venv-latest
TOOLS  ?= .venv-tools
# pytest workers (2 cores on the reference machine); override: make test JOBS=1
JOBS   ?= 2
PYTEST_ARGS := -n $(JOBS) --dist loadfile -p no:dash -q --durations=25
# hashes checked, nothing resolved: the lock is the whole environment
PIP_LOCKED := -m pip install --quiet --require-hashes --no-deps
PIP_COMPILE := $(abspath $(TOOLS))/bin/pip-compile --quiet --generate-hashes --allow-unsafe --strip-extras \
	--no-emit-index-url --no-emit-find-links --no-emit-trusted-host

.PHONY: all demo test bench bench-tiny lock test-latest clean-venv

all: $(STAMP)

$(STAMP): $(LOCK) pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) $(PIP_LOCKED) -r $(LOCK)
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	$(PY) -m pip check
	$(VENV)/bin/splatbridge nodes --refresh > /dev/null  # the op manifest (validate/explain import no method)
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/splatbridge run bridge hydra.run.dir=runs/demo

# the Khronos glTF validator the texture tests call, pinned by tests/js/package-lock.json
JS_TOOLS := tests/js/node_modules/.installed
$(JS_TOOLS): tests/js/package-lock.json
	npm ci --prefix tests/js --silent --no-audit --no-fund
	touch $(JS_TOOLS)

test: $(STAMP) $(JS_TOOLS)
	$(PY) -m pytest $(PYTEST_ARGS)

# peers for the ratios (open3d-cpu, cgal, pyransac3d; gsplat comes with the test extra)
bench: $(STAMP)
	-command -v apt-get >/dev/null && (dpkg -s libusb-1.0-0 >/dev/null 2>&1 || (apt-get update -qq && apt-get install -y -qq libusb-1.0-0))
	$(PY) $(PIP_LOCKED) -r $(BENCH_LOCK)
	$(PY) benchmarks/run_all.py

bench-tiny: $(STAMP)
	$(PY) benchmarks/run_all.py --tiny

$(TOOLS)/bin/pip-compile:
	$(PYTHON) -m venv $(TOOLS)
	$(TOOLS)/bin/pip install --quiet 'pip-tools==7.*'

# Re-resolve pyproject's ranges (keeps current pins where they still fit; add --upgrade to move them):
#   make lock            # after editing pyproject
#   make lock UPGRADE=1  # take the newest versions, then `make test` before committing
lock: $(TOOLS)/bin/pip-compile
	$(PIP_COMPILE) $(if $(UPGRADE),--upgrade) --extra test -o $(LOCK) pyproject.toml requirements/torch-cpu.in
	cd requirements && $(PIP_COMPILE) $(if $(UPGRADE),--upgrade) -o bench.txt bench.in

# The canary: newest versions the ranges allow (torch stays the local CPU wheel), same suite.
test-latest:
	rm -rf $(LATEST)
	$(PYTHON) -m venv $(LATEST)
	$(LATEST)/bin/pip install --quiet -r requirements/torch-cpu.in
	# -c keeps torch on the CPU wheel: an eager upgrade otherwise swaps in PyPI's newest torch, a CUDA build of GBs
	$(LATEST)/bin/pip install --quiet --upgrade --upgrade-strategy eager -c requirements/torch-cpu.in -e '.[test]'
	$(LATEST)/bin/pip freeze --exclude-editable > $(LATEST)/versions.txt
	@echo "newest versions: $(LATEST)/versions.txt (diff against $(LOCK) to see what moved)"
	$(LATEST)/bin/python -m pytest $(PYTEST_ARGS)

clean-venv:
	rm -rf $(VENV)
