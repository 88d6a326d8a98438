"""The controlled backflip's plan (paper III-F4, V-D): the sagittal single-rigid-body trajectory that
:mod:`rfmpc.backflip_trajopt` optimises, and its geometry.

The robot starts at rest with its front feet on a stage of height ``stage_m`` and its hind feet on
the ground, flips backwards about its y axis (pitch theta from about -asin(h / L) down to -pi: the
nose comes up, the body passes upright at theta = -pi/2, the Euler-singular pose, while the hind legs
push) and lands upside down on its feet. Phases, in this order and with optimised durations:

0. four-leg stance: front pair on the stage, hind pair on the ground;
1. hind-leg stance;
2. flight, ending at the landing (touchdown) knot.

Frames: {S} x forward, z up; the sagittal model moves in x-z and rotates about y. The body frame's
x axis in {S} is (cos theta, -sin theta) in (x, z); positive theta is nose down (right hand about
+y), so the backflip runs to negative theta. Forces are per leg *pair* (both front or both hind
legs), in {S}. This module needs numpy only; solving a new plan needs CasADi
(:func:`rfmpc.backflip_trajopt.solve_backflip`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from rfmpc.errors import ConfigError
from rfmpc.reference import HorizonReference
from rfmpc.robot import GRAVITY_MPS2, PANTHER, RobotParams
from rfmpc.so3 import rot_y
from rfmpc.srb import BodyState

PLANS_DIR = Path(__file__).with_name("data")
"""Where the package keeps solved plans, one JSON file per stage height."""
CACHED_STAGES_MM = (50, 80, 100, 130, 150)
"""Stage heights with a cached plan [mm]."""
N_STATES, N_FORCES = 6, 4
PHASES = ("four-leg stance", "hind stance", "flight")
BODY_HALF_LENGTH_M, BODY_HALF_HEIGHT_M = 0.16, 0.03
"""Half the URDF's body box along x and z [m] (collision checks of the plan)."""


@dataclass(frozen=True)
class BackflipSpec:
    """The backflip problem.

    Attributes:
        stage_m: height of the stage under the front feet [m].
        knots: collocation knots per phase (each phase's last knot is the next one's first).
        phase_s_bounds: (low, high) duration of each phase [s] (the paper's front stance lasts
            about 0.12 s and the body passes upright about 0.3 s in, in the hind stance).
        reach_m: (shortest, longest) distance from a hip to its stance foot [m] (the leg's
            2 x 0.14 m, with margins; the knee's range follows from it).
        hip_range_rad: (low, high) hip angle of a stance leg [rad], from its two-link inverse
            kinematics (within the robot's joint range, :data:`rfmpc.robot.JOINT_LIMITS_RAD`: a
            stance foot stays below the hip's horizontal plus 0.6 rad).
        friction: Coulomb coefficient of the friction constraint (below the MPC's 1.0, for margin).
        max_pair_force_N: largest normal force of a leg pair [N].
        landing_height_m: (low, high) CoM height at touchdown [m].
        landing_pitch_rad: pitch at touchdown (upside down).
        landing_pitch_tolerance_rad: allowed deviation from it at touchdown [rad].
        max_landing_rate_radps: largest |pitch rate| at touchdown [rad/s].
        max_landing_speed_mps: largest downward CoM speed at touchdown [m/s].
        max_landing_vx_mps: largest horizontal CoM speed at touchdown [m/s].
        clearance_m: body corners stay this far above the ground and the stage [m].
        smoothness_weight: weight of the squared force change between knots against the squared
            forces in the cost.
    """

    stage_m: float = 0.08
    knots: tuple[int, int, int] = (9, 10, 10)
    phase_s_bounds: tuple[tuple[float, float], ...] = ((0.1, 0.15), (0.15, 0.35), (0.1, 0.4))
    reach_m: tuple[float, float] = (0.08, 0.265)
    hip_range_rad: tuple[float, float] = (-2.15, 2.15)
    friction: float = 0.7
    max_pair_force_N: float = 150.0
    landing_height_m: tuple[float, float] = (0.17, 0.24)
    landing_pitch_rad: float = -math.pi
    landing_pitch_tolerance_rad: float = 0.05
    max_landing_rate_radps: float = 8.0
    max_landing_speed_mps: float = 1.5
    max_landing_vx_mps: float = 0.5
    clearance_m: float = 0.01
    smoothness_weight: float = 10.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.stage_m) and 0.0 <= self.stage_m <= 0.2):
            raise ConfigError(f"BackflipSpec.stage_m must be in [0, 0.2] m, got {self.stage_m!r}")
        if len(self.knots) != 3 or min(self.knots) < 2:
            raise ConfigError(f"BackflipSpec.knots needs three phases of >= 2 knots, got {self.knots!r}")

    @property
    def n_knots(self) -> int:
        """All knots (shared phase boundaries counted once)."""
        return sum(self.knots) - 2

    def phase_of_knot(self) -> np.ndarray:
        """(n_knots,) the phase of the interval that starts at each knot (2 for the last)."""
        phases = []
        for phase, count in enumerate(self.knots):
            phases += [phase] * (count - 1)
        return np.array([*phases, 2])


def hip_positions(
    p_xz: np.ndarray, theta: float, robot: RobotParams = PANTHER
) -> tuple[np.ndarray, np.ndarray]:
    """Front and hind hip (x, z) [m] in {S} of a body at CoM (x, z) and pitch ``theta`` [rad]."""
    half = 0.5 * robot.body_length_m
    axis = np.array([math.cos(theta), -math.sin(theta)])
    return p_xz + half * axis, p_xz - half * axis


def sagittal_leg_angles(
    theta: float, hip_xz: np.ndarray, foot_xz: np.ndarray, robot: RobotParams = PANTHER
) -> tuple[float, float]:
    """(hip, knee) angles [rad] of the knee-backward two-link leg, abduction zero, from the hip
    (x, z) to the foot contact point (x, z) in {S}, the body at pitch ``theta`` (the kinematics end
    at the foot sphere's centre; the hip angle is continuous past +-pi/2, where the foot passes
    the body's x axis)."""
    dx, dz = foot_xz[0] - hip_xz[0], foot_xz[1] + robot.foot_radius_m - hip_xz[1]
    x_b = math.cos(theta) * dx - math.sin(theta) * dz
    z_b = math.sin(theta) * dx + math.cos(theta) * dz
    l1, l2 = robot.thigh_length_m, robot.shank_length_m
    reach = min(max(math.hypot(x_b, z_b), abs(l1 - l2) + 1e-9), l1 + l2 - 1e-9)
    q_knee = -math.acos((reach * reach - l1 * l1 - l2 * l2) / (2.0 * l1 * l2))
    q_hip = math.atan2(-x_b, -z_b) + math.atan2(l2 * math.sin(-q_knee), l1 + l2 * math.cos(q_knee))
    return q_hip, q_knee


def initial_pose(
    stage_m: float, robot: RobotParams = PANTHER
) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
    """CoM (x, z) [m], pitch [rad], front and hind foot (x, z) [m] of the robot at rest with its
    front feet on the stage: each hip the nominal height above its foot, the CoM between the hips
    above x = 0."""
    theta = -math.asin(stage_m / robot.body_length_m)
    p = np.array([0.0, robot.nominal_height_m + 0.5 * stage_m])
    front_hip, hind_hip = hip_positions(p, theta, robot)
    return p, theta, np.array([front_hip[0], stage_m]), np.array([hind_hip[0], 0.0])


@dataclass(frozen=True)
class BackflipPlan:
    """A solved backflip (K knots; interpolate with :meth:`sample`).

    Attributes:
        stage_m: stage height [m].
        t: (K,) knot times from the start [s].
        phase_end_s: (3,) end of each phase [s] (the last: touchdown).
        states: (K, 6) x, z [m], theta [rad], vx, vz [m/s], pitch rate [rad/s], {S}.
        forces: (K, 4) front pair fx, fz, hind pair fx, fz [N], {S} (zero where the pair is off the
            ground).
        front_foot, hind_foot: (2,) the stance feet (x, z) [m].
        variables, constraints: the size of the optimisation.
        solve_time_s, iterations, status: IPOPT's report.
        cost: the optimal cost.
    """

    stage_m: float
    t: np.ndarray
    phase_end_s: np.ndarray
    states: np.ndarray
    forces: np.ndarray
    front_foot: np.ndarray
    hind_foot: np.ndarray
    variables: int
    constraints: int
    solve_time_s: float
    iterations: int
    status: str
    cost: float

    def phase_at(self, t_s) -> np.ndarray:
        """Phase index (0, 1, 2; 3 after touchdown) at times ``t_s`` [s]."""
        return np.searchsorted(self.phase_end_s, np.asarray(t_s, dtype=float), side="right")

    def sample(self, t_s) -> tuple[np.ndarray, np.ndarray]:
        """States (n, 6) and forces (n, 4) at times ``t_s`` (n,) [s]: forces linear between knots
        (trapezoidal collocation), states from the collocation's quadratic in time (velocities
        linear, positions integrated exactly); clamped to the plan's span."""
        t = np.clip(np.atleast_1d(np.asarray(t_s, dtype=float)), self.t[0], self.t[-1])
        k = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.t) - 2)
        h = self.t[k + 1] - self.t[k]
        tau = t - self.t[k]
        s = (tau / h)[:, None]
        forces = (1.0 - s) * self.forces[k] + s * self.forces[k + 1]
        rates0, rates1 = self.states[k, 3:], self.states[k + 1, 3:]
        rates = (1.0 - s) * rates0 + s * rates1
        positions = self.states[k, :3] + tau[:, None] * rates0 + 0.5 * tau[:, None] * s * (rates1 - rates0)
        return np.hstack([positions, rates]), forces

    def to_json(self) -> dict:
        """A JSON-ready dict (lists of floats)."""
        return {
            "stage_m": self.stage_m, "t": self.t.tolist(), "phase_end_s": self.phase_end_s.tolist(),
            "states": self.states.tolist(), "forces": self.forces.tolist(),
            "front_foot": self.front_foot.tolist(), "hind_foot": self.hind_foot.tolist(),
            "variables": self.variables, "constraints": self.constraints,
            "solve_time_s": self.solve_time_s, "iterations": self.iterations, "status": self.status,
            "cost": self.cost,
        }  # fmt: skip

    @staticmethod
    def from_json(data: dict) -> BackflipPlan:
        """The plan of :meth:`to_json`."""
        arrays = {key: np.asarray(data[key], dtype=float) for key in
                  ("t", "phase_end_s", "states", "forces", "front_foot", "hind_foot")}  # fmt: skip
        return BackflipPlan(
            float(data["stage_m"]), **arrays, variables=int(data["variables"]),
            constraints=int(data["constraints"]), solve_time_s=float(data["solve_time_s"]),
            iterations=int(data["iterations"]), status=str(data["status"]), cost=float(data["cost"]),
        )  # fmt: skip

    def save(self, path: Path) -> None:
        """Write the plan as JSON."""
        Path(path).write_text(json.dumps(self.to_json(), indent=1) + "\n")


def plan_path(stage_mm: int) -> Path:
    """The package's cached plan for a stage of ``stage_mm`` millimetres."""
    return PLANS_DIR / f"backflip_stage_{int(stage_mm)}mm.json"


@lru_cache(maxsize=len(CACHED_STAGES_MM))
def cached_plan(stage_mm: int) -> BackflipPlan:
    """The package's plan for a stage of ``stage_mm`` mm (one of :data:`CACHED_STAGES_MM`), read once
    (the same object on every call, its arrays read-only).

    Raises:
        ConfigError: no plan is cached for that height.
    """
    path = plan_path(stage_mm)
    if not path.is_file():
        raise ConfigError(
            f"no cached backflip plan for a {stage_mm} mm stage (cached: {CACHED_STAGES_MM} mm); "
            "solve one with rfmpc.backflip_trajopt.solve_backflip (needs CasADi)"
        )
    plan = BackflipPlan.from_json(json.loads(path.read_text()))
    for array in (plan.t, plan.phase_end_s, plan.states, plan.forces, plan.front_foot, plan.hind_foot):
        array.flags.writeable = False
    return plan


def interpolated_plan(stage_mm: float) -> BackflipPlan:
    """The plan for a stage of ``stage_mm`` millimetres: the cached plan where there is one, else the
    knot-wise linear blend of the two cached plans around it (their knots share the phase
    structure; the blend satisfies the collocation only approximately, :func:`plan_residual`).

    Raises:
        ConfigError: ``stage_mm`` outside the cached range.
    """
    low, high = CACHED_STAGES_MM[0], CACHED_STAGES_MM[-1]
    if not (math.isfinite(stage_mm) and low <= stage_mm <= high):
        raise ConfigError(f"a backflip plan needs a stage in [{low}, {high}] mm, got {stage_mm!r}")
    if float(stage_mm).is_integer() and int(stage_mm) in CACHED_STAGES_MM:
        return cached_plan(int(stage_mm))
    upper = next(mm for mm in CACHED_STAGES_MM if mm > stage_mm)
    lower = CACHED_STAGES_MM[CACHED_STAGES_MM.index(upper) - 1]
    a, b = cached_plan(lower), cached_plan(upper)
    w = (stage_mm - lower) / (upper - lower)

    def blend(x, y):
        return (1.0 - w) * x + w * y

    return BackflipPlan(
        stage_mm / 1000.0, blend(a.t, b.t), blend(a.phase_end_s, b.phase_end_s), blend(a.states, b.states),
        blend(a.forces, b.forces), blend(a.front_foot, b.front_foot), blend(a.hind_foot, b.hind_foot),
        a.variables, a.constraints, 0.0, 0, f"blend of the {lower} and {upper} mm plans",
        blend(a.cost, b.cost),
    )  # fmt: skip


def pair_torque(p_xz: np.ndarray, foot_xz: np.ndarray, force_xz: np.ndarray) -> np.ndarray:
    """Pitch torque (about +y) [N m] of pair forces (n, 2) at feet (2,) on CoMs (n, 2):
    tau_y = r_z f_x - r_x f_z with r = foot - CoM."""
    r = foot_xz - p_xz
    return r[..., 1] * force_xz[..., 0] - r[..., 0] * force_xz[..., 1]


def plan_residual(plan: BackflipPlan, robot: RobotParams = PANTHER) -> float:
    """Largest residual of the trapezoidal collocation of the plan's dynamics (a check that a loaded
    plan is a solution: about 1e-8 for a converged one)."""
    x = plan.states
    p = x[:, :2]
    front, hind = plan.forces[:, :2], plan.forces[:, 2:]
    torque = pair_torque(p, plan.front_foot, front) + pair_torque(p, plan.hind_foot, hind)
    accel = np.stack(
        [
            (front[:, 0] + hind[:, 0]) / robot.mass_kg,
            (front[:, 1] + hind[:, 1]) / robot.mass_kg - GRAVITY_MPS2,
            torque / robot.inertia_body[1],
        ],
        axis=1,
    )
    derivative = np.hstack([x[:, 3:], accel])
    h = np.diff(plan.t)[:, None]
    defect = x[1:] - x[:-1] - 0.5 * h * (derivative[1:] + derivative[:-1])
    return float(np.abs(defect).max())


def feet_world(plan: BackflipPlan, robot: RobotParams = PANTHER) -> np.ndarray:
    """(4, 3) the stance feet FL, FR, HL, HR in {S} [m]: each pair at its sagittal foot, the legs
    of a pair under their shoulders (y = +-(W/2 + d))."""
    y = robot.shoulder_positions_body[:, 1]
    xz = np.array([plan.front_foot, plan.front_foot, plan.hind_foot, plan.hind_foot])
    return np.column_stack([xz[:, 0], y, xz[:, 1]])


def body_state_at(plan: BackflipPlan, t_s: float) -> BodyState:
    """The plan's 3-D body state at ``t_s`` [s]: CoM at y = 0, R = R_y(theta), omega_body = (0,
    pitch rate, 0) (a rotation about y has the same axis in {S} and {B})."""
    state = plan.sample(t_s)[0][0]
    return BodyState(
        np.array([state[0], 0.0, state[1]]), np.array([state[3], 0.0, state[4]]), rot_y(state[2]),
        np.array([0.0, state[5], 0.0]),
    )  # fmt: skip


class BackflipContacts:
    """The plan's fixed contact sequence as a :class:`rfmpc.locomotion.ContactPlan`: the front legs
    in stance in phase 0, the hind legs until the end of phase 1, no leg after."""

    def __init__(self, plan: BackflipPlan) -> None:
        self.plan = plan
        ends = plan.phase_end_s
        self._liftoff = np.array([ends[0], ends[0], ends[1], ends[1]])
        self._touchdown = float(ends[2])

    @property
    def stance_duration_s(self) -> float:
        """The hind legs' stance (both stance phases) [s] (for eq. 50's footholds)."""
        return float(self.plan.phase_end_s[1])

    def in_stance(self, t_s) -> np.ndarray:
        """(4,) bool (or (n, 4) for n times): legs in stance at ``t_s``."""
        t = np.asarray(t_s, dtype=float)
        return t[..., None] < self._liftoff - 1e-9

    def swing_progress(self, t_s: float) -> np.ndarray:
        """(4,) time since lift-off over the flight to touchdown, in [0, 1]; 0 in stance."""
        span = np.maximum(self._touchdown - self._liftoff, 1e-9)
        progress = np.clip((t_s - self._liftoff) / span, 0.0, 1.0)
        return np.where(self.in_stance(t_s), 0.0, progress)

    def contact_schedule(self, t_s: float, n_steps: int, dt_s: float) -> np.ndarray:
        """(n_steps, 4) bool stance at t + k dt_s."""
        return self.in_stance(t_s + dt_s * np.arange(n_steps))


class BackflipReference:
    """The plan as a :class:`rfmpc.reference_sources.ReferenceSource`: states sampled at
    t + k T_pred (k = 0..N), each pair's force split over its two legs (zero where a leg is not in
    the schedule's stance) and scaled by :attr:`force_scale`."""

    def __init__(self, plan: BackflipPlan) -> None:
        self.plan = plan
        self.force_scale = 1.0
        """Factor on the plan's forces in the horizon reference (a policy's launch-force input)."""

    def horizon(
        self, t_s: float, contact: np.ndarray, dt_pred_s: float, state: BodyState, p_feet_world: np.ndarray
    ) -> HorizonReference:
        """The reference over the horizon of an update at ``t_s`` [s] (contact (N, 4))."""
        n = contact.shape[0]
        states, pair_forces = self.plan.sample(t_s + dt_pred_s * np.arange(n + 1))
        zeros = np.zeros(n + 1)
        p = np.column_stack([states[:, 0], zeros, states[:, 1]])
        v = np.column_stack([states[:, 3], zeros, states[:, 4]])
        rotations = np.stack([rot_y(theta) for theta in states[:, 2]])
        omega = np.column_stack([zeros, states[:, 5], zeros])
        forces = np.zeros((n, 4, 3))
        forces[:, :2, 0], forces[:, :2, 2] = 0.5 * pair_forces[:-1, 0:1], 0.5 * pair_forces[:-1, 1:2]
        forces[:, 2:, 0], forces[:, 2:, 2] = 0.5 * pair_forces[:-1, 2:3], 0.5 * pair_forces[:-1, 3:4]
        forces = np.where(contact[:, :, None], self.force_scale * forces, 0.0)
        return HorizonReference(p, v, rotations, omega, forces, contact)
