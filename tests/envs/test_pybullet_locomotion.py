"""Pure RF-MPC on the full multibody Panther in PyBullet: standing, pose and the walking trot."""

import numpy as np
import pytest

from envs.panther_urdf import LegMassModel
from envs.pybullet_sim import PyBulletPanther, quaternion_from_rotation, rotation_from_quaternion
from rfmpc import so3
from rfmpc.config import EXP_POSE, EXP_TROT_WALK
from rfmpc.gait import STAND, WALKING_TROT, GaitSchedule
from rfmpc.locomotion import LocomotionController, PoseReference, RampReference
from rfmpc.mpc import RFMPC
from rfmpc.reference import PlanarCommand, VelocityRampReference
from rfmpc.robot import PANTHER


@pytest.fixture
def sim():
    robot = PyBulletPanther()
    yield robot
    robot.close()


def run(sim, controller, seconds, on_step=None):
    for _ in range(round(seconds / sim.physics_dt_s)):
        measurement = sim.measure()
        sim.step(controller.joint_torques(sim.t, measurement.body, measurement.q, measurement.dq))
        if on_step is not None:
            on_step(sim.t, measurement, controller)
    return sim.measure()


def test_quaternion_round_trip():
    rotation = so3.exp(np.array([0.3, -1.0, 2.0]))
    np.testing.assert_allclose(
        rotation_from_quaternion(quaternion_from_rotation(rotation)), rotation, atol=1e-12
    )


def test_stands_and_tracks_a_commanded_pose(sim):
    start = sim.reset()
    assert start.foot_contact.all() or not start.foot_contact.any()  # touching, or 1e-4 m above
    target = so3.rot_z(0.2) @ so3.rot_y(0.15) @ so3.rot_x(-0.1)
    reference = PoseReference([0.0, 0.0, 0.22], target, PANTHER)
    controller = LocomotionController(RFMPC(EXP_POSE), GaitSchedule(STAND), reference, PANTHER)
    final = run(sim, controller, 1.5)
    assert np.linalg.norm(so3.log(target.T @ final.body.R_world_from_body)) < 0.02
    assert abs(final.body.p_com_world[2] - 0.22) < 0.01
    assert final.foot_contact.all()
    assert np.abs(final.body.p_com_world[:2]).max() < 0.01


@pytest.mark.slow
def test_walking_trot_at_half_a_metre_per_second(sim):
    sim.reset()
    ramp = VelocityRampReference(PANTHER, PlanarCommand(vx=0.5), accel_mps2=0.5)
    controller = LocomotionController(
        RFMPC(EXP_TROT_WALK), GaitSchedule(WALKING_TROT), RampReference(ramp), PANTHER, foothold_gain=0.8
    )
    orientation_errors, velocity_errors = [], []

    def record(t, measurement, ctrl):
        reference = ctrl.last_command.reference
        if t > 1.5:
            rotation_error = reference.R_world_from_body[0].T @ measurement.body.R_world_from_body
            orientation_errors.append(np.linalg.norm(so3.log(rotation_error)))
            velocity_errors.append(
                np.linalg.norm(measurement.body.v_com_world[:2] - reference.v_com_world[0, :2])
            )

    final = run(sim, controller, 4.0, record)
    assert final.body.p_com_world[2] > 0.15
    assert max(orientation_errors) < 0.06
    assert np.mean(velocity_errors) < 0.1
    assert final.body.p_com_world[0] > 1.2


def test_knee_momentum_observer_detects_touchdown_of_lowered_feet():
    """Base bolted 3 cm too high, all feet servoed down: r stays quiet until the ground is hit."""
    from rfmpc.contact import KNEE_JOINTS, KneeMomentumObserver
    from rfmpc.leg import feet_world
    from rfmpc.leg_control import SwingGains, leg_torques
    from rfmpc.robot import ActuatorParams

    sim = PyBulletPanther(fixed_base=True)
    try:
        sim.reset(height_m=0.17)
        sim.client.resetBasePositionAndOrientation(sim.body_id, [0.0, 0.0, 0.21], [0.0, 0.0, 0.0, 1.0])
        start = sim.measure()
        feet = feet_world(start.body.p_com_world, start.body.R_world_from_body, start.q, PANTHER)
        observer = KneeMomentumObserver(LegMassModel().knee_inertia(), gain=100.0, dt_s=sim.physics_dt_s)
        observer.reset(start.dq[KNEE_JOINTS])
        contact_at, detected_at, quiet = [None] * 4, [None] * 4, 0.0
        for _ in range(400):
            m = sim.measure()
            target = feet.copy()
            target[:, 2] += PANTHER.foot_radius_m - 0.06 * min(sim.t / 0.4, 1.0)
            body = m.body
            tau = leg_torques(
                m.q, m.dq, body.R_world_from_body, body.omega_body, body.v_com_world, np.zeros(4, bool),
                np.zeros((4, 3)), target, body.p_com_world, PANTHER, ActuatorParams(), SwingGains(),
            )  # fmt: skip
            residual = observer.update(m.dq[KNEE_JOINTS], tau[KNEE_JOINTS])
            for leg in range(4):
                if contact_at[leg] is None and m.foot_contact[leg]:
                    contact_at[leg] = sim.t
                if contact_at[leg] is None:
                    quiet = max(quiet, abs(residual[leg]))
                if detected_at[leg] is None and abs(residual[leg]) > 0.1:
                    detected_at[leg] = sim.t
            sim.step(tau)
        assert all(t is not None for t in contact_at)
        assert quiet < 0.05  # no false alarm while airborne (measured 0.02 N m)
        delays = np.array(detected_at) - np.array(contact_at)
        assert np.all(delays >= 0.0) and np.all(delays < 0.03)
    finally:
        sim.close()


def trot_with_estimator(sim, gait, steps, contacts):
    """Trot at 0.5 m/s on ground truth while a complementary filter runs on a noisy IMU and
    ``contacts(measurement, gait)``; returns the gait and the per-step errors after 0.5 s."""
    from envs.imu import SimulatedImu
    from rfmpc.estimation import ComplementaryFilter

    start = sim.reset()
    ramp = VelocityRampReference(PANTHER, PlanarCommand(vx=0.5), accel_mps2=0.5)
    controller = LocomotionController(
        RFMPC(EXP_TROT_WALK), gait, RampReference(ramp), PANTHER, foothold_gain=0.8
    )
    imu = SimulatedImu(np.random.default_rng(0))
    estimator = ComplementaryFilter(PANTHER, sim.physics_dt_s, velocity_gain=10.0, position_gain=5.0)
    estimator.reset(start.body.p_com_world, start.body.v_com_world, start.body.R_world_from_body, start.q)
    previous, errors = start.body.v_com_world, {"height": [], "velocity": [], "orientation": []}
    for step in range(steps):
        m = sim.measure()
        acceleration = (m.body.v_com_world - previous) / sim.physics_dt_s if step else np.zeros(3)
        previous = m.body.v_com_world
        torques = controller.joint_torques(sim.t, m.body, m.q, m.dq)
        estimate = estimator.update(imu.read(m.body, acceleration), m.q, m.dq, contacts(m, gait))
        if step > 500:
            reference = controller.last_command.reference
            errors["height"].append(estimate.p_com_world[2] - m.body.p_com_world[2])
            errors["velocity"].append(estimate.v_com_world - m.body.v_com_world)
            rotation_error = reference.R_world_from_body[0].T @ m.body.R_world_from_body
            errors["orientation"].append(np.linalg.norm(so3.log(rotation_error)))
        sim.step(torques)
    return {k: np.asarray(v) for k, v in errors.items()}


@pytest.mark.slow
def test_complementary_filter_tracks_the_trotting_body_with_true_contacts(sim):
    errors = trot_with_estimator(sim, GaitSchedule(WALKING_TROT), 3000, lambda m, gait: m.foot_contact)
    velocity_rms = np.sqrt(np.mean(np.square(errors["velocity"]), axis=0))
    assert np.abs(errors["height"]).max() < 0.01  # measured 2.4 mm
    assert velocity_rms[2] < 0.03 and velocity_rms[1] < 0.03  # measured 0.011, 0.011
    assert velocity_rms[0] < 0.08  # measured 0.044 (x absorbs accelerometer bias and foot slip)


@pytest.mark.slow
def test_event_based_trot_detects_every_touchdown_and_feeds_the_estimator(sim):
    from rfmpc.contact import KneeMomentumObserver
    from rfmpc.event_gait import EventBasedGait

    observer = KneeMomentumObserver(LegMassModel().knee_inertia(), 100.0, sim.physics_dt_s)
    gait = EventBasedGait(
        GaitSchedule(WALKING_TROT), observer, threshold_Nm=0.3, late_depth_m=0.04, late_timeout_s=0.05
    )
    errors = trot_with_estimator(sim, gait, 4000, lambda m, g: g.in_stance(sim.t))
    kinds = [kind for _, _, kind in gait.touchdown_times]
    assert len(kinds) >= 30 and "timeout" not in kinds  # measured: every touchdown seen by the observer
    assert errors["orientation"].max() < 0.06  # measured 0.027
    assert np.abs(errors["height"]).max() < 0.01  # measured 3 mm


@pytest.mark.slow
def test_balances_on_a_rocking_platform_with_the_body_nearly_level(sim):
    from envs.platform import RockingMotion, RockingPlatform

    platform = RockingPlatform(sim, RockingMotion(amplitude_rad=0.15, frequency_hz=0.5))
    sim.reset(ground_z_m=platform.top_height_m)
    height = platform.top_height_m + PANTHER.nominal_height_m
    controller = LocomotionController(
        RFMPC(EXP_POSE), GaitSchedule(STAND), PoseReference([0.0, 0.0, height], np.eye(3), PANTHER), PANTHER
    )
    body_tilt, board_tilt = [], []
    for step in range(5000):
        platform.drive(sim.t)
        m = sim.measure()
        sim.step(controller.joint_torques(sim.t, m.body, m.q, m.dq))
        if step > 1000:
            body_tilt.append(np.arccos(np.clip(m.body.R_world_from_body[2, 2], -1.0, 1.0)))
            board_tilt.append(platform.tilt_rad())
    assert max(board_tilt) > 0.14
    assert max(body_tilt) < 0.1 * max(board_tilt)  # measured 0.0025 rad against 0.15 rad
    assert platform.feet_on_board().all()
    assert abs(sim.measure().body.p_com_world[2] - height) < 0.02
