"""How far a tracking run's tuner moved the impedance, and how large its actions were.

For each run directory given (``kneetune track --out DIR``), over its trials:
the largest distance from the trial's initial impedance reached by each parameter,
in the protocol's maximum steps (``config.json``'s ``step``), and the mean |u| of the
scaled actions.  Used in docs/tracking.md ("dHDP against its paper").

    PYTHONPATH=src python scripts/dhdp_travel.py runs/dhdp-bipolar runs/dhdp-tanh
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

PHASES = ("STF", "STE", "SWF", "SWE")
PARAMS = (("K", "K_{}"), ("B", "B_{}"), ("theta_e", "theta_e_rad_{}"))


def main(dirs: list[str]) -> None:
    for d in dirs:
        run = Path(d)
        step = np.asarray(json.loads((run / "config.json").read_text())["step"]["K_B_theta_e_per_phase"], dtype=float)
        travel, mean_u, succ = [], [], []
        for f in sorted((run / "trials").glob("trial_*.parquet")):
            t = pq.read_table(f)
            meta = json.loads(f.with_suffix(".json").read_text())
            succ.append(bool(meta["success"]))
            tr = np.zeros((4, 3))
            us = []
            for m, ph in enumerate(PHASES):
                for p, (name, col) in enumerate(PARAMS):
                    v = np.asarray(t.column(col.format(ph)).to_numpy(zero_copy_only=False), dtype=float)
                    v = v[np.isfinite(v)]
                    if len(v):
                        tr[m, p] = np.max(np.abs(v - v[0])) / step[m, p]
                    u = np.asarray(t.column(f"u_{name}_{ph}").to_numpy(zero_copy_only=False), dtype=float)
                    us.append(np.nanmean(np.abs(u)))
            travel.append(tr)
            mean_u.append(float(np.nanmean(us)))
        tr_all = np.array(travel)
        print(f"{d}: {sum(succ)}/{len(succ)} trials succeeded; mean |u| {np.mean(mean_u):.3f}; "
              f"largest travel per trial [steps] median {np.median(tr_all.max(axis=(1, 2))):.1f}, "
              f"max {tr_all.max():.1f}; per parameter (median over trials, STF..SWE x K,B,theta_e):")
        print(np.round(np.median(tr_all, axis=0), 1))


if __name__ == "__main__":
    main(sys.argv[1:])
