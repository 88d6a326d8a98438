"""The Panther URDF, generated from the constants of :mod:`rfmpc.robot` so the two cannot disagree.

``python -m envs.panther_urdf`` rewrites ``envs/assets/panther.urdf``; a test checks that the committed
file equals the generated text and that PyBullet loads masses, inertia, hip positions, link lengths
and joint order matching :data:`rfmpc.robot.PANTHER`. Leg link masses and inertias are assumptions
(the paper says only that the legs weigh under 10 % of the 5.5 kg total); see ``envs/assets/README.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rfmpc.leg_dynamics import LegInertia
from rfmpc.robot import LEG_NAMES, PANTHER, ActuatorParams, RobotParams

URDF_PATH = Path(__file__).with_name("assets") / "panther.urdf"
JOINT_NAMES = tuple(f"{leg}_{joint}" for leg in LEG_NAMES for joint in ("abad", "hip", "knee"))
"""Actuated joints in the order of every (12,) joint vector: legs FL, FR, HL, HR; ABAD, HIP, KNEE."""


@dataclass(frozen=True)
class LegMassModel:
    """Masses [kg] of one leg's links (assumptions; 4 legs x 0.126 kg = 9.2 % of 5.5 kg)."""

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


JOINT_LIMITS_RAD = {"abad": (-0.7, 0.7), "hip": (-2.2, 2.2), "knee": (-2.7, -0.2)}
"""Joint ranges [rad] (assumptions: knees bend backward only)."""


def leg_inertia(leg: int, robot: RobotParams = PANTHER, legs: LegMassModel | None = None) -> LegInertia:
    """The URDF's links of leg ``leg`` (0..3) as :class:`rfmpc.leg_dynamics.LegInertia`."""
    legs = LegMassModel() if legs is None else legs
    side = 1.0 if LEG_NAMES[leg].endswith("L") else -1.0
    l1, l2 = robot.thigh_length_m, robot.shank_length_m
    shank_mass = legs.shank_kg + legs.foot_kg
    shank_com = (legs.shank_kg * (-l2 / 2) + legs.foot_kg * (-l2)) / shank_mass
    # rod about its own centre, moved to the lumped centre of mass (parallel axis), plus the foot
    rod = np.array(_rod(legs.shank_kg, l2))
    foot_own = 1e-8  # the foot link's own (tiny) inertia in the URDF
    shank_transverse = (
        rod[0] + legs.shank_kg * (-l2 / 2 - shank_com) ** 2 + legs.foot_kg * (-l2 - shank_com) ** 2 + foot_own
    )
    return LegInertia(
        masses=(legs.abad_kg, legs.thigh_kg, shank_mass),
        coms=(np.array([0.0, side * robot.abad_offset_m / 2, 0.0]), np.array([0.0, 0.0, -l1 / 2]),
              np.array([0.0, 0.0, shank_com])),
        inertias=(np.diag([1e-5, 1e-5, 1e-5]), np.diag(_rod(legs.thigh_kg, l1)),
                  np.diag([shank_transverse, shank_transverse, rod[2] + foot_own])),
    )  # fmt: skip


def realizable_inertia(
    moments: tuple[float, float, float], margin: float = 1e-3
) -> tuple[float, float, float]:
    """The principal moments nearest (least squares) to ``moments`` that a rigid body can have.

    Every rigid body satisfies I_a + I_b >= I_c for its principal moments. Table I's
    (0.026, 0.112, 0.075) does not (0.026 + 0.075 < 0.112), and PyBullet then zeroes the inertia;
    each violated inequality is restored to a ``margin`` [kg m^2] by the smallest equal shift.
    """
    values = list(moments)
    for _ in range(3):
        for c in range(3):
            a, b = (i for i in range(3) if i != c)
            deficit = values[c] + margin - values[a] - values[b]
            if deficit > 0.0:
                values[a] += deficit / 3.0
                values[b] += deficit / 3.0
                values[c] -= deficit / 3.0
    return values[0], values[1], values[2]


def _inertial(mass: float, ixx: float, iyy: float, izz: float, xyz: str = "0 0 0") -> str:
    return (
        f'    <inertial>\n      <origin xyz="{xyz}" rpy="0 0 0"/>\n      <mass value="{mass:.6g}"/>\n'
        f'      <inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/>\n'
        "    </inertial>\n"
    )


def _rod(mass: float, length: float) -> tuple[float, float, float]:
    """Inertia of a thin rod along z about its centre (plus a small radial term)."""
    transverse = mass * length**2 / 12.0
    return transverse, transverse, 1e-7


def panther_urdf(
    robot: RobotParams = PANTHER, actuators: ActuatorParams | None = None, legs: LegMassModel | None = None
) -> str:
    """URDF text of Panther: base at the CoM, four 3-DoF legs, point feet.

    The base carries Table I's inertia made physically realizable (:func:`realizable_inertia`:
    (0.030, 0.108, 0.079) kg m^2 instead of (0.026, 0.112, 0.075)).
    """
    actuators = ActuatorParams() if actuators is None else actuators
    legs = LegMassModel() if legs is None else legs
    base_kg = robot.mass_kg - 4 * legs.leg_kg
    ixx, iyy, izz = realizable_inertia(robot.inertia_body)
    l1, l2 = robot.thigh_length_m, robot.shank_length_m
    parts = [
        '<?xml version="1.0"?>\n',
        "<!-- Generated by envs/panther_urdf.py from rfmpc.robot.PANTHER; do not edit. -->\n",
        '<robot name="panther">\n',
        '  <link name="base">\n',
        _inertial(base_kg, ixx, iyy, izz),
        '    <visual>\n      <geometry><box size="0.32 0.2 0.06"/></geometry>\n    </visual>\n',
        '    <collision>\n      <geometry><box size="0.32 0.2 0.06"/></geometry>\n    </collision>\n',
        "  </link>\n",
    ]
    for index, leg in enumerate(LEG_NAMES):
        hip = robot.hip_positions_body[index]
        side = 1.0 if leg.endswith("L") else -1.0
        offset = side * robot.abad_offset_m
        joints = (
            ("abad", "base", f"{hip[0]:.6g} {hip[1]:.6g} {hip[2]:.6g}", "1 0 0"),
            ("hip", f"{leg}_abad_link", f"0 {offset:.6g} 0", "0 1 0"),
            ("knee", f"{leg}_thigh", f"0 0 {-l1:.6g}", "0 1 0"),
        )
        children = (f"{leg}_abad_link", f"{leg}_thigh", f"{leg}_shank")
        for (name, parent, xyz, axis), child in zip(joints, children):
            low, high = JOINT_LIMITS_RAD[name]
            parts.append(
                f'  <joint name="{leg}_{name}" type="revolute">\n'
                f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
                f'    <origin xyz="{xyz}" rpy="0 0 0"/>\n    <axis xyz="{axis}"/>\n'
                f'    <limit lower="{low}" upper="{high}" effort="{actuators.max_torque_Nm:.6g}" '
                f'velocity="{actuators.max_velocity_radps:.6g}"/>\n'
                "  </joint>\n"
            )
        parts.append(
            f'  <link name="{leg}_abad_link">\n'
            + _inertial(legs.abad_kg, 1e-5, 1e-5, 1e-5, f"0 {offset / 2:.6g} 0")
            + "  </link>\n"
        )
        for link, mass, length in ((f"{leg}_thigh", legs.thigh_kg, l1), (f"{leg}_shank", legs.shank_kg, l2)):
            parts.append(
                f'  <link name="{link}">\n'
                + _inertial(mass, *_rod(mass, length), f"0 0 {-length / 2:.6g}")
                + f'    <visual>\n      <origin xyz="0 0 {-length / 2:.6g}"/>\n'
                f'      <geometry><cylinder radius="0.01" length="{length:.6g}"/></geometry>\n    </visual>\n'
                "  </link>\n"
            )
        parts.append(
            f'  <joint name="{leg}_foot_fixed" type="fixed">\n    <parent link="{leg}_shank"/>\n'
            f'    <child link="{leg}_foot"/>\n    <origin xyz="0 0 {-l2:.6g}" rpy="0 0 0"/>\n  </joint>\n'
            f'  <link name="{leg}_foot">\n'
            + _inertial(legs.foot_kg, 1e-8, 1e-8, 1e-8)
            + "    <collision>\n"
            + f'      <geometry><sphere radius="{robot.foot_radius_m:.6g}"/></geometry>\n    </collision>\n'
            f'    <contact>\n      <lateral_friction value="{robot.friction_coefficient:.6g}"/>\n'
            '      <restitution value="0"/>\n    </contact>\n'
            "  </link>\n"
        )
    parts.append("</robot>\n")
    return "".join(parts)


def main() -> None:
    """Write ``envs/assets/panther.urdf``."""
    URDF_PATH.parent.mkdir(parents=True, exist_ok=True)
    URDF_PATH.write_text(panther_urdf())
    print(f"wrote {URDF_PATH}")


if __name__ == "__main__":
    main()
