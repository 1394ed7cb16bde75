"""Continuous tracking on a walker whose symmetric gait is stable: the design attempt of docs/tracking.md.

    PYTHONPATH=src python scripts/tracking_friction.py --subject tutorial --friction 0.4 \
        --scenario level --tuner oracle --trials 10 --out runs/friction/tutorial-0.4-oracle-level

The presets limp in continuous walking (docs/tracking.md, "The walker limps"); at a
lower MuJoCo foot friction (tutorial mu <= 0.45) the two knees' profiles at equal
impedance coincide.  This runs ``kneetune track``'s training stage unchanged (the
same scenarios, problem, protocol and tuners) on the preset with only its contact
friction replaced (and optionally the contact damping ratio), to measure whether
continuous tracking becomes reachable once the limp is gone.  It changes no preset:
the nominal impedance and ranges are the preset's, not re-searched for the new
friction.  Prints the ``kneetune track --json`` summary without ``per_trial``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from functools import partial
from pathlib import Path

from kneetune.report.atomic import write_text_atomic
from kneetune.sim.continuous import ContinuousSimulator, make_continuous_simulator
from kneetune.subjects import Subject
from kneetune.tuning.config import ExperimentConfig, load_config, with_overrides
from kneetune.tuning.track_run import run_tracking
from kneetune.tuning.tracking import TrackingConfig


def with_contact(backend: str, friction: float, damping_ratio: float | None, subject: Subject,
                 **kw: bool) -> ContinuousSimulator:
    """A continuous walker of ``subject`` with its foot friction (and damping ratio) replaced."""
    c = subject.contact
    solref = c.mujoco_solref if damping_ratio is None else (c.mujoco_solref[0], damping_ratio)
    changed = dataclasses.replace(subject, contact=dataclasses.replace(c, friction=friction, mujoco_solref=solref))
    return make_continuous_simulator(backend, changed, **kw)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--subject", default="tutorial", choices=("tutorial", "adult"))
    ap.add_argument("--friction", type=float, required=True)
    ap.add_argument("--damping-ratio", type=float, default=None)
    ap.add_argument("--scenario", default="level", choices=("level", "terrain", "pace"))
    ap.add_argument("--walk", default="continuous", choices=("continuous", "episodic"))
    ap.add_argument("--tuner", default="oracle")
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--config", type=Path, default=None, help="experiment config TOML (as kneetune track --config)")
    ap.add_argument("--out", type=Path, required=True)
    a = ap.parse_args()
    if not 0.05 <= a.friction <= 2.0:
        raise SystemExit(f"--friction {a.friction} is outside [0.05, 2]")
    base = load_config(a.config) if a.config else ExperimentConfig()
    cfg = with_overrides(base, tuner=a.tuner, subject=a.subject, backend="mujoco", trials=a.trials,
                         seed=a.seed, workers=a.workers)
    tc = TrackingConfig(scenario=a.scenario, stage="train", walk=a.walk)
    factory = partial(with_contact, "mujoco", a.friction, a.damping_ratio)
    a.out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(a.out / "contact.json", json.dumps({"friction": a.friction, "damping_ratio": a.damping_ratio}))
    summary = run_tracking(cfg, tc, a.out, factory)
    per = summary.pop("per_trial")
    summary["resets_mean"] = sum(t["resets"] for t in per) / len(per)
    summary["falls_mean"] = sum(t["walker_falls"] for t in per) / len(per)
    summary["friction"], summary["damping_ratio"] = a.friction, a.damping_ratio
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
