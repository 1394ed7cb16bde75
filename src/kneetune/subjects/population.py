"""A seeded population of simulated transfemoral amputees (pure draws; walking is checked elsewhere).

Each :class:`Person` is a draw of

* **body**: height ``N(1.72, 0.09) m`` truncated to 1.55-1.95 m, then a body-mass index
  ``N(27, 4.5) kg/m^2`` truncated to 18.5-35 kg/m^2, and mass = BMI x height^2, redrawn until it
  lies in 50-110 kg (the adult presets' supported range,
  :data:`kneetune.subjects.anthropometry.ADULT_MASS_RANGE_KG`).  The BMI bound keeps bodies
  real: a 50 kg, 1.95 m person (BMI 13) or a 110 kg, 1.55 m person (BMI 46) is not drawn.  The
  figures are this package's choice for an adult clinic population (adults with a lower-limb
  amputation are on average overweight), not fitted to a registry;
* **pace**: a walking-speed factor ``f`` uniform in :data:`PACE_FACTOR_RANGE` applied to the
  base walker's hip clock as period x ``f^-0.5`` and amplitude x ``f^0.5`` (cadence and step
  length each carry half of a speed change), the initial forward speed x ``f``.  The speed it
  corresponds to is ``f x`` :data:`BASE_SPEED_M_PER_S` ``x sqrt(height / 1.75 m)`` (the presets'
  dynamic similarity): the point-footed adult's speed at 1.75 m, measured as two kinematic step
  lengths (hip-to-foot distances at the heel strikes) per gait cycle, MuJoCo, cycles 4-10 of a
  continuous walk at nominal: 0.797, 0.988, 1.084 m/s at f = 0.8, 1.0, 1.1 (0.752, 0.930, 1.019 at
  1.55 m).  f = 0.7 does not walk from the hand-set start; with the prosthesis f = 0.8 falls in
  the first step too (a 70 kg, 1.74 m person), 0.85 walks: :data:`PACE_FACTOR_RANGE` is 0.85-1.1
  (0.79-1.15 m/s at 1.55-1.95 m), about the self-selected speeds of transfemoral prosthesis users
  (slower than the 1.2-1.4 m/s of unimpaired adults);
* **stride-to-stride variability** of the hip drive: a stride-time coefficient of variation
  uniform between :data:`HEALTHY_STRIDE_CV` and :data:`AMPUTEE_STRIDE_CV`.  Healthy young adults:
  1.3 +- 0.1 % (Hausdorff et al. 1999, J Appl Physiol 86:1040, gait maturation study, PhysioNet
  ``gait-maturation-db``).  Gait variability grows with the level of limb loss (transfemoral >
  transtibial > unimpaired: e.g. the treadmill study of trained transtibial and transfemoral
  amputees in J Orthop Surg 2019, doi:10.1177/2309499019832665, on step-length variability).  No
  stride-time CV of transfemoral amputees was found in the sources at hand, so the upper level,
  3 %, is this package's assumption (a little over twice the healthy figure), to be replaced by a
  measured one.  The walker draws one :class:`~kneetune.subjects.variation.GaitVariation` per
  cycle (:meth:`Person.stride_variation`): period scale sd = the CV, amplitude scale sd = the CV
  (stride length varies about as much as stride time in healthy adults), clipped at 3 sd.  These
  are independent draws; the clinic walker turns them into the person's strides
  (:class:`kneetune.experiment.clinic_session.ClinicWalker`: by default a persistent process,
  correlated from stride to stride, with the stride length following the stride time);
* **hip-drive asymmetry** (optional, off by default: ``asymmetry_sd = 0``): the intact hip's
  amplitude over the prosthetic hip's, ``1 + N(0, asymmetry_sd)`` clipped at 3 sd
  (:attr:`~kneetune.subjects.model.HipTrajectory.left_amplitude_scale`);
* **the prosthesis**: the Open-Source Leg's knee, pylon, ankle and foot in place of the right
  shank and foot, masses and inertias of myo-sim 0.2.3's OSL model
  (:func:`kneetune.subjects.foot.osl_shank`, :func:`~kneetune.subjects.foot.osl_foot`).  On
  the point-footed ``adult-compass`` they become one prosthetic shank segment
  (:attr:`~kneetune.subjects.model.Subject.prosthetic_shank`: 4.34 kg, its centre of mass and
  inertia lumped from the parts, the foot at the shank's end); the footed ``adult`` already
  carries them.  The OSL is a device: its masses do not scale with the person.  The pelvis
  carries what is left of the body mass, so that the walker weighs the person's mass.

Splits: ``train`` (for priors and pretrained policies) and ``test`` (held out) have fixed,
different default seeds (:data:`DEFAULT_SEEDS`); another seed draws another population of the
split.  A person's split and population seed are part of its identity (:attr:`Person.key`), so
:func:`require_split` can check that nothing is trained on a test person.

Draws are pure (no simulation).  :func:`draw_population` takes a ``walks(person) -> bool``
check from a layer that simulates (``kneetune.experiment.clinic_population``) and redraws the
people who fail it, from their own seeded stream, counting the redraws.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from kneetune.impedance import Impedance
from kneetune.subjects.anthropometry import ADULT_HEIGHT_RANGE_M, ADULT_MASS_RANGE_KG
from kneetune.subjects.foot import lumped, osl_foot, osl_shank
from kneetune.subjects.model import Segment, Subject, with_body_mass
from kneetune.subjects.presets import make_subject
from kneetune.subjects.variation import GaitVariation
from kneetune.validate import check_integer, check_number

SPLITS: tuple[str, ...] = ("train", "test")
#: fixed default seeds of the two splits (different: no person is in both)
DEFAULT_SEEDS: dict[str, int] = {"train": 20_260_101, "test": 20_260_202}
#: base walkers a population can be drawn on: the point-footed ``adult-compass`` and the footed
#: ``adult`` (the default adult: docs/simulation.md)
BASE_PRESETS: tuple[str, ...] = ("adult-compass", "adult")
#: a population's default base (Newton's population prior was fitted on it, and stays reproducible)
DEFAULT_BASE = "adult-compass"
#: the clinic benchmark's base walker: the footed adult, the human-scale walker the benchmark is
#: measured on (docs/clinic-benchmark.md, "The footed walker as the default base")
CLINIC_BASE = "adult"

HEIGHT_MEAN_SD_M = (1.72, 0.09)
BMI_MEAN_SD = (27.0, 4.5)
BMI_RANGE = (18.5, 35.0)
PACE_FACTOR_RANGE = (0.85, 1.1)
#: the point-footed adult's walking speed at 1.75 m and pace factor 1 (see the module docstring)
BASE_SPEED_M_PER_S = 0.988
REFERENCE_HEIGHT_M = 1.75
HEALTHY_STRIDE_CV = 0.013  #: Hausdorff et al. 1999, healthy young adults
AMPUTEE_STRIDE_CV = 0.03  #: assumed (see the module docstring)
_MAX_BODY_DRAWS = 1000


@dataclass(frozen=True)
class Pace:
    """A walking pace: the hip clock's period and amplitude as a walking-speed factor."""

    factor: float  #: walking speed over the base walker's at the person's height
    speed_m_per_s: float  #: the walking speed it corresponds to (see the module docstring)

    @property
    def period_scale(self) -> float:
        return float(self.factor ** -0.5)

    @property
    def amplitude_scale(self) -> float:
        return float(self.factor ** 0.5)


@dataclass(frozen=True)
class Person:
    """One simulated amputee of a population (see the module docstring)."""

    id: str  #: ``<split>-<index:03d>``, e.g. ``test-007``
    split: str
    index: int
    population_seed: int
    base: str  #: the base walker preset (``adult-compass`` or ``adult``)
    mass_kg: float
    height_m: float
    pace: Pace
    stride_time_cv: float  #: stride-to-stride CV of the hip drive's period (fraction)
    hip_asymmetry: float  #: intact hip amplitude / prosthetic hip amplitude (1: symmetric)
    draws: int = 1  #: draws this person took (1: the first draw walked)

    def __post_init__(self) -> None:
        if self.split not in SPLITS:
            raise ValueError(f"population split {self.split!r} is not one of {', '.join(SPLITS)}")
        if self.base not in BASE_PRESETS:
            raise ValueError(f"population base {self.base!r} is not one of {', '.join(BASE_PRESETS)}")

    @property
    def bmi(self) -> float:
        return self.mass_kg / self.height_m**2

    @property
    def key(self) -> str:
        """The identity of this person: split, population seed, index and everything drawn."""
        blob = json.dumps(self.to_dict(), sort_keys=True)
        return f"{self.id}@{self.population_seed}:{hashlib.sha256(blob.encode()).hexdigest()[:12]}"

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["bmi"] = self.bmi
        return d

    def subject(self) -> Subject:
        """The walker this person walks as (base preset at their size, pace, asymmetry, prosthesis)."""
        return person_subject(self)

    def nominal_impedance(self) -> Impedance:
        return self.subject().nominal_impedance

    def stride_variation(self, rng: np.random.Generator) -> GaitVariation:
        """One gait cycle's hip-drive variation (two draws from ``rng``): a continuous walker's pace
        (:meth:`kneetune.sim.continuous.ContinuousSimulator.set_pace`)."""
        z = np.clip(rng.standard_normal(2), -3.0, 3.0)
        return GaitVariation(period_scale=1.0 + self.stride_time_cv * float(z[0]),
                             amplitude_scale=1.0 + self.stride_time_cv * float(z[1]))


def prosthetic_shank_segment(shank_length_m: float) -> Segment:
    """The Open-Source Leg below the knee with its foot at the shank's end, as one segment of the
    point-footed walker (myo-sim 0.2.3's masses, :mod:`kneetune.subjects.foot`)."""
    shank, foot = osl_shank(shank_length_m), osl_foot()
    body = lumped(((shank.mass_kg, 0.0, shank.com_z_m, shank.inertia_kg_m2),
                   (foot.mass_kg, 0.0, -shank_length_m, foot.inertia_kg_m2)))
    return Segment(body.mass_kg, shank_length_m, com_fraction=-body.com_z_m / shank_length_m,
                   own_inertia_kg_m2=body.inertia_kg_m2)


def person_subject(person: Person) -> Subject:
    """The :class:`Subject` of ``person`` (see the module docstring)."""
    base = make_subject(person.base, mass_kg=person.mass_kg, height_m=person.height_m)
    p = person.pace
    hip = dataclasses.replace(base.hip, period_s=base.hip.period_s * p.period_scale,
                              amplitude=base.hip.amplitude * p.amplitude_scale,
                              left_amplitude_scale=person.hip_asymmetry)
    ini = base.initial
    initial = dataclasses.replace(
        ini, forward_speed_m_per_s=ini.forward_speed_m_per_s * p.factor,
        knee_rate_rad_per_s=(ini.knee_rate_rad_per_s[0] / p.period_scale,
                             ini.knee_rate_rad_per_s[1] / p.period_scale))
    changes: dict[str, Any] = {"hip": hip, "initial": initial, "name": f"{person.base}:{person.id}",
                               "description": (f"{person.id}: {person.mass_kg:.1f} kg, {person.height_m:.3f} m, "
                                               f"{p.speed_m_per_s:.2f} m/s, OSL prosthesis ({person.base})")}
    if base.foot is None:
        # the OSL below the knee; the walker weighs the person (Winter's segments leave the feet's
        # 2.9 % on no segment)
        changes["prosthetic_shank"] = prosthetic_shank_segment(base.shank.length_m)
    # the footed adult carries the OSL and weighs the person already (the same rule)
    return with_body_mass(dataclasses.replace(base, **changes), person.mass_kg)


@dataclass(frozen=True)
class Population:
    """The people of one split drawn from one seed."""

    people: tuple[Person, ...]
    split: str
    seed: int
    base: str
    redrawn: int  #: draws rejected by the walk check (0 without a check)
    checked: bool  #: whether a walk check was applied
    asymmetry_sd: float = 0.0

    def __len__(self) -> int:
        return len(self.people)

    def __iter__(self) -> Iterator[Person]:
        return iter(self.people)

    def summary(self) -> dict[str, Any]:
        """Ranges and means of the drawn quantities, and the redraw count."""
        def stat(values: list[float]) -> dict[str, float]:
            a = np.asarray(values, dtype=float)
            return {"min": float(a.min()), "mean": float(a.mean()), "max": float(a.max())}
        ps = self.people
        return {
            "split": self.split, "seed": self.seed, "base": self.base, "people": len(ps),
            "redrawn": self.redrawn, "checked": self.checked,
            "mass_kg": stat([p.mass_kg for p in ps]), "height_m": stat([p.height_m for p in ps]),
            "bmi": stat([p.bmi for p in ps]), "speed_m_per_s": stat([p.pace.speed_m_per_s for p in ps]),
            "pace_factor": stat([p.pace.factor for p in ps]),
            "stride_time_cv": stat([p.stride_time_cv for p in ps]),
            "hip_asymmetry": stat([p.hip_asymmetry for p in ps]),
        }


def default_seed(split: str) -> int:
    if split not in DEFAULT_SEEDS:
        raise ValueError(f"population split {split!r} is not one of {', '.join(SPLITS)}")
    return DEFAULT_SEEDS[split]


def _truncated_normal(rng: np.random.Generator, mean: float, sd: float, lo: float, hi: float) -> float:
    for _ in range(_MAX_BODY_DRAWS):
        v = float(rng.normal(mean, sd))
        if lo <= v <= hi:
            return v
    raise RuntimeError(f"no draw of N({mean}, {sd}) in [{lo}, {hi}]")  # pragma: no cover


def draw_person(split: str, index: int, seed: int, *, base: str = DEFAULT_BASE, attempt: int = 0,
                asymmetry_sd: float = 0.0) -> Person:
    """Person ``index`` of ``split`` drawn from ``seed``; ``attempt`` > 0 is a redraw (each
    attempt has its own stream, so a redraw never changes another person)."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, SPLITS.index(split), index, attempt]))
    h_lo, h_hi = ADULT_HEIGHT_RANGE_M
    m_lo, m_hi = ADULT_MASS_RANGE_KG
    for _ in range(_MAX_BODY_DRAWS):
        height = _truncated_normal(rng, *HEIGHT_MEAN_SD_M, h_lo, h_hi)
        bmi = _truncated_normal(rng, *BMI_MEAN_SD, *BMI_RANGE)
        mass = bmi * height**2
        if m_lo <= mass <= m_hi:
            break
    else:  # pragma: no cover
        raise RuntimeError("no body draw in the supported mass range")
    factor = float(rng.uniform(*PACE_FACTOR_RANGE))
    speed = factor * BASE_SPEED_M_PER_S * math.sqrt(height / REFERENCE_HEIGHT_M)
    cv = float(rng.uniform(HEALTHY_STRIDE_CV, AMPUTEE_STRIDE_CV))
    z = float(np.clip(rng.standard_normal(), -3.0, 3.0))
    asym = 1.0 + asymmetry_sd * z if asymmetry_sd > 0 else 1.0
    return Person(id=f"{split}-{index:03d}", split=split, index=index, population_seed=seed, base=base,
                  mass_kg=round(mass, 3), height_m=round(height, 4), pace=Pace(factor, speed),
                  stride_time_cv=cv, hip_asymmetry=asym, draws=attempt + 1)


def draw_population(
    n: int,
    split: str,
    seed: int | None = None,
    *,
    base: str = DEFAULT_BASE,
    walks: Callable[[Person], bool] | None = None,
    max_draws: int = 20,
    asymmetry_sd: float = 0.0,
) -> Population:
    """``n`` people of ``split`` (seed: the split's default); with ``walks``, every person who
    fails it is redrawn (up to ``max_draws`` draws per person; ValueError beyond)."""
    check_integer("population size", n, 1, 10_000)
    s = default_seed(split) if seed is None else seed
    check_integer("population seed", s, 0, 2**63 - 1)
    if base not in BASE_PRESETS:
        raise ValueError(f"population base {base!r} is not one of {', '.join(BASE_PRESETS)}")
    check_integer("population max_draws", max_draws, 1, 1000)
    check_number("population asymmetry_sd", asymmetry_sd, 0.0, 0.15)
    people: list[Person] = []
    redrawn = 0
    for i in range(n):
        for attempt in range(max_draws):
            p = draw_person(split, i, s, base=base, attempt=attempt, asymmetry_sd=asymmetry_sd)
            if walks is None or walks(p):
                break
            redrawn += 1
        else:
            raise ValueError(f"person {split}-{i:03d} (seed {s}) did not walk in {max_draws} draws")
        people.append(p)
    return Population(tuple(people), split, s, base, redrawn, walks is not None, asymmetry_sd)


def require_split(people: Iterable[Person], split: str = "train") -> None:
    """ValueError naming the first person not of ``split`` (e.g. a test person given to training)."""
    for p in people:
        if p.split != split:
            raise ValueError(f"person {p.id} (seed {p.population_seed}) is in the {p.split} split; "
                             f"only {split} people are allowed here")


def mean_nominal(people: Iterable[Person]) -> Impedance:
    """The mean of the people's nominal impedances (the ``factory`` start's source)."""
    arrs = [p.nominal_impedance().to_array() for p in people]
    if not arrs:
        raise ValueError("the mean nominal impedance of no people")
    return Impedance.from_array(np.mean(arrs, axis=0))
