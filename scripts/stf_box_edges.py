"""Walk the edges and the corners of a footed STF interval (docs/simulation.md, "The admissible STF interval").

Each walk is :func:`kneetune.sim.foot_ranges.check_walk` (40 cycles, MuJoCo, the prosthetic knee
changed alone, the leg's 2 N m/kg torque cap) at a person's pace-time-scaled nominal::

    python scripts/stf_box_edges.py edges K_LO K_HI B_LO B_HI TH_LO TH_HI PEOPLE
    python scripts/stf_box_edges.py corners K_LO K_HI B_LO B_HI TH_LO TH_HI PEOPLE

K and B as factors of nominal, theta_e as offsets in deg; PEOPLE is a comma-separated list of
``subject/mass_kg/height_m/pace_pct``, e.g. ``adult/110/1.95/120,adult-foot-symmetric/70/1.75/100``.
``edges`` walks the nominal and each edge alone (one Markdown row each); ``corners`` walks the 8
corners of the STF interval (the other phases at nominal).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import sys

from kneetune.hardware.direct import LEG_TORQUE_CAP_NM_PER_KG
from kneetune.impedance import Impedance, ImpedanceRange
from kneetune.sim.foot_ranges import check_walk
from kneetune.subjects import make_subject
from kneetune.subjects.variation import NOMINAL_GAIT
from kneetune.task.tracking import pace_impedance, pace_variation


def _row(label: str, who: str, imp: Impedance, subject: object, variation: object) -> str:
    c = check_walk(subject, imp, variation=variation, max_torque_nm_per_kg=LEG_TORQUE_CAP_NM_PER_KG)  # type: ignore[arg-type]
    return (f"| {who} | {label} | {'yes' if c.clean else 'no'} | {c.stance_peak_deg:.1f} | {c.swing_peak_deg:.1f} "
            f"| {c.scuffs} | {c.slip_mm:.2f} | {c.torque_nm_per_kg:.2f} | {'; '.join(c.violations)} |")


def main(argv: list[str]) -> None:
    mode = argv[0]
    k_lo, k_hi, b_lo, b_hi, t_lo, t_hi = (float(x) for x in argv[1:7])
    print("| person | STF change | clean | stance peak deg | swing peak deg | scuffs | slip mm | torque N m/kg "
          "| why not clean |\n|---|---|---|---:|---:|---:|---:|---:|---|")
    for spec in argv[7].split(","):
        name, mass, height, pace = spec.split("/")
        s = make_subject(name, mass_kg=float(mass), height_m=float(height))
        var = NOMINAL_GAIT if float(pace) == 100 else pace_variation(float(pace))
        nom = pace_impedance(s, s.nominal_impedance, var)
        s = dataclasses.replace(s, nominal_impedance=nom, intact_impedance=nom, impedance_range=ImpedanceRange.around(
            nom, low_factor=0.01, high_factor=100.0, equilibrium_margin_rad=1.0))
        base = nom.to_array()
        who = f"{name} {mass} kg {height} m {pace} %"
        if mode == "edges":
            changes = [("nominal", None, 1.0)] + [(f"K x{v:g}", 0, v) for v in (k_lo, k_hi)] + [
                (f"B x{v:g}", 1, v) for v in (b_lo, b_hi)] + [(f"theta_e {v:+g}", 2, v) for v in (t_lo, t_hi)]
            for label, j, v in changes:
                arr = base.copy()
                if j is not None:
                    arr[0, j] = arr[0, j] * v if j < 2 else arr[0, j] + math.radians(v)
                print(_row(label, who, Impedance.from_array(arr), s, var), flush=True)
        elif mode == "corners":
            for k, b, t in itertools.product((k_lo, k_hi), (b_lo, b_hi), (t_lo, t_hi)):
                arr = base.copy()
                arr[0, 0] *= k
                arr[0, 1] *= b
                arr[0, 2] += math.radians(t)
                print(_row(f"K x{k:g}, B x{b:g}, theta_e {t:+g}", who, Impedance.from_array(arr), s, var), flush=True)
        else:
            raise SystemExit(f"mode {mode!r} is not edges or corners")


if __name__ == "__main__":
    main(sys.argv[1:])
