"""Capture-point foothold heuristic, paper eq. 50 (with the authors' code's clipping).

p_foot = p_shoulder + k T_st v_d + sqrt(z0 / g) (v_shoulder - v_d), projected on the ground z = 0,
the correction clipped to +-``max_step_m`` per axis. The paper's gain is k = 1/2; the authors' code
uses k = 0.8 and a 0.15 m clip.

:func:`capture_point_footholds` and :func:`shoulder_motion` are the readable implementation, on
Python floats; :func:`touchdown_footholds` is the compiled kernel of the controller's per-tick use of
them (:meth:`rfmpc.locomotion.LocomotionController`), tested against them.
"""

from __future__ import annotations

import math

import numpy as np

from rfmpc.jit import njit
from rfmpc.robot import GRAVITY_MPS2, RobotParams
from rfmpc.srb import BodyState

MAX_STEP_M = 0.15
"""The authors' code's clip of the step from the shoulder, per horizontal axis [m]."""
PAPER_FOOTHOLD_GAIN = 0.5
"""k of eq. 50 as published (the paper's SRB studies)."""
CODE_FOOTHOLD_GAIN = 0.8
"""k of the authors' code (``fcns/``), used where a study follows that code."""
ROBOT_FOOTHOLD_GAIN = 0.4
"""k on the jointed robot, whose feet land where the eq. 47-49 swing control sends them: in PyBullet
the authors' 0.8 pitched the walking trot to 0.055 rad, 0.5 to 0.0096 rad and 0.4 to 0.0087 rad
(measured)."""
RUNNING_TROT_FOOTHOLD_GAIN = 0.2
"""k of the running trot: forward footholds make the MPC settle into a nose-up lean that grows with
k (T_pred 0.03 s: 0.10 rad at k = 0.5, 0.025 at 0.2, on the SRB plant and in PyBullet, measured)."""


def shoulder_motion(
    R_world_from_body: np.ndarray, v_com_world: np.ndarray, omega_body: np.ndarray, robot: RobotParams
) -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
    """Per leg (FL, FR, HL, HR): the shoulder relative to the CoM in {S} [m] and its velocity
    v + (R omega) x r in {S} [m/s], three floats each, for a body with that rotation, CoM
    velocity (3,) in {S} and angular velocity (3,) in {B}. On floats: it runs every MPC tick."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R_world_from_body.tolist()
    vx, vy, vz = v_com_world.tolist()
    ox, oy, oz = omega_body.tolist()
    wx, wy, wz = (  # omega in {S}
        r00 * ox + r01 * oy + r02 * oz,
        r10 * ox + r11 * oy + r12 * oz,
        r20 * ox + r21 * oy + r22 * oz,
    )
    motion = []
    for sx, sy, sz in robot.shoulder_positions_body.tolist():
        rx, ry, rz = (
            r00 * sx + r01 * sy + r02 * sz,
            r10 * sx + r11 * sy + r12 * sz,
            r20 * sx + r21 * sy + r22 * sz,
        )
        motion.append(
            ((rx, ry, rz), (vx + wy * rz - wz * ry, vy + wz * rx - wx * rz, vz + wx * ry - wy * rx))
        )
    return motion


def capture_point_footholds(
    state: BodyState,
    v_des_world: np.ndarray,
    stance_s: float,
    robot: RobotParams,
    feedforward_gain: float = 0.5,
    max_step_m: float = MAX_STEP_M,
) -> np.ndarray:
    """(4, 3) footholds on z = 0 in {S} [m] for the current body state.

    Args:
        state: current body state.
        v_des_world: (3,) desired CoM velocity in {S} [m/s] (only x, y are used).
        stance_s: stance duration T_st of the gait [s].
        robot: shoulder geometry and nominal height z0.
        feedforward_gain: k of eq. 50 (paper 0.5, code 0.8).
        max_step_m: clip of the horizontal offset from the shoulder, per axis [m].
    """
    px, py, _ = state.p_com_world.tolist()
    vdx, vdy = float(v_des_world[0]), float(v_des_world[1])
    feedforward, capture = feedforward_gain * stance_s, math.sqrt(robot.nominal_height_m / GRAVITY_MPS2)
    footholds = []
    for (rx, ry, _), (vx, vy, _) in shoulder_motion(
        state.R_world_from_body, state.v_com_world, state.omega_body, robot
    ):
        step_x = feedforward * vdx + capture * (vx - vdx)
        step_y = feedforward * vdy + capture * (vy - vdy)
        step_x, step_y = min(max(step_x, -max_step_m), max_step_m), min(max(step_y, -max_step_m), max_step_m)
        footholds.append((px + rx + step_x, py + ry + step_y, 0.0))
    return np.array(footholds)


@njit
def _shoulder_motion(R, v, omega, shoulder):
    """The shoulder (3 floats, {B}) relative to the CoM in {S} and its velocity in {S}, as one leg
    of :func:`shoulder_motion`."""
    wx = R[0, 0] * omega[0] + R[0, 1] * omega[1] + R[0, 2] * omega[2]
    wy = R[1, 0] * omega[0] + R[1, 1] * omega[1] + R[1, 2] * omega[2]
    wz = R[2, 0] * omega[0] + R[2, 1] * omega[1] + R[2, 2] * omega[2]
    sx, sy, sz = shoulder
    rx = R[0, 0] * sx + R[0, 1] * sy + R[0, 2] * sz
    ry = R[1, 0] * sx + R[1, 1] * sy + R[1, 2] * sz
    rz = R[2, 0] * sx + R[2, 1] * sy + R[2, 2] * sz
    return (rx, ry, rz), (v[0] + wy * rz - wz * ry, v[1] + wz * rx - wx * rz, v[2] + wx * ry - wy * rx)


@njit
def touchdown_footholds(
    p, v, R, omega, v_des, omega_des, shoulders, feedforward, capture, max_step_m, progress, rate, offsets
):
    """(4, 3) footholds [m] in {S}: eq. 50 (:func:`capture_point_footholds`) for the body now, each
    shoulder moved ahead by the reference motion until its leg's touchdown, plus ``offsets``.

    Args:
        p, v: (3,) CoM position [m] and velocity [m/s] in {S}; R: (3, 3) body-to-world rotation;
            omega: (3,) body angular velocity in {B} [rad/s].
        v_des, omega_des: (3,) the reference's CoM velocity in {S} [m/s] and angular velocity in
            {B} [rad/s] now.
        shoulders: (4, 3) shoulders in {B} relative to the CoM [m].
        feedforward: k T_st [s]; capture: sqrt(z0 / g) [s]; max_step_m: the clip [m].
        progress, rate: (4,) swing phase and its rate [1/s]; a leg with rate > 0 touches down after
            (1 - progress) / rate, the others now.
        offsets: (4, 3) added to the footholds [m].
    """
    footholds = np.empty((4, 3))
    vdx, vdy = v_des[0], v_des[1]
    for leg in range(4):
        shoulder = (shoulders[leg, 0], shoulders[leg, 1], shoulders[leg, 2])
        (rx, ry, _), (vx, vy, _) = _shoulder_motion(R, v, omega, shoulder)
        step_x = feedforward * vdx + capture * (vx - vdx)
        step_y = feedforward * vdy + capture * (vy - vdy)
        step_x, step_y = min(max(step_x, -max_step_m), max_step_m), min(max(step_y, -max_step_m), max_step_m)
        _, (ux, uy, _) = _shoulder_motion(R, v_des, omega_des, shoulder)
        to_touchdown = (1.0 - progress[leg]) / rate[leg] if rate[leg] > 0.0 else 0.0
        footholds[leg, 0] = p[0] + rx + step_x + to_touchdown * ux + offsets[leg, 0]
        footholds[leg, 1] = p[1] + ry + step_y + to_touchdown * uy + offsets[leg, 1]
        footholds[leg, 2] = offsets[leg, 2]
    return footholds
