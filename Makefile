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
# MyoSuite's OSL model and controller: myosuite 3.0.0 pins gymnasium < 1.3 and its viewer rich < 15, .venv has
# gymnasium 1.4 and rich 15: its own environment, with OSMesa from Debian for off-screen rendering
VENV_MYO := .venv-myosuite
PY_MYO := $(VENV_MYO)/bin/python
STAMP_MYO := $(VENV_MYO)/.installed

.PHONY: demo test test-all bench lint typecheck clean osl rl myosuite serve chromium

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

$(STAMP_MYO): requirements-myosuite.lock pyproject.toml
	test -e /usr/lib/x86_64-linux-gnu/libOSMesa.so.8 || test -e /usr/lib/aarch64-linux-gnu/libOSMesa.so.8 || \
		{ apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q libosmesa6; }
	test -x $(PY_MYO) || $(PYTHON) -m venv $(VENV_MYO)
	$(PY_MYO) -m pip install -q --upgrade pip==25.3
	$(PY_MYO) -m pip install -q -r requirements-myosuite.lock
	$(PY_MYO) -m pip install -q --no-deps -e .
	touch $(STAMP_MYO)

myosuite: $(STAMP_MYO)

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

test: $(STAMP) $(STAMP_RL) $(STAMP_OSL) $(STAMP_MYO) chromium
	$(PY) -m pytest -q
	$(PY_OSL) -m pytest -q tests/hardware
	$(PY_MYO) -m pytest -q tests/myosuite

test-all: $(STAMP) $(STAMP_RL) $(STAMP_OSL) $(STAMP_MYO) chromium
	$(PY) -m pytest -q -m ""
	$(PY_OSL) -m pytest -q -m "" tests/hardware
	$(PY_MYO) -m pytest -q -m "" tests/myosuite

bench: $(STAMP)
	$(PY) -m kneetune.cli.main bench all --out BENCHMARKS.md

lint: $(STAMP)
	$(PY) -m ruff check src tests
	$(PY) -m mypy
	$(VENV)/bin/lint-imports

clean:
	rm -rf $(VENV) $(VENV_OSL) $(VENV_MYO) build *.egg-info src/*.egg-info
