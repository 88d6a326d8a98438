import numpy as np
import pytest

from envs.srb_sim import GroundPlane, SRBSimulator
from rfmpc import jit, so3
from rfmpc.robot import PANTHER
from rfmpc.srb import BodyState, ExternalWrench

NO_STANCE = np.zeros(4, dtype=bool)
ZERO = np.zeros((4, 3))


def test_free_flight_conserves_momentum_and_energy_and_falls_at_g():
    rotation = so3.exp(np.array([0.2, 0.4, -0.3]))
    state = BodyState(
        np.array([0.0, 0.0, 1.0]), np.array([0.5, 0.0, 1.0]), rotation, np.array([3.0, -6.0, 2.0])
    )
    sim = SRBSimulator(PANTHER, state, PANTHER.nominal_feet_world())
    inertia = PANTHER.inertia_matrix

    def energy_and_momentum(s):
        kinetic = (
            0.5 * PANTHER.mass_kg * s.v_com_world @ s.v_com_world
            + 0.5 * s.omega_body @ inertia @ s.omega_body
        )
        potential = PANTHER.mass_kg * 9.81 * s.p_com_world[2]
        return kinetic + potential, s.R_world_from_body @ inertia @ s.omega_body

    energy0, momentum0 = energy_and_momentum(sim.state)
    for _ in range(400):
        sim.step(ZERO, NO_STANCE, sim.feet)
    energy1, momentum1 = energy_and_momentum(sim.state)
    assert energy1 == pytest.approx(energy0, rel=1e-9)
    np.testing.assert_allclose(momentum1, momentum0, rtol=1e-8, atol=1e-10)
    assert sim.t == pytest.approx(0.4)
    assert sim.state.p_com_world[2] == pytest.approx(1.0 + 1.0 * 0.4 - 0.5 * 9.81 * 0.4**2, abs=1e-10)
    assert sim.state.v_com_world[0] == pytest.approx(0.5, abs=1e-12)


def test_forces_act_only_on_stance_legs_and_stance_feet_stay_put():
    sim = SRBSimulator(PANTHER, BodyState.standing(PANTHER), PANTHER.nominal_feet_world())
    weight = np.zeros((4, 3))
    weight[:, 2] = PANTHER.mass_kg * 9.81 / 2
    stance = np.array([True, False, False, True])
    moved = sim.feet + np.array([0.05, 0.0, 0.03])
    sim.step(weight, stance, moved)
    np.testing.assert_allclose(sim.feet[stance], PANTHER.nominal_feet_world()[stance])
    np.testing.assert_allclose(sim.feet[~stance], moved[~stance])
    np.testing.assert_allclose(sim.state.v_com_world, 0.0, atol=1e-12)  # two diagonal legs hold the weight


def test_touchdown_puts_the_foot_on_the_ground_plane_and_external_force_pushes():
    slope = GroundPlane.slope(np.deg2rad(30.0))
    sim = SRBSimulator(PANTHER, BodyState.standing(PANTHER), PANTHER.nominal_feet_world(), ground=slope)
    np.testing.assert_allclose(slope.height(sim.feet), 0.0, atol=1e-12)
    swing = np.array([False, True, True, True])
    target = sim.feet + np.array([0.0, 0.0, 0.05])
    sim.step(ZERO, ~swing, target)
    sim.step(ZERO, np.ones(4, dtype=bool), target)  # touchdown of legs 1..3
    np.testing.assert_allclose(slope.height(sim.feet), 0.0, atol=1e-12)
    push = ExternalWrench(np.array([0.0, 11.0, 0.0]), np.zeros(3))
    before = sim.state.v_com_world[1]
    sim.step(ZERO, NO_STANCE, sim.feet, push)
    assert sim.state.v_com_world[1] - before == pytest.approx(11.0 / PANTHER.mass_kg * 1e-3)


def test_a_slippery_ground_transmits_no_pull_and_at_most_mu_times_the_normal_force():
    sim = SRBSimulator(PANTHER, BodyState.standing(PANTHER), PANTHER.nominal_feet_world(), friction=0.2)
    forces = np.array([[10.0, 0.0, 10.0], [0.0, 1.0, 10.0], [3.0, 4.0, 20.0], [5.0, 0.0, -2.0]])
    transmitted = sim.transmitted(forces)
    np.testing.assert_allclose(transmitted[0], [2.0, 0.0, 10.0])  # clipped to 0.2 * 10 N
    np.testing.assert_allclose(transmitted[1], forces[1])  # inside the cone
    np.testing.assert_allclose(transmitted[2], [2.4, 3.2, 20.0])  # 5 N clipped to 4 N, same direction
    np.testing.assert_allclose(transmitted[3], 0.0)  # the ground cannot pull


def test_held_inputs_over_ten_steps_agree_with_ten_single_steps():
    """The env integrates runs of held inputs at once (RKMK4 steps up to 10 ms); check against 1 ms steps."""
    rng = np.random.default_rng(2)
    state = BodyState(
        np.array([0.01, -0.02, 0.21]),
        rng.normal(0.0, 0.3, 3),
        so3.exp(rng.normal(0.0, 0.2, 3)),
        rng.normal(0.0, 2.0, 3),
    )
    forces = np.array([[3.0, -1.0, 14.0], [0.0, 0.0, 0.0], [-2.0, 1.5, 16.0], [0.0, 0.0, 0.0]])
    stance = np.array([True, False, True, False])
    swing = PANTHER.nominal_feet_world() + np.array([0.0, 0.0, 0.05])
    single = SRBSimulator(PANTHER, state, PANTHER.nominal_feet_world())
    held = SRBSimulator(PANTHER, state, PANTHER.nominal_feet_world())
    push = ExternalWrench(np.array([0.0, 20.0, 0.0]), np.zeros(3))
    for _ in range(10):
        single.step(forces, stance, swing, push)
    held.step(forces, stance, swing, push, steps=10)
    assert held.t == pytest.approx(single.t)
    np.testing.assert_allclose(held.state.p_com_world, single.state.p_com_world, atol=1e-12)
    np.testing.assert_allclose(held.state.v_com_world, single.state.v_com_world, atol=1e-12)
    # measured 1.1e-8 and 1.3e-7 rad/s (one 10 ms RKMK4 step against ten 1 ms steps)
    np.testing.assert_allclose(held.state.R_world_from_body, single.state.R_world_from_body, atol=5e-8)
    np.testing.assert_allclose(held.state.omega_body, single.state.omega_body, atol=5e-7)
    np.testing.assert_array_equal(held.feet, single.feet)


@pytest.mark.parametrize("kernels", ["numba", "numpy"])
def test_a_stance_grid_steps_as_one_held_step_per_run_of_equal_rows(kernels):
    """``step_grid`` (one kernel call over the runs when compiled) leaves the plant, its feet and its
    clock as ``step`` called once per run does, bit for bit; touchdowns land on the ground."""
    rng = np.random.default_rng(3)
    state = BodyState(np.array([0.0, 0.0, 0.2]), rng.normal(0.0, 0.2, 3), so3.exp(rng.normal(0.0, 0.1, 3)),
                      rng.normal(0.0, 1.0, 3))  # fmt: skip
    forces = rng.uniform(-3.0, 3.0, (4, 3)) + np.array([0.0, 0.0, 14.0])
    swing = PANTHER.nominal_feet_world() + np.array([0.02, 0.0, 0.03])
    grid = np.ones((17, 4), dtype=bool)
    grid[2:9, [1, 2]] = False  # a trot pair swings, lands, the other pair lifts off
    grid[12:, [0, 3]] = False
    with jit.kernels(kernels):
        by_runs = SRBSimulator(PANTHER, state, PANTHER.nominal_feet_world(), friction=0.8)
        by_grid = SRBSimulator(PANTHER, state, PANTHER.nominal_feet_world(), friction=0.8)
    for start, end in ((0, 2), (2, 9), (9, 12), (12, 17)):
        by_runs.step(forces, grid[start], swing, steps=end - start)
    by_grid.step_grid(forces, grid, swing)
    assert by_grid.t == by_runs.t
    for name in ("p_com_world", "v_com_world", "R_world_from_body", "omega_body"):
        np.testing.assert_array_equal(getattr(by_grid.state, name), getattr(by_runs.state, name))
    np.testing.assert_array_equal(by_grid.feet, by_runs.feet)
    assert np.abs(by_grid.feet[[1, 2], 2]).max() < 1e-12  # landed on z = 0
