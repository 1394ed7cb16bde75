"""The ``pretrained`` arm of ``reproduce pice-table2`` with a given policy file and online settings.

Runs the same trials as the table's arm (its protocol, 30 % initial spread, run seed, trial
streams) from ``--policy``, online with the ``[pice]`` settings of ``--config`` (default: the
paper's), so that a policy pretrained one way can be followed by online updates another way
(docs/pice.md, "The regularised evaluation: measured").

    PYTHONPATH=src python scripts/pice_pretrained_arm.py --row tutorial --policy P.json --out DIR [--trials 10]
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from kneetune.cli.tune import simulator_factory
from kneetune.experiment.config import ExperimentConfig, load_config
from kneetune.experiment.tune import run_experiment
from kneetune.reproduce.pice import TABLE2_SUBJECTS, pice_base


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--row", required=True, choices=[r[0].replace(" ", "-").replace(".", "") for r in TABLE2_SUBJECTS])
    ap.add_argument("--policy", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--config", default=None)
    a = ap.parse_args()
    row = next(r for r in TABLE2_SUBJECTS if r[0].replace(" ", "-").replace(".", "") == a.row)
    base = load_config(a.config) if a.config else ExperimentConfig(tuner="pice")
    cfg = pice_base(dataclasses.replace(base, trials=a.trials, seed=0))
    cfg = dataclasses.replace(cfg, subject=row[1], mass_kg=row[2], height_m=row[3])
    cfg = cfg.with_settings("pice", dataclasses.replace(cfg.settings("pice"), policy_file=a.policy))
    summary = run_experiment(cfg, Path(a.out), simulator_factory(cfg.backend))
    print(summary.get("success_rate"))


if __name__ == "__main__":
    main()
