"""The soak (a ``slow`` experiment, also ``kneetune bench serve-soak``): a simulated session at 20 x real time for
10 minutes with two observer pages: no update missing from the run directory or the pages, server memory grows
less than 50 MB."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from tests.conftest import require_extra

require_extra("selenium", "serve")
require_extra("fastapi", "serve")

from kneetune.serve.browser import chromium_missing  # noqa: E402

SRC = Path(__file__).parents[2] / "src"


@pytest.mark.slow
def test_soak_two_observers_20x_real_time_10_minutes() -> None:
    why = chromium_missing()
    if why:
        if os.environ.get("CI"):
            pytest.fail(why)
        pytest.skip(why)
    from kneetune.serve.bench import run_soak

    res = run_soak(None, minutes=10.0, speed=20.0, observers=2, src=SRC)
    assert res["updates"] > 1000
    assert res["missing_run_dir"] == 0 and res["run_dir_seq_ok"] and res["parquet_rows"] == res["updates"]
    assert res["missing_pages"] == [0, 0] and [p["gaps"] for p in res["pages"]] == [0, 0]
    assert res["rss_growth_mb"] < 50.0, res
