"""The footed walkers weigh the person: a clinic's body mass is that of the person wearing the prosthesis."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from kneetune.subjects import make_subject
from kneetune.subjects.model import with_body_mass
from kneetune.subjects.population import draw_person
from kneetune.subjects.walker_id import model_digest
from tests.conftest import require_backend

MASSES_KG = (50.0, 60.0, 70.0, 80.0, 90.0, 100.0, 110.0)
HEIGHTS_M = (1.55, 1.65, 1.75, 1.85, 1.95)
FOOTED = ("adult", "adult-foot-symmetric")


@pytest.mark.parametrize("name", FOOTED)
def test_footed_walker_weighs_the_person_over_the_grid(name: str) -> None:
    for mass in MASSES_KG:
        for height in HEIGHTS_M:
            s = make_subject(name, mass_kg=mass, height_m=height)
            assert s.body_mass_kg == pytest.approx(mass, abs=1e-9), (name, mass, height)
            assert s.pelvis.mass_kg + sum(s.leg_masses_kg) == pytest.approx(mass, abs=1e-9)


@pytest.mark.parametrize("name", FOOTED)
def test_the_compiled_model_weighs_the_person(name: str) -> None:
    """What the physics carries, not only what the subject says: the MuJoCo model's bodies."""
    require_backend("mujoco")
    from kneetune.sim.registry import make_physics

    for mass, height in ((50.0, 1.95), (70.0, 1.75), (110.0, 1.55), (100.0, 1.90)):
        s = make_subject(name, mass_kg=mass, height_m=height)
        phys = make_physics("mujoco", s)
        assert float(np.sum(phys.model.body_mass)) == pytest.approx(mass, abs=1e-6), (name, mass, height)
        phys.close()


def test_the_amputee_pelvis_takes_up_the_prosthesis_difference() -> None:
    """The OSL below the knee (4.34 kg) weighs more than Winter's shank and foot at 50 kg and less at
    110 kg: the pelvis takes up the difference, the legs keep their masses."""
    for mass in (50.0, 110.0):
        amp, sym = make_subject("adult", mass_kg=mass), make_subject("adult-foot-symmetric", mass_kg=mass)
        assert amp.foot is not None and amp.foot.prosthetic_shank is not None and amp.foot.prosthetic_foot
        osl = amp.foot.prosthetic_shank.mass_kg + amp.foot.prosthetic_foot.mass_kg
        assert sym.foot is not None
        winter = sym.foot.shank.mass_kg + sym.foot.foot.mass_kg
        assert amp.pelvis.mass_kg == pytest.approx(sym.pelvis.mass_kg - (osl - winter), abs=1e-9)
    assert make_subject("adult", mass_kg=50.0).pelvis.mass_kg < 0.678 * 50.0
    assert make_subject("adult", mass_kg=110.0).pelvis.mass_kg > 0.678 * 110.0


def test_the_clinic_population_does_not_correct_the_footed_walker_twice() -> None:
    """A footed person's walker carries the preset's pelvis at the person's size: one rule, once."""
    for i in range(4):
        p = draw_person("train", i, 11, base="adult")
        s = p.subject()
        preset = make_subject("adult", mass_kg=p.mass_kg, height_m=p.height_m)
        assert s.pelvis.mass_kg == preset.pelvis.mass_kg
        assert s.body_mass_kg == pytest.approx(p.mass_kg, abs=1e-9)
        compass = dataclasses.replace(p, base="adult-compass").subject()
        assert compass.body_mass_kg == pytest.approx(p.mass_kg, abs=1e-9)


def test_with_body_mass_is_idempotent_and_refuses_a_body_lighter_than_its_legs() -> None:
    s = make_subject("adult", mass_kg=80.0)
    assert model_digest(with_body_mass(s, 80.0)) == model_digest(s)
    with pytest.raises(ValueError, match="leaves .* kg for the pelvis"):
        with_body_mass(s, sum(s.leg_masses_kg) - 1.0)


def test_the_point_footed_presets_keep_their_masses() -> None:
    """adult-compass (Winter's HAT on the pelvis, feet massless) is not re-weighed."""
    s = make_subject("adult-compass", mass_kg=80.0)
    assert s.pelvis.mass_kg == 0.678 * 80.0


def test_bench_walker_torque_per_kg_is_of_the_body_mass() -> None:
    from kneetune.bench.walker import _row
    from kneetune.sim.continuous_gait import ContinuousWalk

    n = 6
    peaks = np.full((n, 4), 20.0)
    dur = np.full((n, 4), 0.25)
    prof = np.zeros((n, 101))
    w = ContinuousWalk(False, None, peaks, peaks.copy(), dur, dur.copy(), prof, prof.copy(),
                       np.full(n, 1.0), 1.0, float(n), peak_torque_nm=np.full((2, 4), 150.0))
    person = make_subject("adult", mass_kg=100.0)
    row = _row(person, 90.0, 1.75, 100.0, [w], 2, n, 1.0, spread=False)  # labelled 90, weighs 100
    assert row.knee_torque_peak_nm_per_kg == pytest.approx(150.0 / person.body_mass_kg)
    assert row.knee_torque_peak_nm_per_kg == pytest.approx(1.5)
