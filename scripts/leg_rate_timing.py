"""Watchdog trips of the paced virtual leg under each design of its rate and deadline, in one run.

Designs (``--designs``, comma-separated ``RATE[:DEADLINE_MS]``): the leg at RATE Hz with the watchdog's
deadline DEADLINE_MS (default: 2.5 periods).  Each design runs ``--seconds`` of paced loop idle and
``--seconds`` with an FPI trial in the tuner process (``kneetune.hardware.bench.loop_timing``), the
designs interleaved ``--repeats`` times so that they see the same load.  Per row: the leg time it ran
(a watchdog trip ends it), the trips, the tick periods over its deadline, the host's pauses of the
control process longer than the margin a 900- and a 300-Hz loop have before their watchdog takes over
(1.5 periods: 1.67 and 5 ms; :func:`kneetune.hardware.bench.pauses_over`), the rate, p99 and largest
period, the steal time of the machine's CPUs over the row (``/proc/stat``) and ``/proc/loadavg``.

    PYTHONPATH=src .venv-osl/bin/python scripts/leg_rate_timing.py --subject adult \\
        --designs 900,900:8.333,300 --seconds 20
"""

from __future__ import annotations

import argparse
import json

from kneetune.hardware.bench import loop_timing
from kneetune.hardware.direct import LegSettings


def _steal_ms() -> float:
    """Steal time of all CPUs since boot [ms] (``/proc/stat``, in clock ticks of 10 ms)."""
    with open("/proc/stat") as f:
        return 10.0 * float(f.readline().split()[8])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--subject", default="adult")
    ap.add_argument("--designs", default="900,900:8.333,300")
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    designs = []
    for d in a.designs.split(","):
        rate, _, ms = d.partition(":")
        designs.append((float(rate), float(ms) * 1e-3 if ms else None))
    rows = []
    print("| design | tuner | ran [s] | watchdog trips | periods > deadline | pauses > 1.67 / > 5 ms | rate [Hz] | "
          "p99 [ms] | max [ms] | CPU steal [ms] | /proc/loadavg |")
    print("|---|---|---:|---:|---:|---|---:|---:|---:|---:|---|")
    for _ in range(a.repeats):
        for rate, deadline in designs:
            for tuner in (False, True):
                steal0 = _steal_ms()
                r = loop_timing(a.subject, a.seconds, with_tuner=tuner, settings=LegSettings(rate_hz=rate),
                                watchdog_deadline_s=deadline)
                r["steal_ms"] = _steal_ms() - steal0
                over = (f"{r['periods_over_ms'][0][1]} | "
                        + " / ".join(str(n) for _, n in r["pauses_over_ms"]))
                name = f"{rate:g} Hz, deadline {r['watchdog_deadline_ms']:.2f} ms"
                print(f"| {name} | {'FPI' if tuner else 'idle'} | {r['ran_s']:.1f} | {len(r['watchdog_trips'])} | "
                      f"{over} | {r['rate_hz_mean']:.1f} | {r['period_p99_ms']:.2f} | {r['period_max_ms']:.2f} | "
                      f"{r['steal_ms']:.0f} | {r['uptime']} |", flush=True)
                rows.append({"rate_hz": rate, **r})
    if a.json:
        print(json.dumps(rows, default=str))


if __name__ == "__main__":
    main()
