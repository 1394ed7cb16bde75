"""The independent rigid-body model behind the OpenSim airborne test reproduces its reference angles."""

from __future__ import annotations

import numpy as np

from tests.sim.lagrangian_walker import REFERENCE_DEG, knee_flexion_deg_at_ticks


def test_the_lagrangian_model_regenerates_the_opensim_reference_angles() -> None:
    np.testing.assert_allclose(knee_flexion_deg_at_ticks(), np.array(REFERENCE_DEG), atol=0.002)
