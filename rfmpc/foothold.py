"""Capture-point foothold heuristic, paper eq. 50 (with the authors' code's clipping).

p_foot = p_shoulder + k T_st v_d + sqrt(z0 / g) (v_shoulder - v_d), projected on the ground z = 0,
the correction clipped to +-``max_step_m`` per axis. The paper's gain is k = 1/2; the authors' code
uses k = 0.8 and a 0.15 m clip (notes section 0, item 10).
"""

from __future__ import annotations

import numpy as np

from rfmpc import so3
from rfmpc.robot import GRAVITY_MPS2, RobotParams
from rfmpc.srb import BodyState


def capture_point_footholds(
    state: BodyState,
    v_des_world: np.ndarray,
    stance_s: float,
    robot: RobotParams,
    feedforward_gain: float = 0.5,
    max_step_m: float = 0.15,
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
    rotation = state.R_world_from_body
    shoulders_world = state.p_com_world + robot.shoulder_positions_body @ rotation.T
    omega_world = rotation @ state.omega_body
    v_shoulders = state.v_com_world + so3.cross(omega_world, shoulders_world - state.p_com_world)
    v_des = np.asarray(v_des_world, dtype=float)
    step = feedforward_gain * stance_s * v_des + np.sqrt(robot.nominal_height_m / GRAVITY_MPS2) * (
        v_shoulders - v_des
    )
    footholds = shoulders_world.copy()
    footholds[:, :2] += np.minimum(np.maximum(step[:, :2], -max_step_m), max_step_m)  # (np.clip is slower)
    footholds[:, 2] = 0.0
    return footholds
