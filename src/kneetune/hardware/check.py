"""``kneetune leg check``: read every sensor before anything moves and report units and signs.

The actuator stays in its start mode (no impedance is commanded).  For each
reading: mean, spread and unit over ``samples`` reads, and the checks a
prosthetist does before the first step:

* every reading finite;
* the knee angle inside the plausible range, flexion positive (near 0 at
  full extension after homing at the extension stop);
* the joint encoder and the motor encoder (over the gear ratio) agree in
  sign and within ``agree_rad``;
* the own-foot load is ``-Fz`` (the OSL load cell's Fz is negative in
  stance): standing on the leg it should be positive, near body weight.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from kneetune.hardware.io import LegIO


@dataclass(frozen=True)
class Reading:
    name: str
    unit: str
    mean: float
    spread: float
    ok: bool
    note: str

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "unit": self.unit, "mean": self.mean, "spread": self.spread, "ok": self.ok,
                "note": self.note}


def check_leg(io: LegIO, *, samples: int = 30, body_weight_n: float | None = None,
              angle_range_rad: tuple[float, float] = (math.radians(-10), math.radians(135)),
              agree_rad: float = math.radians(5.0), still_rad_per_s: float = 1.0) -> list[Reading]:
    """Read ``samples`` times (``io`` already started, nothing commanded) and check."""
    names = ("angle_rad", "velocity_rad_per_s", "motor_angle_rad", "own_load_n", "other_load_n", "current_a",
             "case_temp_c", "winding_temp_c")
    data = {n: np.empty(samples) for n in names}
    for i in range(samples):
        io.read()
        for n in names:
            data[n][i] = getattr(io, n)

    def stat(n: str) -> tuple[float, float]:
        v = data[n]
        return (float(np.mean(v)), float(np.std(v))) if np.all(np.isfinite(v)) else (math.nan, math.nan)

    out = []
    a, sa = stat("angle_rad")
    lo, hi = angle_range_rad
    out.append(Reading("knee angle (joint encoder)", "rad, flexion positive", a, sa,
                       math.isfinite(a) and lo <= a <= hi,
                       f"{math.degrees(a):.1f} deg; expect about 0 at full extension after homing"))
    v, sv = stat("velocity_rad_per_s")
    out.append(Reading("knee velocity", "rad/s", v, sv, math.isfinite(v) and abs(v) < still_rad_per_s,
                       "the leg should be still during the check"))
    m, sm = stat("motor_angle_rad")
    agree = math.isfinite(m) and math.isfinite(a) and abs(m - a) <= agree_rad
    out.append(Reading("knee angle (motor encoder / gear ratio)", "rad", m, sm, agree,
                       f"differs from the joint encoder by {math.degrees(m - a):.2f} deg (limit "
                       f"{math.degrees(agree_rad):.1f}); a sign error shows as a large difference once flexed"))
    f, sf = stat("own_load_n")
    note = "own-foot load = -Fz (Fz negative in stance)"
    ok = math.isfinite(f)
    if body_weight_n is not None and ok:
        note += f"; {f / body_weight_n:.2f} body weight (standing on the leg: near 1; unloaded: near 0)"
        ok = -0.2 * body_weight_n <= f <= 2.0 * body_weight_n
    out.append(Reading("own-foot load", "N", f, sf, ok, note))
    o, so = stat("other_load_n")
    out.append(Reading("other-foot load", "N", o, so, True,
                       "no load cell under the other foot" if not np.any(np.isfinite(data["other_load_n"]))
                       else "-Fz of the intact side's load cell"))
    c, sc = stat("current_a")
    out.append(Reading("motor current", "A", c, sc, math.isfinite(c), "no command yet: near 0"))
    for n, label in (("case_temp_c", "case temperature"), ("winding_temp_c", "winding temperature")):
        t, st = stat(n)
        out.append(Reading(label, "degC", t, st, math.isfinite(t) and t < 60.0, "below the SDK's soft limits"))
    return out


def check_virtual(subject_name: str = "adult-compass", samples: int = 30,
                  rate_hz: float | None = None) -> list[Reading]:
    """``leg check`` on the virtual leg's SDK devices (the walker at its initial state), at the leg's
    control rate (``rate_hz``; None: the default, :func:`~kneetune.hardware.direct.leg_rate_hz`)."""
    from kneetune.hardware.direct import LegSettings, leg_rate_hz
    from kneetune.hardware.io import SdkLegIO
    from kneetune.hardware.plant import VirtualPlant, new_registers
    from kneetune.hardware.virtual_sdk import virtual_devices
    from kneetune.sim.registry import make_physics
    from kneetune.subjects import make_subject

    s = make_subject(subject_name)
    plant = VirtualPlant(s, make_physics("mujoco", s), new_registers(),
                         rate_hz=leg_rate_hz(s, LegSettings(rate_hz=rate_hz)))
    act, enc, cell, _ = virtual_devices(plant, other_foot=False)
    io = SdkLegIO(act, enc, cell, units=plant.units, plant=plant)
    for dev in (act, enc, cell):
        dev.start()
    act._started = True  # noqa: SLF001 - read the initial state without advancing the walker
    act.update = lambda: None  # type: ignore[method-assign]  # nothing moves during a check
    # the walker's initial state is mid-stride (the knee flexing at 3.6 rad/s): no stillness check
    return check_leg(io, samples=samples, body_weight_n=9.80665 * s.body_mass_kg, still_rad_per_s=math.inf)
