"""``leg.toml``: a real Open-Source Leg's configuration (validated, unknown keys refused).

Top-level keys are the fields of :class:`LegConfig`; the tables ``[limits]``
and ``[supervisor]`` are :class:`~kneetune.hardware.limits.CommandLimits`
and :class:`~kneetune.hardware.supervisor.SupervisorConfig`; no limit may exceed the
actuator's documented ceiling (:mod:`kneetune.hardware.ceilings`).  See
docs/hardware.md for the checklist (homing, load-cell calibration, limits)
and ``configs/leg/osl-knee.toml`` for an example.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from kneetune.experiment.config import from_mapping
from kneetune.fileio import read_toml
from kneetune.hardware.ceilings import check_limits
from kneetune.hardware.limits import CommandLimits
from kneetune.hardware.supervisor import SupervisorConfig


@dataclass(frozen=True)
class LegConfig:
    """The devices, the user and the limits of one real leg."""

    actuator_port: str = "/dev/ttyACM0"
    """Serial port of the knee's Dephy actpack."""
    gear_ratio: float = 41.5
    """Knee transmission ratio (41.5 on the OSL knee)."""
    encoder_bus: str = "/dev/i2c-1"
    """I2C bus of the joint encoder (AS5048B)."""
    encoder_a1: bool = True
    encoder_a2: bool = False
    loadcell_matrix_file: str = ""
    """6 x 6 calibration matrix of the load cell (text file, 6 rows of 6 numbers)."""
    loadcell_bus: int = 1
    body_mass_kg: float = 70.0
    """The user's body mass [kg]: the prosthesis-only FSM's thresholds are fractions of body weight."""
    fsm: str = "prosthesis"
    """prosthesis (own load cell only) or two-foot (needs a load cell under the other foot)."""
    initial_impedance_file: str = ""
    """The prosthetist's starting impedance (TOML, one table per phase)."""
    target_file: str = ""
    """Target features (TOML, one table per phase)."""
    rate_hz: float = 300.0
    limits: CommandLimits = field(default_factory=CommandLimits.osl_knee)
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)

    def __post_init__(self) -> None:
        if self.fsm not in ("prosthesis", "two-foot"):
            raise ValueError(f"leg fsm {self.fsm!r} is not one of prosthesis, two-foot")
        if not (20.0 <= self.body_mass_kg <= 200.0):
            raise ValueError(f"body_mass_kg = {self.body_mass_kg} is outside [20, 200] kg")
        if not (math.isfinite(self.gear_ratio) and self.gear_ratio > 0):
            raise ValueError(f"gear_ratio = {self.gear_ratio} must be a positive number")
        check_limits(self.limits, self.supervisor, self.gear_ratio)


def load_leg_config(path: str | Path) -> LegConfig:
    data = read_toml(Path(path), "leg config")
    return from_mapping(LegConfig, data, where=str(path))


def loadcell_matrix(cfg: LegConfig) -> Any:
    if not cfg.loadcell_matrix_file:
        raise ValueError("leg config: loadcell_matrix_file is required on a real leg (6 x 6 calibration matrix)")
    m = np.loadtxt(cfg.loadcell_matrix_file, dtype=float)
    if m.shape != (6, 6) or not np.all(np.isfinite(m)):
        raise ValueError(f"load cell matrix {cfg.loadcell_matrix_file!r} must be 6 x 6 finite numbers, got {m.shape}")
    return m


def real_devices(cfg: LegConfig) -> tuple[Any, Any, Any]:
    """The OSL knee's DephyActuator, AS5048B joint encoder and Dephy load cell amplifier (SDK)."""
    from kneetune.hardware.sdk import require_sdk

    require_sdk(dephy=True)
    from opensourceleg.actuators.dephy import DephyActuator
    from opensourceleg.sensors.encoder import AS5048B
    from opensourceleg.sensors.loadcell import DephyLoadcellAmplifier

    act = DephyActuator(port=cfg.actuator_port, gear_ratio=cfg.gear_ratio, frequency=int(cfg.rate_hz))
    enc = AS5048B(bus=cfg.encoder_bus, A1_adr_pin=cfg.encoder_a1, A2_adr_pin=cfg.encoder_a2)
    cell = DephyLoadcellAmplifier(calibration_matrix=loadcell_matrix(cfg), bus=cfg.loadcell_bus)
    return act, enc, cell
