"""The nonlinear single-rigid-body plant of the paper's numerical studies (Sec. III, eq. 4).

Integrates eq. 4 with fixed-step RKMK4 (``rfmpc.srb.rk4_step``, R exactly on SO(3)) under
zero-order-hold forces: by default each held interval in one compiled call
(:func:`rfmpc.srb_kernels.held_step`), with ``rfmpc.jit.kernels("numpy")`` at construction in
numpy (the oracle). Feet are kinematic, as in the authors' code: stance feet stay where they
touched down, swing feet go where the controller puts them and are projected onto the ground at
touchdown. Ground-reaction forces are applied only on legs in stance; the plant has no contact
model of its own (the MPC's constraints are the only unilaterality), as in the paper's simulations.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rfmpc import jit, srb_kernels
from rfmpc.errors import ConfigError
from rfmpc.robot import RobotParams
from rfmpc.so3 import rot_y
from rfmpc.srb import BodyState, ExternalWrench, rk4_step

MAX_HELD_STEP_S = 0.01
"""Longest RKMK4 step over an interval of held inputs [s]."""

_NO_WRENCH = np.zeros(3)


def held_runs(stance_grid: np.ndarray, other_changes: np.ndarray) -> list[tuple[int, int]]:
    """The [start, end) runs of a (n, 4) bool stance grid that neither a change of its rows nor a
    True in ``other_changes`` (n - 1,) (a change between row k and k + 1) breaks."""
    changes = (stance_grid[1:] != stance_grid[:-1]).any(axis=1) | other_changes
    return list(itertools.pairwise([0, *(np.flatnonzero(changes) + 1).tolist(), len(stance_grid)]))


@dataclass(frozen=True)
class GroundPlane:
    """A ground plane through ``point_world`` (3,) with unit ``normal_world`` (3,)."""

    point_world: np.ndarray
    normal_world: np.ndarray

    @staticmethod
    def flat() -> GroundPlane:
        """The level ground z = 0."""
        return GroundPlane(np.zeros(3), np.array([0.0, 0.0, 1.0]))

    @staticmethod
    def slope(angle_rad: float) -> GroundPlane:
        """Ground through the origin rising toward +x by ``angle_rad`` (a rotation about -y)."""
        return GroundPlane(np.zeros(3), rot_y(-angle_rad) @ np.array([0.0, 0.0, 1.0]))

    def project(self, points_world: np.ndarray) -> np.ndarray:
        """(K, 3) points moved along the normal onto the plane."""
        height = (points_world - self.point_world) @ self.normal_world
        return points_world - height[:, None] * self.normal_world

    def height(self, points_world: np.ndarray) -> np.ndarray:
        """(K,) signed distances of points above the plane [m]."""
        return (points_world - self.point_world) @ self.normal_world


class SRBSimulator:
    """The SRB body with four kinematic feet.

    Args:
        robot: mass and inertia.
        state: initial body state.
        p_feet_world: (4, 3) initial feet.
        physics_dt_s: integration step [s] (1 ms or finer in the studies).
        ground: the ground plane.
        friction: None (the paper's studies: every commanded force is applied), or the ground's
            Coulomb coefficient: then the ground cannot pull, and the tangential part of each force
            is clipped to ``friction`` times its normal part (the feet do not slide; this limits
            what a ground more slippery than the MPC assumes can transmit).
        ground_motion: for a moving support (the rocking platform), ``t -> (R (3, 3), origin (3,))``
            of the ground's frame in {S}, its surface the frame's x-y plane; stance feet move with it.
        project_feet: put the initial feet on the ground plane (False: keep them where given, e.g.
            on a stage that only they stand on; later touchdowns are still projected).

    The compiled kernels (:mod:`rfmpc.jit`) in force at construction integrate every held interval
    in one call (:func:`rfmpc.srb_kernels.held_step` on fixed ground); otherwise the numpy code.
    """

    def __init__(
        self,
        robot: RobotParams,
        state: BodyState,
        p_feet_world: np.ndarray,
        physics_dt_s: float = 1e-3,
        ground: GroundPlane | None = None,
        friction: float | None = None,
        ground_motion: Callable[[float], tuple[np.ndarray, np.ndarray]] | None = None,
        project_feet: bool = True,
    ) -> None:
        if friction is not None and not friction > 0.0:
            raise ConfigError(f"friction must be > 0, got {friction}")
        self.friction = friction
        self.robot = robot
        self.ground = GroundPlane.flat() if ground is None else ground
        self.ground_motion = ground_motion
        self.physics_dt_s = float(physics_dt_s)
        self.state = state
        self.t = 0.0
        self._move_ground()
        feet = np.array(p_feet_world, dtype=float)
        self.feet = self.ground.project(feet) if project_feet else feet
        self._feet_on_ground = self._to_ground_frame(self.feet)
        self._stance = np.ones(4, dtype=bool)
        self._compiled = jit.compiled()

    def _move_ground(self) -> None:
        """Put the ground plane where ``ground_motion`` has it at :attr:`t`."""
        if self.ground_motion is not None:
            rotation, origin = self.ground_motion(self.t)
            self._ground_frame = (np.asarray(rotation, dtype=float), np.asarray(origin, dtype=float))
            self.ground = GroundPlane(self._ground_frame[1], self._ground_frame[0][:, 2])

    def _to_ground_frame(self, points_world: np.ndarray) -> np.ndarray | None:
        if self.ground_motion is None:
            return None
        rotation, origin = self._ground_frame
        return (points_world - origin) @ rotation

    def step(
        self,
        forces_world: np.ndarray,
        stance: np.ndarray,
        swing_feet_world: np.ndarray,
        external: ExternalWrench | None = None,
        steps: int = 1,
    ) -> None:
        """Advance ``steps`` physics steps with (4, 3) forces on the (4,) stance legs, inputs held.

        On fixed ground the held interval is integrated in RKMK4 steps of at most
        :data:`MAX_HELD_STEP_S` (fourth order under constant inputs: ten held 1 ms steps, one 10 ms
        RKMK4 step, agree with ten single steps to 1.1e-8 in R and 1.3e-7 rad/s in omega at
        |omega| = 1.8 rad/s, see the tests); on moving ground, one per physics step.
        """
        if self.ground_motion is not None and steps > 1:
            for _ in range(steps):
                self.step(forces_world, stance, swing_feet_world, external)
            return
        duration = steps * self.physics_dt_s
        pieces = max(1, math.ceil(duration / MAX_HELD_STEP_S - 1e-9))
        if self._compiled and self.ground_motion is None:
            self._held_step_compiled(
                forces_world, stance, swing_feet_world, external, duration / pieces, pieces
            )
            self.t += duration
            return
        touchdown = stance & ~self._stance
        swing = ~stance
        self._move_ground()
        if self.ground_motion is not None:  # stance feet ride on the moving ground
            rotation, origin = self._ground_frame
            held = stance & self._stance
            self.feet[held] = origin + self._feet_on_ground[held] @ rotation.T
        self.feet[swing] = swing_feet_world[swing]
        if touchdown.any():
            self.feet[touchdown] = self.ground.project(swing_feet_world[touchdown])
            if self.ground_motion is not None:
                self._feet_on_ground[touchdown] = self._to_ground_frame(self.feet[touchdown])
        self._stance = stance.copy()
        applied = np.where(stance[:, None], forces_world, 0.0)
        if self.friction is not None:
            applied = self.transmitted(applied)
        if self._compiled:
            self.state = srb_kernels.rk4_steps(
                self.state, applied, self.feet, self.robot, duration / pieces, pieces, external
            )
        else:
            for _ in range(pieces):
                self.state = rk4_step(self.state, applied, self.feet, self.robot, duration / pieces, external)
        self.t += duration

    def step_grid(
        self, forces_world: np.ndarray, stance_grid: np.ndarray, swing_feet_world: np.ndarray
    ) -> None:
        """Advance one physics step per row of the (n, 4) bool ``stance_grid`` under held (4, 3) forces
        and swing feet and no external wrench: :meth:`step` once per run of equal rows (on fixed
        ground with the compiled kernels: every run in one kernel call,
        :func:`rfmpc.srb_kernels.held_span`)."""
        if self._compiled and self.ground_motion is None:
            state, ground, f64 = self.state, self.ground, np.ascontiguousarray
            *body, self.t = srb_kernels.held_span(
                f64(state.p_com_world, dtype=float), f64(state.v_com_world, dtype=float),
                f64(state.R_world_from_body, dtype=float), f64(state.omega_body, dtype=float), self.feet,
                self._stance, f64(stance_grid, dtype=bool), f64(swing_feet_world, dtype=float),
                f64(forces_world, dtype=float), f64(ground.point_world, dtype=float),
                f64(ground.normal_world, dtype=float), self.friction is not None,
                0.0 if self.friction is None else self.friction, self.robot.mass_kg,
                self.robot.inertia_matrix, self.physics_dt_s, MAX_HELD_STEP_S, self.t,
            )  # fmt: skip
            self.state = BodyState(*body)
            return
        for start, end in held_runs(stance_grid, np.zeros(len(stance_grid) - 1, dtype=bool)):
            self.step(forces_world, stance_grid[start], swing_feet_world, steps=end - start)

    def _held_step_compiled(
        self, forces_world: np.ndarray, stance: np.ndarray, swing_feet_world: np.ndarray,
        external: ExternalWrench | None, dt: float, pieces: int,
    ) -> None:  # fmt: skip
        """The fixed-ground held interval of :meth:`step` in one kernel call: ``pieces`` RKMK4 steps
        of ``dt`` [s]."""
        state, ground, f64 = self.state, self.ground, np.ascontiguousarray
        push, point = (
            (_NO_WRENCH, _NO_WRENCH) if external is None else (external.force_world, external.point_body)
        )
        self.state = BodyState(
            *srb_kernels.held_step(
                f64(state.p_com_world, dtype=float), f64(state.v_com_world, dtype=float),
                f64(state.R_world_from_body, dtype=float), f64(state.omega_body, dtype=float), self.feet,
                self._stance, f64(stance, dtype=bool), f64(swing_feet_world, dtype=float),
                f64(forces_world, dtype=float), f64(ground.point_world, dtype=float),
                f64(ground.normal_world, dtype=float), self.friction is not None,
                0.0 if self.friction is None else self.friction, external is not None, f64(push, dtype=float),
                f64(point, dtype=float), self.robot.mass_kg, self.robot.inertia_matrix, dt, pieces,
            )
        )  # fmt: skip

    def transmitted(self, forces_world: np.ndarray) -> np.ndarray:
        """(4, 3) forces the ground can transmit: no pull, tangential part within the friction cone."""
        normal = self.ground.normal_world
        if self._compiled:
            f64 = np.ascontiguousarray
            return srb_kernels.transmitted(
                f64(forces_world, dtype=float), f64(normal, dtype=float), self.friction
            )
        pressing = np.maximum(forces_world @ normal, 0.0)
        tangential = forces_world - (forces_world @ normal)[:, None] * normal
        size = np.linalg.norm(tangential, axis=1)
        limit = self.friction * pressing
        scale = np.where(size > limit, limit / np.maximum(size, 1e-12), 1.0)
        return pressing[:, None] * normal + scale[:, None] * tangential
