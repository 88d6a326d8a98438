"""The compiled SRB plant (rfmpc.srb_kernels) against its numpy oracle: rfmpc.srb.rk4_step, the
numpy path of envs.srb_sim.SRBSimulator and of envs.srb_backend.SRBBackend.joint_angles."""

import numpy as np
import pytest

from envs.rocking import RockingMotion
from envs.srb_backend import SRBBackend
from envs.srb_sim import GroundPlane, SRBSimulator
from rfmpc import jit, so3, srb_kernels
from rfmpc.errors import ShapeError
from rfmpc.robot import GRAVITY_MPS2, PANTHER
from rfmpc.srb import BodyState, ExternalWrench, rk4_step

TOLERANCE = 1e-9
"""What "the same rollout" means: every state entry within this of the oracle's [m, m/s, 1, rad/s]."""


def states_close(a: BodyState, b: BodyState) -> float:
    """The largest difference between two body states."""
    return max(
        np.abs(x - y).max()
        for x, y in zip(
            (a.p_com_world, a.v_com_world, a.R_world_from_body, a.omega_body),
            (b.p_com_world, b.v_com_world, b.R_world_from_body, b.omega_body),
        )
    )


def spinning_state(rng) -> BodyState:
    return BodyState(
        np.array([0.01, -0.02, 0.21]), rng.normal(0.0, 0.3, 3), so3.exp(rng.normal(0.0, 0.3, 3)),
        rng.normal(0.0, 2.0, 3),
    )  # fmt: skip


def varied_forces(state: BodyState, rng) -> np.ndarray:
    """(4, 3) forces [N]: the weight shared by four legs, a PD pull of the CoM toward 0.2 m above the
    origin (keeps the rollout bounded, so differences show the kernel, not chaos), and 3 N of noise."""
    accel = np.array([0.0, 0.0, GRAVITY_MPS2]) + 40.0 * (np.array([0.0, 0.0, 0.2]) - state.p_com_world)
    accel -= 10.0 * state.v_com_world
    return np.tile(PANTHER.mass_kg * accel / 4.0, (4, 1)) + rng.normal(0.0, 3.0, (4, 3))


def test_rk4_steps_follow_rk4_step_over_a_2_s_rollout_with_varied_forces_and_a_push():
    """200 held intervals of 10 ms: ten numpy steps against ten one-step kernel calls and one
    ten-step call, a push on every third interval."""
    rng = np.random.default_rng(4)
    single = held = numpy = spinning_state(rng)
    feet = PANTHER.nominal_feet_world()
    worst = 0.0
    for interval in range(200):
        forces = varied_forces(numpy, rng)
        push = None
        if interval % 3 == 1:
            push = ExternalWrench(rng.normal(0.0, 10.0, 3), rng.normal(0.0, 0.05, 3))
        for _ in range(10):
            numpy = rk4_step(numpy, forces, feet, PANTHER, 1e-3, push)
            single = srb_kernels.rk4_steps(single, forces, feet, PANTHER, 1e-3, 1, push)
        held = srb_kernels.rk4_steps(held, forces, feet, PANTHER, 1e-3, 10, push)
        worst = max(worst, states_close(single, numpy), states_close(held, numpy))
    assert worst < TOLERANCE, worst
    assert np.abs(numpy.omega_body).max() > 1.0  # the body kept turning: a test of the rotation


def test_one_kernel_step_is_the_numpy_step_to_rounding():
    rng = np.random.default_rng(5)
    for _ in range(50):
        state = spinning_state(rng)
        forces = varied_forces(state, rng)
        feet = PANTHER.nominal_feet_world() + rng.normal(0.0, 0.02, (4, 3))
        push = ExternalWrench(rng.normal(0.0, 20.0, 3), rng.normal(0.0, 0.1, 3))
        for external in (None, push):
            expected = rk4_step(state, forces, feet, PANTHER, 4e-3, external)
            actual = srb_kernels.rk4_steps(state, forces, feet, PANTHER, 4e-3, 1, external)
            assert states_close(actual, expected) < 1e-14


def simulators(**options) -> tuple[SRBSimulator, SRBSimulator]:
    """The same simulator built on the numpy code and on the compiled kernels."""
    start = BodyState.standing(PANTHER)
    with jit.kernels("numpy"):
        oracle = SRBSimulator(PANTHER, start, PANTHER.nominal_feet_world(), **options)
    with jit.kernels("numba"):
        compiled = SRBSimulator(PANTHER, start, PANTHER.nominal_feet_world(), **options)
    return oracle, compiled


@pytest.mark.parametrize(
    "options",
    [
        {"friction": 0.6},
        {"ground": GroundPlane.slope(np.deg2rad(10.0))},
        {"friction": 1.0, "ground_motion": lambda t_s: RockingMotion().top_frame(t_s, 0.0)},
    ],
    ids=["friction", "slope", "rocking"],
)
def test_the_compiled_simulator_follows_the_numpy_one_over_2_s(options):
    """Random contacts (touchdowns projected onto the ground), swing feet, held intervals of 1 to 10
    steps, a push now and then: states and feet within 1e-9 after every interval."""
    rng = np.random.default_rng(6)
    oracle, compiled = simulators(**options)
    stance, worst = np.ones(4, dtype=bool), 0.0
    while oracle.t < 2.0 - 1e-9:
        if rng.random() < 0.3:
            stance = stance ^ (rng.random(4) < 0.3)
        forces = varied_forces(oracle.state, rng)
        swing = oracle.feet + rng.normal(0.0, 0.01, (4, 3)) + np.array([0.0, 0.0, 0.01])
        push = (
            ExternalWrench(rng.normal(0.0, 15.0, 3), rng.normal(0.0, 0.1, 3)) if rng.random() < 0.2 else None
        )
        steps = int(rng.integers(1, 11))
        oracle.step(forces, stance, swing, push, steps)
        compiled.step(forces, stance, swing, push, steps)
        worst = max(
            worst, states_close(compiled.state, oracle.state), np.abs(compiled.feet - oracle.feet).max()
        )
        assert compiled.t == oracle.t
    assert worst < TOLERANCE, worst
    assert np.abs(oracle.state.v_com_world).max() > 0.1  # the body moved well beyond rounding


def test_transmitted_forces_match_the_numpy_friction_cone():
    rng = np.random.default_rng(7)
    oracle, compiled = simulators(friction=0.3, ground=GroundPlane.slope(0.2))
    for _ in range(100):
        forces = rng.normal(0.0, 20.0, (4, 3))
        np.testing.assert_allclose(
            compiled.transmitted(forces), oracle.transmitted(forces), rtol=0, atol=1e-12
        )


def backends() -> tuple[SRBBackend, SRBBackend]:
    with jit.kernels("numpy"):
        oracle = SRBBackend()
    with jit.kernels("numba"):
        compiled = SRBBackend()
    for backend in (oracle, compiled):
        backend.reset(np.random.default_rng(0), PANTHER.nominal_height_m)
    return oracle, compiled


def test_joint_angles_match_the_inverse_kinematics_of_every_leg():
    """Feet placed anywhere around their hips, in reach or not (then on the workspace boundary)."""
    rng = np.random.default_rng(8)
    oracle, compiled = backends()
    for _ in range(200):
        state = BodyState(
            rng.normal([0.0, 0.0, 0.2], 0.02), np.zeros(3), so3.exp(rng.normal(0.0, 0.3, 3)), np.zeros(3)
        )
        feet = PANTHER.nominal_feet_world() + rng.normal(0.0, 0.15, (4, 3))
        for backend in (oracle, compiled):
            backend.sim.state, backend.sim.feet = state, feet
        np.testing.assert_allclose(compiled.joint_angles(), oracle.joint_angles(), rtol=0, atol=1e-12)


def test_joint_angles_of_a_diverged_plant_raise_as_the_numpy_ones_do():
    oracle, compiled = backends()
    for backend in (oracle, compiled):
        backend.sim.feet[2, 0] = np.nan
        with pytest.raises(ShapeError):
            backend.joint_angles()
