# kneetune: every target bootstraps the pinned .venv it needs by itself.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# the rl extra (SB3 + torch, ~5 GB with PyPI's CUDA torch) on top of .venv: `make test` needs it, `make demo` not
STAMP_RL := $(VENV)/.installed-rl
# the hardware environment: the opensourceleg SDK pins numpy < 2, opensim needs >= 2.1
VENV_OSL := .venv-osl
PY_OSL := $(VENV_OSL)/bin/python
STAMP_OSL := $(VENV_OSL)/.installed

.PHONY: demo test test-all bench lint typecheck clean osl rl serve chromium

$(STAMP): requirements.lock pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip==25.3
	$(PY) -m pip install -q -r requirements.lock
	$(PY) -m pip install -q --no-deps -e .
	touch $(STAMP)

$(STAMP_RL): $(STAMP) requirements-rl.lock
	$(PY) -m pip install -q -r requirements.lock -r requirements-rl.lock
	touch $(STAMP_RL)

rl: $(STAMP_RL)

$(STAMP_OSL): requirements-osl.lock pyproject.toml
	test -x $(PY_OSL) || $(PYTHON) -m venv $(VENV_OSL)
	$(PY_OSL) -m pip install -q --upgrade pip==25.3
	$(PY_OSL) -m pip install -q -r requirements-osl.lock
	$(PY_OSL) -m pip install -q --no-deps -e .
	touch $(STAMP_OSL)

osl: $(STAMP_OSL)

demo: $(STAMP)
	$(PY) -m kneetune.cli.main demo

# the clinic's screen (docs/clinic.md): prints its URL with the token, binds 127.0.0.1:8765
serve: $(STAMP)
	$(PY) -m kneetune.cli.main serve

# Debian's chromium and its driver for the browser tests of kneetune serve (installed when missing)
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
chromium:
	@command -v chromium >/dev/null && command -v chromedriver >/dev/null || \
	  { $(SUDO) apt-get update -q && $(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium chromium-driver; }

test: $(STAMP) $(STAMP_RL) $(STAMP_OSL) chromium
	$(PY) -m pytest -q
	$(PY_OSL) -m pytest -q tests/hardware

test-all: $(STAMP) $(STAMP_RL) $(STAMP_OSL) chromium
	$(PY) -m pytest -q -m ""
	$(PY_OSL) -m pytest -q -m "" tests/hardware

bench: $(STAMP)
	$(PY) -m kneetune.cli.main bench all --out BENCHMARKS.md

lint: $(STAMP)
	$(PY) -m ruff check src tests
	$(PY) -m mypy

clean:
	rm -rf $(VENV) $(VENV_OSL) build *.egg-info src/*.egg-info
