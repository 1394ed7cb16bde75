"""The myosuite engines: the package's model unchanged, the stand, the walker, the CLI."""

from __future__ import annotations

import hashlib
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.myosuite.conftest import require_myosuite

require_myosuite()

from kneetune.controller.prosthesis_fsm import OSL_DEFAULT_KNEE  # noqa: E402
from kneetune.impedance import Impedance  # noqa: E402
from kneetune.sim import myosuite_model as mm  # noqa: E402
from kneetune.sim.myosuite_backend import MyoOslWalker  # noqa: E402
from kneetune.sim.myosuite_sim import MyoSuiteSimulator  # noqa: E402


def _digest(folder: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(folder.rglob("*.xml")):
        h.update(p.read_bytes())
    return h.hexdigest()


def test_the_package_model_loads_unchanged_and_gets_the_added_parts_in_memory() -> None:
    folder = mm.model_path().parent
    before = _digest(folder)
    model, ix = mm.build_model()
    assert _digest(folder) == before
    assert len(ix.muscles) == 54
    assert model.actuator(mm.OSL_KNEE_MOTOR).gear[0] == pytest.approx(49.4)
    assert all(model.actuator(f"kt_pos_{j}").id >= 0 for j, _, _ in mm.DRIVEN_JOINTS)
    assert model.opt.timestep == pytest.approx(0.001)


@pytest.fixture(scope="module")
def bench() -> MyoSuiteSimulator:
    return MyoSuiteSimulator("myosuite-bench")


def test_the_stand_repeats_its_cycle_and_the_knee_swings(bench: MyoSuiteSimulator) -> None:
    res = bench.walk(OSL_DEFAULT_KNEE, cycles=2)
    assert not res.fell, res.fall_reason
    a, b = (np.array([[p.peak_deg, p.duration_s] for p in c.prosthetic.phases]) for c in res.cycles)
    np.testing.assert_array_equal(a, b)  # episodic: the same start, the same cycle
    swf, swe = res.cycles[0].prosthetic.phases[2], res.cycles[0].prosthetic.phases[3]
    assert 40.0 < swf.peak_deg < 130.0 and swe.peak_deg < swf.peak_deg
    assert res.cycles[0].duration_s == pytest.approx(mm.SAMPLE_CYCLE_S, abs=0.01)  # the hip's clock


def test_a_stiffer_swing_flexion_lowers_the_swing_peak(bench: MyoSuiteSimulator) -> None:
    arr = OSL_DEFAULT_KNEE.to_array()
    arr[2, 0] *= 2.5
    stiff = bench.walk(Impedance.from_array(arr))
    nominal = bench.walk(OSL_DEFAULT_KNEE)
    assert stiff.cycles[0].prosthetic.phases[2].peak_deg < nominal.cycles[0].prosthetic.phases[2].peak_deg - 3.0


def test_an_impedance_outside_the_range_is_refused(bench: MyoSuiteSimulator) -> None:
    arr = OSL_DEFAULT_KNEE.to_array()
    arr[0, 0] *= 10.0
    with pytest.raises(ValueError, match="STF K"):
        bench.walk(Impedance.from_array(arr))


def test_the_walker_keeps_its_pelvis_upright_and_moves_forward() -> None:
    w = MyoOslWalker()
    quats: list[np.ndarray] = []
    res, _ = w.run(OSL_DEFAULT_KNEE, cycles=2, on_step=lambda d: quats.append(d.xquat[w.index.root_body].copy()))
    assert not res.fell, res.fall_reason
    q = np.array(quats)
    assert np.max(np.abs(q - q[0])) < 5e-3  # held by the weld
    x = res.trace.col("pelvis_forward_m")
    assert x[-1] - x[0] > 0.5
    assert res.trace.col("pelvis_height_m").min() > 0.6


def test_walk_renders_a_strip_and_plots_off_screen(tmp_path: Path) -> None:
    png, plot = tmp_path / "strip.png", tmp_path / "plot.png"
    env = {**os.environ, "MUJOCO_GL": "osmesa"}
    out = subprocess.run(
        [sys.executable, "-m", "kneetune.cli.main", "walk", "--backend", "myosuite-bench", "--cycles", "1",
         "--json", "--render", str(png), "--plot", str(plot)],
        capture_output=True, text=True, env=env, timeout=600, check=False,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    res = json.loads(out.stdout)
    assert res["backend"] == "myosuite-bench" and not res["fell"] and len(res["cycles"]) == 1
    from PIL import Image

    img = np.asarray(Image.open(png))
    assert img.shape[1] == 8 * img.shape[0] * 320 // 400  # 8 frames of 320 x 400
    assert img.max() > 50  # something was drawn
    assert plot.stat().st_size > 1000


def test_render_is_refused_on_other_engines(tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "kneetune.cli.main", "walk", "--backend", "mujoco", "--render", str(tmp_path / "x.png")],
        capture_output=True, text=True, timeout=300, check=False,
    )
    assert out.returncode == 2 and "--render needs a myosuite backend" in out.stderr
    assert not (tmp_path / "x.png").exists()


def test_newton_tunes_the_knee_on_the_stand(tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "kneetune.cli.main", "tune", "--backend", "myosuite-bench", "--tuner", "newton",
         "--trials", "1", "--workers", "1", "--max-cycles", "40", "--json", "--out", str(tmp_path / "run")],
        capture_output=True, text=True, timeout=900, check=False,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    summary = json.loads(out.stdout)
    assert summary["success_rate"] == 1.0, summary
    assert math.isfinite(summary["tuning_cycles_mean"]) and summary["tuning_cycles_mean"] <= 40
    # the benchmark section reads the same run
    from kneetune.bench.myosuite import format_section, read_tune_run

    row = read_tune_run(tmp_path / "run")
    assert (row.trials, row.success_rate, row.within_target, row.max_cycles) == (1, 1.0, 1.0, 40)
    assert row.cycles_mean == summary["tuning_cycles_mean"]
    text = format_section("kneetune bench myosuite", [], [row])
    assert "| newton | myosuite-bench | myosuite-bench | 1 | 100 % | 100 % |" in text
