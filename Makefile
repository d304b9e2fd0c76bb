# Two commands do all set-up on a fresh machine with Python 3.11:
#   make demo   -- creates .venv, installs crestrl with its 'train' extra, runs the main job
#                  into runs/demo (which it owns: a second run replaces it once it has finished)
#   make test   -- creates .venv, installs the dev extras, runs lint, type checks and tests
#   make test-marl -- creates .venv-marl, installs the dev and benchmarl extras, runs the
#                  BenchMARL tests (skipped by make test)
#   make docs   -- creates .venv, installs the docs extra, builds the site into docs/_build/html
#                  (warnings are errors; the tutorials run with small budgets while it builds)
#   make docs-check -- builds the site, then opens it and `crestrl view` pages in headless
#                  Chromium (Debian's chromium and chromium-driver, apt-get installed if missing)
PYTHON ?= python3.11
VENV   ?= .venv
BIN    := $(VENV)/bin
PIP    := $(BIN)/python -m pip
export OMP_NUM_THREADS ?= 1

.PHONY: demo test test-ray test-marl docs docs-fast docs-check chromium lint typecheck pytest bench bench-quick clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip

$(VENV)/.installed: $(BIN)/python pyproject.toml constraints.txt
	$(PIP) install -q -c constraints.txt -e .
	touch $@

$(VENV)/.installed-train: $(BIN)/python pyproject.toml constraints.txt
	$(PIP) install -q -c constraints.txt -e '.[train]'
	touch $(VENV)/.installed $@

$(VENV)/.installed-dev: $(BIN)/python pyproject.toml constraints.txt
	$(PIP) install -q -c constraints.txt -e '.[dev]'
	touch $(VENV)/.installed $(VENV)/.installed-train $@

$(VENV)/.installed-docs: $(BIN)/python pyproject.toml constraints.txt
	$(PIP) install -q -c constraints.txt -e '.[docs]'
	touch $(VENV)/.installed $(VENV)/.installed-train $@

# The demo trains DDPG, so it needs the 'train' extra (torch). It owns runs/demo: --force
# replaces the previous demo, and only once the new one is complete.
demo: $(VENV)/.installed-train
	$(BIN)/crestrl demo --out runs/demo --force

lint: $(VENV)/.installed-dev
	$(BIN)/ruff check src tests benchmarks tools docs
	$(BIN)/ruff format --check src tests benchmarks tools docs

typecheck: $(VENV)/.installed-dev
	$(BIN)/mypy

pytest: $(VENV)/.installed-dev
	$(BIN)/pytest -q

test: lint typecheck pytest

# The optional 'ray' extra (Ray Tune sweeps, rollout workers) and the tests that need it, which
# `make test` skips without it.
$(VENV)/.installed-ray: $(VENV)/.installed-dev
	$(PIP) install -q -c constraints.txt -e '.[dev,ray]'
	touch $@

test-ray: $(VENV)/.installed-ray
	$(BIN)/pytest -q -m ray

# The optional 'benchmarl' extra (crestrl's tasks in BenchMARL, crestrl.integrations.benchmarl;
# `python benchmarks/baselines.py --marl`) and the tests that need it, which `make test` skips
# without it. BenchMARL 1.5 needs torchrl < 0.12, older than the 'clients' extra's, so the
# extra has a virtualenv of its own, MARL_VENV (same Python, same constraints).
MARL_VENV ?= .venv-marl
MARL_BIN  := $(MARL_VENV)/bin

$(MARL_BIN)/python:
	$(PYTHON) -m venv $(MARL_VENV)
	$(MARL_BIN)/python -m pip install -q --upgrade pip

$(MARL_VENV)/.installed-marl: $(MARL_BIN)/python pyproject.toml constraints.txt
	$(MARL_BIN)/python -m pip install -q -c constraints.txt -e '.[dev,benchmarl]'
	touch $@

test-marl: $(MARL_VENV)/.installed-marl
	$(MARL_BIN)/pytest -q -m benchmarl

# -W: any warning fails (broken cross-references, bad docstring markup, a public name without
# a docstring); -n: every reference into crestrl is checked; -E: every page is read again, so
# no warning hides in a saved environment. Needs nothing but PyPI. Doctrees that builds before
# -d wrote into the site (they hold this checkout's paths) are removed first.
docs: $(VENV)/.installed-docs
	rm -rf docs/_build/html/.doctrees
	$(BIN)/sphinx-build -E -W --keep-going -n -q -b html -d build/doctrees docs docs/_build/html
	@echo "docs: docs/_build/html/index.html"

# The same build without running the tutorials (their pages show the code, no outputs): for
# iterating on the other pages. `make docs` is the build that counts.
docs-fast: $(VENV)/.installed-docs
	rm -rf docs/_build/html/.doctrees
	CRESTRL_DOCS_TUTORIALS=0 $(BIN)/sphinx-build -E -W --keep-going -n -q -b html -d build/doctrees docs docs/_build/html
	@echo "docs (tutorials not run): docs/_build/html/index.html"

# The browser checks (tests marked 'browser' and tests/docs/test_built_html.py): `crestrl view`
# pages play without a script error and draw the trajectory file's positions (to 1e-6), on a
# simulate run and on reproduce's videos; the built report and Getting started have no script
# error and no table or code block wider than their column; the built HTML holds no raw
# backticks and no prose shown as a type. The browser is the system's: Debian's chromium and
# chromium-driver, installed with apt-get when missing (root, or sudo); nothing downloads a
# browser. DOCS_CHECK_BUILD is the build it checks: docs (default, the full build), docs-fast
# (tutorials not run), or empty to check the site already in docs/_build/html. Under
# docs-check a missing browser or site fails the checks (CRESTRL_DOCS_CHECK=1) instead of
# skipping them.
DOCS_CHECK_BUILD ?= docs
CHROMIUM_PACKAGES := chromium chromium-driver

$(VENV)/.installed-browser: $(BIN)/python pyproject.toml constraints.txt
	$(PIP) install -q -c constraints.txt -e '.[dev,docs,browser]'
	touch $(VENV)/.installed $(VENV)/.installed-train $(VENV)/.installed-dev $(VENV)/.installed-docs $@

chromium:
	@if command -v chromium >/dev/null 2>&1 && command -v chromedriver >/dev/null 2>&1; then \
	  :; \
	elif command -v apt-get >/dev/null 2>&1; then \
	  echo "docs-check: installing Debian's $(CHROMIUM_PACKAGES)"; \
	  SUDO=$$([ "$$(id -u)" = 0 ] || echo sudo); \
	  $$SUDO apt-get update -q && $$SUDO apt-get install -y -q --no-install-recommends $(CHROMIUM_PACKAGES); \
	else \
	  echo "docs-check needs chromium and chromedriver (Debian: apt-get install $(CHROMIUM_PACKAGES))"; \
	  exit 1; \
	fi

docs-check: $(VENV)/.installed-browser chromium $(DOCS_CHECK_BUILD)
	CRESTRL_DOCS_CHECK=1 $(BIN)/pytest -q -p no:cacheprovider tests/browser tests/docs/test_built_html.py

# Stable-Baselines3 (the optional 'bench' extra) is installed if it can be; without it the
# training comparison is recorded as skipped.
bench: $(VENV)/.installed-dev
	-$(PIP) install -q -c constraints.txt -e '.[bench]'
	$(BIN)/crestrl bench --out runs/bench --force

bench-quick: $(VENV)/.installed-dev
	-$(PIP) install -q -c constraints.txt -e '.[bench]'
	$(BIN)/crestrl bench --quick --out runs/bench-quick --force

clean:
	rm -rf $(VENV) $(MARL_VENV) build dist src/*.egg-info .pytest_cache .mypy_cache .ruff_cache docs/_build docs/generated
