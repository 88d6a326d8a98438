"""Physical constants of the Panther quadruped, each with its source.

Sources:
- [T1] Ding et al., "Representation-Free MPC for Dynamic Motions in Quadrupeds", IEEE T-RO 2021,
  Table I (mass, inertia, link length).
- [C] The authors' MATLAB code, YanranDing/RF-MPC, ``fcns/get_params.m`` (hip layout, ABAD
  offset, nominal height, friction coefficient).

Leg order everywhere is FL, FR, HL, HR (paper Fig. 2).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from rfmpc.errors import ConfigError

LEG_NAMES: tuple[str, str, str, str] = ("FL", "FR", "HL", "HR")
N_LEGS = 4
GRAVITY_MPS2 = 9.81
"""Gravitational acceleration [m/s^2] [C]."""


@dataclass(frozen=True)
class RobotParams:
    """Single-rigid-body and geometric parameters of a quadruped.

    Attributes:
        mass_kg: total mass M [kg] [T1].
        inertia_body: (3,) principal moments of the body inertia about the CoM in {B} [kg m^2] [T1].
        body_length_m: fore-aft distance between front and hind hip axes L [m] [C].
        body_width_m: lateral distance between left and right hip axes W [m] [C].
        abad_offset_m: lateral offset d from the ABAD axis to the leg plane [m] [C].
        thigh_length_m, shank_length_m: link lengths l1, l2 [m] [T1].
        nominal_height_m: nominal CoM height z0 [m] [C].
        friction_coefficient: mu used by the friction pyramid [C] (the paper gives no value).
        foot_radius_m: radius of the point foot's contact sphere [m] (assumption; sorbothane
            feet). Kinematics end at the sphere centre; the ground contact is this far below it.
    """

    mass_kg: float = 5.5
    inertia_body: tuple[float, float, float] = (0.026, 0.112, 0.075)
    body_length_m: float = 0.301
    body_width_m: float = 0.088
    abad_offset_m: float = 0.05
    thigh_length_m: float = 0.14
    shank_length_m: float = 0.14
    nominal_height_m: float = 0.2
    friction_coefficient: float = 1.0
    foot_radius_m: float = 0.01
    _inertia: np.ndarray = field(init=False, repr=False, compare=False)
    _hips: np.ndarray = field(init=False, repr=False, compare=False)
    _shoulders: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        positive = {
            "mass_kg": self.mass_kg,
            "body_length_m": self.body_length_m,
            "body_width_m": self.body_width_m,
            "thigh_length_m": self.thigh_length_m,
            "shank_length_m": self.shank_length_m,
            "nominal_height_m": self.nominal_height_m,
        }
        for name, value in positive.items():
            if not np.isfinite(value) or value <= 0.0:
                raise ConfigError(f"RobotParams.{name} must be positive and finite, got {value!r}")
        if len(self.inertia_body) != 3 or min(self.inertia_body) <= 0.0:
            raise ConfigError(
                f"RobotParams.inertia_body must be 3 positive moments, got {self.inertia_body!r}"
            )
        if self.abad_offset_m < 0.0 or self.friction_coefficient < 0.0 or self.foot_radius_m < 0.0:
            raise ConfigError("RobotParams.abad_offset_m, friction_coefficient, foot_radius_m must be >= 0")
        half_l, half_w = 0.5 * self.body_length_m, 0.5 * self.body_width_m
        hips = np.array(
            [[half_l, half_w, 0.0], [half_l, -half_w, 0.0], [-half_l, half_w, 0.0], [-half_l, -half_w, 0.0]]
        )
        shoulders = hips + np.outer([1.0, -1.0, 1.0, -1.0], [0.0, self.abad_offset_m, 0.0])
        for name, value in (
            ("_inertia", np.diag(np.asarray(self.inertia_body, dtype=float))), ("_hips", hips),
            ("_shoulders", shoulders),
        ):  # fmt: skip
            value.flags.writeable = False
            object.__setattr__(self, name, value)

    @property
    def inertia_matrix(self) -> np.ndarray:
        """(3, 3) body-frame inertia tensor I_B [kg m^2] (read-only)."""
        return self._inertia

    @property
    def hip_positions_body(self) -> np.ndarray:
        """(4, 3) ABAD-axis positions in {B} relative to the CoM [m], order FL, FR, HL, HR [C] (read-only)."""
        return self._hips

    @property
    def shoulder_positions_body(self) -> np.ndarray:
        """(4, 3) hip positions including the ABAD offset, in {B} [m]: the points above the feet.

        This is the ``p_hip`` of the capture-point heuristic (eq. 50) in the authors' code (read-only).
        """
        return self._shoulders

    def nominal_feet_world(self, p_com_world: np.ndarray | None = None) -> np.ndarray:
        """(4, 3) feet directly below the shoulders on the ground z = 0, for a level body [m]."""
        feet = self.shoulder_positions_body.copy()
        if p_com_world is not None:
            feet[:, :2] += np.asarray(p_com_world, dtype=float)[:2]
        feet[:, 2] = 0.0
        return feet


@dataclass(frozen=True)
class ActuatorParams:
    """Joint actuator limits of Panther's legs: **assumptions**, configurable.

    No public rating of Panther's BLDC modules exists. Known: a 23.36:1 planetary gearbox [T1 text]
    and a measured peak knee torque of 6.3 N m in the running trot (paper Sec. V-B). Assumed here:
    a joint torque limit of about twice that peak, and a joint speed limit from a ~450 rad/s
    (4300 rpm) motor through the gearbox.

    Attributes:
        gear_ratio: motor turns per joint turn [T1].
        max_torque_Nm: symmetric joint torque limit, all joints [N m] (assumption).
        max_velocity_radps: symmetric joint speed limit [rad/s] (assumption).
    """

    gear_ratio: float = 23.36
    max_torque_Nm: float = 12.0
    max_velocity_radps: float = 20.0

    def __post_init__(self) -> None:
        for name in ("gear_ratio", "max_torque_Nm", "max_velocity_radps"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0.0:
                raise ConfigError(f"ActuatorParams.{name} must be positive and finite, got {value!r}")


PANTHER = RobotParams()
"""Panther as published: Table I of the paper and ``get_params.m`` of the authors' code."""


@dataclass(frozen=True)
class LegInertia:
    """Mass [kg], centre of mass (3,) in the link frame [m] and inertia (3, 3) about it [kg m^2]
    of the ABAD link, thigh and shank (foot included), in joint order."""

    masses: tuple[float, float, float]
    coms: tuple[np.ndarray, np.ndarray, np.ndarray]
    inertias: tuple[np.ndarray, np.ndarray, np.ndarray]

    @cached_property
    def as_floats(self):
        """(masses, coms, inertias) as nested tuples of Python floats, for the scalar RNEA."""
        return (
            tuple(float(m) for m in self.masses),
            tuple(tuple(float(x) for x in c) for c in self.coms),
            tuple(tuple(tuple(float(x) for x in row) for row in np.asarray(i)) for i in self.inertias),
        )


@dataclass(frozen=True)
class LegMassModel:
    """Masses [kg] of one leg's links (assumptions; 4 legs x 0.126 kg = 9.2 % of 5.5 kg).

    The paper says only that the legs weigh under 10 % of the total. The controller uses this model
    for the swing feed-forward of eq. 47 (:func:`leg_inertia`) and the knee inertia of the momentum
    observer (eq. 52); the simulated robot's URDF is generated from it.
    """

    abad_kg: float = 0.04
    thigh_kg: float = 0.05
    shank_kg: float = 0.035
    foot_kg: float = 0.001

    @property
    def leg_kg(self) -> float:
        """Mass of one whole leg [kg]."""
        return self.abad_kg + self.thigh_kg + self.shank_kg + self.foot_kg

    def knee_inertia(self, robot: RobotParams = PANTHER) -> float:
        """Inertia about the knee axis of what the knee moves, shank rod plus foot [kg m^2]."""
        length = robot.shank_length_m
        return self.shank_kg * length**2 / 3.0 + self.foot_kg * length**2


ABAD_LINK_INERTIA_KGM2 = 1e-5
"""Principal moments of the small ABAD link [kg m^2] (assumption)."""
FOOT_LINK_INERTIA_KGM2 = 1e-8
"""Principal moments of the foot link, a near point mass [kg m^2] (assumption)."""
JOINT_LIMITS_RAD = {"abad": (-0.7, 0.7), "hip": (-2.2, 4.4), "knee": (-2.7, -0.2)}
"""Joint ranges [rad] (assumptions: knees bend backward only; the thigh, outboard of the body,
swings forward to 2.2 rad from straight down and backward over the back to 4.4 rad, the upside-down
stance the backflip lands in)."""


def leg_inertia(leg: int, robot: RobotParams = PANTHER, legs: LegMassModel | None = None) -> LegInertia:
    """The links of leg ``leg`` (0..3) under the mass model ``legs``, as :class:`LegInertia`.

    Thin rods for thigh and shank, the foot lumped into the shank; the Panther URDF
    (``envs.panther_urdf``) is generated from the same model, and a test checks the two agree.
    """
    legs = LegMassModel() if legs is None else legs
    side = 1.0 if LEG_NAMES[leg].endswith("L") else -1.0
    l1, l2 = robot.thigh_length_m, robot.shank_length_m
    shank_mass = legs.shank_kg + legs.foot_kg
    shank_com = (legs.shank_kg * (-l2 / 2) + legs.foot_kg * (-l2)) / shank_mass
    # rod about its own centre, moved to the lumped centre of mass (parallel axis), plus the foot
    rod = np.array(rod_inertia(legs.shank_kg, l2))
    foot_own = FOOT_LINK_INERTIA_KGM2
    shank_transverse = (
        rod[0] + legs.shank_kg * (-l2 / 2 - shank_com) ** 2 + legs.foot_kg * (-l2 - shank_com) ** 2 + foot_own
    )
    return LegInertia(
        masses=(legs.abad_kg, legs.thigh_kg, shank_mass),
        coms=(np.array([0.0, side * robot.abad_offset_m / 2, 0.0]), np.array([0.0, 0.0, -l1 / 2]),
              np.array([0.0, 0.0, shank_com])),
        inertias=(np.diag([ABAD_LINK_INERTIA_KGM2] * 3), np.diag(rod_inertia(legs.thigh_kg, l1)),
                  np.diag([shank_transverse, shank_transverse, rod[2] + foot_own])),
    )  # fmt: skip


def rod_inertia(mass: float, length: float) -> tuple[float, float, float]:
    """Inertia of a thin rod along z about its centre (plus a small radial term)."""
    transverse = mass * length**2 / 12.0
    return transverse, transverse, 1e-7
