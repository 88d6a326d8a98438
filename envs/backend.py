"""What the Panther environment asks of a simulated robot: the backend protocols.

Two kinds, by what the plant takes:

* :class:`JointBackend` (the multibody robot, :class:`envs.pybullet_backend.PyBulletBackend`):
  a :class:`rfmpc.stack.JointCommand` in, the next :class:`rfmpc.stack.Measurement` out, one
  physics step at a time (:func:`envs.loops.run_servo_loop` drives it with the stack);
* :class:`ForceBackend` (the paper's single-rigid-body plant, :class:`envs.srb_backend.SRBBackend`):
  ground-reaction forces and swing feet in, through its :class:`envs.srb_sim.SRBSimulator`
  (:class:`envs.loops.HeldForceLoop` drives it with the stack's MPC ticks).

Both reset the world to a stand and report the simulator's true base state.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from envs.srb_sim import SRBSimulator
from envs.world import World
from rfmpc.srb import BodyState
from rfmpc.stack import JointCommand, Measurement


class Backend(Protocol):
    """A simulated Panther."""

    physics_dt_s: float
    """Physics step [s]."""
    world: World
    """The ground it simulates."""

    def reset(self, rng: np.random.Generator, height_m: float) -> Measurement:
        """Stand the robot at rest, its base ``height_m`` [m] above its feet on the world's ground;
        sensor noise from ``rng``. The first measurement (t = 0)."""
        ...

    def set_friction(self, friction: float) -> None:
        """The ground's friction coefficient from the next :meth:`reset` on."""
        ...

    @property
    def truth(self) -> BodyState:
        """The simulator's base state now, in {S}."""
        ...

    def close(self) -> None:
        """Release what the simulator holds."""
        ...


class JointBackend(Backend, Protocol):
    """A robot with joints: torques through motor drivers."""

    def step(self, command: JointCommand, external_force_world: np.ndarray | None = None) -> Measurement:
        """Apply ``command`` (and a (3,) force [N] at the base CoM) for one physics step."""
        ...


class ForceBackend(Backend, Protocol):
    """A plant driven by ground-reaction forces at kinematic feet."""

    sim: SRBSimulator
    """The plant the force loop integrates."""

    def joint_angles(self) -> np.ndarray:
        """(12,) joint angles of the feet where the plant has them [rad]."""
        ...

    def measure(self, q_one_step_ago: np.ndarray, t_s: float = 0.0) -> Measurement:
        """The state at ``t_s`` [s], joint rates against ``q_one_step_ago`` (12,)."""
        ...
