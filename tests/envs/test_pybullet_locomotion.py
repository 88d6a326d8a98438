"""Pure RF-MPC on the full multibody Panther in PyBullet: standing, pose, trotting, bounding, pushes,
and the swing-leg servo of eqs. 47-49 on a bolted base.

Margins: every closed-loop bound below is stated with the value measured when it was written (one
PyBullet run, 1 ms physics, ground-truth body state).
"""

from dataclasses import replace

import numpy as np
import pytest

from envs.pybullet_sim import PyBulletPanther, quaternion_from_rotation, rotation_from_quaternion
from rfmpc import so3
from rfmpc.bound_reference import BoundingPlan
from rfmpc.config import EXP_BOUND, EXP_POSE, EXP_TROT_WALK, SIM_BOUND
from rfmpc.foothold import ROBOT_FOOTHOLD_GAIN, RUNNING_TROT_FOOTHOLD_GAIN
from rfmpc.gait import RUNNING_TROT, STAND, WALKING_TROT, GaitParams, GaitSchedule
from rfmpc.leg import feet_world
from rfmpc.leg_control import SwingGains, leg_torques
from rfmpc.locomotion import LocomotionController
from rfmpc.mpc import RFMPC
from rfmpc.reference import PlanarCommand, VelocityRampReference
from rfmpc.reference_sources import BoundingReference, PoseReference, RampReference
from rfmpc.robot import PANTHER, ActuatorParams, LegMassModel, leg_inertia
from rfmpc.stack import RUNNING_TROT_MPC
from rfmpc.swing import swing_foot_state

LEGS = tuple(leg_inertia(leg) for leg in range(4))
"""The URDF's leg links, the model of the eq. 47 feed-forward."""

"""k of eq. 50 for the walking gaits here, with ``footholds_in_mpc``. With the eqs. 47-49 servo the
feet land where they are sent, and forward footholds pitch the body: in the 0.5 m/s trot the max
orientation error is 0.0087 rad at k = 0.4, 0.017 at 0.5, 0.029 at 0.6 (measured; without
``footholds_in_mpc`` 0.0096 at 0.5 and 0.055 at the authors' 0.8, which suited the earlier
PD-only servo whose feet lagged behind their targets)."""


@pytest.fixture
def sim():
    robot = PyBulletPanther()
    yield robot
    robot.close()


def run(sim, controller, seconds, on_step=None, push=None):
    """Closed loop for ``seconds``; ``push`` = (start [s], duration [s], (3,) force [N]) on the base.

    ``on_step(t, measurement, controller)`` sees each measurement with its time, after the step.
    """
    for _ in range(round(seconds / sim.physics_dt_s)):
        t, measurement = sim.t, sim.measure()
        torques = controller.joint_torques(t, measurement.body, measurement.q, measurement.dq)
        force = None
        if push is not None and push[0] <= t < push[0] + push[1]:
            force = np.asarray(push[2], dtype=float)
        sim.step(torques, force)
        if on_step is not None:
            on_step(t, measurement, controller)
    return sim.measure()


def controller_for(gait, reference, config=EXP_TROT_WALK, foothold_gain=ROBOT_FOOTHOLD_GAIN):
    """RF-MPC with the eqs. 47-49 swing servo on the URDF's legs, swing footholds in the MPC."""
    return LocomotionController(
        RFMPC(config), gait, reference, PANTHER, foothold_gain, leg_inertia=LEGS, footholds_in_mpc=True
    )


def trot_controller(command, gait=WALKING_TROT, **options):
    """A trot from standstill, the reference ramping at 0.5 m/s^2 to ``command``."""
    ramp = VelocityRampReference(PANTHER, command, accel_mps2=0.5)
    return controller_for(GaitSchedule(gait), RampReference(ramp), **options)


class Tracking:
    """Per-step errors after ``after_s``: orientation |log(R_d^T R)| [rad], its pitch part, planar
    velocity [m/s], lateral velocity [m/s], and swing-foot position [m] (legs in scheduled swing)."""

    def __init__(self, after_s):
        self.after_s = after_s
        self.orientation, self.pitch, self.velocity, self.lateral, self.swing = [], [], [], [], []

    def __call__(self, t, measurement, controller):
        if t <= self.after_s:
            return
        reference, body = controller.last_command.reference, measurement.body
        rotation_error = so3.log(reference.R_world_from_body[0].T @ body.R_world_from_body)
        self.orientation.append(np.linalg.norm(rotation_error))
        self.pitch.append(abs(rotation_error[1]))
        planar_error = body.v_com_world[:2] - reference.v_com_world[0, :2]
        self.velocity.append(np.linalg.norm(planar_error))
        self.lateral.append(planar_error[1])
        swing = ~controller.gait.in_stance(t)
        feet = feet_world(body.p_com_world, body.R_world_from_body, measurement.q, PANTHER)
        desired = controller.swing_targets(t)[0]
        self.swing.extend(np.linalg.norm(feet - desired, axis=1)[swing])

    def swing_rms_m(self):
        return float(np.sqrt(np.mean(np.square(self.swing))))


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
    tracking = Tracking(after_s=1.5)
    final = run(sim, trot_controller(PlanarCommand(vx=0.5)), 4.0, tracking)
    assert final.body.p_com_world[2] > 0.15
    assert max(tracking.orientation) < 0.02  # measured 0.0087 rad (PD-only servo, k = 0.8: 0.014)
    assert np.mean(tracking.velocity) < 0.05  # measured 0.027 m/s (PD-only servo: 0.034)
    assert tracking.swing_rms_m() < 0.005  # measured 1.8 mm (PD-only servo: 34 mm behind its target)
    assert final.body.p_com_world[0] > 1.6  # measured 1.74 m


@pytest.mark.slow
@pytest.mark.parametrize(
    ("command", "max_orientation"),
    [
        (PlanarCommand(vy=0.3), 0.05),  # measured 0.027 rad (PD-only servo, k = 0.8: 0.038)
        (PlanarCommand(vx=0.3, yaw_rate=0.5), 0.03),  # measured 0.014 rad (PD-only servo: 0.014)
    ],
    ids=["sideways", "turning"],
)
def test_trots_sideways_and_turning(sim, command, max_orientation):
    sim.reset()
    tracking = Tracking(after_s=1.5)
    controller = trot_controller(command)
    final = run(sim, controller, 4.0, tracking)
    reference = controller.last_command.reference
    assert max(tracking.orientation) < max_orientation
    assert np.mean(tracking.velocity) < 0.05  # measured 0.026 (sideways), 0.016 m/s (turning)
    assert tracking.swing_rms_m() < 0.004  # measured 1.4, 1.2 mm
    # measured 0.011, 0.004 m from the reference position, 0.002, 0.0001 rad of heading
    assert np.linalg.norm(final.body.p_com_world[:2] - reference.p_com_world[0, :2]) < 0.05
    heading_error = so3.log(reference.R_world_from_body[0].T @ final.body.R_world_from_body)[2]
    assert abs(heading_error) < 0.02


@pytest.mark.slow
def test_recovers_from_a_lateral_push_while_trotting(sim):
    """20 N sideways on the base for 0.2 s at 2 s, trotting at 0.5 m/s."""
    sim.reset()
    tracking = Tracking(after_s=1.5)
    final = run(sim, trot_controller(PlanarCommand(vx=0.5)), 4.0, tracking, push=(2.0, 0.2, (0.0, 20.0, 0.0)))
    lateral = np.asarray(tracking.lateral)
    assert lateral.max() > 0.2  # the push is felt: measured 0.41 m/s
    assert np.abs(lateral[-300:]).max() < 0.06  # and recovered: 0.031 m/s, the trot's own sway
    assert max(tracking.orientation) < 0.25  # measured 0.15 rad (PD-only servo, k = 0.8: 0.26)
    assert final.body.p_com_world[2] > 0.15 and final.body.R_world_from_body[2, 2] > 0.95


@pytest.mark.slow
def test_bounds_at_one_metre_per_second_with_the_sim_bound_gains(sim):
    """Table II Sim. Bound (T_st 0.1 s, T_sw 0.16 s), impulse-scaled Bezier reference."""
    sim.reset()
    timing = GaitParams("bound", stance_s=0.1, swing_s=0.16, offsets=(0.0, 0.0, 0.5, 0.5))
    plan = BoundingPlan.from_timing(timing.stance_s, timing.swing_s, PANTHER)
    reference = BoundingReference(plan, PANTHER, PlanarCommand(vx=1.0), accel_mps2=1.0)
    controller = controller_for(GaitSchedule(timing), reference, SIM_BOUND)
    tracking = Tracking(after_s=1.5)
    final = run(sim, controller, 4.0, tracking)
    assert max(tracking.pitch) < 0.1  # measured 0.052 rad (PD-only servo, k = 0.8: 0.048)
    assert np.mean(tracking.velocity) < 0.1  # measured 0.050 m/s (PD-only servo: 0.056)
    assert tracking.swing_rms_m() < 0.01  # measured 5.5 mm (PD-only servo: 36 mm)
    assert final.body.p_com_world[0] > 3.0  # measured 3.42 m
    assert final.body.R_world_from_body[2, 2] > 0.95


@pytest.mark.slow
def test_bounds_with_the_exp_bound_weights_on_a_longer_horizon(sim):
    """Table II Exp. Bound (T_st 0.1 s, T_sw 0.2 s: 50 ms flights) with T_pred 0.02 s, k = 0.2.

    As published (N = 7 steps of T_pred 0.01 s: a 70 ms horizon, gamma 0.8) the robot falls within
    0.5 s, with either swing servo and on the SRB plant too (0.48 s): the horizon barely spans a
    flight. Doubling T_pred is the only change to the weights here.
    """
    sim.reset()
    timing = GaitParams("bound", stance_s=0.1, swing_s=0.2, offsets=(0.0, 0.0, 0.5, 0.5))
    plan = BoundingPlan.from_timing(timing.stance_s, timing.swing_s, PANTHER)
    reference = BoundingReference(plan, PANTHER, PlanarCommand(vx=1.0), accel_mps2=1.0)
    config = replace(EXP_BOUND, dt_pred_s=0.02)
    controller = controller_for(GaitSchedule(timing), reference, config, foothold_gain=0.2)
    tracking = Tracking(after_s=1.5)
    final = run(sim, controller, 4.0, tracking)
    assert max(tracking.pitch) < 0.15  # measured 0.079 rad (0.11, 0.14 at k = 0.3, 0.4)
    assert np.mean(tracking.velocity) < 0.25  # measured 0.15 m/s
    assert tracking.swing_rms_m() < 0.015  # measured 8.8 mm
    assert final.body.p_com_world[0] > 3.0  # measured 3.51 m
    assert final.body.R_world_from_body[2, 2] > 0.95


@pytest.mark.slow
def test_running_trot_with_flight_phases_at_half_a_metre_per_second(sim):
    """RUNNING_TROT (0.12 s stance, 0.2 s swing: 40 ms flights), Table II Exp. TrotRun weights with the
    authors' code's T_pred of 0.03 s (the Table II cell reads 0.05), footholds in the MPC, k = 0.2.

    Forward footholds make the MPC settle into a nose-up lean that grows with k, on the SRB plant
    too (T_pred 0.03 s: 0.10 rad at k = 0.5, 0.025 at 0.2). Max pitch error / mean velocity error,
    measured: PD-only servo 0.18 rad at k = 0.8 and T_pred 0.05 s, 0.022 rad / 0.10 m/s at k = 0.5
    and T_pred 0.03 s (its feet land behind their targets); eqs. 47-49 at T_pred 0.03 s: 0.14 rad at
    k = 0.5, 0.10 with the footholds in the MPC, 0.042 rad / 0.028 m/s at k = 0.2 (0.022 / 0.041
    at k = 0.1).
    """
    sim.reset()
    tracking, airborne = Tracking(after_s=1.5), []

    def record(t, measurement, controller):
        tracking(t, measurement, controller)
        airborne.append(not measurement.foot_contact.any())

    config = RUNNING_TROT_MPC
    controller = trot_controller(
        PlanarCommand(vx=0.5), RUNNING_TROT, config=config, foothold_gain=RUNNING_TROT_FOOTHOLD_GAIN
    )
    final = run(sim, controller, 4.0, record)
    assert np.mean(airborne[1500:]) > 0.1  # it runs: all feet off the ground 18 % of the time (measured)
    assert max(tracking.pitch) < 0.08  # measured 0.042 rad
    assert np.mean(tracking.velocity) < 0.05  # measured 0.028 m/s
    assert tracking.swing_rms_m() < 0.004  # measured 1.7 mm
    assert final.body.p_com_world[0] > 1.6 and final.body.R_world_from_body[2, 2] > 0.95


def test_knee_momentum_observer_detects_touchdown_of_lowered_feet():
    """Base bolted 3 cm too high, all feet servoed down: r stays quiet until the ground is hit."""
    from rfmpc.contact import KNEE_JOINTS, KneeMomentumObserver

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


def bolted_swing_errors(legs, gains=None, hold=False, seconds=0.9, period_s=0.15):
    """Foot tracking errors [m] of all four legs, base bolted 0.35 m up so the feet hang free.

    Every foot swings 0.12 m fore and aft along the swing curve of :mod:`rfmpc.swing` (apex 0.05 m,
    ``period_s`` per swing), or with ``hold`` stays where it started; the eqs. 47-49 servo with the
    leg model ``legs`` (None: the feedback alone) and ``gains`` (None: the defaults). Errors after
    the first swing, (steps, 4).
    """
    gains = SwingGains() if gains is None else gains
    half_stride = np.array([0.06, 0.0, 0.0])
    sim = PyBulletPanther(fixed_base=True)
    try:
        sim.reset()
        sim.client.resetBasePositionAndOrientation(sim.body_id, [0.0, 0.0, 0.35], [0.0, 0.0, 0.0, 1.0])
        start = sim.measure()
        centre = feet_world(start.body.p_com_world, start.body.R_world_from_body, start.q, PANTHER)
        back, front = centre - half_stride, centre + half_stride
        errors = []
        for _ in range(round(seconds / sim.physics_dt_s)):
            t, m = sim.t, sim.measure()
            swings, phase = divmod(t / period_s, 1.0)
            liftoff, foothold = (back, front) if int(swings) % 2 == 0 else (front, back)
            if hold:
                p, v, a = centre.copy(), np.zeros((4, 3)), np.zeros((4, 3))
            else:
                rate = np.full(4, 1.0 / period_s)
                p, v, a = swing_foot_state(liftoff, foothold, np.full(4, phase), rate, 0.05)
            feet = feet_world(m.body.p_com_world, m.body.R_world_from_body, m.q, PANTHER)
            if t > period_s:
                errors.append(np.linalg.norm(feet - p, axis=1))
            p[:, 2] += PANTHER.foot_radius_m  # the servo tracks the foot sphere centre
            body = m.body
            tau = leg_torques(
                m.q, m.dq, body.R_world_from_body, body.omega_body, body.v_com_world, np.zeros(4, bool),
                np.zeros((4, 3)), p, body.p_com_world, PANTHER, ActuatorParams(), gains, v, a, legs,
            )  # fmt: skip
            sim.step(tau)
        return np.asarray(errors)
    finally:
        sim.close()


def test_inverse_dynamics_feed_forward_tracks_a_swinging_foot_far_better_than_feedback_alone():
    with_model = np.sqrt(np.mean(np.square(bolted_swing_errors(LEGS))))
    feedback_only = np.sqrt(np.mean(np.square(bolted_swing_errors(None))))
    assert with_model < 0.001  # measured 0.39 mm RMS
    assert with_model < 0.2 * feedback_only  # feedback alone (velocity feed-forward included): 3.5 mm


def test_gravity_compensation_alone_holds_a_leg_still():
    off = SwingGains(kp=(0.0,) * 3, kd=(0.0,) * 3, kp_ff=(0.0,) * 3, kd_ff=(0.0,) * 3)
    assert bolted_swing_errors(LEGS, off, hold=True, seconds=0.5).max() < 1e-6  # measured 3e-13 m
    assert bolted_swing_errors(None, off, hold=True, seconds=0.5).max() > 0.05  # limp legs fall


def trot_with_estimator(sim, gait, steps, contacts):
    """Trot at 0.5 m/s on ground truth while a complementary filter runs on a noisy IMU and
    ``contacts(measurement, gait)``; returns the gait and the per-step errors after 0.5 s."""
    from envs.imu import SimulatedImu
    from rfmpc.estimation import ComplementaryFilter, ImuReading
    from rfmpc.so3 import rotation_from_quaternion

    start = sim.reset()
    ramp = VelocityRampReference(PANTHER, PlanarCommand(vx=0.5), accel_mps2=0.5)
    controller = controller_for(gait, RampReference(ramp))
    imu = SimulatedImu(np.random.default_rng(0))
    estimator = ComplementaryFilter(PANTHER, sim.physics_dt_s, velocity_gain=10.0, position_gain=5.0)
    estimator.reset(start.body.p_com_world, start.body.v_com_world, start.body.R_world_from_body, start.q)
    previous, errors = start.body.v_com_world, {"height": [], "velocity": [], "orientation": []}
    for step in range(steps):
        m = sim.measure()
        acceleration = (m.body.v_com_world - previous) / sim.physics_dt_s if step else np.zeros(3)
        previous = m.body.v_com_world
        torques = controller.joint_torques(sim.t, m.body, m.q, m.dq)
        quaternion, gyro, accel = imu.read(m.body, m.quaternion_wxyz, acceleration)
        reading = ImuReading(rotation_from_quaternion(quaternion), gyro, accel)
        estimate = estimator.update(reading, m.q, m.dq, contacts(m, gait))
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
    assert np.abs(errors["height"]).max() < 0.01  # measured 3.2 mm
    assert velocity_rms[2] < 0.03 and velocity_rms[1] < 0.03  # measured 0.015, 0.011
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
    # measured: all 32 touchdowns seen by the observer, none early (no false alarm in swing)
    assert len(kinds) >= 30 and "timeout" not in kinds and "early" not in kinds
    assert errors["orientation"].max() < 0.04  # measured 0.018 (PD-only servo: 0.027)
    assert np.abs(errors["height"]).max() < 0.01  # measured 3.4 mm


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
