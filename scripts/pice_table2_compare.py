"""Two ``kneetune reproduce pice-table2`` runs side by side, trial by trial (also while one is running).

For each subject row and each arm (``pretrained``, ``random``): the trials both runs have
finished (the same trial indices, so the same initial impedances), their successes,
impedance updates to success (a failure counted as 135) and phases that needed online
policy updates; and each run's offline training summary.  Used in docs/pice.md ("The
regularised evaluation: measured").

    PYTHONPATH=src python scripts/pice_table2_compare.py runs/t2-paper runs/t2-reg
"""

from __future__ import annotations

import json
import statistics
import sys
from pathlib import Path

MAX_UPDATES = 135
CYCLES_PER_UPDATE = 4


def trial(path: Path) -> dict[str, float]:
    d = json.loads(path.read_text())
    stats = d["tuner_stats"]
    updates = d["tuning_cycles"] // CYCLES_PER_UPDATE if d["success"] else MAX_UPDATES
    needing = sum(int(stats.get(f"policy_updates_{m}", 0)) > 0 for m in range(4))
    return {"success": float(d["success"]), "updates": float(updates), "needing": float(needing)}


def main(a: str, b: str) -> None:
    for row in sorted(p.name for p in Path(a).iterdir() if p.is_dir()):
        for which, run in ((a, Path(a) / row), (b, Path(b) / row)):
            pol = run / "offline-105.json"
            if pol.exists():
                s = json.loads(pol.read_text())
                conv = sum(t["converged"] for t in s["training"])
                print(f"{row} {which}: offline {conv}/4 phases converged, iterations "
                      f"{[t['iterations'] for t in s['training']]}, wall {s['summary']['wall_s']:.2f} s")
        for arm in ("pretrained", "random"):
            ta, tb = Path(a) / row / arm / "trials", Path(b) / row / arm / "trials"
            if not (ta.is_dir() and tb.is_dir()):
                continue
            names = sorted(p.name for p in ta.glob("trial_[0-9][0-9][0-9][0-9].json")
                           if (tb / p.name).exists())
            if not names:
                continue
            ra = [trial(ta / n) for n in names]
            rb = [trial(tb / n) for n in names]
            line = [f"{row} {arm}: {len(names)} paired trials"]
            for which, r in ((a, ra), (b, rb)):
                line.append(f"{which}: success {int(sum(t['success'] for t in r))}/{len(r)}, updates median "
                            f"{statistics.median(t['updates'] for t in r):g} mean "
                            f"{statistics.mean(t['updates'] for t in r):.1f}, phases needing online updates "
                            f"{statistics.mean(t['needing'] for t in r):.2f}")
            print(" | ".join(line))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
