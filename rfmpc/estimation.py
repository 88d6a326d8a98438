"""State estimation by complementary filters, paper eq. 51 (Sec. IV-E).

Velocity: the integrated accelerometer (high frequency, biased) corrected toward the leg-kinematics
velocity of the stance feet (low frequency, unbiased):

    v_{k+1} = v_k + a_k dt,   a_k = a_acc,k - K_v (v_k - v_enc,k),

with a_acc the world-frame acceleration from the IMU's specific force. Position likewise: the
estimated velocity integrated and pulled toward p_enc, the CoM seen from the stance feet's
touchdown points. Orientation and angular velocity come from the IMU (the VN-100 is an AHRS).
A foot on the ground does not move, so p_foot = p + R r with r = foot position in {B} gives
v_enc = -R (omega x r + J dq) for every stance foot.

A filter built under ``jit.kernels("numpy")`` steps on Python floats (the oracle); otherwise by the
compiled :func:`rfmpc.leg_kernels.complementary_filter`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rfmpc import jit, leg_kernels
from rfmpc.errors import ConfigError
from rfmpc.leg import feet_position_body, foot_kinematics, leg_geometry, leg_table
from rfmpc.robot import GRAVITY_MPS2, RobotParams
from rfmpc.srb import GRAVITY_WORLD, BodyState


@dataclass(frozen=True)
class ImuReading:
    """One IMU sample: orientation (3, 3) body to world, gyro (3,) in {B} [rad/s], specific force (3,)
    in {B} [m/s^2] (what an accelerometer measures: R^T (a - g))."""

    R_world_from_body: np.ndarray
    gyro_body: np.ndarray
    specific_force_body: np.ndarray


class ComplementaryFilter:
    """CoM position and velocity from IMU and leg kinematics (eq. 51).

    Args:
        robot: leg geometry.
        dt_s: update period (the IMU rate, 1 kHz on Panther).
        velocity_gain: K_v (3,) or scalar [1/s], the crossover of the velocity filter.
        position_gain: K_p (3,) or scalar [1/s], the crossover of the position filter.
        ground_height_m: height of flat ground [m]: touchdown points are put on it (their foot
            sphere centre ``foot_radius_m`` above), which keeps the height observable; None
            trusts the kinematics alone (uneven ground).

    Attributes:
        p, v: (3,) the estimated CoM position [m] and velocity [m/s] in {S} (the filter's state;
            :meth:`update` returns copies).
    """

    def __init__(
        self, robot: RobotParams, dt_s: float = 1e-3, velocity_gain: float | np.ndarray = 10.0,
        position_gain: float | np.ndarray = 5.0, ground_height_m: float | None = 0.0,
    ) -> None:  # fmt: skip
        self.robot = robot
        self.ground_height_m = ground_height_m
        self.dt_s = float(dt_s)
        gains = np.empty((2, 3))  # K_v and K_p, the rows the compiled step reads
        gains[0], gains[1] = velocity_gain, position_gain
        self.velocity_gain, self.position_gain = gains
        if not dt_s > 0.0 or (self.velocity_gain < 0).any() or (self.position_gain < 0).any():
            raise ConfigError(f"ComplementaryFilter needs dt > 0 and gains >= 0, got {dt_s}, {velocity_gain}")
        self._compiled = jit.compiled()
        touchdown_z = math.nan if ground_height_m is None else ground_height_m + robot.foot_radius_m
        self._kernel_args = (
            leg_table(robot),
            gains,
            np.array([robot.thigh_length_m, robot.shank_length_m, self.dt_s, GRAVITY_MPS2, touchdown_z]),
        )
        self.reset(np.array([0.0, 0.0, robot.nominal_height_m]), np.zeros(3), np.eye(3), np.zeros(12))

    def reset(
        self, p_world: np.ndarray, v_world: np.ndarray, R_world_from_body: np.ndarray, q: np.ndarray
    ) -> None:
        """Start at a known state; every foot's touchdown point is taken from the current kinematics."""
        self.p = np.array(p_world, dtype=float)
        self.v = np.array(v_world, dtype=float)
        anchors = self.p + feet_position_body(q, self.robot) @ R_world_from_body.T
        self._anchors = anchors if self._compiled else anchors.tolist()
        self._stance = np.ones(4, dtype=bool) if self._compiled else [True] * 4

    def update(self, imu: ImuReading, q: np.ndarray, dq: np.ndarray, stance: np.ndarray) -> BodyState:
        """One step with the IMU sample, joint angles and rates (12,), and the legs in stance (4,).

        The oracle runs on Python floats (it runs at the IMU rate; on 3-vectors numpy's per-call
        overhead costs more than the arithmetic).
        """
        rotation, omega = imu.R_world_from_body, imu.gyro_body
        if self._compiled:
            leg_kernels.complementary_filter(
                self.p, self.v, self._anchors, self._stance, rotation, omega, imu.specific_force_body, q, dq,
                stance, *self._kernel_args,
            )  # fmt: skip
            return BodyState(self.p.copy(), self.v.copy(), rotation, omega)
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rotation.tolist()
        angles, rates, in_stance = q.tolist(), dq.tolist(), stance.tolist()
        px, py, pz = self.p.tolist()
        l1, l2 = self.robot.thigh_length_m, self.robot.shank_length_m
        count, feet, leg_rates, anchors = 0, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
        for leg, (y0, hip) in enumerate(leg_geometry(self.robot)):
            if not in_stance[leg]:
                continue
            _, foot, j = foot_kinematics(y0, l1, l2, *angles[3 * leg : 3 * leg + 3])
            rx, ry, rz = hip[0] + foot[0], hip[1] + foot[1], hip[2] + foot[2]  # r: the foot in {B}
            anchor = self._anchors[leg]
            if not self._stance[leg]:  # touchdown: the foot's point on the ground, p + R r
                anchor[0] = px + r00 * rx + r01 * ry + r02 * rz
                anchor[1] = py + r10 * rx + r11 * ry + r12 * rz
                anchor[2] = pz + r20 * rx + r21 * ry + r22 * rz
                if self.ground_height_m is not None:
                    anchor[2] = self.ground_height_m + self.robot.foot_radius_m
            w0, w1, w2 = rates[3 * leg : 3 * leg + 3]
            count += 1
            feet[0], feet[1], feet[2] = feet[0] + rx, feet[1] + ry, feet[2] + rz
            leg_rates[0] += j[0] * w0 + j[1] * w1 + j[2] * w2  # J dq
            leg_rates[1] += j[3] * w0 + j[4] * w1 + j[5] * w2
            leg_rates[2] += j[6] * w0 + j[7] * w1 + j[8] * w2
            anchors[0], anchors[1], anchors[2] = (
                anchors[0] + anchor[0],
                anchors[1] + anchor[1],
                anchors[2] + anchor[2],
            )
        self._stance = in_stance
        acceleration = rotation @ imu.specific_force_body + GRAVITY_WORLD
        if count:
            # means over the stance feet: v_enc = -R (omega x r + J dq), p_enc = anchor - R r (both
            # linear in r, so the means go inside)
            rx, ry, rz = (f / count for f in feet)
            wx, wy, wz = omega.tolist()
            bx = wy * rz - wz * ry + leg_rates[0] / count
            by = wz * rx - wx * rz + leg_rates[1] / count
            bz = wx * ry - wy * rx + leg_rates[2] / count
            v_enc = np.array(
                [
                    -(r00 * bx + r01 * by + r02 * bz),
                    -(r10 * bx + r11 * by + r12 * bz),
                    -(r20 * bx + r21 * by + r22 * bz),
                ]
            )
            p_enc = np.array(
                [
                    anchors[0] / count - (r00 * rx + r01 * ry + r02 * rz),
                    anchors[1] / count - (r10 * rx + r11 * ry + r12 * rz),
                    anchors[2] / count - (r20 * rx + r21 * ry + r22 * rz),
                ]
            )
            acceleration = acceleration - self.velocity_gain * (self.v - v_enc)
            position_rate = self.v - self.position_gain * (self.p - p_enc)
        else:  # flight: inertial only
            position_rate = self.v
        self.p = self.p + position_rate * self.dt_s
        self.v = self.v + acceleration * self.dt_s
        return BodyState(self.p.copy(), self.v.copy(), rotation, omega)
