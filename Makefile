PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: setup test demo bench clean

setup: $(STAMP)

# Reinstall only when the project metadata changes, so a second `make setup` is instant.
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test]'
	touch $(STAMP)

test: setup
	$(BIN)/python -m pytest -q

demo: setup
	$(BIN)/python -m game demo

# All three benchmarks; each writes results.json (+ report) under out/.
bench: setup
	$(BIN)/python -m game bench --fracture-only
	$(BIN)/python -m game bench --scene bodies
	$(BIN)/python -m game bench

clean:
	rm -rf $(VENV) out build *.egg-info
