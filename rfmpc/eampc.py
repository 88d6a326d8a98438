"""The Euler-angle convex MPC baseline (EA-MPC, Di Carlo et al., IROS 2018), for the paper's comparisons.

State x = [p, p_dot, Theta, omega_world] (12): CoM position and velocity in {S}, Z-Y-X Euler angles
Theta = [roll, pitch, yaw] (eq. 40) and the world-frame angular velocity, in the same block order as
RF-MPC so that the same weight vectors apply. Per Di Carlo et al. the model is linear time-invariant
over the horizon: Theta_dot = T_Theta(Theta_lin)^-1 omega, I_world omega_dot = sum_i r_i x u_i
(the gyroscopic term dropped), I_world = R I_B R^T, all evaluated at the current state, forward Euler.

Two Euler-rate maps (``euler_rates``):
- "full" (default): T_Theta^-1 of eq. 41 at the current roll, pitch and yaw. Its entries grow as
  1/cos(pitch), which is how the singularity degrades the baseline in Figs. 3 and 6.
- "yaw_only": Di Carlo's small-angle simplification Rz(yaw)^T, exact only for level bodies.

The orientation error is Theta - Theta_d, with yaw unwrapped toward the current yaw.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from rfmpc import so3
from rfmpc.config import MPCConfig
from rfmpc.errors import ConfigError
from rfmpc.euler import euler_rate_matrix, euler_zyx_from_rotation, unwrap_toward
from rfmpc.mpc import ConvexMPC
from rfmpc.qp import CondensedQP
from rfmpc.reference import HorizonReference
from rfmpc.robot import PANTHER, RobotParams
from rfmpc.solvers import DEFAULT_SOLVER, QPSolver
from rfmpc.srb import GRAVITY_WORLD, BodyState

EulerRates = Literal["full", "yaw_only"]
_PITCH_LIMIT = np.pi / 2 - 1e-6  # T_Theta^-1 is evaluated no closer than this to gimbal lock


class EAMPC(ConvexMPC):
    """Convex MPC in Z-Y-X Euler angles on the same QP layer as RF-MPC.

    Args:
        config: the same :class:`MPCConfig` as RF-MPC (its ``linearization`` field is not used).
        robot, solver: as :class:`rfmpc.mpc.ConvexMPC`.
        euler_rates: "full" (T_Theta^-1 at the current angles) or "yaw_only" (Di Carlo's Rz^T).
    """

    def __init__(
        self,
        config: MPCConfig,
        robot: RobotParams = PANTHER,
        solver: str | QPSolver = DEFAULT_SOLVER,
        euler_rates: EulerRates = "full",
    ) -> None:
        if euler_rates not in ("full", "yaw_only"):
            raise ConfigError(f"euler_rates must be 'full' or 'yaw_only', got {euler_rates!r}")
        super().__init__(config, robot, solver)
        self.euler_rates = euler_rates
        dt = config.dt_pred_s
        self._A = np.eye(12)
        self._A[0:3, 3:6] = dt * np.eye(3)
        self._B = np.zeros((12, 12))
        self._B[3:6, :] = np.tile((dt / robot.mass_kg) * np.eye(3), (1, 4))
        self._c = np.zeros(12)
        self._c[3:6] = dt * GRAVITY_WORLD

    def _euler_rate_inverse(self, angles: np.ndarray) -> np.ndarray:
        if self.euler_rates == "yaw_only":
            return so3.rot_z(angles[2]).T
        clipped = angles.copy()
        clipped[1] = np.clip(clipped[1], -_PITCH_LIMIT, _PITCH_LIMIT)
        return np.linalg.inv(euler_rate_matrix(clipped))

    def _build(
        self, state: BodyState, p_feet_world: np.ndarray, reference: HorizonReference
    ) -> tuple[CondensedQP, None]:
        config, dt = self.config, self.config.dt_pred_s
        rotation = state.R_world_from_body
        angles = euler_zyx_from_rotation(rotation)
        inertia_world_inv = rotation @ np.linalg.inv(self.robot.inertia_matrix) @ rotation.T
        a, b = self._A, self._B
        a[6:9, 9:12] = dt * self._euler_rate_inverse(angles)
        levers = p_feet_world - state.p_com_world
        for leg in range(4):
            b[9:12, 3 * leg : 3 * leg + 3] = dt * inertia_world_inv @ so3.hat(levers[leg])
        x0 = np.concatenate([state.p_com_world, state.v_com_world, angles, rotation @ state.omega_body])

        n = config.horizon
        desired_angles = np.stack([euler_zyx_from_rotation(r) for r in reference.R_world_from_body[1:]])
        desired_angles = unwrap_toward(desired_angles, angles)
        x_ref, fz_max = self._targets(reference, desired_angles)
        x_ref[:, 9:12] = np.einsum("kij,kj->ki", reference.R_world_from_body[1:], reference.omega_body[1:])
        active = self._builder.active_legs(reference.contact, fz_max)
        u_ref = reference.forces_world.reshape(n, 12)
        return self._builder.build(a, b, self._c, x0, x_ref, u_ref, active, fz_max), None
