"""The safety supervisor: what may go to the motors, decided every tick.

The same :class:`SafetySupervisor` stands between the controller and the wire on the robot and in
simulation. Its rules:

* **Damping by default.** :meth:`SafetySupervisor.command` starts every tick from the damping
  command (mode DAMP: kp = 0, tau_ff = 0, kd = ``kd_safe``); only a validated command of the
  controller, while armed and fault-free, replaces it.
* **Latched faults.** A fault (:class:`Fault`) holds damping until :meth:`clear_faults`, an
  explicit act that succeeds only once the fault's cause is gone, and then :meth:`arm`, which
  ramps the joints from where they are to the stand over ``ramp_s`` before the controller's
  commands pass again. A fault during the ramp latches as any other.
* **The measurement's checks** (:meth:`observe`, on every accepted STATE frame): the robot's own
  fault bits, the IMU (quaternion norm, rate and specific force within their limits, and not frozen
  while the joints move), encoder jumps, joint speed, joint range, motor temperature, battery
  voltage and body tilt.
* **Watchdogs** (:meth:`tick`, every control tick): a state older than ``state_timeout_s`` and an
  e-stop heartbeat older than ``heartbeat_timeout_s`` are faults while armed; a pressed e-stop is
  one at once (:meth:`press_estop`), and releasing it alone resumes nothing.
* **The MPC** (:meth:`mpc_update`, on every new MPC result): more than ``mpc_failures_max``
  unsolved updates in a row (failed, infeasible, capped, ill-conditioned, or late: found after
  ``mpc_budget_s``) are a fault; until then the MPC's own fallback holds the last good forces.
* **The command gate** (:meth:`command`): a non-finite value, a negative or excessive gain, or a
  torque beyond twice ``tau_max`` is a fault; a torque between one and two ``tau_max`` is clipped
  and a position target beyond the joint range is moved into it, each counted.

Times are the caller's monotonic clock [s]; joints (12,) in the order FL, FR, HL, HR, each (abad,
hip, knee).
"""

from __future__ import annotations

import enum
import math
from collections import Counter
from dataclasses import dataclass, fields

import numpy as np

from deploy.protocol import MODE_ACTIVE, MODE_DAMP, StateFrame
from rfmpc.robot import JOINT_LIMITS_RAD
from rfmpc.stack import JointCommand

N_JOINTS = 12
_LEG_JOINTS = ("abad", "hip", "knee")
JOINT_MIN_RAD = tuple(float(JOINT_LIMITS_RAD[name][0]) for _ in range(4) for name in _LEG_JOINTS)
JOINT_MAX_RAD = tuple(float(JOINT_LIMITS_RAD[name][1]) for _ in range(4) for name in _LEG_JOINTS)


class Fault(enum.IntFlag):
    """The latched faults, one bit each."""

    STATE_STALE = enum.auto()
    ROBOT = enum.auto()
    IMU_INVALID = enum.auto()
    IMU_FROZEN = enum.auto()
    ENCODER_JUMP = enum.auto()
    JOINT_SPEED = enum.auto()
    JOINT_RANGE = enum.auto()
    OVER_TEMPERATURE = enum.auto()
    BATTERY = enum.auto()
    TILT = enum.auto()
    ESTOP = enum.auto()
    HEARTBEAT = enum.auto()
    COMMAND = enum.auto()
    CONTROLLER = enum.auto()
    LOOP_STALL = enum.auto()
    LATENCY = enum.auto()
    SOLVER = enum.auto()


class Mode(enum.Enum):
    """The supervisor's mode: damping, ramping to the stand, or passing the controller's commands."""

    DISARMED = "disarmed"
    RAMPING = "ramping"
    ACTIVE = "active"


class SafetyConfigError(ValueError):
    """A safety configuration that does not validate; nothing arms with it."""


@dataclass(frozen=True)
class SafetyConfig:
    """Every limit of the supervisor, validated when made (and by :meth:`from_mapping`).

    Attributes:
        control_period_s: the controller's tick T_c [s].
        bridge_period_s: the robot's state period T_b [s].
        robot_tick_s: the period of the robot's tick counter (``robot_tick``) [s]: the encoder-jump
            and frozen-IMU checks time successive states by it, not by their arrival, which a
            network or a busy computer bunches.
        state_timeout_s: W_state, the oldest state the controller may act on [s] (3 T_b).
        heartbeat_timeout_s: the e-stop source's heartbeat timeout [s].
        loop_stall_s: a control period longer than this is a stalled controller (its plan is stale;
            a paused process, A2) [s]. Periods on this project's 2-core VM reach 5-9 ms.
        latency_max_s: the longest round trip from sending a CMD frame to receiving the STATE frame
            that acknowledges it (``ack_cmd_seq``) [s]: the robot's command watchdog W_cmd.
        mpc_budget_s: the longest an MPC update may take in a free-running loop [s]: a solution
            found later is discarded (:attr:`rfmpc.mpc.ConvexMPC.time_budget_s`), as its tick's
            deadline has passed. T_c minus the rest of the tick (about 0.5 ms).
        step_deadline_s: in a free-running loop, a tick's deadline after its time on the loop's
            grid [s]: a stack step still running then has the last command sent in its place
            (:mod:`deploy.runtime`; its own command is then discarded). At least
            ``mpc_budget_s``, below T_b.
        mpc_failures_max: unsolved MPC updates in a row that the MPC's fallback (the last good
            forces on the legs now in stance) may cover; one more is a fault. 3 at 250 Hz is
            12 ms, half the trot's 6-step horizon.
        ramp_s: the ramp to the stand after arming [s], >= 1.
        kd_safe: the damping command's joint damping [N m s/rad].
        stand_kp, stand_kd: the ramp's joint gains [N m/rad], [N m s/rad].
        q_min_rad, q_max_rad: (12,) joint ranges [rad]; measured angles beyond them by more than
            ``q_margin_rad`` are a fault (and refuse arming), commanded targets are moved into them.
        q_margin_rad: slack on the measured joint range [rad].
        dq_max_radps: joint speed limit [rad/s] (measured peak in a clean 0.8 m/s PyBullet trot:
            30 rad/s, in the swing legs).
        jump_margin_rad: an encoder step beyond dq_max * dt + this is a jump [rad].
        tau_max_nm: joint torque limit [N m]; commands beyond it are clipped, beyond twice it a fault.
        kp_max, kd_max: the largest gains a command may carry [N m/rad], [N m s/rad].
        tilt_max_rad: the largest angle of the body's z axis from the vertical [rad].
        gyro_max_radps: IMU rate limit [rad/s] (bounding peaks at 4.5 rad/s on PyBullet).
        acc_max_mps2: IMU specific-force limit, below its saturation [m/s^2].
        quat_norm_tolerance: allowed | |q| - 1 | of the IMU quaternion.
        imu_freeze_s: an IMU sample repeated this long while a joint moves faster than
            ``imu_freeze_motion_radps`` is a frozen IMU [s].
        imu_freeze_motion_radps: see ``imu_freeze_s``.
        temp_warn_c, temp_crit_c: above the first no arming, above the second a fault [deg C].
        vbus_low_v, vbus_crit_v: below the first no arming, below the second a fault [V].
    """

    control_period_s: float = 0.004
    bridge_period_s: float = 0.002
    robot_tick_s: float = 0.001
    state_timeout_s: float = 0.006
    heartbeat_timeout_s: float = 0.2
    loop_stall_s: float = 0.02
    latency_max_s: float = 0.012
    mpc_budget_s: float = 0.0015
    step_deadline_s: float = 0.0018
    mpc_failures_max: int = 3
    ramp_s: float = 1.0
    kd_safe: float = 0.5
    stand_kp: float = 20.0
    stand_kd: float = 0.5
    q_min_rad: tuple[float, ...] = JOINT_MIN_RAD
    q_max_rad: tuple[float, ...] = JOINT_MAX_RAD
    q_margin_rad: float = 0.05
    dq_max_radps: float = 40.0
    jump_margin_rad: float = 0.05
    tau_max_nm: float = 12.0
    kp_max: float = 100.0
    kd_max: float = 10.0
    tilt_max_rad: float = 1.0
    gyro_max_radps: float = 10.0
    acc_max_mps2: float = 150.0
    quat_norm_tolerance: float = 0.05
    imu_freeze_s: float = 0.01
    imu_freeze_motion_radps: float = 0.5
    temp_warn_c: float = 70.0
    temp_crit_c: float = 85.0
    vbus_low_v: float = 21.0
    vbus_crit_v: float = 19.5

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("q_min_rad", "q_max_rad"):
                array = np.asarray(value, dtype=float) if _numbers(value) else None
                if array is None or array.shape != (N_JOINTS,) or not np.isfinite(array).all():
                    raise SafetyConfigError(f"SafetyConfig.{f.name} must be 12 finite angles, got {value!r}")
                object.__setattr__(self, f.name, tuple(float(x) for x in array))
            elif isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise SafetyConfigError(f"SafetyConfig.{f.name} must be a finite number, got {value!r}")
        signed = ("q_min_rad", "q_max_rad", "temp_warn_c", "temp_crit_c", "q_margin_rad", "kd_safe")
        for name in (f.name for f in fields(self) if f.name not in signed):
            if getattr(self, name) <= 0.0:
                raise SafetyConfigError(f"SafetyConfig.{name} must be > 0, got {getattr(self, name)!r}")
        rules = (
            (self.kd_safe >= 0.0, "kd_safe must be >= 0"),
            (self.q_margin_rad >= 0.0, "q_margin_rad must be >= 0"),
            (all(lo < hi for lo, hi in zip(self.q_min_rad, self.q_max_rad)), "q_min_rad must be < q_max_rad"),
            (self.ramp_s >= 1.0, "ramp_s must be >= 1 s"),
            (self.temp_warn_c < self.temp_crit_c, "temp_warn_c must be below temp_crit_c"),
            (self.vbus_crit_v < self.vbus_low_v, "vbus_crit_v must be below vbus_low_v"),
            (max(self.kd_safe, self.stand_kd) <= self.kd_max, "kd_safe and stand_kd must be <= kd_max"),
            (self.stand_kp <= self.kp_max, "stand_kp must be <= kp_max"),
            (self.tilt_max_rad <= math.pi, "tilt_max_rad must be <= pi"),
            (self.state_timeout_s >= self.bridge_period_s, "state_timeout_s must be >= bridge_period_s"),
            (self.loop_stall_s >= self.control_period_s, "loop_stall_s must be >= control_period_s"),
            (self.mpc_budget_s <= self.control_period_s, "mpc_budget_s must be <= control_period_s"),
            (self.mpc_budget_s <= self.step_deadline_s, "step_deadline_s must be >= mpc_budget_s"),
            (self.step_deadline_s < self.bridge_period_s, "step_deadline_s must be < bridge_period_s"),
            (float(self.mpc_failures_max).is_integer(), "mpc_failures_max must be a whole number"),
        )  # fmt: skip
        for holds, message in rules:
            if not holds:
                raise SafetyConfigError(f"SafetyConfig: {message}")

    @classmethod
    def from_mapping(cls, mapping: dict) -> SafetyConfig:
        """A config from a mapping (a loaded JSON or TOML file): every key a field, the others
        their defaults.

        Raises:
            SafetyConfigError: an unknown key, or a value that does not validate.
        """
        if not isinstance(mapping, dict):
            raise SafetyConfigError(f"a safety config must be a mapping, got {type(mapping).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(mapping) - known)
        if unknown:
            raise SafetyConfigError(f"unknown safety config keys {unknown}; known: {sorted(known)}")
        return cls(**mapping)


LOOPBACK_SIM_LIMITS = {
    "state_timeout_s": 0.1,
    "latency_max_s": 0.2,
    "loop_stall_s": 0.1,
    "mpc_failures_max": 25,
}
"""The limits for a simulated robot on the controller's own machine (``deploy run --safety
loopback-sim``, with ``sim-robot --watchdog-ms 100``), set from the stalls measured on a shared
2-core VM with both ends in Python (docs/deploy.md): a state 100 ms old, a 200 ms round trip, a
100 ms loop period, and held frames and MPC fallbacks of up to 25 MPC periods (100 ms at 250 Hz).
Far too loose for a robot: ``deploy run`` takes them only for a robot on a loopback address."""


def _numbers(value) -> bool:
    try:
        np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return True


class SafetySupervisor:
    """Decides each tick's motor command (see the module docstring).

    Args:
        config: the limits.
        stand_q: (12,) the stand's joint angles [rad], the ramp's end (within the joint range).

    Attributes:
        mode: :class:`Mode`.
        faults: the latched :class:`Fault` bits.
        counters: ``clipped_torque``, ``clamped_target``, ``mpc_unsolved``, ``damping`` (ticks that
            sent damping), ``ramp``, ``active`` and one per fault kind raised (``fault_<name>``).
        refusal: why the last :meth:`arm` or :meth:`clear_faults` refused (empty when it did not).
        peaks: the largest ``state_age_s`` (at a watchdog check), ``loop_period_s`` and
            ``round_trip_s`` that passed their limits while armed [s]: how close a run came to
            ``state_timeout_s``, ``loop_stall_s`` and ``latency_max_s`` (run with loose limits,
            what a machine's jitter needs).

    Raises:
        SafetyConfigError: ``stand_q`` is not 12 finite angles within the joint range.
    """

    def __init__(self, config: SafetyConfig, stand_q: np.ndarray) -> None:
        self.config = config
        stand = np.asarray(stand_q, dtype=float) if _numbers(stand_q) else None
        self._q_min, self._q_max = np.array(config.q_min_rad), np.array(config.q_max_rad)
        if stand is None or stand.shape != (N_JOINTS,) or not np.isfinite(stand).all():
            raise SafetyConfigError(f"stand_q must be 12 finite angles, got {stand_q!r}")
        if ((stand < self._q_min) | (stand > self._q_max)).any():
            raise SafetyConfigError("stand_q must lie within the joint range")
        self.stand_q = stand
        self.mode = Mode.DISARMED
        self.faults = Fault(0)
        self.counters: Counter[str] = Counter()
        self.refusal = ""
        self.peaks = {"state_age_s": 0.0, "loop_period_s": 0.0, "round_trip_s": 0.0}
        self._state: StateFrame | None = None
        self._state_t: float | None = None
        self._imu_frozen_s = 0.0  # how long the IMU has repeated its sample while joints move [s]
        self._gate_low = np.array([[0.0], [0.0], [-2.0 * config.tau_max_nm]])  # kp, kd, tau_ff
        self._gate_high = np.array([[config.kp_max], [config.kd_max], [2.0 * config.tau_max_nm]])
        self._q_low = [lo - config.q_margin_rad for lo in config.q_min_rad]
        self._q_high = [hi + config.q_margin_rad for hi in config.q_max_rad]
        self._previous_q: list[float] = []
        self._previous_imu: list[float] = []
        self._mpc_failures = 0  # unsolved MPC updates in a row
        self._heartbeat_t: float | None = None
        self._estop_pressed = False
        self._ramp_start_t = 0.0
        self._ramp_from = stand.copy()
        self._damping = JointCommand.damping(config.kd_safe)

    # --- faults -----------------------------------------------------------------------------------
    def _raise(self, fault: Fault) -> None:
        if not fault & self.faults:
            self.counters[f"fault_{fault.name.lower()}"] += 1
        self.faults |= fault
        if self.mode is not Mode.DISARMED:
            self.mode = Mode.DISARMED

    def _state_faults(self, t_s: float, state: StateFrame, previous: StateFrame | None) -> Fault:
        """The faults ``state`` shows on its own and against the previous state (at ``self._state_t``).

        On Python floats: this runs on every received frame, and numpy's per-call cost on 12-element
        arrays would be most of it. A sum is not finite exactly when an entry is not (or when
        finite entries overflow, which only values far beyond every limit do)."""
        c, found = self.config, Fault(0)
        if state.fault_bits:
            found |= Fault.ROBOT
        quat, gyro, acc = (
            np.asarray(a, dtype=float).tolist() for a in (state.quat_wxyz, state.gyro, state.acc)
        )
        imu = quat + gyro + acc
        w, x, y, z = quat
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        if not (
            math.isfinite(sum(imu)) and abs(norm - 1.0) <= c.quat_norm_tolerance
            and max(map(abs, gyro)) <= c.gyro_max_radps and max(map(abs, acc)) <= c.acc_max_mps2
        ):  # fmt: skip
            found |= Fault.IMU_INVALID
        q, dq = np.asarray(state.q, dtype=float).tolist(), np.asarray(state.dq, dtype=float).tolist()
        if not math.isfinite(sum(q) + sum(dq)) or max(map(abs, dq)) > c.dq_max_radps:
            found |= Fault.JOINT_SPEED
        if not all(lo <= a <= hi for a, lo, hi in zip(q, self._q_low, self._q_high, strict=True)):
            found |= Fault.JOINT_RANGE
        if previous is not None:
            dt = ((state.robot_tick - previous.robot_tick) % (1 << 32)) * c.robot_tick_s
            step = c.dq_max_radps * dt + c.jump_margin_rad
            if not all(abs(a - b) <= step for a, b in zip(q, self._previous_q, strict=True)):
                found |= Fault.ENCODER_JUMP
            if imu == self._previous_imu and max(map(abs, dq)) > c.imu_freeze_motion_radps:
                self._imu_frozen_s += dt
                if self._imu_frozen_s >= c.imu_freeze_s - 1e-9:
                    found |= Fault.IMU_FROZEN
            else:
                self._imu_frozen_s = 0.0
        self._previous_q, self._previous_imu = q, imu
        temp = np.asarray(state.temp, dtype=float).tolist()
        if not math.isfinite(sum(temp)) or max(temp) > c.temp_crit_c:
            found |= Fault.OVER_TEMPERATURE
        if not math.isfinite(state.vbus) or state.vbus < c.vbus_crit_v:
            found |= Fault.BATTERY
        if not Fault.IMU_INVALID & found:
            cos_tilt = 1.0 - 2.0 * (x * x + y * y) / (
                norm * norm
            )  # R[2, 2]: the body z axis against the vertical
            if cos_tilt < math.cos(c.tilt_max_rad):
                found |= Fault.TILT
        return found

    def observe(self, t_s: float, state: StateFrame) -> Fault:
        """Check an accepted STATE frame received at ``t_s``; latch and return the faults it shows.

        While disarmed, only the faults that would make arming unsafe latch (the robot's fault
        bits, an invalid or frozen IMU, encoder jumps, over-temperature, a critical battery); the
        joint range, speed and tilt refuse arming instead (:meth:`arm`)."""
        found = self._state_faults(t_s, state, self._state)
        self._state, self._state_t = state, t_s
        if self.mode is Mode.DISARMED:
            found &= ~(Fault.JOINT_RANGE | Fault.JOINT_SPEED | Fault.TILT)
        if found:
            self._raise(found)
        return found

    def heartbeat(self, t_s: float) -> None:
        """The e-stop source is alive at ``t_s`` (and its button released)."""
        self._heartbeat_t = t_s

    def press_estop(self) -> None:
        """The e-stop: damping now, latched; releasing it (:meth:`release_estop`) resumes nothing."""
        self._estop_pressed = True
        self._raise(Fault.ESTOP)

    def release_estop(self) -> None:
        """The e-stop button released: :meth:`clear_faults` and :meth:`arm` may then follow."""
        self._estop_pressed = False

    def controller_failed(self) -> None:
        """The controller's tick raised or gave no command: damping, latched."""
        self._raise(Fault.CONTROLLER)

    def loop_period(self, period_s: float) -> None:
        """The controller's loop took ``period_s`` [s] since its last tick: beyond ``loop_stall_s``
        its plan is stale (a paused or starved process): damping, latched."""
        if period_s > self.config.loop_stall_s:
            self._raise(Fault.LOOP_STALL)
        self._peak("loop_period_s", period_s)

    def round_trip(self, rtt_s: float) -> None:
        """A STATE frame acknowledged a CMD frame sent ``rtt_s`` [s] before it arrived: beyond
        ``latency_max_s``, while not disarmed, the robot acts on commands too old: damping, latched."""
        if rtt_s > self.config.latency_max_s and self.mode is not Mode.DISARMED:
            self._raise(Fault.LATENCY)
        self._peak("round_trip_s", rtt_s)

    def mpc_update(self, solved: bool) -> None:
        """A new MPC result, ``solved`` or not: more than ``mpc_failures_max`` unsolved in a row,
        while not disarmed, is a fault: damping, latched. Counted as ``mpc_unsolved``."""
        if solved:
            self._mpc_failures = 0
            return
        self._mpc_failures += 1
        self.counters["mpc_unsolved"] += 1
        if self._mpc_failures > self.config.mpc_failures_max and self.mode is not Mode.DISARMED:
            self._raise(Fault.SOLVER)

    def peaks_ms(self) -> dict[str, float]:
        """:attr:`peaks` in milliseconds, named without the unit (``state_age``, ...), for reports."""
        return {name.removesuffix("_s"): 1e3 * value for name, value in self.peaks.items()}

    def _peak(self, name: str, value_s: float) -> None:
        if self.mode is not Mode.DISARMED and value_s > self.peaks[name]:
            self.peaks[name] = value_s

    def tick(self, t_s: float) -> Fault:
        """The watchdogs at control tick ``t_s``: a state older than ``state_timeout_s`` or an e-stop
        heartbeat older than ``heartbeat_timeout_s`` is a fault while not disarmed. Returns the
        faults raised."""
        c, found = self.config, Fault(0)
        if self.mode is not Mode.DISARMED:
            if self._state_t is None or t_s - self._state_t > c.state_timeout_s + 1e-9:
                found |= Fault.STATE_STALE
            if self._heartbeat_t is None or t_s - self._heartbeat_t > c.heartbeat_timeout_s + 1e-9:
                found |= Fault.HEARTBEAT
        if found:
            self._raise(found)
        elif self._state_t is not None:
            self._peak("state_age_s", t_s - self._state_t)
        return found

    # --- arming -----------------------------------------------------------------------------------
    def _unsafe_now(self, t_s: float) -> str:
        """Why the robot may not be armed at ``t_s`` ("" if it may)."""
        c, state = self.config, self._state
        if self._estop_pressed:
            return "the e-stop is pressed"
        if self._heartbeat_t is None or t_s - self._heartbeat_t > c.heartbeat_timeout_s:
            return "no e-stop heartbeat"
        if state is None or t_s - self._state_t > c.state_timeout_s:
            return "no fresh state"
        found = self._state_faults(self._state_t, state, None)
        if found:
            return f"the state shows {found!r}"
        if np.max(state.temp) > c.temp_warn_c:
            return f"a motor is above {c.temp_warn_c} deg C"
        if state.vbus < c.vbus_low_v:
            return f"the battery is below {c.vbus_low_v} V"
        return ""

    def clear_faults(self, t_s: float) -> bool:
        """The explicit re-arm's first step: clear the latched faults if their causes are gone at
        ``t_s`` (the robot stays disarmed; :meth:`arm` ramps it back). Returns whether it cleared."""
        self.refusal = self._unsafe_now(t_s)
        if self.refusal:
            return False
        self.faults = Fault(0)
        return True

    def arm(self, t_s: float) -> bool:
        """Start the ramp from the measured joints to the stand at ``t_s`` (then the controller's
        commands pass). Refused with latched faults or when :meth:`clear_faults` would refuse."""
        if self.mode is not Mode.DISARMED:
            self.refusal = ""
            return True
        self.refusal = f"latched faults {self.faults!r}" if self.faults else self._unsafe_now(t_s)
        if self.refusal:
            return False
        self.mode, self._ramp_start_t, self._mpc_failures = Mode.RAMPING, t_s, 0
        self._ramp_from = np.asarray(self._state.q, dtype=float).copy()
        return True

    # --- the gate ---------------------------------------------------------------------------------
    def command(self, t_s: float, desired: JointCommand | None) -> tuple[int, JointCommand]:
        """The (mode, joint command) to send at ``t_s``: damping unless armed and fault-free; the
        ramp to the stand while ramping (its last tick the stand itself, after which the mode is
        ACTIVE); ``desired`` once validated while active (None there, no
        command from the controller, is a controller fault). Every returned value is finite and
        within the limits."""
        self.tick(t_s)
        if self.mode is Mode.RAMPING:  # its last tick sends the stand itself, then the controller's
            s = min(max((t_s - self._ramp_start_t) / self.config.ramp_s, 0.0), 1.0)
            if s >= 1.0:
                self.mode = Mode.ACTIVE
            self.counters["ramp"] += 1
            return MODE_ACTIVE, self._ramp(s)
        if self.mode is Mode.ACTIVE and desired is not None:
            checked = self._checked(desired)
            if checked is not None:
                self.counters["active"] += 1
                return MODE_ACTIVE, checked
        elif self.mode is Mode.ACTIVE:
            self.controller_failed()
        self.counters["damping"] += 1
        return MODE_DAMP, self._damping

    def _ramp(self, s: float) -> JointCommand:
        """The stand ramp's command at fraction ``s`` in [0, 1]: a smooth (cubic) blend of the
        measured angles at arming into the stand, with the stand gains."""
        c = self.config
        blend = s * s * (3.0 - 2.0 * s)
        q = self._ramp_from + blend * (self.stand_q - self._ramp_from)
        zeros = np.zeros(N_JOINTS)
        return JointCommand(q, zeros, np.full(N_JOINTS, c.stand_kp), np.full(N_JOINTS, c.stand_kd), zeros)

    def _checked(self, desired: JointCommand) -> JointCommand | None:
        """``desired`` clipped into the limits, or None (and a latched COMMAND fault) when it is
        not finite, has a gain outside [0, max] or a torque beyond twice ``tau_max``."""
        c = self.config
        try:
            a = np.array(desired, dtype=float)  # (5, 12): q, dq, kp, kd, tau_ff (a fresh copy)
        except (TypeError, ValueError):
            a = None
        if a is None or a.shape != (5, N_JOINTS) or not np.isfinite(a).all():
            self._raise(Fault.COMMAND)
            return None
        if ((a[2:] < self._gate_low) | (a[2:] > self._gate_high)).any():  # gains, then |tau| > 2 tau_max
            self._raise(Fault.COMMAND)
            return None
        q, dq, kp, kd, tau = a
        if np.abs(tau).max() > c.tau_max_nm:
            self.counters["clipped_torque"] += 1
            np.clip(tau, -c.tau_max_nm, c.tau_max_nm, out=tau)
        if ((q < self._q_min) | (q > self._q_max)).any():
            self.counters["clamped_target"] += 1
            np.clip(q, self._q_min, self._q_max, out=q)
        np.clip(dq, -c.dq_max_radps, c.dq_max_radps, out=dq)
        return JointCommand(q, dq, kp, kd, tau)
