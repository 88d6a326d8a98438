"""Action parameterisations: what a policy's action means to the robot stack.

Each maps a vector in the box [-1, 1]^size to :class:`rfmpc.stack.StackInputs`, every entry scaled
to a documented physical range, and applies it through :meth:`rfmpc.stack.LocomotionStack.set_inputs`.
The zero action is always the pure RF-MPC baseline (the configured gait, eq. 50 footholds, the
task's reference). Gait timing waits for the end of the gait's start-up stance (0.525 s into the
trot, 0.23 s into the bound) and is ignored by always-stance gaits (pose, balance).

Adding one: a class with ``name``, ``size``, ``ranges`` and ``apply(stack, action, t_s)``, and its
entry in :data:`ACTIONS`. One that also has ``motion(action)`` chooses a gait preset: the velocity
environments call it at an episode's first decision and rebuild the stack on that preset.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from rfmpc.errors import ConfigError
from rfmpc.stack import LocomotionStack, StackInputs

DURATION_RANGE = 0.3
"""Stance and swing durations at +-1: +-30 % of the gait's."""
WIDE_DURATION_RANGE = 0.6
"""Stance and swing durations at +-1 in the ``_wide`` parameterisations: +-60 % of the gait's."""
PHASE_RANGE = 0.05
"""Per-leg phase shift at +-1, applied once per decision: +-0.05 of the period."""
FOOTHOLD_RANGE_M = 0.05
"""Foothold residual (x, y) at +-1, world frame: +-0.05 m about eq. 50."""
VELOCITY_RANGE_MPS = 0.3
"""Forward-velocity command offset at +-1: +-0.3 m/s (velocity references only)."""
HEIGHT_RANGE_M = 0.03
"""Body height offset at +-1: +-0.03 m."""
PITCH_RANGE_RAD = 0.15
"""Body pitch offset at +-1: +-0.15 rad."""


class ActionParameterization(Protocol):
    """A policy's action space over the stack."""

    name: str
    """Its name in :data:`ACTIONS`."""
    size: int
    """Length of the action vector (each entry in [-1, 1])."""
    ranges: tuple[tuple[str, str], ...]
    """(entries, meaning and range at +-1) per group of entries, for documentation."""

    def apply(self, stack: LocomotionStack, action: np.ndarray, t_s: float) -> None:
        """Set the stack's inputs for ``action`` (size,), already clipped to [-1, 1], from ``t_s`` [s]."""
        ...


def _timing(
    stack: LocomotionStack, action: np.ndarray, duration_range: float = DURATION_RANGE
) -> tuple[float, float, np.ndarray]:
    """Stance and swing durations [s] (the gait's times 1 + ``duration_range`` x entry) and the
    (4,) phase shift of action entries 0-5."""
    gait = stack.config.gait
    stance = gait.stance_s * (1.0 + duration_range * action[0])
    swing = gait.swing_s * (1.0 + duration_range * action[1])
    return stance, swing, PHASE_RANGE * action[2:6]


@dataclass(frozen=True)
class GaitFootholdBodyAction:
    """17 entries: gait timing, foothold residuals and body-reference offsets.

    ========  =====================================================  ==============
    index     meaning                                                range at +-1
    ========  =====================================================  ==============
    0, 1      stance and swing duration, relative to the gait's      +-30 %
    2-5       phase shift of legs FL, FR, HL, HR, once per decision  +-0.05 period
    6-13      foothold residual (x, y) per leg, world frame          +-0.05 m
    14        forward-velocity command offset (velocity tasks)       +-0.3 m/s
    15        body height offset                                     +-0.03 m
    16        body pitch offset                                      +-0.15 rad
    ========  =====================================================  ==============
    """

    name: str = "gait_footholds_body"
    size: int = 17
    ranges: tuple[tuple[str, str], ...] = (
        ("0, 1", "stance and swing duration, relative to the gait's: +-30 %"),
        ("2-5", "phase shift of legs FL, FR, HL, HR, once per decision: +-0.05 of the period"),
        ("6-13", "foothold residual (x, y) per leg, world frame: +-0.05 m"),
        ("14", "forward-velocity command offset (velocity tasks): +-0.3 m/s"),
        ("15", "body height offset: +-0.03 m"),
        ("16", "body pitch offset: +-0.15 rad"),
    )

    def apply(self, stack: LocomotionStack, action: np.ndarray, t_s: float) -> None:
        """See the class docstring."""
        stack.set_inputs(self.inputs(stack, action), t_s)

    @staticmethod
    def inputs(
        stack: LocomotionStack, action: np.ndarray, duration_range: float = DURATION_RANGE
    ) -> StackInputs:
        """The stack inputs of ``action`` (17,), the durations scaled by ``duration_range`` at +-1."""
        stance, swing, shift = _timing(stack, action, duration_range)
        offsets = np.zeros((4, 3))
        offsets[:, :2] = FOOTHOLD_RANGE_M * action[6:14].reshape(4, 2)
        return StackInputs(
            stance_s=stance, swing_s=swing, phase_shift=shift, foothold_offsets_world=offsets,
            command_offset=(VELOCITY_RANGE_MPS * action[14], 0.0, 0.0),
            height_offset_m=HEIGHT_RANGE_M * action[15], pitch_offset_rad=PITCH_RANGE_RAD * action[16],
        )  # fmt: skip


@dataclass(frozen=True)
class GaitTimingAction:
    """6 entries: gait timing only (footholds from eq. 50, the task's reference untouched).

    ========  =====================================================  ==============
    index     meaning                                                range at +-1
    ========  =====================================================  ==============
    0, 1      stance and swing duration, relative to the gait's      +-30 %
    2-5       phase shift of legs FL, FR, HL, HR, once per decision  +-0.05 period
    ========  =====================================================  ==============
    """

    name: str = "gait_timing"
    size: int = 6
    ranges: tuple[tuple[str, str], ...] = (
        ("0, 1", "stance and swing duration, relative to the gait's: +-30 %"),
        ("2-5", "phase shift of legs FL, FR, HL, HR, once per decision: +-0.05 of the period"),
    )

    def apply(self, stack: LocomotionStack, action: np.ndarray, t_s: float) -> None:
        """See the class docstring."""
        stance, swing, shift = _timing(stack, action)
        stack.set_inputs(StackInputs(stance_s=stance, swing_s=swing, phase_shift=shift), t_s)


GAIT_PRESET_CHOICES = ((1.0 / 3.0, "running_trot"), (2.0 / 3.0, "bound"))
"""Entry 0 of :class:`GaitPresetAction`: from each threshold up, this gait preset (below the first:
the environment's own gait)."""


@dataclass(frozen=True)
class GaitPresetAction:
    """18 entries: a gait preset chosen at the first decision, then the 17 of
    :class:`GaitFootholdBodyAction`.

    ========  =====================================================  ==================
    index     meaning                                                range
    ========  =====================================================  ==================
    0         gait preset, read at the first decision only (the      < 1/3: own gait,
              robot still stands): each preset with its own          [1/3, 2/3): running
              Table II gains and reference (velocity tasks)          trot, >= 2/3: bound
    1-17      entries 0-16 of :class:`GaitFootholdBodyAction`        as there
    ========  =====================================================  ==================

    The thresholds are ordered by speed, so a policy that moves entry 0 smoothly with the commanded
    speed passes from the environment's gait through the running trot to the bound. The zero action
    is the pure baseline on the environment's own gait.
    """

    name: str = "gait_preset_footholds_body"
    size: int = 18
    ranges: tuple[tuple[str, str], ...] = (
        (
            "0",
            "gait preset at the first decision: < 1/3 the env's own gait, [1/3, 2/3) running trot, "
            ">= 2/3 bound",
        ),
        ("1-17", "entries 0-16 of gait_footholds_body"),
    )

    def motion(self, action: np.ndarray) -> str | None:
        """The gait preset entry 0 of ``action`` (18,) chooses; None for the environment's own."""
        return _preset(action)

    def apply(self, stack: LocomotionStack, action: np.ndarray, t_s: float) -> None:
        """Entries 1-17 as :class:`GaitFootholdBodyAction` (the preset is the environment's to set)."""
        GaitFootholdBodyAction().apply(stack, action[1:], t_s)


def _preset(action: np.ndarray) -> str | None:
    """The gait preset of entry 0 (:data:`GAIT_PRESET_CHOICES`); None for the environment's own."""
    chosen = None
    for threshold, preset_name in GAIT_PRESET_CHOICES:
        if action[0] >= threshold:
            chosen = preset_name
    return chosen


SWING_HEIGHT_RANGE_M = 0.04
"""Swing apex height offset at +-1: +-0.04 m about the configured apex (6 cm by default: 2-10 cm)."""


@dataclass(frozen=True)
class GaitPresetSwingAction:
    """19 entries: the 18 of :class:`GaitPresetAction`, then the swing apex height.

    ========  =====================================================  ==================
    index     meaning                                                range at +-1
    ========  =====================================================  ==================
    0-17      entries 0-17 of :class:`GaitPresetAction`              as there
    18        swing apex height offset, about the configured apex,   +-0.04 m
              taken by each leg at its next lift-off (a swing in
              flight keeps its curve)
    ========  =====================================================  ==================

    The swing apex sets how far each foot rises above the chord from lift-off to foothold: lower
    arcs cost less swing work, higher ones clear more. The zero action is the pure baseline on the
    environment's own gait. :data:`GAIT_PRESET_SWING_WIDE` is the same action with stance and swing
    durations of +-60 % (``duration_range``) at +-1, for gaits far faster than the preset's (push
    recovery steps quickly).
    """

    name: str = "gait_preset_footholds_body_swing"
    size: int = 19
    duration_range: float = DURATION_RANGE
    """Entries 1 and 2 (stance and swing duration) at +-1: this fraction of the gait's, +-."""
    ranges: tuple[tuple[str, str], ...] = (
        ("0-17", "entries 0-17 of gait_preset_footholds_body"),
        ("18", "swing apex height offset about the configured apex, from each leg's next lift-off: +-0.04 m"),
    )

    def motion(self, action: np.ndarray) -> str | None:
        """The gait preset entry 0 of ``action`` (19,) chooses; None for the environment's own."""
        return _preset(action)

    def apply(self, stack: LocomotionStack, action: np.ndarray, t_s: float) -> None:
        """See the class docstring (the preset is the environment's to set)."""
        inputs = GaitFootholdBodyAction.inputs(stack, action[1:18], self.duration_range)
        height = max(stack.config.swing_height_m + SWING_HEIGHT_RANGE_M * float(action[18]), 0.0)
        stack.set_inputs(replace(inputs, swing_height_m=height), t_s)


GAIT_PRESET_SWING_WIDE = GaitPresetSwingAction(
    name="gait_preset_footholds_body_swing_wide",
    duration_range=WIDE_DURATION_RANGE,
    ranges=(
        ("0", "gait preset at the first decision, as in gait_preset_footholds_body"),
        ("1, 2", "stance and swing duration, relative to the gait's: +-60 %"),
        ("3-17", "entries 2-16 of gait_footholds_body"),
        ("18", "swing apex height offset about the configured apex, from each leg's next lift-off: +-0.04 m"),
    ),
)
"""19 entries: :class:`GaitPresetSwingAction` with stance and swing durations of +-60 % at +-1."""


FLIP_STAGE_MM = (50.0, 80.0, 150.0)
"""The backflip plan's stage height at -1, 0 and +1 [mm] (linear in between)."""
FLIP_FORCE_RANGE = 0.15
"""Factor on the backflip plan's forces at +-1: 1 +- 0.15."""
LANDING_HEIGHT_M = (0.17, 0.2, 0.21)
"""The landing posture's foot-to-hip height at -1, 0 and +1 [m] (linear in between; the folded
front legs reach at most 0.211 m)."""


RESIDUAL_FORCE_N = (10.0, 10.0, 15.0)
"""Stance-force residual (x, y, z) at +-1, world frame [N]."""
RESIDUAL_SWING_M = 0.03
"""Swing-foot target residual (x, y, z) at +-1, world frame [m]."""


@dataclass(frozen=True)
class ResidualAction:
    """24 entries: bounded residuals on what RF-MPC and the swing servo command.

    ========  =====================================================  ================
    index     meaning                                                range at +-1
    ========  =====================================================  ================
    0-11      stance-force residual (x, y, z) per leg FL, FR, HL,    +-10, +-10, +-15 N
              HR, world frame, added to the MPC's forces and kept
              in the friction pyramid (legs in stance only)
    12-23     swing-foot target residual (x, y, z) per leg, world    +-0.03 m
              frame (legs in swing only)
    ========  =====================================================  ================

    The zero action adds nothing: the pure RF-MPC baseline.
    """

    name: str = "residual"
    size: int = 24
    ranges: tuple[tuple[str, str], ...] = (
        ("0-11", "stance-force residual (x, y, z) per leg, world frame: +-10, +-10, +-15 N"),
        ("12-23", "swing-foot target residual (x, y, z) per leg, world frame: +-0.03 m"),
    )

    def apply(self, stack: LocomotionStack, action: np.ndarray, t_s: float) -> None:
        """See the class docstring."""
        forces = np.asarray(action[:12], dtype=float).reshape(4, 3) * RESIDUAL_FORCE_N
        swing = np.asarray(action[12:24], dtype=float).reshape(4, 3) * RESIDUAL_SWING_M
        stack.set_inputs(
            StackInputs(  # zero residuals are none: the zero action is exactly the baseline
                force_residual_world=forces if forces.any() else None,
                swing_residual_world=swing if swing.any() else None,
            ),
            t_s,
        )


def _piecewise(values: tuple[float, float, float], a: float) -> float:
    """The value at ``a`` in [-1, 1] on the line through (-1, low), (0, mid), (1, high)."""
    low, mid, high = values
    return mid + a * ((high - mid) if a > 0.0 else (mid - low))


@dataclass(frozen=True)
class FlipAction:
    """4 entries: the backflip's reference (``Panther/Backflip-v0``).

    ========  ==========================================================  ================
    index     meaning                                                     range at -1 / +1
    ========  ==========================================================  ================
    0         stage height of the plan tracked (cached plans blended),    50 / 150 mm
              taken until the flip starts (0.5 s in), then frozen         (0: 80 mm)
    1         factor on the plan's forces in the MPC reference            0.85 / 1.15
    2         body pitch offset of the MPC reference                      -0.15 / +0.15 rad
    3         landing posture: foot-to-hip height                         0.17 / 0.21 m
                                                                          (0: 0.2 m)
    ========  ==========================================================  ================

    The zero action is the nominal reference for the 80 mm stage. Entries 1 and 2 act in the stance
    phases (the MPC runs only there), entry 3 until the touchdown.
    """

    name: str = "flip_reference"
    size: int = 4
    ranges: tuple[tuple[str, str], ...] = (
        ("0", "stage height of the plan, taken until the flip starts: 50 mm at -1, 80 mm at 0, 150 mm at +1"),
        ("1", "factor on the plan's forces in the MPC reference: 1 +- 0.15"),
        ("2", "body pitch offset of the MPC reference: +-0.15 rad"),
        ("3", "landing posture's foot-to-hip height: 0.17 m at -1, 0.2 m at 0, 0.21 m at +1"),
    )

    def apply(self, stack: LocomotionStack, action: np.ndarray, t_s: float) -> None:
        """See the class docstring."""
        stack.set_inputs(
            StackInputs(
                pitch_offset_rad=PITCH_RANGE_RAD * float(action[2]),
                flip_plan_stage_mm=_piecewise(FLIP_STAGE_MM, float(action[0])),
                flip_force_scale=1.0 + FLIP_FORCE_RANGE * float(action[1]),
                landing_height_m=_piecewise(LANDING_HEIGHT_M, float(action[3])),
            ),
            t_s,
        )


ACTIONS: dict[str, ActionParameterization] = {
    action.name: action
    for action in (
        GaitFootholdBodyAction(),
        GaitTimingAction(),
        GaitPresetAction(),
        GaitPresetSwingAction(),
        GAIT_PRESET_SWING_WIDE,
        ResidualAction(),
        FlipAction(),
    )
}
"""Every action parameterisation, by name."""


def action_parameterization(spec: str | ActionParameterization) -> ActionParameterization:
    """The parameterisation named ``spec`` in :data:`ACTIONS`, or ``spec`` itself.

    Raises:
        ConfigError: an unknown name, or an object without a positive integer ``size`` and ``apply``.
    """
    if isinstance(spec, str):
        if spec not in ACTIONS:
            raise ConfigError(f"action must be one of {sorted(ACTIONS)} or a parameterisation, got {spec!r}")
        return ACTIONS[spec]
    size = getattr(spec, "size", None)
    if not (isinstance(size, int) and size > 0 and callable(getattr(spec, "apply", None))):
        raise ConfigError(f"action must have a positive integer size and an apply method, got {spec!r}")
    return spec
