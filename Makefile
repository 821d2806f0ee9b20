# hjb-synth: common tasks. `make synth` regenerates generated/ (commit the result).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: venv synth test lint bench

venv: $(BIN)/synth

$(BIN)/synth: pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -e ".[dev]"
	touch $@

synth: venv
	$(BIN)/synth generate --out generated

test: venv
	$(BIN)/python -m pytest --numprocesses=auto --maxprocesses=4 --dist=loadfile

lint: venv
	$(BIN)/ruff check synth sim hjb_paper tests bench
	$(BIN)/ruff format --check synth sim hjb_paper tests bench

bench: venv
	for f in bench/*_bench.py; do [ -e "$$f" ] || continue; $(BIN)/python "$$f" || exit 1; done
