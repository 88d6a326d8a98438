"""The stack each ``deploy run --task`` runs behind the wire.

Behind a wire the command reaches the motors a few milliseconds after the state it was computed
from (the state's flight, the controller's wake-up and compute, the command's flight, the drivers'
next step). The swing servo's workspace feedback of the simulation presets (eq. 49, kp 400 N/m,
kd 8 N s/m) does not tolerate that: in lockstep on PyBullet with a 2 ms servo step, the 0.5 m/s
walking trot falls once its commands are applied 2 ms late. :data:`WIRE_SWING_GAINS` (a quarter
of them) trots with 4 ms of delay (and falls at 6 ms), so the tasks here use it.

Pure torque commands (kp = kd = 0) leave the joints without feedback on the drivers between
commands. With :data:`WIRE_JOINT_DAMPING_KD` on every command (the drivers damp the change of
joint speed since the state the command came from), the same lockstep trot with a 500 Hz
controller trots with 12 ms of command delay instead of falling at 6 ms, and rides out a 50 ms
stall of the controller. At 0.2 N m s/rad it falls even without delay.
"""

from __future__ import annotations

from dataclasses import replace

from rfmpc.leg_control import SwingGains
from rfmpc.stack import BoundSpec, RampSpec, StackConfig, preset

TASKS = ("trot", "bound", "pose", "stand")
WIRE_SWING_GAINS = SwingGains(kp=(100.0, 100.0, 100.0), kd=(2.0, 2.0, 2.0))
"""Eq. 49's swing feedback behind a wire [N/m], [N s/m] (see the module docstring)."""
WIRE_JOINT_DAMPING_KD = 0.05
"""The commands' joint damping behind a wire [N m s/rad]
(:attr:`rfmpc.stack.StackConfig.joint_damping_kd`; see the module docstring)."""


def task_config(
    task: str, speed_mps: float, servo_dt_s: float, mpc_time_budget_s: float | None = None
) -> StackConfig:
    """The stack of ``task`` (one of :data:`TASKS`): ``trot`` the walking trot and ``bound`` the
    bound, each ramping to ``speed_mps`` forward; ``pose`` and ``stand`` hold the nominal stand
    pose. Its servo step is ``servo_dt_s`` [s], its swing gains :data:`WIRE_SWING_GAINS`, its
    commands' joint damping :data:`WIRE_JOINT_DAMPING_KD` and its MPC's time budget
    ``mpc_time_budget_s`` [s] (None: none; see :attr:`rfmpc.stack.StackConfig.mpc_time_budget_s`).

    Raises:
        ConfigError: an unknown task, or a speed or servo step the stack refuses.
    """
    from rfmpc.errors import ConfigError

    if task == "trot":
        config = preset("walking_trot", reference=RampSpec(vx_mps=speed_mps))
    elif task == "bound":
        config = preset("bound", reference=BoundSpec(vx_mps=speed_mps))
    elif task in ("pose", "stand"):
        config = preset("pose")
    else:
        raise ConfigError(f"task must be one of {TASKS}, got {task!r}")
    return replace(
        config, servo_dt_s=servo_dt_s, swing_gains=WIRE_SWING_GAINS, mpc_time_budget_s=mpc_time_budget_s,
        joint_damping_kd=WIRE_JOINT_DAMPING_KD,
    )  # fmt: skip
