# All set-up a fresh machine needs; every target is idempotent.
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# DVC runs `python` from PATH: make it the venv's.
export PATH := $(CURDIR)/$(VENV)/bin:$(PATH)
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl
# The store `make ui` opens: MLFLOW_TRACKING_URI when set (the stages take it over
# tracking.uri too), else conf/tracking's embedded default. Not exported: a default here
# would override a tracking server named in tracking.uri.
MLFLOW_TRACKING_URI ?= sqlite:///mlflow.db
# torch's OpenMP threads spin while waiting; on a shared 2-core machine that made a
# forward ~9x slower (python -m marstrav.evaluation.benchmark). Sleep instead.
export OMP_WAIT_POLICY ?= PASSIVE
DEB_PACKAGES := libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri

.PHONY: setup repro navigate test test-slow lint format ui report bench clean-venv params constraints

setup: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	@missing=$$(for p in $(DEB_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages: $$missing"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing; \
	fi
	@test -x $(PY) || command -v python3.11 >/dev/null || { echo "error: python3.11 not found: install Python 3.11"\
	  "and its venv module (Debian/Ubuntu: apt-get install python3.11 python3.11-venv)" >&2; exit 2; }
	test -x $(PY) || python3.11 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -c constraints.txt -e '.[dev]'
	@test -d .git && { test -f .dvc/config || $(VENV)/bin/dvc init -q; } || true
	touch $(STAMP)

# The table (every stage up to the report); the closed-loop drives are `make navigate`.
repro: setup
	$(VENV)/bin/dvc repro report terrain_report

navigate: setup
	$(VENV)/bin/dvc repro navigate

test: setup
	$(VENV)/bin/pytest -q

test-slow: setup
	$(VENV)/bin/pytest -q -m slow

# ruff (pyproject.toml [tool.ruff]): lint and the formatter's check; CI runs it before the tests.
LINTED := src tests benchmarks pipelines
lint: setup
	$(VENV)/bin/ruff check $(LINTED)
	$(VENV)/bin/ruff format --check $(LINTED)

# Apply the formatter and ruff's safe fixes.
format: setup
	$(VENV)/bin/ruff check --fix $(LINTED)
	$(VENV)/bin/ruff format $(LINTED)

# Recompose params.yaml from conf/ (commit it; a test fails when the two disagree).
params: setup
	$(PY) -m marstrav.config compose --out params.yaml

# Speed figures of each stage -> reports/benchmarks/*.json (run on a quiet machine).
bench: setup
	for script in benchmarks/*.py; do $(PY) $$script || exit 1; done

# The ablation table, findings and figures from the stored metrics alone (seconds).
report: setup
	$(PY) pipelines/report.py -cd . -cn params hydra.run.dir=. hydra.output_subdir=null hydra/job_logging=stdout

ui: setup
	@$(PY) -m marstrav.tracking ui-url --tracking-uri $(MLFLOW_TRACKING_URI) --server-url http://127.0.0.1:5000
	$(VENV)/bin/mlflow ui --backend-store-uri $(MLFLOW_TRACKING_URI) --host 127.0.0.1 --port 5000

clean-venv:
	rm -rf $(VENV)

# Rewrite constraints.txt from the current environment (after changing a pin in pyproject.toml).
constraints: setup
	{ sed -n '1,3p' constraints.txt; $(PY) -m pip freeze --exclude-editable | grep -v '^marstrav'; } > constraints.txt.new
	mv constraints.txt.new constraints.txt
