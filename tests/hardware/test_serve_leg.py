"""A ``kneetune serve`` session on the virtual leg (needs .venv-osl: make test runs tests/hardware there): the leg's
processes are the control and watchdog of ``leg run --virtual``, the server runs the tuner; the run directory has
the rendered impedance; Safe stops the actuator through the control process and leaves no process behind."""

from __future__ import annotations

import importlib.util
import json
import time
from pathlib import Path
from typing import Any

import pytest

from tests.hardware.conftest import require_sdk

TOKEN = "leg-test-token"
H = {"Authorization": f"Bearer {TOKEN}", "X-Kneetune-Client": "clinician"}


def _client(tmp_path: Path) -> Any:
    if importlib.util.find_spec("fastapi") is None:
        pytest.skip("needs the serve extra (fastapi) in this environment")
    from fastapi.testclient import TestClient

    from kneetune.serve.app import create_app

    return TestClient(create_app(tmp_path, TOKEN))


def _wait(c: Any, sid: str, cond: Any, timeout: float = 240.0) -> dict[str, Any]:
    end = time.monotonic() + timeout
    while True:
        s: dict[str, Any] = c.get(f"/api/sessions/{sid}", headers=H).json()
        if cond(s):
            return s
        assert time.monotonic() < end, s
        time.sleep(0.1)


def _start(c: Any, subject: str, tuner: str) -> str:
    """A virtual-leg session that walks on (its success rule never ends it); its id."""
    body = {"plant": "virtual-leg", "subject": subject, "tuner": tuner,
            "protocol": {"max_cycles": 1000, "success_window": 1000, "success_required": 1000}}
    r = c.post("/api/sessions", headers=H, json=body)
    assert r.status_code == 200, r.text
    sid: str = r.json()["id"]
    return sid


def test_a_virtual_leg_session_and_safe(tmp_path: Path) -> None:
    require_sdk()
    import pyarrow.parquet as pq

    with _client(tmp_path) as c:
        sid = _start(c, "adult-compass", "fpi")
        s = _wait(c, sid, lambda s: s["updates"] >= 3)
        assert s["leg"]["rate_hz"] is not None and s["leg"]["ticks"] > 0
        trial = c.app.state.server.sessions[sid].trial
        control = trial.leg.session.control
        assert control.is_alive() and control.pid is not None
        assert c.post(f"/api/sessions/{sid}/safe", headers=H).status_code == 200
        s = _wait(c, sid, lambda s: s["state"] == "stopped")
        run = tmp_path / "serve" / sid
        rows = [json.loads(x) for x in (run / "cycles.jsonl").read_text().splitlines()]
        assert all(r["rendered"] is not None and len(r["rendered"]) == 12 for r in rows)
        table = pq.read_table(run / "trials" / "trial_0000.parquet")
        assert "K_rendered_STF" in table.column_names and table.num_rows == len(rows)
        actions = [e["action"] for e in c.get(f"/api/sessions/{sid}/events", headers=H).json()]
        assert "safe" in actions and actions.index("safe") < actions.index("stopped")
        _wait(c, sid, lambda s: not control.is_alive(), 30)
        assert control.exitcode == 0
        assert not trial.leg.session.watchdog.is_alive()


def test_a_virtual_leg_session_on_the_footed_adult_runs_at_the_legs_rate(tmp_path: Path) -> None:
    """The page's default subject is the footed adult (a 900-Hz walker): the serve layer's virtual leg runs
    it at the leg's default 300 Hz (3 physics ticks per control tick, watchdog deadline 8.33 ms), as
    ``leg run`` does; before, at 900 Hz, the watchdog's 2.78 ms deadline stopped such a session on this
    host within seconds.  Counted in ticks: the session walks an update, and its ticks run at 300 Hz of leg
    time (the leg time of the walked cycles over the ticks run).  Whether the host pauses the loop past the
    deadline is the host's, not the code's, so a trip is not asserted on here (``bench serve-leg`` measures
    it: BENCHMARKS.md, serve-leg)."""
    require_sdk()
    with _client(tmp_path) as c:
        sid = _start(c, "adult", "newton")
        s = _wait(c, sid, lambda s: s["updates"] >= 1 or s["state"] in ("stopped", "error"))
        assert s["state"] != "error", s
        assert s["leg"]["rate_target_hz"] == 300.0
        assert s["leg"]["watchdog_deadline_ms"] == pytest.approx(2.5e3 / 300.0)  # 2.5 periods
        trial = c.app.state.server.sessions[sid].trial
        plant_ticks = int(trial.leg.session.source.status.a[0])
        ring = trial.leg.session.source.ring
        from kneetune.hardware.shm import COL

        last = ring.rows(ring.count - 1, ring.count)
        assert float(last[COL["t_s"]][0]) * 300.0 == pytest.approx(float(last[COL["tick"]][0]))  # leg time at 300 Hz
        assert plant_ticks > 0
        if s["state"] != "stopped":
            assert c.post(f"/api/sessions/{sid}/safe", headers=H).status_code == 200
        _wait(c, sid, lambda s: s["state"] == "stopped")
        control = trial.leg.session.control
        _wait(c, sid, lambda s: not control.is_alive(), 30)
        assert control.exitcode == 0
