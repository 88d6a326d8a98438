"""Cross-tests of the Python-float fast paths against plain numpy oracles written from their docstrings.

Each ``*_oracle`` restates one documented equation with numpy matrices (no code shared with the
fast path beyond the vectorised kinematics and the RNEA-based D(q), h(q, dq)); the tests drive both
with random inputs and require agreement to rounding.
"""

import numpy as np
import pytest

from rfmpc import so3
from rfmpc.estimation import ComplementaryFilter, ImuReading
from rfmpc.foothold import shoulder_motion
from rfmpc.leg import feet_jacobian, feet_position_body, foot_jacobian, foot_kinematics, foot_position_body
from rfmpc.leg_control import (
    DAMPING_M,
    SwingGains,
    _solve_damped,
    jacobian_rate_product,
    leg_torques,
    swing_leg_torques,
)
from rfmpc.leg_dynamics import bias_torques, mass_matrix
from rfmpc.robot import GRAVITY_MPS2, PANTHER, ActuatorParams

try:
    from rfmpc.robot import leg_inertia
except ImportError:
    from envs.panther_urdf import leg_inertia

GRAVITY = np.array([0.0, 0.0, -GRAVITY_MPS2])
STANDING = np.tile([0.0, 0.8, -1.6], 4)
"""Joint angles of a standing pose (feet below the hips, knees bent backward) [rad]."""


def assert_relatively_close(actual, expected, rtol=1e-9):
    """Every component within rtol of the largest component of ``expected``."""
    np.testing.assert_allclose(actual, expected, rtol=rtol, atol=rtol * np.abs(expected).max())


def random_leg_angles(rng, size=()):
    """ABAD, HIP, KNEE angles [rad] over the legs' working range (knee bent backward)."""
    return rng.uniform([-0.5, -1.2, -2.5], [0.5, 1.2, -0.3], size=(*size, 3))


# --- eq. 51: the complementary filter -------------------------------------------------------------


def complementary_filter_oracle(state, imu, q, dq, stance, robot, dt, k_v, k_p, ground_height_m):
    """Numpy oracle of :meth:`rfmpc.estimation.ComplementaryFilter.update` (paper eq. 51).

    ``state`` is (p, v, anchors (4, 3), stance at the previous step (4,)); returns the next state.
    A leg touching down anchors its foot at p + R r_i (z on the ground plus the foot radius when
    ``ground_height_m`` is given); over the stance legs, v_enc = mean(-R (omega x r_i + J_i dq_i)),
    p_enc = mean(anchor_i - R r_i); a = R f + g - K_v (v - v_enc), p_dot = v - K_p (p - p_enc),
    then explicit Euler. In flight (no stance leg) a = R f + g and p_dot = v.
    """
    p, v, anchors, was_stance = state
    R, omega = imu.R_world_from_body, imu.gyro_body
    feet, jacobians, rates = feet_position_body(q, robot), feet_jacobian(q, robot), dq.reshape(4, 3)
    anchors = anchors.copy()
    legs = np.flatnonzero(stance)
    for i in legs:
        if not was_stance[i]:
            anchors[i] = p + R @ feet[i]
            if ground_height_m is not None:
                anchors[i, 2] = ground_height_m + robot.foot_radius_m
    a, p_dot = R @ imu.specific_force_body + GRAVITY, v
    if legs.size:
        v_enc = np.mean([-R @ (np.cross(omega, feet[i]) + jacobians[i] @ rates[i]) for i in legs], axis=0)
        p_enc = np.mean([anchors[i] - R @ feet[i] for i in legs], axis=0)
        a, p_dot = a - k_v * (v - v_enc), v - k_p * (p - p_enc)
    return p + p_dot * dt, v + a * dt, anchors, np.array(stance, dtype=bool)


@pytest.mark.parametrize("ground_height_m", [0.0, None])
def test_complementary_filter_matches_its_numpy_oracle(ground_height_m):
    rng = np.random.default_rng(51)
    dt, k_v, k_p = 2e-3, np.array([10.0, 8.0, 12.0]), np.array([5.0, 4.0, 6.0])
    estimator = ComplementaryFilter(PANTHER, dt, k_v, k_p, ground_height_m=ground_height_m)
    p0, v0, R0 = np.array([0.1, -0.05, 0.21]), np.array([0.3, -0.1, 0.05]), so3.exp([0.1, -0.2, 0.3])
    estimator.reset(p0, v0, R0, STANDING)
    state = (p0, v0, p0 + feet_position_body(STANDING, PANTHER) @ R0.T, np.ones(4, bool))  # all planted
    stance, counts = np.ones(4, bool), {"touchdowns": 0, "lift-offs": 0, "flight": 0}
    for k in range(200):
        new = np.zeros(4, bool) if k % 25 in (10, 11) else stance ^ (rng.random(4) < 0.15)
        counts["touchdowns"] += int((new & ~stance).sum())
        counts["lift-offs"] += int((stance & ~new).sum())
        counts["flight"] += int(not new.any())
        stance = new
        R = so3.exp(rng.normal(size=3) * 0.3)
        imu = ImuReading(R, rng.normal(size=3), R.T @ -GRAVITY + rng.normal(size=3))
        q, dq = STANDING + rng.normal(size=12) * 0.2, rng.normal(size=12) * 3.0
        estimate = estimator.update(imu, q, dq, stance)
        state = complementary_filter_oracle(state, imu, q, dq, stance, PANTHER, dt, k_v, k_p, ground_height_m)
        np.testing.assert_allclose(estimate.p_com_world, state[0], rtol=0.0, atol=1e-12)
        np.testing.assert_allclose(estimate.v_com_world, state[1], rtol=0.0, atol=1e-12)
    assert min(counts.values()) >= 2, counts  # the sequence exercised every branch
    assert np.abs(state[1] - v0).max() > 0.1  # and the state moved well beyond rounding


# --- eqs. 47-49: swing-leg torques ------------------------------------------------------------------


def damped_solve_oracle(J, r):
    """Numpy oracle of :func:`rfmpc.leg_control._solve_damped`: the damped least-squares
    J^-1 r = J^T (J J^T + lambda^2 I)^-1 r with lambda = ``DAMPING_M`` (the inverse of eq. 47)."""
    return J.T @ np.linalg.solve(J @ J.T + DAMPING_M**2 * np.eye(3), r)


def jacobian_rate_product_oracle(leg, q, dq, robot):
    """Numpy oracle of :func:`rfmpc.leg_control.jacobian_rate_product`: Jdot(q, dq) dq = (d/dt J(q + t dq)) dq
    at t = 0 (the Jdot dq term of eq. 47), by a complex step through :func:`rfmpc.leg.foot_jacobian`
    (exact to rounding, no truncation error)."""
    step = 1e-30
    return (foot_jacobian(leg, q + 1j * step * dq, robot).imag / step) @ dq


def swing_torques_oracle(leg, q, dq, p_d, v_d, a_d, robot, gains, inertia, gravity_body):
    """Numpy oracle of :func:`rfmpc.leg_control.swing_leg_torques`, eqs. 47-49 in {B}:
    a_fx = a_d + K_p,ff e + K_d,ff e_dot (48), tau_ff = D J^-1 (a_fx - Jdot dq) + h (47) with the damped
    J^-1 and D, h from :mod:`rfmpc.leg_dynamics`, tau = tau_ff + J^T (K_p,fb e + K_d,fb e_dot) (49),
    e = p_d - FK(q), e_dot = v_d - J dq; without a leg model tau_ff = 0."""
    J = foot_jacobian(leg, q, robot)
    e, e_dot = p_d - foot_position_body(leg, q, robot), v_d - J @ dq
    kp, kd, kp_ff, kd_ff = (np.array(g, dtype=float) for g in (gains.kp, gains.kd, gains.kp_ff, gains.kd_ff))
    tau = J.T @ (kp * e + kd * e_dot)
    if inertia is None:
        return tau
    a_fx = a_d + kp_ff * e + kd_ff * e_dot
    ddq = damped_solve_oracle(J, a_fx - jacobian_rate_product_oracle(leg, q, dq, robot))
    D, h = mass_matrix(leg, q, robot, inertia), bias_torques(leg, q, dq, robot, inertia, gravity_body)
    return tau + D @ ddq + h


def leg_torques_oracle(
    q, dq, R, omega, v_com, stance, forces, p_d, p_com, robot, limit, gains, v_d, a_d, legs
):
    """Numpy oracle of :func:`rfmpc.leg_control.leg_torques`: stance tau = -J^T R^T u; swing eqs. 47-49
    on the {B} targets p_d,B = R^T (p_d - p_com), v_d,B = R^T (v_d - v_com) - omega x p_d,B,
    a_d,B = R^T a_d with gravity R^T g; every torque clipped to +-limit."""
    tau = np.zeros((4, 3))
    for i in range(4):
        qi, dqi = q[3 * i : 3 * i + 3], dq[3 * i : 3 * i + 3]
        if stance[i]:
            tau[i] = -foot_jacobian(i, qi, robot).T @ R.T @ forces[i]
        else:
            p_body = R.T @ (p_d[i] - p_com)
            v_body = R.T @ (v_d[i] - v_com) - np.cross(omega, p_body)
            inertia = None if legs is None else legs[i]
            tau[i] = swing_torques_oracle(
                i, qi, dqi, p_body, v_body, R.T @ a_d[i], robot, gains, inertia, R.T @ GRAVITY
            )
    return np.clip(tau.ravel(), -limit, limit)


def test_damped_solve_matches_its_numpy_oracle():
    """On the Jacobians a leg can have: its working range, the stretched knee (rank 2) and near it,
    and random matrices at leg scale. (A rank-1 J, which no 3-DoF leg has, is outside: there the
    adjugate's determinant ~ sigma^2 lambda^4 cancels and the fast path keeps only ~1e-3.)"""
    rng = np.random.default_rng(48)
    y0, l1, l2 = PANTHER.abad_offset_m, PANTHER.thigh_length_m, PANTHER.shank_length_m
    angles = np.concatenate(
        [
            random_leg_angles(rng, (200,)),
            rng.uniform(-1e-4, 1e-4, (50, 3)),  # near the stretched knee
            np.c_[rng.uniform(-0.5, 0.5, (20, 2)), np.zeros(20)],  # on it
        ]
    )
    jacobians = [foot_kinematics(y0, l1, l2, *q)[2] for q in angles]
    jacobians += [tuple(rng.normal(size=9) * 0.2) for _ in range(40)]
    for j in jacobians:
        r = rng.normal(size=3) * 50.0
        expected = damped_solve_oracle(np.reshape(j, (3, 3)), r)
        actual = np.array(_solve_damped(j, *r))
        assert_relatively_close(actual, expected)


def test_jacobian_rate_product_matches_its_complex_step_oracle():
    rng = np.random.default_rng(49)
    for k in range(300):
        leg, q, dq = k % 4, random_leg_angles(rng), rng.normal(size=3) * 8.0
        expected = jacobian_rate_product_oracle(leg, q, dq, PANTHER)
        actual = jacobian_rate_product(leg, q, dq, PANTHER)
        assert_relatively_close(actual, expected)


@pytest.mark.parametrize("with_inertia", [True, False])
def test_swing_leg_torques_match_their_numpy_oracle(with_inertia):
    rng = np.random.default_rng(47)
    gains = SwingGains(
        kp=(400.0, 350.0, 450.0), kd=(8.0, 6.0, 9.0), kp_ff=(1600.0, 1400.0, 1800.0), kd_ff=(40.0, 35.0, 45.0)
    )
    for k in range(300):
        leg, q, dq = k % 4, random_leg_angles(rng), rng.normal(size=3) * 5.0
        p_d = foot_position_body(leg, q, PANTHER) + rng.normal(size=3) * 0.03
        v_d, a_d = rng.normal(size=3) * 0.5, rng.normal(size=3) * 10.0
        gravity = so3.exp(rng.normal(size=3) * 0.4).T @ GRAVITY
        inertia = leg_inertia(leg) if with_inertia else None
        expected = swing_torques_oracle(leg, q, dq, p_d, v_d, a_d, PANTHER, gains, inertia, gravity)
        actual = swing_leg_torques(leg, q, dq, p_d, v_d, a_d, PANTHER, gains, inertia, gravity)
        assert_relatively_close(actual, expected)


@pytest.mark.parametrize("with_inertia", [True, False])
def test_leg_torques_match_their_numpy_oracle(with_inertia):
    rng = np.random.default_rng(50)
    gains, legs = SwingGains(), [leg_inertia(leg) for leg in range(4)] if with_inertia else None
    limit, clipped = ActuatorParams().max_torque_Nm, 0
    for k in range(300):
        q, dq = np.concatenate(random_leg_angles(rng, (4,))), rng.normal(size=12) * 5.0
        R, omega = so3.exp(rng.normal(size=3) * 0.4), rng.normal(size=3) * 2.0
        p_com, v_com = rng.normal(size=3) * 0.2, rng.normal(size=3) * 0.5
        stance = rng.random(4) < 0.5
        forces = rng.normal(size=(4, 3)) * [5.0, 5.0, 20.0]
        p_d = p_com + (feet_position_body(q, PANTHER) + rng.normal(size=(4, 3)) * 0.03) @ R.T
        v_d, a_d = rng.normal(size=(4, 3)) * 0.5, rng.normal(size=(4, 3)) * 10.0
        if k % 3 == 0:  # the default: feet held still in the world
            v_d, a_d, v_arg, a_arg = np.zeros((4, 3)), np.zeros((4, 3)), None, None
        else:
            v_arg, a_arg = v_d, a_d
        args = (q, dq, R, omega, v_com, stance, forces, p_d, p_com, PANTHER)
        expected = leg_torques_oracle(*args, limit, gains, v_d, a_d, legs)
        actual = leg_torques(*args, ActuatorParams(), gains, v_arg, a_arg, legs)
        assert_relatively_close(actual, expected)
        clipped += int((np.abs(expected) == limit).sum())
    assert clipped < 0.05 * 300 * 12  # the limit must not hide the comparison


# --- eq. 50: shoulder motion ---------------------------------------------------------------------------


def shoulder_motion_oracle(R, v_com, omega_body, robot):
    """Numpy oracle of :func:`rfmpc.foothold.shoulder_motion` (the p_hip, v_hip of eq. 50): per leg
    (4, 2, 3) the shoulder R s_i relative to the CoM and its velocity v + R (omega x s_i), in {S}."""
    s = robot.shoulder_positions_body
    return np.stack([s @ R.T, v_com + np.cross(omega_body, s) @ R.T], axis=1)


def test_shoulder_motion_matches_its_numpy_oracle():
    rng = np.random.default_rng(50)
    for k in range(300):
        R, v_com = so3.exp(rng.normal(size=3) * 2.0), rng.normal(size=3)
        omega = rng.normal(size=3) * 3.0 if k % 2 else np.array([0.0, 0.0, rng.normal() * 3.0])  # pure yaw
        expected = shoulder_motion_oracle(R, v_com, omega, PANTHER)
        actual = np.array(shoulder_motion(R, v_com, omega, PANTHER))
        assert actual.shape == (4, 2, 3)
        np.testing.assert_allclose(actual, expected, rtol=0.0, atol=1e-12)
