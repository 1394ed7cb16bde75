"""MyoSuite tests: they need the myosuite extra, which lives in .venv-myosuite (its gymnasium pin differs
from .venv's); `make test` runs tests/myosuite again there, where nothing is skipped."""

from __future__ import annotations

import importlib.util

import pytest


def require_myosuite() -> None:
    if importlib.util.find_spec("myosuite") is None:
        pytest.skip("needs the myosuite extra (.venv-myosuite, make myosuite)", allow_module_level=True)
