# fingersim: `make demo` (set-up and main job) and `make test`.
# Both create .venv with python3 -m venv and install the project on a fresh machine.

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test fmus fuzz clean references docs platform-tools

# Debian packages for the binaries of other platforms and their tests: win64 (MinGW-w64
# cross compiler, wine) and aarch64-linux (cross compiler and C library, qemu-user);
# installed when missing if we may (root with apt-get, as in CI); otherwise the platform
# is left out of the build and its tests are skipped
CROSS_PKGS := gcc-mingw-w64-x86-64 wine64 gcc-aarch64-linux-gnu libc6-dev-arm64-cross qemu-user

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test,bench]'
	touch $(STAMP)

platform-tools:
	@if command -v x86_64-w64-mingw32-gcc >/dev/null && \
	    { command -v wine64 || command -v wine || test -x /usr/lib/wine/wine64; } >/dev/null && \
	    command -v aarch64-linux-gnu-gcc >/dev/null && command -v qemu-aarch64 >/dev/null && \
	    test -f /usr/aarch64-linux-gnu/include/stdio.h; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "installing the Debian packages $(CROSS_PKGS)"; \
	    apt-get update -q >/dev/null && \
	    DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends $(CROSS_PKGS) >/dev/null; \
	else \
	    echo "note: $(CROSS_PKGS) not all installed (needs root): those platforms are not built, their tests are skipped"; \
	fi

# build every FMU, validate them, run every study into results/
demo: $(STAMP) platform-tools
	$(VENV)/bin/fingersim all

fmus: $(STAMP) platform-tools
	$(VENV)/bin/fingersim build

# the test suite builds the FMUs it needs into fmu/ first; the API reference must build
# without a warning
test: $(STAMP) platform-tools
	$(VENV)/bin/fingersim build
	$(PY) -m pytest -q
	$(VENV)/bin/sphinx-build -q -W -b html docs docs/_build/html

# the API reference (Sphinx, numpydoc) into docs/_build/html
docs: $(STAMP)
	$(VENV)/bin/sphinx-build -q -W -b html docs docs/_build/html

# a long campaign of the sanitized FMI call-sequence fuzzer (make test runs a short one);
# FINGERSIM_FUZZ_SEED picks another reproducible campaign
fuzz: $(STAMP)
	$(VENV)/bin/fingersim build
	FINGERSIM_FUZZ_SEQUENCES=$${FINGERSIM_FUZZ_SEQUENCES:-3000} FINGERSIM_FUZZ_CALLS=$${FINGERSIM_FUZZ_CALLS:-120} \
	    $(PY) -m pytest -q tests/test_fmu_fuzz.py -k fuzzed

# regenerate the shipped regression references under python/fingersim/data/references/
references: $(STAMP)
	$(VENV)/bin/fingersim build
	$(VENV)/bin/fingersim references

clean:
	rm -rf fmu/fmi2 fmu/fmi3 results .pytest_cache docs/_build
