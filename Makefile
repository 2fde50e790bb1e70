# Quick start: `make demo` runs the whole loop, `make test` runs every test.
# Each target builds its own virtual environment and the C firmware first.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp

.PHONY: demo test firmware clean

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "cuv-hil needs Python >= 3.11, found " + sys.version.split()[0])'
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test,campaign]'
	@# MAVProxy for the GCS tests, headless: its declared dependencies pull a 3-D map stack (vtk, opencv-python)
	@# that extras cannot leave out, so it goes in without them; what it needs is in the test extra.
	$(BIN)/python -m pip install -q --no-deps mavproxy==1.8.75
	@touch $@

firmware:
	@if [ -f firmware_proto/Makefile ]; then $(MAKE) -s -C firmware_proto; fi

demo: $(STAMP) firmware
	$(BIN)/cuv-hil demo

test: $(STAMP) firmware
	@if [ -f firmware_proto/Makefile ]; then $(MAKE) -s -C firmware_proto test; fi
	$(BIN)/python -m pytest -q

clean:
	rm -rf $(VENV) build runs
	@if [ -f firmware_proto/Makefile ]; then $(MAKE) -s -C firmware_proto clean; fi
