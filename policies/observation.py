"""What a policy observes: one vector from the stack's state, the same in simulation and on the
robot.

The observation (float32) is, in order: the body's rotation matrix R (world from body, row-major,
9), its angular velocity in {B} (3) [rad/s], the CoM velocity in {B} (3) [m/s], the CoM height (1)
[m], the joint angles (12) [rad] and rates (12) [rad/s], sin and cos of each leg's gait phase (4 +
4), the command (3: vx [m/s], vy [m/s], yaw rate [rad/s]; pose tasks their own) and the last
action. Each entry is clipped to :func:`observation_bounds` (an infinity to the bound) and NaN
becomes 0.
"""

from __future__ import annotations

import numpy as np

from rfmpc.srb import BodyState

STATE_BOUNDS = np.concatenate(
    [
        np.full(9, 1.0),  # rotation matrix entries
        np.full(3, 50.0),  # body angular velocity [rad/s]
        np.full(3, 10.0),  # body-frame CoM velocity [m/s]
        [2.0],  # CoM height [m] (lower bound -2 as well: symmetric box)
        np.full(12, np.pi),  # joint angles [rad]
        np.full(12, 200.0),  # joint rates [rad/s]
        np.full(8, 1.0),  # gait phase sin, cos
        np.full(3, 5.0),  # command
    ]
)
"""Observation bounds before the last action (physical limits well beyond normal motion)."""


def observation_bounds(action_size: int) -> np.ndarray:
    """(68 + action_size,) float32 symmetric bounds of the observation."""
    return np.concatenate([STATE_BOUNDS, np.ones(action_size)]).astype(np.float32)


def observation(body: BodyState, q: np.ndarray, dq: np.ndarray, gait_phase: np.ndarray, command: np.ndarray,
                last_action: np.ndarray, bounds: np.ndarray) -> np.ndarray:  # fmt: skip
    """The observation of the module docstring.

    Args:
        body: the body state the controller sees, {S}.
        q, dq: (12,) joint angles [rad] and rates [rad/s].
        gait_phase: (4,) each leg's gait phase in [0, 1).
        command: (3,) the task's command.
        last_action: (action size,) the previous action.
        bounds: :func:`observation_bounds` of the action size.
    """
    phase = 2.0 * np.pi * gait_phase
    parts = (
        body.R_world_from_body.reshape(-1), body.omega_body, body.R_world_from_body.T @ body.v_com_world,
        body.p_com_world[2:3], q, dq, np.sin(phase), np.cos(phase), command, last_action,
    )  # fmt: skip
    out = np.concatenate(parts).astype(np.float32)
    np.clip(out, -bounds, bounds, out=out)
    out[np.isnan(out)] = 0.0
    return out
