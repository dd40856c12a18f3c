# The two targets a newcomer needs: `make run` and `make test`. Both create .venv when missing and
# install exactly what uv.lock records (every package's version and sha256), so two machines build
# the same program; `make lock` refreshes the lock, `make test-latest` tries the day's newest.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
# uv installs from the lock; it is the one tool pip installs, itself pinned by hash (scripts/uv.txt)
TOOLS := .tools
UV := $(TOOLS)/bin/uv
export UV_PROJECT_ENVIRONMENT := $(CURDIR)/$(VENV)
export UV_PYTHON_DOWNLOADS := never
export UV_PYTHON := $(PYTHON)

# Prefect runs offline and keeps its database inside the project (migrated once, not per run).
export PREFECT_HOME ?= $(CURDIR)/.prefect
export PREFECT_SERVER_ANALYTICS_ENABLED := false
export DO_NOT_TRACK := 1
# A fresh ephemeral server needs 24-33 s to create its database here; the default is 20 s.
export PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS ?= 120

# Two pytest workers, one core each (each with Prefect homes of its own, tests/conftest.py)
TEST_WORKERS ?= 2

.PHONY: run test quick lint typecheck bench server lock test-latest clean

$(UV): scripts/uv.txt
	PIP_ROOT_USER_ACTION=ignore $(PYTHON) -m pip install -q --disable-pip-version-check \
		--require-hashes --no-deps \
		--upgrade --target $(TOOLS) -r scripts/uv.txt
	touch $@

# --locked: a pyproject.toml edited without `make lock` is an error, not a silent re-resolve
$(VENV)/.installed-run: pyproject.toml uv.lock | $(UV)
	$(UV) sync --locked --inexact --quiet
	touch $@

$(VENV)/.installed-test: pyproject.toml uv.lock | $(UV)
	$(UV) sync --locked --extra test --quiet
	touch $@ $(VENV)/.installed-run

run: $(VENV)/.installed-run
	@scripts/system-deps.sh run
	$(BIN)/tipforge run

test: $(VENV)/.installed-test
	@scripts/system-deps.sh test
	$(BIN)/ruff check .
	$(BIN)/mypy
	$(BIN)/pytest -n $(TEST_WORKERS) --dist loadgroup

# The developer's inner loop: the unit tests, no Prefect server, no external tools.
quick: $(VENV)/.installed-test
	$(BIN)/pytest -q -m "not slow"

# Refresh uv.lock to the newest releases the ranges in pyproject.toml allow (then `make test`
# and commit the lock: that is how tipforge upgrades its dependencies).
lock: | $(UV)
	$(UV) lock --upgrade

# The whole suite against the day's newest releases, installed without the lock into a venv of
# its own: what a `pip install tipforge` user gets today.
test-latest: | $(UV)
	@scripts/system-deps.sh test
	rm -rf .venv-latest
	$(UV) venv --quiet .venv-latest
	VIRTUAL_ENV=$(CURDIR)/.venv-latest $(UV) pip install --quiet -e '.[test]'
	$(UV) pip freeze --python .venv-latest | grep -iE \
		'^(numpy|scipy|trimesh|manifold3d|open3d-cpu|pandas|pyarrow|prefect|mujoco|coacd)==' || true
	.venv-latest/bin/pytest -n $(TEST_WORKERS) --dist loadgroup

# A Prefect server for scheduled runs (`tipforge serve`), bound to this machine only; its UI is
# at http://127.0.0.1:4200. In another shell: export PREFECT_API_URL=http://127.0.0.1:4200/api
server: $(VENV)/.installed-run
	$(BIN)/prefect server start --host 127.0.0.1 --port 4200

lint: $(VENV)/.installed-test
	$(BIN)/ruff check .

typecheck: $(VENV)/.installed-test
	$(BIN)/mypy

bench: $(VENV)/.installed-test
	@scripts/system-deps.sh run
	for b in bench/*.py; do $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) .venv-latest $(TOOLS) .prefect .prefect-test* runs \
		.pytest_cache .mypy_cache .ruff_cache
