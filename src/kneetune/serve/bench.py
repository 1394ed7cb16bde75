"""``kneetune bench serve-latency|serve-soak|serve-leg``: the clinic screen's targets, measured in real browsers.

* **latency**: a simulated newton session at real-time pace started from the page; for each
  update, from the end of its gait cycle in the plant (the server's clock when the paced cycle
  ends) to the page having drawn it (the browser's clock after the frame that draws it; one
  machine, one clock); the baseline in the same run is the same path up to the message's
  arrival in the page, before drawing.  Target: p95 <= 100 ms.
* **soak**: a simulated session at 20 x real time for 10 minutes, driven through the API, with
  two observer pages: every update in the run directory (``cycles.jsonl`` and the trial's
  Parquet record) and on both pages, none missing; the server's resident memory from the
  session's first update to its last.  Target: nothing missing, growth < 50 MB.
* **leg**: a virtual-leg session started from the page while two browsers watch, its loop
  timing measured as ``kneetune bench leg`` measures it (the control process' period
  histogram, rate = ticks over the window's wall time), beside ``bench leg``'s own row (an FPI
  trial in the tuner process, no server) measured in the same run.  Target: 300 Hz +-1 %,
  p99 <= 4 ms.  Needs the opensourceleg SDK (``.venv-osl``).

The machine's load average is written beside every figure.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np

from kneetune.report.benchmarks_md import section_preamble, update_section
from kneetune.serve.browser import Served, browser, kt, start_session, wait

#: a session that does not end by success (the success window can never fill): the benchmark decides its length
ENDLESS = {"max_cycles": 100_000, "success_window": 100_000, "success_required": 100_000}


def _load() -> str:
    a, b, c = os.getloadavg()
    return f"{a:.2f} / {b:.2f} / {c:.2f} (1 / 5 / 15 min), {os.cpu_count()} cores"


def _pct(values: list[float]) -> dict[str, float | int | None]:
    if not values:
        return {"n": 0, "p50_ms": None, "p95_ms": None, "p99_ms": None, "max_ms": None}
    v = np.asarray(values, dtype=float)
    return {"n": int(v.size), "p50_ms": float(np.percentile(v, 50)), "p95_ms": float(np.percentile(v, 95)),
            "p99_ms": float(np.percentile(v, 99)), "max_ms": float(v.max())}


def _api(served: Served, method: str, path: str, body: Any = None) -> Any:
    req = urllib.request.Request(served.base + path, method=method,
                                 data=None if body is None else json.dumps(body).encode(),
                                 headers={"Authorization": f"Bearer {served.token}", "Content-Type": "application/json",
                                          "X-Kneetune-Client": "bench"})
    with urllib.request.urlopen(req, timeout=30) as r:
        return json.loads(r.read() or b"null")


def _fmt(v: Any, spec: str = ".1f") -> str:
    return "-" if v is None else format(v, spec)


# -- latency ---------------------------------------------------------------------------------------------
def run_latency(out: Path, *, seconds: float = 60.0, src: Path | None = None, command: str = "") -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="kneetune-bench-serve-") as tmp:
        served = Served(Path(tmp) / "runs", src)
        page = None
        try:
            page = browser()
            page.get(served.url(client="bench-latency"))
            wait(lambda: kt(page, "window.kt.controller") == "bench-latency", what="control")
            start_session(page, pace="realtime", speed=1.0, max_cycles=ENDLESS["max_cycles"],
                          window=ENDLESS["success_window"], required=ENDLESS["success_required"])
            wait(lambda: kt(page, "window.kt.state") == "running", 300, "the session to run")
            load0 = _load()
            time.sleep(seconds)
            drawn = [float(x) for x in kt(page, "window.kt.latencies")]
            received = [float(x) for x in kt(page, "window.kt.received_latencies")]
            costs = [float(x) for x in kt(page, "window.kt.draw_costs")]
            gaps = int(kt(page, "window.kt.gaps"))
            page.find_element("id", "stop").click()
            wait(lambda: kt(page, "window.kt.state") == "stopped", 60, "stopped")
        finally:
            if page is not None:
                page.quit()
            served.kill()
    d: dict[str, Any] = dict(_pct(drawn))
    r: dict[str, Any] = dict(_pct(received))
    c: dict[str, Any] = dict(_pct(costs))
    res: dict[str, Any] = {"seconds": seconds, "drawn": d, "received": r, "draw_cost": c, "gaps": gaps,
                           "load": load0, "load_end": _load()}
    ok = d["p95_ms"] is not None and d["p95_ms"] <= 100.0
    body = (f"<!-- written by kneetune.serve.bench.run_latency -->\n## Clinic screen: cycle-to-screen latency\n\n"
            f"{section_preamble(command)}- load average: {res['load']} at the start, {res['load_end']} at the end\n\n"
            "A simulated adult walking at real-time pace with the newton tuner, started from the page in Debian's "
            "chromium (headless, selenium). Latency per update: from the end of its gait cycle in the plant "
            "(server clock) to the page having drawn it (browser clock, after the frame); baseline in the same "
            "run: to the message's arrival in the page, before drawing.\n\n"
            "| path | updates | p50 [ms] | p95 [ms] | p99 [ms] | max [ms] | target |\n"
            "|---|---:|---:|---:|---:|---:|---|\n"
            f"| end of cycle -> drawn | {d['n']} | {_fmt(d['p50_ms'])} | {_fmt(d['p95_ms'])} | {_fmt(d['p99_ms'])} | "
            f"{_fmt(d['max_ms'])} | p95 <= 100 ms: {'met' if ok else 'missed'} |\n"
            f"| end of cycle -> received (baseline) | {r['n']} | {_fmt(r['p50_ms'])} | {_fmt(r['p95_ms'])} | "
            f"{_fmt(r['p99_ms'])} | {_fmt(r['max_ms'])} | |\n"
            f"| the page's drawing of one frame (all six charts) | {c['n']} | {_fmt(c['p50_ms'])} | "
            f"{_fmt(c['p95_ms'])} | {_fmt(c['p99_ms'])} | {_fmt(c['max_ms'])} | |\n"
            f"\nUpdates missing on the page: {gaps}.\n")
    update_section(out, "serve-latency", body)
    return res


# -- soak ---------------------------------------------------------------------------------------------------
def run_soak(out: Path | None, *, minutes: float = 10.0, speed: float = 20.0, observers: int = 2,
             src: Path | None = None, command: str = "") -> dict[str, Any]:
    """The soak; ``out`` None: measure only (the ``slow`` test)."""
    import pyarrow.parquet as pq

    with tempfile.TemporaryDirectory(prefix="kneetune-bench-serve-") as tmp:
        served = Served(Path(tmp) / "runs", src)
        pages: list[Any] = []
        try:
            for i in range(observers):
                p = browser()
                p.get(served.url(client=f"observer-{i}", role="observer"))
                pages.append(p)
            sid = _api(served, "POST", "/api/sessions", {"plant": "simulator", "subject": "adult", "tuner": "newton",
                                                         "pace": "realtime", "speed": speed, "protocol": ENDLESS})["id"]
            wait(lambda: _api(served, "GET", f"/api/sessions/{sid}")["updates"] >= 1, 300, "the first update")
            wait(lambda: all(kt(q, "window.kt.session") == sid for q in pages), 60, "the observers to attach")
            rss0, t0 = served.rss_mb(), time.monotonic()
            u0 = _api(served, "GET", f"/api/sessions/{sid}")["updates"]
            load0 = _load()
            rss = [rss0]
            while time.monotonic() - t0 < 60.0 * minutes:
                time.sleep(10.0)
                rss.append(served.rss_mb())
            status = _api(served, "GET", f"/api/sessions/{sid}")
            rss1, t1 = served.rss_mb(), time.monotonic()
            _api(served, "POST", f"/api/sessions/{sid}/stop")
            wait(lambda: _api(served, "GET", f"/api/sessions/{sid}")["state"] == "stopped", 120, "stopped")
            final = _api(served, "GET", f"/api/sessions/{sid}")
            run = served.runs_dir / "serve" / sid
            wait(lambda: all(kt(p, "window.kt.state") == "stopped" for p in pages), 60, "the pages to see the end")
            time.sleep(2.0)
            n = int(final["updates"])
            lines = [json.loads(x) for x in (run / "cycles.jsonl").read_text().splitlines()]
            parquet = pq.read_table(run / "trials" / "trial_0000.parquet").num_rows
            seen = [{"received": int(kt(p, "window.kt.received")), "gaps": int(kt(p, "window.kt.gaps")),
                     "last_seq": int(kt(p, "window.kt.lastSeq"))} for p in pages]
        finally:
            for p in pages:
                p.quit()
            served.kill()
    cycle_s = (t1 - t0) / max(1, status["updates"] - u0)
    res = {
        "minutes": minutes, "speed": speed, "observers": observers, "updates": n,
        "run_dir_updates": len(lines), "run_dir_seq_ok": [r["seq"] for r in lines] == list(range(len(lines))),
        "parquet_rows": parquet, "pages": seen,
        "missing_run_dir": n - len(lines), "missing_pages": [n - s["received"] for s in seen],
        "rss_start_mb": rss0, "rss_end_mb": rss1, "rss_growth_mb": rss1 - rss0, "rss_max_mb": max(rss),
        "updates_per_s": 1.0 / cycle_s if cycle_s > 0 else None, "load": load0, "load_end": _load(),
    }
    if out is not None:
        ok_missing = res["missing_run_dir"] == 0 and parquet == n and all(m == 0 for m in res["missing_pages"]) \
            and all(s["gaps"] == 0 for s in seen) and res["run_dir_seq_ok"]
        ok_mem = res["rss_growth_mb"] < 50.0
        body = (f"<!-- written by kneetune.serve.bench.run_soak -->\n## Clinic screen: soak\n\n"
                f"{section_preamble(command)}- load average: {res['load']} at the start, {res['load_end']} at the end"
                f"\n\nA simulated adult with the newton tuner at {speed:g} x real time for {minutes:g} min (a success "
                f"window that cannot fill, so the session runs until stopped), driven through the API, with "
                f"{observers} observer pages in Debian's chromium.\n\n"
                "| figure | value | target |\n|---|---:|---|\n"
                f"| updates walked | {n} | |\n"
                f"| updates per second (achieved; a {speed:g} x real-time adult walks ~{speed / 1.05:.0f}) | "
                f"{_fmt(res['updates_per_s'])} | |\n"
                f"| missing from the run directory (cycles.jsonl, trial Parquet rows {parquet}) | "
                f"{res['missing_run_dir']} | 0: {'met' if ok_missing else 'missed'} |\n"
                f"| missing from the pages (each observer; gaps) | {', '.join(map(str, res['missing_pages']))} "
                f"({', '.join(str(s['gaps']) for s in seen)}) | 0 |\n"
                f"| server resident memory at the first update / at the end / max [MB] | {rss0:.1f} / {rss1:.1f} / "
                f"{max(rss):.1f} | |\n"
                f"| server memory growth [MB] | {res['rss_growth_mb']:.1f} | < 50: {'met' if ok_mem else 'missed'} |\n")
        update_section(out, "serve-soak", body)
    return res


# -- the virtual leg -----------------------------------------------------------------------------------------
def run_leg(out: Path, *, seconds: float = 60.0, subject: str = "adult", src: Path | None = None,
            command: str = "") -> dict[str, Any]:
    from kneetune.hardware.bench import loop_timing
    from kneetune.hardware.sdk import require_sdk

    require_sdk()
    load_base = _load()
    base = loop_timing(subject, seconds, with_tuner=True)  # bench leg's row, this run
    with tempfile.TemporaryDirectory(prefix="kneetune-bench-serve-") as tmp:
        served = Served(Path(tmp) / "runs", src)
        pages: list[Any] = []
        try:
            a = browser()
            pages.append(a)
            a.get(served.url(client="bench-leg"))
            wait(lambda: kt(a, "window.kt.controller") == "bench-leg", what="control")
            b = browser()
            pages.append(b)
            b.get(served.url(client="observer", role="observer"))
            start_session(a, plant="virtual-leg", tuner="fpi", pace="realtime", max_cycles=ENDLESS["max_cycles"],
                          window=ENDLESS["success_window"], required=ENDLESS["success_required"])
            wait(lambda: kt(a, "window.kt.state") == "running", 300, "the leg session to run")
            sid = kt(a, "window.kt.session")
            wait(lambda: kt(b, "window.kt.session") == sid, 60, "the observer to attach")
            load0 = _load()
            time.sleep(seconds)
            received = [int(kt(p, "window.kt.received")) for p in pages]
            a.find_element("id", "stop").click()
            wait(lambda: kt(a, "window.kt.state") == "stopped", 120, "stopped")
            run = served.runs_dir / "serve" / sid
            status = wait(lambda: (json.loads((run / "session.json").read_text()).get("leg") or {}).get("ticks")
                          and json.loads((run / "session.json").read_text()), 60, "the leg's timing")
        finally:
            for p in pages:
                p.quit()
            served.kill()
    leg = status["leg"]
    res = {"seconds": seconds, "serve": leg, "bench_leg": base, "updates": status["updates"], "received": received,
           "load": load0, "load_base": load_base, "load_end": _load()}

    def ok(rate: float | None, p99: float | None) -> str:
        good = rate is not None and p99 is not None and abs(rate - 300.0) <= 3.0 and p99 <= 4.0
        return "300 Hz +-1 %, p99 <= 4 ms: " + ("met" if good else "missed")

    body = (f"<!-- written by kneetune.serve.bench.run_leg -->\n## Clinic screen: a virtual-leg session from the page"
            f"\n\n{section_preamble(command)}- load average: {res['load_base']} (bench leg row), {res['load']} "
            f"(serve session), {res['load_end']} at the end\n\n"
            f"The virtual leg (paced control process at 300 Hz and the watchdog, `kneetune leg run --virtual`'s) "
            f"started from the page, with FPI in the serving process, for {seconds:g} s while two chromium pages "
            "(the controller and an observer) draw every cycle; timed as `kneetune bench leg` times it. Beside it, "
            "`bench leg`'s own row (an FPI trial, no server) from the same run.\n\n"
            "| run | ticks | mean rate [Hz] | p99 period [ms] | max period [ms] | late ticks | watchdog trips | "
            "target |\n|---|---:|---:|---:|---:|---:|---:|---|\n"
            f"| serve session, 2 browsers watching ({status['updates']} updates) | {leg.get('ticks')} | "
            f"{_fmt(leg.get('rate_hz'), '.2f')} | {_fmt(leg.get('period_p99_ms'), '.2f')} | "
            f"{_fmt(leg.get('period_max_ms'), '.2f')} | {leg.get('late_ticks')} | "
            f"{len(leg.get('watchdog_trips') or [])} | {ok(leg.get('rate_hz'), leg.get('period_p99_ms'))} |\n"
            f"| bench leg: FPI trial, no server (baseline) | {base.get('ticks')} | "
            f"{_fmt(base.get('rate_hz_mean'), '.2f')} | {_fmt(base.get('period_p99_ms'), '.2f')} | "
            f"{_fmt(base.get('period_max_ms'), '.2f')} | "
            f"{base.get('late_ticks')} | | {ok(base.get('rate_hz_mean'), base.get('period_p99_ms'))} |\n")
    update_section(out, "serve-leg", body)
    return res
