"""The Newton tuner on linear problems with a known Jacobian (no simulator), its model and its rules."""

from __future__ import annotations

import json

import numpy as np
import pytest

from kneetune.tuners.newton import (
    ModelPrior,
    NewtonConfig,
    NewtonTuner,
    ResponseModel,
    Structure,
    group_params,
)

TOL = np.array([[0.143, 0.167], [0.201, 0.167], [0.168, 0.167], [0.25, 0.167]])


def _jacobian(seed: int, structure: str = "causal") -> np.ndarray:
    """A random 8 x 12 Jacobian [x per maximum step] with the given sparsity, of the walker's size."""
    rng = np.random.default_rng(seed)
    g = np.zeros((8, 12))
    for m, idx in enumerate(group_params(structure)):
        g[2 * m:2 * m + 2, idx] = rng.normal(scale=0.05, size=(2, len(idx)))
        own = slice(3 * m, 3 * m + 3)
        g[2 * m:2 * m + 2, own] += rng.normal(scale=0.15, size=(2, 3))  # stronger own-phase response
    return g


def _run(tuner: NewtonTuner, jac: np.ndarray, x0: np.ndarray, cycles: int, seed: int,
         sensor: float = 0.0) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Closed loop on x = x0 + J s (the impedance accumulates the actions), sensor noise in tolerances."""
    rng = np.random.default_rng(seed)
    s = np.zeros(12)
    true_x: list[np.ndarray] = []
    acts: list[np.ndarray] = []
    def measure() -> np.ndarray:
        x = (x0.reshape(8) + jac @ s).reshape(4, 2)
        true_x.append(x)
        return x + sensor * rng.uniform(-1, 1, (4, 2)) * TOL
    obs = measure()
    for _ in range(cycles):
        u = np.clip(tuner.act(obs, rng), -1, 1)
        acts.append(u)
        s = s + u.reshape(12)
        nxt = measure()
        tuner.observe(obs, u, np.zeros(4), nxt)
        obs = nxt
    return true_x, acts


def _x0(seed: int) -> np.ndarray:
    rng = np.random.default_rng(100 + seed)
    return rng.uniform(-3, 3, (4, 2)) * TOL  # up to three tolerances off in every component


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("model", ["level", "difference"])
def test_newton_brings_every_phase_inside_its_tolerance(seed: int, model: str) -> None:
    jac = _jacobian(seed)
    tuner = NewtonTuner(NewtonConfig(model=model), TOL)
    xs, acts = _run(tuner, jac, _x0(seed), 40, seed)
    inside = [bool(np.all(np.abs(x) <= TOL)) for x in xs]
    assert all(inside[-10:]), f"not inside over the last 10 cycles: {inside}"
    assert all(np.all(np.abs(u) <= 1.0) for u in acts)


def test_the_level_model_recovers_the_jacobian() -> None:
    jac = _jacobian(3)
    tuner = NewtonTuner(NewtonConfig(hold=False, dither=0.3, dither_floor=1.0), TOL)
    _run(tuner, jac, _x0(3), 60, 3)
    g = tuner.model.jacobian() * TOL.reshape(8, 1)  # back to scaled states
    assert np.max(np.abs(g - jac)) < 0.02 * np.max(np.abs(jac))


def _run_switching(tuner: NewtonTuner, jac: np.ndarray, levels: list[np.ndarray], segment: int,
                   seed: int) -> list[bool]:
    """Closed loop on x = x0_j + J s whose level x0_j switches every ``segment`` cycles (a terrain
    switch of the tracking problem); whether every phase is inside its tolerance, per cycle."""
    rng = np.random.default_rng(seed)
    s = np.zeros(12)
    inside: list[bool] = []

    def measure(k: int) -> np.ndarray:
        x = (levels[k // segment].reshape(8) + jac @ s).reshape(4, 2)
        inside.append(bool(np.all(np.abs(x) <= TOL)))
        return x
    obs = measure(0)
    for k in range(1, segment * len(levels)):
        u = np.clip(tuner.act(obs, rng), -1, 1)
        s = s + u.reshape(12)
        nxt = measure(k)
        tuner.observe(obs, u, np.zeros(4), nxt)
        obs = nxt
    return inside


@pytest.mark.parametrize("seed", range(4))
def test_a_level_jump_keeps_the_jacobian_and_the_new_level_is_tracked_within_its_segment(seed: int) -> None:
    jac = _jacobian(seed)
    levels = [_x0(seed + 10 * j) for j in range(4)]  # a new level every 20 cycles, up to 3 tolerances off
    errors = {}
    for gate in (0.0, 4.0):
        tuner = NewtonTuner(NewtonConfig(level_jump_gate=gate), TOL)
        inside = _run_switching(tuner, jac, levels, 20, seed)
        g = tuner.model.jacobian() * TOL.reshape(8, 1)
        errors[gate] = np.max(np.abs(g - jac)) / np.max(np.abs(jac))
        if gate:
            assert tuner.model.jumps >= 3 and tuner.stats()["level_jumps"] == tuner.model.jumps
            for j in (1, 2, 3):  # after each switch: inside for good before the segment ends
                assert all(inside[20 * j + 17:20 * j + 20]), f"segment {j}: {inside[20 * j:20 * j + 20]}"
        else:
            assert "level_jumps" not in tuner.stats()
    assert errors[4.0] < 0.05  # the Jacobian is carried across the switches
    assert errors[0.0] > 0.5  # without it the forgetting RLS spreads the jumps over the slopes


def test_the_causal_structure_has_no_coefficients_for_later_phases() -> None:
    tuner = NewtonTuner(NewtonConfig(), TOL)
    _run(tuner, _jacobian(1), _x0(1), 20, 1)
    g = tuner.model.jacobian()
    for m in range(4):
        assert np.all(g[2 * m:2 * m + 2, 3 * (m + 1):] == 0.0)


def test_under_sensor_noise_the_level_model_still_converges() -> None:
    jac = _jacobian(2)
    tuner = NewtonTuner(NewtonConfig(), TOL)
    xs, _ = _run(tuner, jac, _x0(2), 60, 2, sensor=0.3)
    assert all(np.all(np.abs(x) <= TOL) for x in xs[-10:])


def test_hold_gives_no_action_while_every_phase_is_inside() -> None:
    tuner = NewtonTuner(NewtonConfig(), TOL)
    a = tuner.act(0.2 * TOL, np.random.default_rng(0))
    assert np.all(a == 0.0) and tuner.holds == 1
    b = NewtonTuner(NewtonConfig(hold=False), TOL).act(0.2 * TOL, np.random.default_rng(0))
    assert np.any(b != 0.0)  # without the hold rule it explores


def _coupled_tuner(shorten_max: int = 6) -> NewtonTuner:
    """A known, coupled model (a tight prior): one step of STF stiffness (parameter 0) lowers the
    STF peak by 0.6 rad and raises the SWF peak by 0.4 rad (a causal row of phase 2 on phase 0)."""
    theta = [np.zeros((2, len(idx))) for idx in group_params("causal")]
    theta[0][0, 0] = -0.6 / TOL[0, 0]
    theta[2][0, 0] = 0.4 / TOL[2, 0]
    cov = [1e-8 * np.eye(len(idx)) for idx in group_params("causal")]
    prior = ModelPrior(Structure.CAUSAL, theta, cov, np.full(8, 1e-4))
    cfg = NewtonConfig(hold=False, prior_dither=0.0, gain=1.0, damping=0.0, safety_fraction=0.8,
                       shorten_max=shorten_max)
    return NewtonTuner(cfg, TOL, prior)


def test_a_step_whose_predicted_state_leaves_the_safety_box_is_shortened() -> None:
    # STF 0.9 rad off, SWF 0.6 rad off: the Gauss-Newton step trades SWF for STF (u0 = 0.77 lands
    # SWF at 0.6 + 0.4 * 0.77 = 0.91 rad, beyond 0.8 of its 1 rad safety box); one halving keeps it inside
    x = np.zeros((4, 2))
    x[0, 0], x[2, 0] = 0.9, 0.6
    tuner = _coupled_tuner()
    a = tuner.act(x, np.random.default_rng(0))
    assert tuner.stats()["shortened_steps"] > 0
    g = tuner.model.jacobian() * TOL.reshape(8, 1)  # rad per maximum step
    pred = x.reshape(8) + g @ a.reshape(12)
    assert abs(pred[4]) <= 0.8 + 1e-9  # the SWF peak stays within the safety fraction of its box
    assert a[0, 0] > 0 and abs(pred[0]) < x[0, 0]  # ... and the shortened step still moves STF towards zero
    # the unshortened step (no halving allowed: the tuner takes no step instead) would have left it
    full = _coupled_tuner(shorten_max=0)
    assert np.all(full.act(x, np.random.default_rng(0)) == 0.0) and full.stats()["shortened_steps"] == 1
    unshortened = 2.0 * a.reshape(12)  # one halving
    assert abs(x[2, 0] + (g @ unshortened)[4]) > 0.8


def test_a_step_that_makes_no_component_worse_is_not_shortened() -> None:
    x = np.zeros((4, 2))
    x[0, 0], x[2, 0] = 0.6, -0.5  # the same step lowers STF and brings SWF towards zero
    tuner = _coupled_tuner()
    a = tuner.act(x, np.random.default_rng(0))
    assert a[0, 0] > 0 and tuner.stats()["shortened_steps"] == 0


def test_the_artefact_is_json_and_names_the_units() -> None:
    tuner = NewtonTuner(NewtonConfig(), TOL)
    _run(tuner, _jacobian(0), _x0(0), 12, 0)
    from kneetune.tuners.newton import artefacts

    doc = json.loads(json.dumps(artefacts(tuner)))
    assert doc["model"]["format"] == "kneetune-newton-model-1"
    assert np.asarray(doc["model"]["jacobian"]).shape == (8, 12)
    assert "tolerance units" in doc["model"]["units"]


def test_a_prior_starts_the_model_from_its_mean() -> None:
    jac = _jacobian(4)
    params = group_params("causal")
    theta = [(jac[2 * m:2 * m + 2, idx] / TOL.reshape(8, 1)[2 * m:2 * m + 2]) for m, idx in enumerate(params)]
    prior = ModelPrior(Structure.CAUSAL, theta, [1e-4 * np.eye(len(i)) for i in params], np.full(8, 1e-3))
    tuner = NewtonTuner(NewtonConfig(), TOL, prior)
    assert np.allclose(tuner.model.jacobian() * TOL.reshape(8, 1), jac)
    xs, _ = _run(tuner, jac, _x0(4), 12, 4)
    first_inside = next(i for i, x in enumerate(xs) if np.all(np.abs(x) <= TOL))
    assert first_inside <= 4  # no identification needed


def test_prior_documents_are_checked() -> None:
    with pytest.raises(ValueError, match="not a kneetune Newton prior"):
        ModelPrior.from_dict({"format": "x"}, "p.json")
    params = group_params("causal")
    good = ModelPrior(Structure.CAUSAL, [np.zeros((2, len(i))) for i in params],
                      [np.eye(len(i)) for i in params], np.ones(8)).to_dict()
    assert ModelPrior.from_dict(json.loads(json.dumps(good))).structure is Structure.CAUSAL
    bad = json.loads(json.dumps(good))
    bad["groups"][1]["covariance"] = (-np.eye(6)).tolist()
    with pytest.raises(ValueError, match="not positive definite"):
        ModelPrior.from_dict(bad, "p.json")
    with pytest.raises(ValueError, match="differs"):
        ResponseModel("phase", 3.0, 0.1, 0.95, 0.9, 0.02).load_prior(ModelPrior.from_dict(good))


@pytest.mark.parametrize(("field", "value"), [("gain", 0.0), ("forgetting", 1.5), ("structure", "full"),
                                              ("model", "arx"), ("identify_cycles", -1), ("noise_sd", 0.0),
                                              ("level_jump_gate", 0.5)])
def test_bad_settings_name_the_value_and_the_range(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        NewtonConfig(**{field: value})  # type: ignore[arg-type]


def test_the_level_jump_needs_the_level_model() -> None:
    with pytest.raises(ValueError, match="level_jump_gate applies to model = 'level' only"):
        NewtonConfig(model="difference", level_jump_gate=4.0)


def test_averaging_holds_the_impedance_and_learns_from_the_mean() -> None:
    tuner = NewtonTuner(NewtonConfig(average_cycles=4), TOL)
    rng = np.random.default_rng(0)
    x = 2.0 * TOL
    for k in range(3):  # three held updates: no step, no model update
        assert not np.any(tuner.act(x + 0.1 * k * TOL, rng)), k
        assert tuner.model.updates == 0
    u = tuner.act(x + 0.3 * TOL, rng)
    assert np.any(u) and tuner.model.updates == 1 and tuner.averaging == []
    tuner.act(x, rng)
    tuner.notify_reset(np.array([True, False, False, False]))
    assert tuner.averaging == []  # measurements of the impedance before a reset are dropped
    assert NewtonConfig(average_cycles=4).label() == "newton-avg4"
    with pytest.raises(ValueError, match="average_cycles = 0 must be an integer in"):
        NewtonConfig(average_cycles=0)
    with pytest.raises(ValueError, match="applies to model = 'level' only"):
        NewtonConfig(average_cycles=2, model="difference")


@pytest.mark.parametrize("seed", range(3))
def test_averaging_reaches_the_tolerance_under_sensor_noise(seed: int) -> None:
    jac = _jacobian(seed)
    tuner = NewtonTuner(NewtonConfig(average_cycles=4), TOL)
    xs, _ = _run(tuner, jac, _x0(seed), 240, seed, sensor=0.5)  # 60 model updates
    inside = [bool(np.all(np.abs(x) <= TOL)) for x in xs]
    assert all(inside[-10:]), f"not inside over the last 10 cycles: {inside}"


def test_the_step_test_uses_the_problems_safety_box() -> None:
    """A start near the papers' box edge, inside a wider session box (the clinic's box around its
    factory start): judged against the papers' box nearly every step is shortened to nothing."""
    jac = _jacobian(2)
    x0 = np.where(np.arange(8).reshape(4, 2) % 2 == 0, 0.9, -0.85)  # box units, past 0.8 of the box
    runs = {}
    for name, box in (("papers", None), ("session", np.full((4, 2), 1.5))):
        tuner = NewtonTuner(NewtonConfig(), TOL, safety_box=box)
        xs, _ = _run(tuner, jac, x0, 60, 2)
        runs[name] = (tuner.shortened, [bool(np.all(np.abs(x) <= TOL)) for x in xs])
    assert all(runs["session"][1][-10:]), runs["session"]
    assert runs["session"][0] < runs["papers"][0]
    with pytest.raises(ValueError, match="safety_box must be 4 x 2 positive"):
        NewtonTuner(NewtonConfig(), TOL, safety_box=np.zeros((4, 2)))


def _falling_plant(tuner: NewtonTuner, jac: np.ndarray, x0: np.ndarray, updates: int, fall_at: float,
                   direction: np.ndarray, seed: int) -> tuple[int, list[float]]:
    """Closed loop on x = x0 + J s where the walker falls once ``s . direction > fall_at``: a fall
    is not measured (no observe), and the session resets all four phases to the initial impedance,
    as the clinic session does.  Returns the falls and the offsets reached along ``direction``."""
    rng = np.random.default_rng(seed)
    s = np.zeros(12)
    falls, reach = 0, []

    def measure() -> np.ndarray:
        return (x0.reshape(8) + jac @ s).reshape(4, 2)

    obs = measure()
    for _ in range(updates):
        u = np.clip(tuner.act(obs, rng), -1, 1).reshape(12)
        s = s + u
        reach.append(float(s @ direction))
        if s @ direction > fall_at:
            falls += 1
            s = np.zeros(12)
            tuner.notify_reset(np.ones(4, dtype=bool))
            obs = measure()
            continue
        nxt = measure()
        tuner.observe(obs, u.reshape(4, 3), np.zeros(4), nxt)
        obs = nxt
    return falls, reach


def _fall_case() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A known linear response whose target lies 6 steps along STF stiffness, beyond a fall at 3."""
    jac = np.zeros((8, 12))
    for i in range(8):
        jac[i, i] = 0.3 * TOL.reshape(8)[i]  # each of the first 8 parameters moves one state
    direction = np.zeros(12)
    direction[0] = 1.0
    x0 = np.zeros(8)
    x0[0] = -6 * 0.3 * TOL[0, 0]  # 6 steps of parameter 0 to the target
    return jac, x0.reshape(4, 2), direction


def _known_model_tuner(jac: np.ndarray, **kw: object) -> NewtonTuner:
    params = group_params("causal")
    theta = [jac[2 * m:2 * m + 2, idx] / TOL.reshape(8, 1)[2 * m:2 * m + 2] for m, idx in enumerate(params)]
    prior = ModelPrior(Structure.CAUSAL, theta, [1e-6 * np.eye(len(i)) for i in params], np.full(8, 1e-4))
    cfg = NewtonConfig(**{"hold": False, "prior_dither": 0.0, **kw})  # type: ignore[arg-type]
    return NewtonTuner(cfg, TOL, prior, safety_box=np.full((4, 2), 100.0))


def test_without_fall_memory_the_tuner_walks_the_same_path_into_the_same_fall() -> None:
    jac, x0, d = _fall_case()
    falls, _ = _falling_plant(_known_model_tuner(jac), jac, x0, 40, 3.0, d, 0)
    assert falls >= 4


def test_fall_memory_keeps_the_tuner_short_of_where_it_fell() -> None:
    jac, x0, d = _fall_case()
    tuner = _known_model_tuner(jac, fall_memory=0.8)
    falls, reach = _falling_plant(tuner, jac, x0, 40, 3.0, d, 0)
    assert falls == 1 and tuner.stats()["falls_remembered"] == 1
    after = reach[reach.index(max(reach)) + 1:]
    assert max(after) <= 0.8 * max(reach) + 1e-9  # never again past 0.8 of the fall's distance
    assert max(after) > 0.5 * max(reach)  # ... but still as far towards the target as that allows


def test_a_safety_reset_of_some_phases_is_not_remembered_as_a_fall() -> None:
    jac, x0, _ = _fall_case()
    tuner = _known_model_tuner(jac, fall_memory=0.8)
    rng = np.random.default_rng(0)
    u = tuner.act(x0, rng)
    tuner.observe(x0, u, np.zeros(4), x0)
    tuner.notify_reset(np.array([True, False, False, False]))
    assert tuner.stats()["falls_remembered"] == 0


def test_a_full_boundary_step_reaches_the_action_bound_far_from_the_target() -> None:
    jac, x0, _ = _fall_case()
    damped = _known_model_tuner(jac, gain=0.7).act(x0, np.random.default_rng(0))
    whole = _known_model_tuner(jac, gain=0.7, full_boundary_step=True).act(x0, np.random.default_rng(0))
    assert damped[0, 0] == pytest.approx(0.7, abs=1e-3)  # the gain shortens even a clipped step
    assert whole[0, 0] == pytest.approx(1.0, abs=1e-3)
    # near the target the Newton step is interior and the gain damps it as before
    near = x0.copy()
    near[0, 0] = -0.5 * 0.3 * TOL[0, 0]
    a = _known_model_tuner(jac, gain=0.7, full_boundary_step=True).act(near, np.random.default_rng(0))
    b = _known_model_tuner(jac, gain=0.7).act(near, np.random.default_rng(0))
    assert 0.0 < a[0, 0] < 0.7 and a[0, 0] == pytest.approx(b[0, 0], rel=1e-6)


def test_hold_on_estimate_keeps_still_when_one_noisy_measurement_is_outside() -> None:
    jac, _, _ = _fall_case()
    rng = np.random.default_rng(3)
    outside = np.zeros((4, 2))
    outside[1, 1] = 1.3 * TOL[1, 1]  # one noisy update: STE duration 1.3 tolerances out
    acts = {}
    for flag in (False, True):
        tuner = _known_model_tuner(jac, hold=True, hold_on_estimate=flag, prior_dither=0.1)
        for _ in range(12):  # at the target, measured inside: the tuner holds and learns the level
            x = rng.uniform(-0.3, 0.3, (4, 2)) * TOL
            u = tuner.act(x, rng)
            assert np.all(u == 0.0)
            tuner.observe(x, u, np.zeros(4), x)
        acts[flag] = tuner.act(outside, rng)
    assert np.any(acts[False] != 0.0)  # the measurement alone: out of the hold, dither and step
    assert np.all(acts[True] == 0.0)  # the estimate is inside and within the deadband: still


def test_the_trust_region_shrinks_after_a_missed_prediction_and_grows_back() -> None:
    jac, x0, _ = _fall_case()
    tuner = _known_model_tuner(jac, trust_region=True)
    rng = np.random.default_rng(0)
    u = tuner.act(x0, rng)
    assert np.max(np.abs(u)) == pytest.approx(0.7, abs=1e-3) and tuner.radius == 1.0
    tuner.observe(x0, u, np.zeros(4), x0)
    # the state jumps by 3 tolerances in every component against the prediction: the bound halves
    jumped = x0 + 3.0 * TOL * np.sign(x0 + 1e-12)
    u2 = tuner.act(jumped, rng)
    assert tuner.radius == 0.5 and np.max(np.abs(u2)) <= 0.5 * 0.7 + 1e-9
    tuner.observe(jumped, u2, np.zeros(4), jumped)
    assert tuner.tr_pred is not None
    tuner.act((tuner.tr_pred * TOL.reshape(8)).reshape(4, 2), rng)  # exactly as predicted: it doubles
    assert tuner.radius == 1.0


def test_the_ratio_trust_region_halves_when_a_promised_reduction_fails_and_doubles_when_it_comes() -> None:
    jac, x0, _ = _fall_case()
    tuner = _known_model_tuner(jac, ratio_trust_region=True)
    rng = np.random.default_rng(0)
    u = tuner.act(x0, rng)
    assert np.max(np.abs(u)) == pytest.approx(0.7, abs=1e-3) and tuner.radius == 1.0
    worse = 1.5 * x0
    tuner.observe(x0, u, np.zeros(4), worse)
    # the cost grew although the model promised a reduction: the bound halves
    u2 = tuner.act(worse, rng)
    assert tuner.radius == 0.5 and 0 < np.max(np.abs(u2)) <= 0.5 * 0.7 + 1e-9
    tuner.observe(worse, u2, np.zeros(4), worse)
    promised = tuner.model.level(tuner.s)[0]  # the model's state at the new impedance
    tuner.act((promised * TOL.reshape(8)).reshape(4, 2), rng)  # the reduction came as promised: it doubles
    assert tuner.radius == 1.0


def test_the_two_trust_region_rules_are_not_combined() -> None:
    with pytest.raises(ValueError, match="choose one"):
        NewtonConfig(trust_region=True, ratio_trust_region=True)
