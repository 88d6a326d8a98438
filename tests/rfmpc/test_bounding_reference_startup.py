"""BoundingReference's fade-in from a stand (``startup_s``)."""

import numpy as np
import pytest

from rfmpc.bound_reference import BoundingPlan
from rfmpc.errors import ConfigError
from rfmpc.gait import GaitParams, GaitSchedule
from rfmpc.reference import PlanarCommand, weight_sharing_forces
from rfmpc.reference_sources import BoundingReference
from rfmpc.robot import PANTHER
from rfmpc.srb import BodyState

TIMING = GaitParams("bound", stance_s=0.1, swing_s=0.16, offsets=(0.0, 0.0, 0.5, 0.5))
PLAN = BoundingPlan.from_timing(TIMING.stance_s, TIMING.swing_s, PANTHER)
STATE, FEET = BodyState.standing(PANTHER), PANTHER.nominal_feet_world()


def horizon(reference, t, n=6, dt=0.01):
    contact = GaitSchedule(TIMING).contact_schedule(t, n, dt)
    return reference.horizon(t, contact, dt, STATE, FEET), contact


def test_the_bound_fades_in_from_the_stand_and_then_equals_the_plain_one():
    faded = BoundingReference(PLAN, PANTHER, PlanarCommand(vx=1.0), startup_s=0.26)
    plain = BoundingReference(PLAN, PANTHER, PlanarCommand(vx=1.0))
    start, contact = horizon(faded, 0.0)
    np.testing.assert_allclose(start.R_world_from_body[0], np.eye(3), atol=1e-12)  # no pitch at t0
    assert start.p_com_world[0, 2] == pytest.approx(PANTHER.nominal_height_m)
    np.testing.assert_allclose(start.forces_world[0], weight_sharing_forces(contact, PANTHER.mass_kg)[0])
    later_faded, _ = horizon(faded, 0.3)
    later_plain, _ = horizon(plain, 0.3)
    for field in ("p_com_world", "v_com_world", "R_world_from_body", "omega_body", "forces_world"):
        np.testing.assert_allclose(getattr(later_faded, field), getattr(later_plain, field), atol=1e-12)


def test_faded_rates_are_the_derivatives_of_the_faded_pitch_and_height():
    faded = BoundingReference(PLAN, PANTHER, PlanarCommand(vx=1.0), startup_s=0.26)
    reference, _ = horizon(faded, 0.05, n=20, dt=0.002)
    pitch = np.arctan2(-reference.R_world_from_body[:, 2, 0], reference.R_world_from_body[:, 2, 2])
    np.testing.assert_allclose(np.gradient(pitch, 0.002)[2:-2], reference.omega_body[2:-2, 1], atol=5e-3)
    z = reference.p_com_world[:, 2]
    np.testing.assert_allclose(np.gradient(z, 0.002)[2:-2], reference.v_com_world[2:-2, 2], atol=5e-3)


def test_a_negative_startup_is_refused():
    with pytest.raises(ConfigError, match="startup_s"):
        BoundingReference(PLAN, PANTHER, PlanarCommand(vx=1.0), startup_s=-0.1)
