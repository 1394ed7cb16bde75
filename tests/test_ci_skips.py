"""In CI (CI set) a missing engine, extra or compiled path fails its tests instead of skipping them."""

from __future__ import annotations

import pytest

from tests.conftest import require_backend, require_compiled


def test_a_missing_compiled_path_skips_outside_ci(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception, match="numba: compiler failed"):
        require_compiled(False, "numba: compiler failed")
    require_compiled(True, "compiled")  # available: nothing happens


def test_a_missing_compiled_path_fails_in_ci(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="unavailable in CI: numba: compiler failed"):
        require_compiled(False, "numba: compiler failed")
    require_compiled(True, "compiled")


def test_a_missing_backend_fails_in_ci(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="not installed in CI"):
        require_backend("no_such_engine_kneetune")
