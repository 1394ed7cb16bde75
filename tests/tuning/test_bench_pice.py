"""The PICE offline-training benchmark: rows, its BENCHMARKS section, input checks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from kneetune.bench.pice import synthetic_samples, time_offline, write_offline_section
from kneetune.tuners.pice import PICEConfig


def test_synthetic_samples_are_a_linear_system_in_the_box() -> None:
    phases = synthetic_samples(30, seed=3)
    assert len(phases) == 4
    for x, u, g, xn in phases:
        assert x.shape == (30, 2) and u.shape == (30, 3) and xn.shape == (30, 2)
        assert np.all(np.abs(u) <= 1.0)
        np.testing.assert_allclose(g, PICEConfig().stage_cost(x, u))
        # consecutive samples within a 15-sample run chain: x_{n+1} = x'_n
        np.testing.assert_array_equal(x[1:15], xn[:14])


def test_time_offline_writes_its_section(tmp_path: Path) -> None:
    rows = time_offline(samples=20, repeats=1, python_baseline=False)
    assert [(r.source, r.kernel, r.samples_per_phase) for r in rows] == [("synthetic", "compiled", 20)]
    r = rows[0]
    assert r.best_s > 0 and len(r.iterations) == 4 and all(1 <= i <= 100 for i in r.iterations)
    md = tmp_path / "B.md"
    write_offline_section(md, rows, "kneetune bench pice-offline --samples 20", (1.25, 3.5))
    text = md.read_text()
    assert "load average (1 min) at the start / end: 1.2 / 3.5" in text
    assert "<!-- bench:pice-offline -->" in text and "| synthetic | paper | compiled | 20 |" in text


def test_time_offline_times_each_evaluation_on_the_same_data() -> None:
    rows = time_offline(samples=20, repeats=1, python_baseline=False, evaluations=("paper", "regularised"))
    assert [(r.source, r.evaluation) for r in rows] == [("synthetic", "paper"), ("synthetic", "regularised")]
    assert all(len(r.converged) == 4 for r in rows)
    with pytest.raises(ValueError, match="evaluation"):
        time_offline(samples=20, repeats=1, evaluations=("lstd",))


@pytest.mark.parametrize(("kw", "message"), [({"samples": 2}, "samples = 2"), ({"repeats": 0}, "repeats = 0")])
def test_time_offline_refuses_bad_sizes(kw: dict[str, int], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        time_offline(**kw)
