"""The two closed loops of a stack over a simulated robot, shared by the environments and the
paper's studies (``experiments``).

* :func:`run_servo_loop`: a jointed robot (PyBullet): every physics step the stack turns the
  latest :class:`rfmpc.stack.Measurement` into a :class:`rfmpc.stack.JointCommand`.
* :class:`HeldForceLoop`: the single-rigid-body plant, which takes forces: the planner (a
  :class:`rfmpc.stack.LocomotionStack` or a bare :class:`rfmpc.locomotion.LocomotionController`)
  runs at its MPC rate and its forces and swing feet are held in between.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from typing import Protocol

import numpy as np

from envs.srb_sim import SRBSimulator, held_runs
from rfmpc.locomotion import LocomotionCommand
from rfmpc.mpc import MPCResult
from rfmpc.srb import BodyState, ExternalWrench
from rfmpc.stack import LocomotionStack, Measurement

Disturbance = Callable[[float], ExternalWrench | None]
"""Time [s] -> the wrench on the body then, or None. A disturbance that returns the same object
over an interval lets the SRB loop integrate that interval in long held steps."""


def run_servo_loop(
    stack: LocomotionStack,
    backend,
    measurement: Measurement,
    steps: int,
    disturbance: Disturbance | None = None,
    on_tick: Callable[[Measurement, LocomotionCommand], None] | None = None,
) -> tuple[Measurement, list[MPCResult]]:
    """``steps`` physics steps of ``stack`` on a joint-level ``backend`` (its ``step(JointCommand,
    external_force_world)`` returns the next measurement), from ``measurement``.

    Returns the last measurement and the MPC results of the ticks among the steps. The disturbance
    acts at the body's CoM (its force only). ``on_tick`` is called after every MPC tick with the
    measurement it ran on and its command (for recording).
    """
    results = []
    step, controller = backend.step, stack.controller
    for _ in range(steps):
        before = controller.last_command
        command = stack.step(measurement)
        if controller.last_command is not before:
            results.append(controller.last_command.mpc)
            if on_tick is not None:
                on_tick(measurement, controller.last_command)
        wrench = None if disturbance is None else disturbance(measurement.t_s)
        measurement = step(command, None if wrench is None else wrench.force_world)
    return measurement, results


class ForcePlanner(Protocol):
    """What :class:`HeldForceLoop` drives: MPC ticks from the plant's state, stance over time."""

    def update(self, t_s: float, state: BodyState, p_feet_world: np.ndarray) -> LocomotionCommand:
        """One MPC tick: forces and swing-foot targets."""
        ...

    def in_stance(self, t_s) -> np.ndarray:
        """(n, 4) bool stance at an array of n times."""
        ...


class HeldForceLoop:
    """A :class:`ForcePlanner` at its MPC rate over the SRB plant at the physics rate.

    Between MPC ticks the forces and swing feet are held, so each run of physics steps with the
    same contacts and disturbance object is integrated in one held interval
    (:meth:`envs.srb_sim.SRBSimulator.step`); contact and disturbance switches still fall on the
    physics grid. Time is ``step_count * sim.physics_dt_s`` from the loop's start.

    Args:
        planner: the controller.
        sim: the plant.
        steps_per_tick: physics steps per MPC period.
        disturbance: wrench on the body over time, or None.
        on_tick: called after every MPC tick with its time [s], the plant's state and the command
            (for recording), or None.
    """

    def __init__(
        self,
        planner: ForcePlanner,
        sim: SRBSimulator,
        steps_per_tick: int,
        disturbance: Disturbance | None = None,
        on_tick: Callable[[float, BodyState, LocomotionCommand], None] | None = None,
    ) -> None:
        self.planner, self.sim, self.steps_per_tick = planner, sim, int(steps_per_tick)
        self.disturbance, self.on_tick = disturbance, on_tick
        self.step_count = 0
        self._next_tick_step = 0
        self._command: LocomotionCommand | None = None

    @property
    def t_s(self) -> float:
        """Time of the next physics step [s]."""
        return self.step_count * self.sim.physics_dt_s

    def run(self, steps: int) -> list[LocomotionCommand]:
        """Advance ``steps`` physics steps; the commands of the MPC ticks among them, in order."""
        sim, dt, commands, done = self.sim, self.sim.physics_dt_s, [], 0
        while done < steps:
            if self.step_count >= self._next_tick_step:
                self._command = self.planner.update(self.t_s, sim.state, sim.feet)
                commands.append(self._command)
                if self.on_tick is not None:
                    self.on_tick(self.t_s, sim.state, self._command)
                self._next_tick_step += self.steps_per_tick
            span = min(self._next_tick_step - self.step_count, steps - done)
            times = (self.step_count + np.arange(span)) * dt
            stance = self.planner.in_stance(times)
            forces, feet = self._command.mpc.forces_world, self._command.swing_feet_world
            if self.disturbance is None:
                sim.step_grid(forces, stance, feet)
            else:  # held intervals end where the stance pattern or the wrench changes
                wrenches = [self.disturbance(t) for t in times.tolist()]
                switches = np.array(
                    [after is not before for before, after in itertools.pairwise(wrenches)], dtype=bool
                )
                for start, end in held_runs(stance, switches):
                    sim.step(forces, stance[start], feet, wrenches[start], steps=end - start)
            self.step_count += span
            done += span
        return commands
