"""Reference sources of the locomotion controller: what turns a contact schedule into the MPC's
horizon reference (:class:`ReferenceSource`).

A velocity ramp for the periodic gaits (:class:`RampReference`), a held pose (:class:`PoseReference`),
the impulse-scaled Bezier bound (:class:`BoundingReference`), and a policy's body offsets on top of
any of them (:class:`BodyOffsetReference`).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from rfmpc.bound_reference import BoundingPlan
from rfmpc.errors import ConfigError
from rfmpc.reference import HorizonReference, PlanarCommand, VelocityRampReference, pose_reference
from rfmpc.robot import RobotParams
from rfmpc.so3 import rot_y, rot_z
from rfmpc.srb import BodyState


class ReferenceSource(Protocol):
    """Anything that turns a contact schedule into a :class:`HorizonReference`."""

    def horizon(
        self, t_s: float, contact: np.ndarray, dt_pred_s: float, state: BodyState, p_feet_world: np.ndarray
    ) -> HorizonReference:
        """Reference over the horizon for an update at ``t_s`` (N, 4 contact schedule)."""
        ...


class RampReference:
    """:class:`VelocityRampReference` as a :class:`ReferenceSource` (trot and other periodic gaits)."""

    def __init__(self, ramp: VelocityRampReference) -> None:
        self.ramp = ramp

    def horizon(
        self, t_s: float, contact: np.ndarray, dt_pred_s: float, state: BodyState, p_feet_world: np.ndarray
    ) -> HorizonReference:
        """The ramp's reference; state and feet are not needed."""
        return self.ramp.horizon(t_s, contact, dt_pred_s)


class PoseReference:
    """A constant commanded pose as a :class:`ReferenceSource` (pose and balance control)."""

    def __init__(self, p_com_world: np.ndarray, R_world_from_body: np.ndarray, robot: RobotParams) -> None:
        self.p_com_world = np.asarray(p_com_world, dtype=float)
        self.R_world_from_body = np.asarray(R_world_from_body, dtype=float)
        self.robot = robot

    def horizon(
        self, t_s: float, contact: np.ndarray, dt_pred_s: float, state: BodyState, p_feet_world: np.ndarray
    ) -> HorizonReference:
        """The pose, held still, with the weight shared over the stance legs."""
        return pose_reference(self.p_com_world, self.R_world_from_body, contact, self.robot)


class BodyOffsetReference:
    """Another reference source with its height raised by ``height_m`` [m] and its pitch turned by
    ``pitch_rad`` [rad] (about the body y-axis): the body-reference offsets a policy sets through
    :meth:`rfmpc.stack.LocomotionStack.set_inputs`."""

    def __init__(self, base: ReferenceSource) -> None:
        self.base = base
        self.height_m = 0.0
        self.pitch_rad = 0.0

    def horizon(
        self, t_s: float, contact: np.ndarray, dt_pred_s: float, state: BodyState, p_feet_world: np.ndarray
    ) -> HorizonReference:
        """The base reference, offset."""
        reference = self.base.horizon(t_s, contact, dt_pred_s, state, p_feet_world)
        if self.height_m == 0.0 and self.pitch_rad == 0.0:
            return reference
        p = reference.p_com_world.copy()
        p[:, 2] += self.height_m
        rotations = reference.R_world_from_body @ rot_y(self.pitch_rad)
        return HorizonReference(
            p,
            reference.v_com_world,
            rotations,
            reference.omega_body,
            reference.forces_world,
            reference.contact,
        )


class BoundingReference:
    """The impulse-scaled Bezier bound (:mod:`rfmpc.bound_reference`) with an x-y velocity ramp.

    Height, pitch and their rates follow :class:`BoundingPlan` over the bound cycle, which starts
    with the front stance at ``t0_s``; x and y follow a constant-acceleration ramp (the authors' code
    hard-codes 1 m/s^2); per-leg forces are the plan's pair wrench split over the stance feet as in
    the code, using the current CoM and feet.

    ``startup_s`` > 0 fades the bound in from a stand: the pitch and the height's deviation from
    the nominal height are scaled by s = min(1, (t - t0) / startup_s) (their rates accordingly),
    and the forces go from the weight shared over the stance legs (1 - s) to the plan's (s), so the
    first ticks neither ask for the cycle's pitch rate from rest nor load the front pair alone
    while all four feet stand. 0 (the paper's studies) starts on the full cycle.
    """

    def __init__(
        self,
        plan: BoundingPlan,
        robot: RobotParams,
        command: PlanarCommand,
        accel_mps2: float = 1.0,
        t0_s=0.0,
        startup_s: float = 0.0,
    ) -> None:
        if not startup_s >= 0.0:
            raise ConfigError(f"startup_s must be >= 0, got {startup_s}")
        self.plan = plan
        self.t0_s = float(t0_s)
        self.cycle_t0_s = float(t0_s)
        """Start of a front stance [s]: the plan's cycle times count from here."""
        self.startup_s = float(startup_s)
        self.nominal_height_m = robot.nominal_height_m
        self.ramp = VelocityRampReference(robot, command, t0_s=t0_s, accel_mps2=accel_mps2)

    def retime(self, plan: BoundingPlan, front_stance_start_s: float) -> None:
        """Follow a retimed gait: ``plan`` (its stance and swing durations) from now on, its cycle
        counted from a front stance that starts at ``front_stance_start_s`` [s]. The ramp and the
        start-up fade keep their start ``t0_s``."""
        self.plan = plan
        self.cycle_t0_s = float(front_stance_start_s)

    def _fade(self, cycle_times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n,) envelope in [0, 1] and its rate [1/s] at times since ``t0_s``."""
        if self.startup_s == 0.0:
            return np.ones_like(cycle_times), np.zeros_like(cycle_times)
        fraction = cycle_times / self.startup_s
        rising = (fraction >= 0.0) & (fraction < 1.0)
        return np.clip(fraction, 0.0, 1.0), np.where(rising, 1.0 / self.startup_s, 0.0)

    def horizon(
        self, t_s: float, contact: np.ndarray, dt_pred_s: float, state: BodyState, p_feet_world: np.ndarray
    ) -> HorizonReference:
        """Plan-driven vertical and pitch reference, ramp-driven planar motion."""
        planar = self.ramp.horizon(t_s, contact, dt_pred_s)
        n = contact.shape[0]
        ahead = dt_pred_s * np.arange(n + 1)
        cycle_times = t_s - self.cycle_t0_s + ahead
        z, z_dot = self.plan.vertical(cycle_times)
        pitch, pitch_rate = self.plan.pitch(cycle_times)
        fade, fade_rate = self._fade(t_s - self.t0_s + ahead)
        z_dot = fade * z_dot + fade_rate * (z - self.nominal_height_m)
        z = self.nominal_height_m + fade * (z - self.nominal_height_m)
        pitch, pitch_rate = fade * pitch, fade * pitch_rate + fade_rate * pitch
        p = planar.p_com_world.copy()
        v = planar.v_com_world.copy()
        p[:, 2], v[:, 2] = z, z_dot
        yaw = np.arctan2(planar.R_world_from_body[:, 1, 0], planar.R_world_from_body[:, 0, 0])
        rotations = np.stack([rot_z(psi) @ rot_y(theta) for psi, theta in zip(yaw, pitch)])
        omega = planar.omega_body.copy()
        omega[:, 1] = pitch_rate
        forces = self.plan.leg_forces(
            cycle_times[:-1], state.p_com_world[0], p_feet_world[:, 0], com_height_m=z[:-1]
        )
        if self.startup_s > 0.0:  # from the weight shared over the stance legs to the plan's forces
            share = fade[:-1, None, None]
            forces = share * forces + (1.0 - share) * planar.forces_world
        return HorizonReference(p, v, rotations, omega, forces, planar.contact)
