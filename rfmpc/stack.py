"""The whole robot stack of paper Fig. 8 behind one call per servo step, the same in simulation and
on hardware.

:class:`LocomotionStack` is built from one frozen :class:`StackConfig` and holds the state
estimator (complementary filter, eq. 51), the contact detection (knee momentum observer, eq. 52,
inside the event-based gait), the gait schedule, the reference source, RF-MPC and the leg control
(stance torques from the MPC forces, swing control of eqs. 47-49)::

    stack = LocomotionStack.from_config(preset("walking_trot"))
    stack.reset(first_measurement)
    while running:
        command = stack.step(measurement)  # Measurement in, JointCommand out, every servo step

The inputs a policy chooses (gait timing, footholds, body-reference offsets) reach the stack only
through :meth:`LocomotionStack.set_inputs`. A plant driven by forces rather than joint torques (the
single-rigid-body plant of the paper's studies) calls :meth:`LocomotionStack.update` at the MPC rate
instead of :meth:`LocomotionStack.step`.

The module needs numpy and the QP solvers only: no simulator, no learning library.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from enum import StrEnum
from typing import NamedTuple

import numpy as np

from rfmpc.backflip import CACHED_STAGES_MM, BackflipReference, interpolated_plan
from rfmpc.backflip_control import BackflipController, landing_posture, start_posture
from rfmpc.bound_reference import BoundingPlan
from rfmpc.config import (
    EXP_BACKFLIP_PITCH,
    EXP_POSE,
    EXP_TROT_RUN,
    EXP_TROT_WALK,
    SIM_BOUND,
    SIM_POSE,
    SIM_TROT_WALK,
    MPCConfig,
)
from rfmpc.contact import KneeMomentumObserver
from rfmpc.eampc import EAMPC
from rfmpc.errors import ConfigError, ShapeError
from rfmpc.estimation import ComplementaryFilter, ImuReading
from rfmpc.event_gait import EventBasedGait
from rfmpc.foothold import PAPER_FOOTHOLD_GAIN, ROBOT_FOOTHOLD_GAIN, RUNNING_TROT_FOOTHOLD_GAIN
from rfmpc.gait import RUNNING_TROT, STAND, WALKING_TROT, GaitParams, GaitSchedule
from rfmpc.leg import feet_position_body
from rfmpc.leg_control import SwingGains
from rfmpc.locomotion import LocomotionCommand, LocomotionController
from rfmpc.mpc import RFMPC
from rfmpc.reference import HorizonReference, PlanarCommand, VelocityRampReference
from rfmpc.reference_sources import BodyOffsetReference, BoundingReference, PoseReference, RampReference
from rfmpc.robot import PANTHER, ActuatorParams, LegMassModel, RobotParams, leg_inertia
from rfmpc.servo_step import FusedServoStep
from rfmpc.so3 import rot_y, rot_z, rotation_from_quaternion
from rfmpc.solvers import DEFAULT_SOLVER, make_solver
from rfmpc.srb import BodyState
from rfmpc.timing import LoopTiming

N_JOINTS = 12
_ZERO_GAINS = np.zeros(N_JOINTS)
_ZERO_GAINS.flags.writeable = False


# --- what goes in and out every servo step -------------------------------------------------------
class Measurement(NamedTuple):
    """What the robot reports at one servo step (immutable; a named tuple because one is made
    every servo step). Joint vectors are (12,), legs FL, FR, HL, HR, each
    (ABAD, HIP, KNEE), in the URDF's sign conventions.

    Attributes:
        t_s: time of the sample on the controller's clock [s].
        q: joint angles [rad].
        dq: joint rates [rad/s].
        imu_quaternion_wxyz: (4,) IMU orientation, body to world (w, x, y, z); None without an IMU.
        imu_gyro_body: (3,) angular rate in {B} [rad/s]; None without an IMU.
        imu_specific_force_body: (3,) accelerometer reading R^T (a - g) in {B} [m/s^2]; None without
            an IMU.
        tau: measured or estimated joint torques over the last step [N m] (motor current times the
            torque constant on hardware); None: the stack takes the torques it commanded.
        ground_truth: the base state in {S} from the simulator (CoM position [m] and velocity [m/s],
            R_world_from_body, body angular velocity [rad/s]); None on hardware.
    """

    t_s: float
    q: np.ndarray
    dq: np.ndarray
    imu_quaternion_wxyz: np.ndarray | None = None
    imu_gyro_body: np.ndarray | None = None
    imu_specific_force_body: np.ndarray | None = None
    tau: np.ndarray | None = None
    ground_truth: BodyState | None = None

    def validate(self) -> Measurement:
        """Check shapes and finiteness (for measurements from outside, e.g. a wire decoder).

        Raises:
            ShapeError: a field has the wrong shape or a non-finite entry.
        """
        shapes = {"q": (N_JOINTS,), "dq": (N_JOINTS,), "imu_quaternion_wxyz": (4,), "imu_gyro_body": (3,),
                  "imu_specific_force_body": (3,), "tau": (N_JOINTS,)}  # fmt: skip
        if not math.isfinite(self.t_s):
            raise ShapeError(f"Measurement.t_s must be finite, got {self.t_s!r}")
        for name, shape in shapes.items():
            value = getattr(self, name)
            if value is None:
                continue
            array = np.asarray(value, dtype=float)
            if array.shape != shape or not np.isfinite(array).all():
                raise ShapeError(f"Measurement.{name} must be {shape} finite numbers, got {value!r}")
        if self.ground_truth is not None and not self.ground_truth.is_finite():
            raise ShapeError("Measurement.ground_truth must be finite")
        return self


class JointCommand(NamedTuple):
    """Per joint (12,) what a motor driver takes (immutable, a named tuple as :class:`Measurement`):
    it applies tau = tau_ff + kp (q_des - q) + kd (dq_des - dq) with its own encoder readings q, dq.

    Attributes:
        q_des: desired angles [rad].
        dq_des: desired rates [rad/s].
        kp: position gains [N m/rad].
        kd: rate gains [N m s/rad].
        tau_ff: feed-forward torques [N m].
    """

    q_des: np.ndarray
    dq_des: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    tau_ff: np.ndarray

    def torques(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """(12,) the driver's torque law at joint angles and rates q, dq (12,) [N m]."""
        if self.kp is _ZERO_GAINS and self.kd is _ZERO_GAINS:  # pure torque command
            return self.tau_ff
        return self.tau_ff + self.kp * (self.q_des - q) + self.kd * (self.dq_des - dq)

    @staticmethod
    def torque(tau: np.ndarray, q: np.ndarray, dq: np.ndarray, kd: np.ndarray | None = None) -> JointCommand:
        """A torque command holding at the measured q, dq (12,): kp = 0, and kd = 0 (a pure torque
        command) or the (12,) ``kd``, damping about the rates the command was computed from."""
        return JointCommand(q, dq, _ZERO_GAINS, _ZERO_GAINS if kd is None else kd, tau)

    @staticmethod
    def damping(kd: float) -> JointCommand:
        """Zero torque plus joint damping ``kd`` [N m s/rad] toward rest: the safe command."""
        zeros = np.zeros(N_JOINTS)
        return JointCommand(zeros, zeros, zeros, np.full(N_JOINTS, float(kd)), zeros)


# --- configuration -------------------------------------------------------------------------------
class StateSource(StrEnum):
    """What the controller takes as the base state."""

    ESTIMATOR = "estimator"
    """The complementary filter of eq. 51 on the IMU and the leg kinematics (the robot's)."""
    GROUND_TRUTH = "ground_truth"
    """``Measurement.ground_truth`` (simulation only)."""


class ContactDetection(StrEnum):
    """How the stack knows which feet are on the ground."""

    OBSERVER = "observer"
    """Touchdowns from the knee momentum observer (eq. 52), the schedule as fallback."""
    SCHEDULE = "schedule"
    """The time-based gait schedule alone."""


class MPCVariant(StrEnum):
    """How the MPC represents the orientation."""

    RFMPC = "rfmpc"
    """The rotation matrix, variation-based (the paper's RF-MPC)."""
    EAMPC = "eampc"
    """Z-Y-X Euler angles (the convex-MPC baseline, :class:`rfmpc.eampc.EAMPC`)."""


@dataclass(frozen=True)
class RampSpec:
    """A planar velocity command reached by a constant-acceleration ramp from rest (trot and other
    periodic gaits): vx, vy [m/s] in the heading frame, yaw rate [rad/s], ramp [m/s^2]."""

    vx_mps: float = 0.5
    vy_mps: float = 0.0
    yaw_rate_radps: float = 0.0
    accel_mps2: float = 0.5

    def __post_init__(self) -> None:
        _check_finite(self, ("vx_mps", "vy_mps", "yaw_rate_radps"))
        if not self.accel_mps2 > 0.0:
            raise ConfigError(f"RampSpec.accel_mps2 must be > 0, got {self.accel_mps2!r}")

    @property
    def command(self) -> PlanarCommand:
        """The planar command."""
        return PlanarCommand(self.vx_mps, self.vy_mps, self.yaw_rate_radps)


@dataclass(frozen=True)
class BoundSpec(RampSpec):
    """The impulse-scaled Bezier bound (:class:`rfmpc.reference_sources.BoundingReference`) on a
    velocity ramp; ``startup_periods`` gait periods fade it in from the stand (0: the full cycle
    from the start, as in the paper's study)."""

    vx_mps: float = 1.0
    accel_mps2: float = 1.0
    startup_periods: float = 1.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (math.isfinite(self.startup_periods) and self.startup_periods >= 0.0):
            raise ConfigError(f"BoundSpec.startup_periods must be >= 0, got {self.startup_periods!r}")


@dataclass(frozen=True)
class PoseSpec:
    """A held body pose: CoM ``height_offset_m`` [m] above the nominal height over ground at
    ``ground_height_m`` [m], pitch then yaw [rad] (R = R_z(yaw) R_y(pitch))."""

    height_offset_m: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    ground_height_m: float = 0.0

    def __post_init__(self) -> None:
        _check_finite(self, ("height_offset_m", "pitch_rad", "yaw_rad", "ground_height_m"))

    @property
    def R_world_from_body(self) -> np.ndarray:
        """(3, 3) the commanded orientation."""
        return rot_z(self.yaw_rad) @ rot_y(self.pitch_rad)

    def p_com_world(self, robot: RobotParams) -> np.ndarray:
        """(3,) the commanded CoM position [m]."""
        return np.array([0.0, 0.0, self.ground_height_m + robot.nominal_height_m + self.height_offset_m])


@dataclass(frozen=True)
class FlipSpec:
    """The controlled backflip (:mod:`rfmpc.backflip_control`): the plan for a stage of
    ``plan_stage_mm`` [mm] (cached or blended, :func:`rfmpc.backflip.interpolated_plan`), started
    ``start_s`` [s] after the reset (the robot holds its start posture until then), landing in
    the upside-down posture whose feet are ``landing_height_m`` [m] from the hips."""

    plan_stage_mm: float = 80.0
    start_s: float = 0.5
    landing_height_m: float = 0.2

    def __post_init__(self) -> None:
        _check_finite(self, ("plan_stage_mm", "start_s", "landing_height_m"))
        low, high = CACHED_STAGES_MM[0], CACHED_STAGES_MM[-1]
        if not low <= self.plan_stage_mm <= high:
            raise ConfigError(
                f"FlipSpec.plan_stage_mm must be in [{low}, {high}], got {self.plan_stage_mm!r}"
            )
        if not 0.0 <= self.start_s <= 10.0:
            raise ConfigError(f"FlipSpec.start_s must be in [0, 10] s, got {self.start_s!r}")
        landing_posture(height_m=self.landing_height_m)  # a height the legs cannot reach fails here


ReferenceSpec = RampSpec | BoundSpec | PoseSpec | FlipSpec


def _check_finite(spec, names: tuple[str, ...]) -> None:
    for name in names:
        value = getattr(spec, name)
        if not isinstance(value, int | float) or not math.isfinite(value):
            raise ConfigError(f"{type(spec).__name__}.{name} must be a finite number, got {value!r}")


@dataclass(frozen=True)
class EstimatorSettings:
    """The complementary filter of eq. 51 (:class:`rfmpc.estimation.ComplementaryFilter`).

    Attributes:
        velocity_gain: K_v [1/s].
        position_gain: K_p [1/s].
        ground_height_m: height of flat ground [m] (touchdown points are put on it); None trusts
            the kinematics alone (moving or uneven ground).
    """

    velocity_gain: float = 10.0
    position_gain: float = 5.0
    ground_height_m: float | None = 0.0


@dataclass(frozen=True)
class ObserverSettings:
    """The knee momentum observer (eq. 52) and the event-based gait around it.

    Defaults measured on the PyBullet trot (every touchdown seen by the observer).

    Attributes:
        gain_per_s: K_I, the observer bandwidth [1/s].
        threshold_Nm: residual that declares contact [N m].
        earliest_progress: fraction of the scheduled swing before which contact is not accepted.
        late_timeout_s: longest wait for a late touchdown before the schedule decides [s].
        late_depth_m: how far below the foothold a late foot is sent [m].
    """

    gain_per_s: float = 100.0
    threshold_Nm: float = 0.3
    earliest_progress: float = 0.6
    late_timeout_s: float = 0.05
    late_depth_m: float = 0.04


@dataclass(frozen=True)
class StackConfig:
    """Everything :meth:`LocomotionStack.from_config` builds a stack from. Variants by
    ``dataclasses.replace``; :func:`preset` gives one per motion.

    Attributes:
        robot: body and leg geometry, mass and inertia of the MPC's model.
        mpc: the MPC problem (Table II column); its ``rate_hz`` is the MPC rate.
        gait: gait timing and phase offsets.
        reference: what the MPC tracks (:class:`RampSpec`, :class:`BoundSpec`, :class:`PoseSpec`
            or :class:`FlipSpec`).
        foothold_gain: k of eq. 50.
        swing_height_m: apex of the swing-foot arc [m].
        touchdown_depth_m: how far below the foothold the swing curve ends [m].
        swing_gains: eqs. 48-49 gains of the swing servo.
        actuators: joint torque limits.
        leg_mass: leg links for the eq. 47 feed-forward and the observer's knee inertia; None for
            a feedback-only swing servo (then contact detection must be the schedule).
        footholds_in_mpc: give the MPC each landing leg's planned foothold as its lever arm.
        state_source: estimator (the robot's) or ground truth (simulation).
        contact_detection: observer or schedule.
        estimator, observer: their settings.
        servo_dt_s: servo step, the period of :meth:`LocomotionStack.step` [s]; the MPC period
            must be an integer multiple of it.
        qp_solver: the MPC's QP solver (:func:`rfmpc.solvers.make_solver`); the default, the compiled
            dual active-set method, is exact and bit-reproducible.
        damping_kd: joint damping of the safe command sent when a measurement or the computed
            torques are not finite [N m s/rad].
        mpc_variant: RF-MPC (the rotation matrix) or the Euler-angle baseline.
        mpc_time_budget_s: the MPC's :attr:`rfmpc.mpc.ConvexMPC.time_budget_s` [s]: None (no budget,
            for simulation) or, for a real-time loop, the longest an MPC update may take before
            its solution is discarded.
        joint_damping_kd: kd of every command [N m s/rad], about the measured rates it was computed
            from (the drivers apply tau_ff + kd (dq_cmd - dq)). 0 gives pure torque commands. A
            driver that runs faster than the commands arrive, or after a late one, then damps
            the joints' change of speed since the state the command was computed from; where the
            commands arrive every physics step (the environments) it has no effect.
    """

    robot: RobotParams = PANTHER
    mpc: MPCConfig = EXP_TROT_WALK
    gait: GaitParams = WALKING_TROT
    reference: ReferenceSpec = field(default_factory=RampSpec)
    foothold_gain: float = ROBOT_FOOTHOLD_GAIN
    swing_height_m: float = 0.06
    touchdown_depth_m: float = 0.002
    swing_gains: SwingGains = field(default_factory=SwingGains)
    actuators: ActuatorParams = field(default_factory=ActuatorParams)
    leg_mass: LegMassModel | None = field(default_factory=LegMassModel)
    footholds_in_mpc: bool = True
    state_source: StateSource = StateSource.ESTIMATOR
    contact_detection: ContactDetection = ContactDetection.OBSERVER
    estimator: EstimatorSettings = field(default_factory=EstimatorSettings)
    observer: ObserverSettings = field(default_factory=ObserverSettings)
    servo_dt_s: float = 0.001
    qp_solver: str = DEFAULT_SOLVER
    damping_kd: float = 0.5
    mpc_variant: MPCVariant = MPCVariant.RFMPC
    mpc_time_budget_s: float | None = None
    joint_damping_kd: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "state_source", _enum(StateSource, self.state_source, "state_source"))
        object.__setattr__(self, "mpc_variant", _enum(MPCVariant, self.mpc_variant, "mpc_variant"))
        object.__setattr__(
            self, "contact_detection", _enum(ContactDetection, self.contact_detection, "contact_detection")
        )
        if not isinstance(self.reference, RampSpec | PoseSpec | FlipSpec):
            raise ConfigError(
                "StackConfig.reference must be a RampSpec, BoundSpec, PoseSpec or FlipSpec, "
                f"got {self.reference!r}"
            )
        if not (math.isfinite(self.foothold_gain) and self.foothold_gain >= 0.0):
            raise ConfigError(f"StackConfig.foothold_gain must be >= 0, got {self.foothold_gain!r}")
        for name in ("damping_kd", "joint_damping_kd"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ConfigError(f"StackConfig.{name} must be >= 0, got {value!r}")
        budget = self.mpc_time_budget_s
        number = isinstance(budget, int | float) and not isinstance(budget, bool)
        if budget is not None and not (number and budget > 0):
            raise ConfigError(f"StackConfig.mpc_time_budget_s must be None or > 0 [s], got {budget!r}")
        if self.contact_detection is ContactDetection.OBSERVER and self.leg_mass is None:
            raise ConfigError("contact_detection 'observer' needs leg_mass (the knee inertia of eq. 52)")
        self.timing(1.0 / self.mpc.rate_hz)  # the MPC period is a multiple of the servo step
        make_solver(self.qp_solver)  # an unknown solver name fails here

    def timing(self, decision_dt_s: float) -> LoopTiming:
        """Servo step, MPC period and a policy's decision period, checked together."""
        return LoopTiming(self.servo_dt_s, 1.0 / self.mpc.rate_hz, decision_dt_s)


def _enum(kind, value, name: str):
    try:
        return kind(value)
    except ValueError:
        choices = [member.value for member in kind]
        raise ConfigError(f"StackConfig.{name} must be one of {choices}, got {value!r}") from None


BOUND_TIMING = GaitParams("bound", stance_s=0.1, swing_s=0.16, offsets=(0.0, 0.0, 0.5, 0.5))
"""Table II Sim. Bound timing (front pair, then hind pair, flights of 30 ms)."""
RUNNING_TROT_MPC = replace(EXP_TROT_RUN, dt_pred_s=0.03)
"""Table II Exp. TrotRun with the authors' code's T_pred of 0.03 s: with Table II's 0.05 s the
body leans nose-up by 0.2 rad (PyBullet and the SRB plant, measured)."""
MOTIONS = ("pose", "balance", "walking_trot", "running_trot", "bound", "backflip")
GAIN_SETS = ("exp", "sim")

_SRB_PLANT = {
    "leg_mass": None,
    "footholds_in_mpc": False,
    "foothold_gain": PAPER_FOOTHOLD_GAIN,
    "state_source": StateSource.GROUND_TRUTH,
    "contact_detection": ContactDetection.SCHEDULE,
}
"""What the "sim" presets change besides the gains: the paper's SRB plant has no legs, IMU or
joints (the MPC's forces act directly), and the paper's k = 0.5 of eq. 50."""


def preset(motion: str, gains: str = "exp", **overrides) -> StackConfig:
    """The stack for ``motion`` (one of :data:`MOTIONS`) with the Table II column ``gains``.

    ``"exp"``: the jointed robot (the multibody simulation and hardware): the experiment gains,
    estimator and observer, leg-inertia feed-forward, the landing legs' footholds in the MPC and
    k = :data:`rfmpc.foothold.ROBOT_FOOTHOLD_GAIN` of eq. 50. ``"sim"``: the
    paper's single-rigid-body plant with the simulation gains. The bound uses the Sim. Bound gains
    in both (the Exp. Bound gains as published fall in PyBullet); the running trot and the
    backflip have only the Exp. column (the backflip: N = 6, T_pred 0.02 s, gamma 0.8, 200 Hz, with
    the pitch weighted, :data:`rfmpc.config.EXP_BACKFLIP_PITCH`; the estimator trusts the
    kinematics alone, since the front feet stand on the stage). ``overrides`` are :class:`StackConfig` fields.

    Raises:
        ConfigError: unknown motion or gain set, or an invalid override.
    """
    if motion not in MOTIONS or gains not in GAIN_SETS:
        raise ConfigError(
            f"preset needs a motion in {MOTIONS} and gains in {GAIN_SETS}, got {motion!r}, {gains!r}"
        )
    exp = gains == "exp"
    if motion in ("pose", "balance"):
        fields = {"mpc": EXP_POSE if exp else SIM_POSE, "gait": STAND, "reference": PoseSpec()}
        if motion == "balance":  # the board moves: the kinematics alone give the height
            fields["estimator"] = EstimatorSettings(ground_height_m=None)
    elif motion == "walking_trot":
        fields = {
            "mpc": EXP_TROT_WALK if exp else SIM_TROT_WALK,
            "gait": WALKING_TROT,
            "reference": RampSpec(),
        }
    elif motion == "running_trot":
        fields = {
            "mpc": RUNNING_TROT_MPC,
            "gait": RUNNING_TROT,
            "reference": RampSpec(),
            "foothold_gain": RUNNING_TROT_FOOTHOLD_GAIN,
        }
    elif motion == "bound":
        fields = {"mpc": SIM_BOUND, "gait": BOUND_TIMING, "reference": BoundSpec()}
    else:
        fields = {"mpc": EXP_BACKFLIP_PITCH, "gait": STAND, "reference": FlipSpec(),
                  "estimator": EstimatorSettings(ground_height_m=None)}  # fmt: skip
    if not exp:
        fields = {**_SRB_PLANT, **fields}
    try:
        return StackConfig(**{**fields, **overrides})
    except TypeError as error:
        raise ConfigError(f"preset: {error}") from None


# --- the policy's inputs -------------------------------------------------------------------------
@dataclass(frozen=True)
class StackInputs:
    """What a high-level policy sets, through :meth:`LocomotionStack.set_inputs`.

    Attributes:
        stance_s, swing_s: gait stance and swing durations [s]; None keeps the configured gait's.
        phase_shift: (4,) per-leg phase shift, fraction of the period, applied once at the call.
        foothold_offsets_world: (4, 3) added to the eq. 50 footholds [m], {S}.
        command_offset: (vx [m/s], vy [m/s], yaw rate [rad/s]) added to the configured velocity
            command (velocity references only).
        height_offset_m: body-reference height offset [m].
        pitch_offset_rad: body-reference pitch offset about the body y-axis [rad].
        force_residual_world: (4, 3) added to the MPC's stance forces [N], {S} (kept in the friction
            pyramid); None for none.
        swing_residual_world: (4, 3) added to the swing feet's targets [m], {S}; None for none.
        swing_height_m: apex of the swing-foot arc [m], >= 0, taken by each leg at its next lift-off
            (a swing in flight keeps its curve); None keeps the configured one.
        flip_plan_stage_mm: the backflip's plan by stage height [mm] (taken only before the flip
            starts); None keeps the current one.
        flip_force_scale: factor on the backflip plan's forces in the MPC reference.
        landing_height_m: the backflip's landing posture, foot to hip [m]; None keeps it.
    """

    stance_s: float | None = None
    swing_s: float | None = None
    phase_shift: tuple[float, float, float, float] | np.ndarray = (0.0, 0.0, 0.0, 0.0)
    foothold_offsets_world: np.ndarray | None = None
    command_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    height_offset_m: float = 0.0
    pitch_offset_rad: float = 0.0
    force_residual_world: np.ndarray | None = None
    swing_residual_world: np.ndarray | None = None
    swing_height_m: float | None = None
    flip_plan_stage_mm: float | None = None
    flip_force_scale: float = 1.0
    landing_height_m: float | None = None


# --- the stack -----------------------------------------------------------------------------------
_FLOAT64 = np.dtype(np.float64)


def _float_array(value, shape: tuple[int, ...]) -> bool:
    return type(value) is np.ndarray and value.dtype is _FLOAT64 and value.shape == shape


def _fusable(m: Measurement) -> bool:
    """Whether the compiled servo step can take ``m``: every field it reads a float64 array of its
    documented shape (anything else takes the general step, which checks it)."""
    return (
        type(m.t_s) is float
        and _float_array(m.q, (N_JOINTS,))
        and _float_array(m.dq, (N_JOINTS,))
        and (m.tau is None or _float_array(m.tau, (N_JOINTS,)))
        and _float_array(m.imu_quaternion_wxyz, (4,))
        and _float_array(m.imu_gyro_body, (3,))
        and _float_array(m.imu_specific_force_body, (3,))
    )


class LocomotionStack:
    """Estimator, contact detection, gait, reference, RF-MPC and leg control (paper Fig. 8).

    Build it with :meth:`from_config`, start every run with :meth:`reset`, then call :meth:`step`
    every servo step (``config.servo_dt_s``). Nothing in :meth:`step` raises: a measurement or a
    computed torque that is not finite gives the damping command (:meth:`JointCommand.damping`),
    and a failed QP keeps the MPC's documented fallback (:class:`rfmpc.mpc.MPCResult`).
    """

    def __init__(self, config: StackConfig) -> None:
        self.config = config
        self._legs = None if config.leg_mass is None else tuple(
            leg_inertia(leg, config.robot, config.leg_mass) for leg in range(4)
        )  # fmt: skip
        self._safe = JointCommand.damping(config.damping_kd)
        kd = config.joint_damping_kd
        self._command_kd = np.full(N_JOINTS, kd) if kd > 0.0 else None
        self._estimating = config.state_source is StateSource.ESTIMATOR
        self.reset()

    @classmethod
    def from_config(cls, config: StackConfig) -> LocomotionStack:
        """The stack of ``config``, at rest (call :meth:`reset` with the first measurement)."""
        return cls(config)

    # --- run -------------------------------------------------------------------------------------
    def reset(self, measurement: Measurement | None = None) -> None:
        """Start over at ``measurement.t_s`` (0 without one): a fresh gait, reference, MPC (its
        solver warm start dropped), observer and estimator.

        The estimator starts from ``measurement.ground_truth`` if given, else at rest, oriented as
        the IMU says, its CoM above the feet at the height the leg kinematics give (the feet on the
        estimator's ground, or on the pose reference's where the estimator assumes none).

        Raises:
            ShapeError: ``measurement`` has a malformed or non-finite field, or neither an IMU
                orientation nor a ground truth to start from.
        """
        if measurement is not None:
            measurement.validate()
            if measurement.ground_truth is None and measurement.imu_quaternion_wxyz is None:
                raise ShapeError("reset needs a measurement with the IMU orientation or the ground truth")
        config = self.config
        t0 = 0.0 if measurement is None else float(measurement.t_s)
        self._gait = GaitSchedule(config.gait, t0)
        self._timing = (config.gait.stance_s, config.gait.swing_s)
        self._ramp, base = self._reference_source(t0)
        self._reference = BodyOffsetReference(base)
        mpc = (RFMPC if config.mpc_variant is MPCVariant.RFMPC else EAMPC)(
            config.mpc, config.robot, solver=config.qp_solver
        )
        mpc.time_budget_s = config.mpc_time_budget_s
        if isinstance(config.reference, FlipSpec):
            self.controller = self._flip_controller(mpc, measurement, t0)
        else:
            plan = self._gait
            if config.contact_detection is ContactDetection.OBSERVER and not config.gait.always_stance:
                obs = config.observer
                plan = EventBasedGait(self._gait, self._observer(), obs.threshold_Nm, obs.earliest_progress,
                                      obs.late_timeout_s, obs.late_depth_m)  # fmt: skip
            self.controller = LocomotionController(
                mpc, plan, self._reference, config.robot, config.foothold_gain, config.swing_height_m,
                config.actuators, config.swing_gains, self._legs, config.touchdown_depth_m,
                config.footholds_in_mpc,
            )  # fmt: skip
        est = config.estimator
        self._estimator = ComplementaryFilter(
            config.robot, config.servo_dt_s, est.velocity_gain, est.position_gain, est.ground_height_m
        )
        self._fused = (
            FusedServoStep(self.controller, self._estimator)
            if self._estimating and FusedServoStep.applies(self.controller, self._estimator)
            else None
        )
        self.body: BodyState | None = None
        """The base state the controller saw at the latest step (estimate or ground truth)."""
        if measurement is not None:
            self.body = measurement.ground_truth or self._initial_state(measurement)
            body = self.body
            self._estimator.reset(body.p_com_world, body.v_com_world, body.R_world_from_body, measurement.q)

    def _observer(self) -> KneeMomentumObserver:
        """A fresh knee momentum observer (eq. 52) of the configured legs."""
        config = self.config
        return KneeMomentumObserver(
            config.leg_mass.knee_inertia(config.robot), config.observer.gain_per_s, config.servo_dt_s
        )

    def _flip_controller(self, mpc, measurement: Measurement | None, t0: float) -> BackflipController:
        """The backflip's controller: it holds the measured joint angles (the plan's start posture
        without a measurement) until ``FlipSpec.start_s``."""
        config, spec = self.config, self.config.reference
        plan = self._reference.base.plan
        hold_q = start_posture(plan, robot=config.robot)[1] if measurement is None else measurement.q
        observer = self._observer() if config.contact_detection is ContactDetection.OBSERVER else None
        return BackflipController(
            plan, mpc, hold_q, t0 + spec.start_s, self._reference,
            landing_posture(config.robot, spec.landing_height_m), leg_inertia=self._legs,
            actuators=config.actuators, robot=config.robot, observer=observer,
            observer_threshold_Nm=config.observer.threshold_Nm,
        )  # fmt: skip

    def _initial_state(self, m: Measurement) -> BodyState:
        """At rest, oriented as the IMU says, the CoM above the mean foot at the kinematics' height
        (for the backflip: placed by the hind feet, which stand on the ground where the plan has
        them)."""
        rotation = rotation_from_quaternion(m.imu_quaternion_wxyz)
        feet = feet_position_body(m.q, self.config.robot) @ rotation.T
        if isinstance(self.config.reference, FlipSpec):
            hind = np.array([self._reference.base.plan.hind_foot[0], 0.0, self.config.robot.foot_radius_m])
            return BodyState(hind - feet[2:].mean(axis=0), np.zeros(3), rotation, np.zeros(3))
        ground = self.config.estimator.ground_height_m
        if ground is None:
            reference = self.config.reference
            ground = reference.ground_height_m if isinstance(reference, PoseSpec) else 0.0
        p = np.array([0.0, 0.0, ground + self.config.robot.foot_radius_m - feet[:, 2].mean()])
        return BodyState(p, np.zeros(3), rotation, np.zeros(3))

    def _reference_source(self, t0: float):
        """(velocity ramp or None, the reference source) of ``config.reference``."""
        config, spec = self.config, self.config.reference
        if isinstance(spec, FlipSpec):
            return None, BackflipReference(interpolated_plan(spec.plan_stage_mm))
        if isinstance(spec, BoundSpec):
            timing = config.gait
            plan = BoundingPlan.from_timing(timing.stance_s, timing.swing_s, config.robot)
            source = BoundingReference(plan, config.robot, spec.command, spec.accel_mps2, t0,
                                       spec.startup_periods * timing.period_s)  # fmt: skip
            return source.ramp, source
        if isinstance(spec, RampSpec):
            ramp = VelocityRampReference(config.robot, spec.command, t0_s=t0, accel_mps2=spec.accel_mps2)
            return ramp, RampReference(ramp)
        return None, PoseReference(spec.p_com_world(config.robot), spec.R_world_from_body, config.robot)

    def step(self, measurement: Measurement) -> JointCommand:
        """One servo step: estimation, contact detection, the MPC when due, leg control.

        Returns the joint command for the robot at ``measurement.t_s``: the stance torques of the
        MPC forces (-J^T R^T u) and the swing servo's (eqs. 47-49) as feed-forward torques (kp = 0,
        kd = ``joint_damping_kd``, 0 by default), or the damping command if a field the step reads
        is missing, not an array of its documented shape or not finite, or the result is not finite.
        """
        m = measurement
        if self._fused is not None and _fusable(m):
            fused = self._fused.step(m.t_s, m.q, m.dq, m.tau, m.imu_quaternion_wxyz, m.imu_gyro_body,
                                     m.imu_specific_force_body)  # fmt: skip
            if fused is None:
                return self._safe
            torques, self.body = fused
            if torques is None:
                return self._safe
            return JointCommand.torque(torques, m.q, m.dq, self._command_kd)
        if not self._finite(m):
            return self._safe
        t = m.t_s
        if self._estimating:
            imu = ImuReading(rotation_from_quaternion(m.imu_quaternion_wxyz), m.imu_gyro_body,
                             m.imu_specific_force_body)  # fmt: skip
            body = self._estimator.update(imu, m.q, m.dq, self.controller.in_stance(t))
        else:
            body = m.ground_truth
        self.body = body
        torques = self.controller.joint_torques(t, body, m.q, m.dq, m.tau)
        if not math.isfinite(sum(torques.tolist())):
            return self._safe
        return JointCommand.torque(torques, m.q, m.dq, self._command_kd)

    def _finite(self, m: Measurement) -> bool:
        """Whether everything :meth:`step` reads from ``m`` is present, an array of its documented
        shape and finite (by sums of Python floats: numpy's per-call cost would be most of this
        check's)."""
        arrays = [(m.q, (N_JOINTS,)), (m.dq, (N_JOINTS,))]
        if m.tau is not None:
            arrays.append((m.tau, (N_JOINTS,)))
        if self._estimating:
            imu = m.imu_quaternion_wxyz, m.imu_gyro_body, m.imu_specific_force_body
            arrays += zip(imu, ((4,), (3,), (3,)))
        else:
            body = m.ground_truth
            if body is None:
                return False
            arrays += ((body.p_com_world, (3,)), (body.v_com_world, (3,)), (body.omega_body, (3,)),
                       (body.R_world_from_body, (3, 3)))  # fmt: skip
        if not all(type(a) is np.ndarray and a.shape == shape for a, shape in arrays):
            return False
        if not isinstance(m.t_s, (float, int)):
            return False
        total = float(m.t_s)
        for a, _ in arrays:
            total += sum(a.ravel().tolist())
        return math.isfinite(total)

    def update(self, t_s: float, body: BodyState, p_feet_world: np.ndarray) -> LocomotionCommand:
        """One MPC tick for a plant that takes forces, not joint torques (the SRB plant): the body
        state and the feet (4, 3) in {S} in; forces and swing-foot targets out."""
        self.body = body
        command = self.controller.update(t_s, body, p_feet_world)
        force_residual = getattr(self.controller, "force_residual_world", None)
        swing_residual = getattr(self.controller, "swing_residual_world", None)
        if force_residual is None and swing_residual is None:
            return command
        forces = self.controller.applied_forces(command.mpc.forces_world)
        feet = (
            command.swing_feet_world if swing_residual is None else command.swing_feet_world + swing_residual
        )
        return LocomotionCommand(replace(command.mpc, forces_world=forces), feet, command.reference)

    def _retime_bound_reference(self) -> None:
        """Keep the bound's reference cycle (pitch, height, pair forces) on the retimed gait: its
        plan for the new durations, from the front-left leg's stance start."""
        bound = self._reference.base
        if isinstance(bound, BoundingReference):
            params = self._gait.params
            plan = BoundingPlan.from_timing(params.stance_s, params.swing_s, self.config.robot)
            bound.retime(plan, self._gait.t0_s + params.offsets[0] * params.period_s)

    def in_stance(self, t_s) -> np.ndarray:
        """(4,) bool (or (n, 4) for n times): the legs in stance at ``t_s``."""
        return self.controller.in_stance(t_s)

    # --- the policy's inputs -----------------------------------------------------------------------
    def set_inputs(self, inputs: StackInputs, t_s: float) -> None:
        """Apply a policy's inputs from ``t_s`` [s] on (see :class:`StackInputs`).

        Gait timing and phase shifts wait for the end of the gait's start-up stance (every leg
        lifted off once): before that the waiting legs have no phase a retiming could keep; always-
        stance gaits ignore them. A bound's swing is at least its stance (its flight phases last
        (T_sw - T_st) / 2): a longer stance lengthens the swing to it. A command offset on a pose
        reference is ignored. The backflip takes only the body offsets and the flip's fields (a plan
        change only before it starts).

        Raises:
            ConfigError: a duration that is not positive and finite, or a swing height that is not
                finite and >= 0.
        """
        swing_height = self.config.swing_height_m if inputs.swing_height_m is None else inputs.swing_height_m
        number = isinstance(swing_height, (int, float, np.floating, np.integer))
        if isinstance(swing_height, bool) or not number:
            raise ConfigError(f"swing_height_m must be a number or None, got {inputs.swing_height_m!r}")
        if not (math.isfinite(swing_height) and swing_height >= 0.0):
            raise ConfigError(f"swing_height_m must be finite and >= 0, got {inputs.swing_height_m!r}")
        self._reference.height_m = float(inputs.height_offset_m)
        self._reference.pitch_rad = float(inputs.pitch_offset_rad)
        if isinstance(self.controller, BackflipController):
            self._set_flip_inputs(inputs, t_s)
            return
        base = self.config.gait
        if not base.always_stance and t_s >= self._gait.startup_end_s:
            timing = (
                base.stance_s if inputs.stance_s is None else float(inputs.stance_s),
                base.swing_s if inputs.swing_s is None else float(inputs.swing_s),
            )
            if isinstance(self._reference.base, BoundingReference):  # a bound's flight is never < 0
                timing = (timing[0], max(timing[1], timing[0]))
            shift = np.asarray(inputs.phase_shift, dtype=float)
            shifted = bool(shift.any())
            if timing != self._timing or shifted:
                params = GaitParams(base.name, timing[0], timing[1], base.offsets)
                self._gait = self._gait.retimed(params, t_s, shift if shifted else None)
                self._retime_bound_reference()
                if isinstance(self.controller.gait, EventBasedGait):
                    self.controller.gait.schedule = self._gait
                else:
                    self.controller.gait = self._gait
                self._timing = timing
        offsets = inputs.foothold_offsets_world
        self.controller.foothold_offsets_world = np.zeros((4, 3)) if offsets is None else offsets
        self.controller.force_residual_world = inputs.force_residual_world
        self.controller.swing_residual_world = inputs.swing_residual_world
        self.controller.swing_height_m = float(swing_height)
        if self._ramp is not None:
            spec = self.config.reference
            dvx, dvy, dyaw = inputs.command_offset
            self._ramp.command = PlanarCommand(
                spec.vx_mps + dvx, spec.vy_mps + dvy, spec.yaw_rate_radps + dyaw
            )

    def _set_flip_inputs(self, inputs: StackInputs, t_s: float) -> None:
        """The backflip's inputs: another plan before the flip starts, the force scale, the
        landing posture."""
        flip = self.controller
        stage = inputs.flip_plan_stage_mm
        if stage is not None and t_s < flip.start_s and abs(stage - 1e3 * flip.plan.stage_m) > 1e-6:
            plan = interpolated_plan(float(stage))
            self._reference.base = BackflipReference(plan)
            flip.replan(plan, self._reference)
        self._reference.base.force_scale = float(inputs.flip_force_scale)
        if inputs.landing_height_m is not None:
            flip.landing_q = landing_posture(self.config.robot, float(inputs.landing_height_m))

    # --- what callers read -------------------------------------------------------------------------
    @property
    def gait(self) -> GaitSchedule:
        """The current (possibly retimed) gait schedule."""
        return self._gait

    @property
    def velocity_command(self) -> PlanarCommand | None:
        """The velocity command the reference ramps to now (configured plus the policy's offset);
        None for a pose reference."""
        return None if self._ramp is None else self._ramp.command

    @property
    def body_offsets(self) -> tuple[float, float]:
        """The body-reference offsets now: height [m] and pitch [rad]."""
        return self._reference.height_m, self._reference.pitch_rad

    @property
    def last_command(self) -> LocomotionCommand | None:
        """The latest MPC tick's command (None before the first)."""
        return self.controller.last_command

    @property
    def reference_now(self) -> HorizonReference | None:
        """The horizon reference of the latest MPC tick (index 0: then)."""
        command = self.controller.last_command
        return None if command is None else command.reference
