PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
LOCK := requirements.lock
LATEST := .venv-latest
# The one command that wrote $(LOCK) (uv also records it in the file's header).
COMPILE := $(BIN)/uv pip compile pyproject.toml requirements-tools.in --extra test --extra bake \
	--python-version 3.11 --python-platform linux --generate-hashes -q -o $(LOCK)

.PHONY: setup test demo bench lock test-latest clean

setup: $(STAMP)

# Installs exactly the locked versions (hash-checked), then the project itself
# without build isolation, so its build backend is the locked setuptools too.
# Reinstalls only when the lock or the project metadata changes: a second
# `make setup` is instant.
$(STAMP): pyproject.toml $(LOCK)
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --require-hashes -r $(LOCK)
	$(BIN)/python -m pip install -q --no-deps --no-build-isolation -e .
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

# Re-resolve the newest versions within pyproject.toml's ranges into the lock.
lock: setup
	$(COMPILE) --upgrade

# The suite against the newest releases, ignoring the lock, in a throw-away venv.
test-latest:
	rm -rf $(LATEST)
	$(PY) -m venv $(LATEST)
	$(LATEST)/bin/python -m pip install -q --upgrade pip
	$(LATEST)/bin/python -m pip install -q --upgrade setuptools -e '.[test]'
	$(LATEST)/bin/python -m pip freeze --exclude-editable
	SHATTER_UNLOCKED=1 $(LATEST)/bin/python -m pytest -q -p no:cacheprovider; rc=$$?; rm -rf $(LATEST); exit $$rc

clean:
	rm -rf $(VENV) $(LATEST) out build *.egg-info
