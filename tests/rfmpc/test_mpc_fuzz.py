"""The RF-MPC update fuzzed (hypothesis): any state, finite or not, any contact schedule (all
swing and all stance included), friction from 0 to 1.5 and force bounds down to nearly nothing.
It never raises, never returns a non-finite force, returns a classified status, gives no force to
a leg in swing, and a tick that is not solved leaves the operating point as it was."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from rfmpc.config import SIM_TROT_WALK
from rfmpc.mpc import RFMPC
from rfmpc.reference import pose_reference
from rfmpc.robot import PANTHER
from rfmpc.solvers import QPStatus
from rfmpc.srb import BodyState
from tests.fuzzing import FUZZ

N = SIM_TROT_WALK.horizon
FEET = PANTHER.nominal_feet_world()
WILD = st.sampled_from([math.nan, math.inf, -math.inf, 1e300])


def _vector(low: float, high: float, size: int):
    return st.lists(st.floats(low, high), min_size=size, max_size=size).map(np.array)


@st.composite
def states(draw):
    quat = draw(_vector(-1.0, 1.0, 4))
    norm = np.linalg.norm(quat)
    w, x, y, z = quat / norm if norm > 1e-3 else (1.0, 0.0, 0.0, 0.0)
    R = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip
    p = np.array([draw(st.floats(-1, 1)), draw(st.floats(-1, 1)), draw(st.floats(0.05, 0.4))])
    fields = [p, draw(_vector(-3, 3, 3)), R, draw(_vector(-10, 10, 3))]
    if draw(st.booleans()):  # one entry of one field made non-finite or huge
        k = draw(st.integers(0, 3))
        flat = fields[k].reshape(-1).copy()
        flat[draw(st.integers(0, flat.size - 1))] = draw(WILD)
        fields[k] = flat.reshape(fields[k].shape)
    return BodyState(*fields)


@FUZZ
@given(
    state=states(),
    contact=st.lists(st.lists(st.booleans(), min_size=4, max_size=4), min_size=N, max_size=N).map(np.array),
    mu=st.floats(0.0, 1.5),
    fz_max_factor=st.floats(1e-3, 5.0),
    fz_min=st.floats(0.0, 60.0),
)
def test_any_state_schedule_and_bounds_give_finite_forces_and_a_classified_status(
    state, contact, mu, fz_max_factor, fz_min
):
    config = replace(SIM_TROT_WALK, mu=mu, fz_max_factor=fz_max_factor, fz_min_N=fz_min)
    mpc = RFMPC(config)
    before = mpc.u_op.copy()
    reference = pose_reference(np.array([0.0, 0.0, 0.2]), np.eye(3), contact, PANTHER)
    result = mpc.update(state, FEET, reference)
    assert isinstance(result.status, QPStatus)
    assert result.forces_world.shape == (4, 3) and np.isfinite(result.forces_world).all()
    assert (result.forces_world[~contact[0]] == 0.0).all()
    if not result.ok:
        np.testing.assert_array_equal(mpc.u_op, before)
