# fingersim: `make demo` (set-up and main job) and `make test`.
# Both create .venv with python3 -m venv and install the project on a fresh machine.

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test fmus clean references

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

# build every FMU, validate them, run every study into results/
demo: $(STAMP)
	$(VENV)/bin/fingersim all

fmus: $(STAMP)
	$(VENV)/bin/fingersim build

# the test suite builds the FMUs it needs into fmu/ first
test: $(STAMP)
	$(VENV)/bin/fingersim build
	$(PY) -m pytest -q

# regenerate the committed regression references under tests/reference/
references: $(STAMP)
	$(VENV)/bin/fingersim build
	$(PY) tests/make_references.py

clean:
	rm -rf fmu/fmi2 fmu/fmi3 results .pytest_cache
