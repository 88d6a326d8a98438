"""A simulated Panther behind the wire protocol: PyBullet, driven as motor firmware drives motors.

:class:`SimRobot` takes CMD frames (:meth:`SimRobot.receive`) and runs one 1 kHz physics step per
:meth:`SimRobot.step`, which returns the STATE frame of the new state. Like the firmware of a motor
driver it:

* decodes and checks every CMD (:class:`deploy.protocol.FrameDecoder`; the first controller whose
  frame is accepted owns the session) and holds the last valid one;
* applies it at every step: ACTIVE tau = kp (q_des - q) + kd (dq_des - dq) + tau_ff, DAMP
  tau = -kd_safe dq, OFF zero torque, each saturated at the drivers' torque limit;
* drops to DAMP on its own watchdog when no valid CMD came for ``watchdog_s``, and latches it:
  the STATE frames carry :data:`FAULT_WATCHDOG` in ``fault_bits`` and ACTIVE commands are ignored
  until a DAMP or OFF command (the controller's acknowledgement) arrives;
* reports the state with a noisy, biased IMU (:mod:`envs.imu`) and encoders quantised to their
  resolution, and keeps a ground-truth trace and frame counters;
* can be given robot faults (:class:`deploy.faults.RobotFaults`: a frozen IMU, an encoder jump,
  an over-temperature, a low battery) that change what it reports from a time on.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from deploy.faults import FaultSpec, RobotFaults
from deploy.protocol import (
    MODE_ACTIVE,
    MODE_DAMP,
    MSG_CMD,
    Accept,
    FrameDecoder,
    Header,
    StateFrame,
    encode_state,
)
from envs.pybullet_backend import PyBulletBackend
from rfmpc.robot import PANTHER, ActuatorParams
from rfmpc.stack import JointCommand, Measurement

N_JOINTS = 12
FAULT_WATCHDOG = 1
"""``fault_bits`` of a STATE frame: the drivers' command watchdog tripped (latched until a DAMP or
OFF command)."""


@dataclass(frozen=True)
class FirmwareConfig:
    """The simulated drivers.

    Attributes:
        watchdog_s: with no valid CMD for this long the drivers damp [s] (W_cmd: max(3 T_c, 10 ms)
            at the MPC's 250 Hz).
        kd_safe: the damping of DAMP [N m s/rad].
        encoder_resolution_rad: encoder quantum [rad] (a 14-bit encoder through the 23.36:1 gear).
        temperature_c: the motor temperature reported [deg C].
        vbus_v: the battery voltage reported [V].
    """

    watchdog_s: float = 0.012
    kd_safe: float = 0.5
    encoder_resolution_rad: float = 2.0 * np.pi / (2**14 * 23.36)
    temperature_c: float = 40.0
    vbus_v: float = 24.0


class SimRobot:
    """Panther in PyBullet behind the protocol (see the module docstring).

    Args:
        firmware: the drivers' settings.
        seed: the IMU's noise and biases.
        backend: the simulated robot (default: Panther on flat ground, 1 kHz).
        faults: robot faults (:data:`deploy.faults.ROBOT_KINDS`) on the reported state, their
            windows in simulated time.

    Attributes:
        decoder: the CMD decoder, with its counters.
        damp_steps: physics steps run under DAMP because of the watchdog.
        fault_bits: what the STATE frames report (:data:`FAULT_WATCHDOG`).
        trace: per step (t [s], CoM position (3,) and velocity (3,) in {S}, and the body z axis's
            vertical component) of the ground truth.
    """

    def __init__(
        self,
        firmware: FirmwareConfig | None = None,
        seed: int = 0,
        backend=None,
        faults: tuple[FaultSpec, ...] = (),
    ) -> None:
        self.firmware = FirmwareConfig() if firmware is None else firmware
        self.faults = RobotFaults(faults)
        self.backend = PyBulletBackend(PANTHER) if backend is None else backend
        self.decoder = FrameDecoder(MSG_CMD)
        self._rng = np.random.default_rng(seed)
        self._seq = 0
        self._command = None
        self._command_t = -np.inf
        self._measurement: Measurement | None = None
        self._applied = np.zeros(N_JOINTS)
        self.damp_steps = 0
        self.fault_bits = 0
        self.trace: list[tuple] = []

    def reset(self, height_m: float | None = None) -> bytes:
        """Stand the robot at rest (base ``height_m`` above its feet, default the nominal CoM height);
        returns the first STATE frame."""
        height = PANTHER.nominal_height_m if height_m is None else float(height_m)
        self._measurement = self.backend.reset(self._rng, height)
        self._command, self._command_t, self.damp_steps, self.trace = None, -np.inf, 0, []
        self.fault_bits = 0
        self._applied = np.zeros(N_JOINTS)
        return self.state_frame()

    @property
    def t_s(self) -> float:
        """Simulated time since the reset [s]."""
        return self.backend.t_s

    def receive(self, data) -> Accept | object:
        """Decode a CMD datagram; an accepted one replaces the command the drivers hold."""
        result = self.decoder.decode(data)
        if isinstance(result, Accept):
            self._command, self._command_t = result.frame, self.t_s
            if self.fault_bits & FAULT_WATCHDOG and result.frame.mode != MODE_ACTIVE:
                self.fault_bits &= ~FAULT_WATCHDOG
        return result

    def _joint_command(self) -> JointCommand:
        c, zeros = self._command, np.zeros(N_JOINTS)
        if c is not None and self.t_s - self._command_t > self.firmware.watchdog_s + 1e-9:
            self.fault_bits |= FAULT_WATCHDOG
        if c is None or self.fault_bits & FAULT_WATCHDOG:
            self.damp_steps += c is not None
            return JointCommand.damping(self.firmware.kd_safe)
        if c.mode == MODE_ACTIVE:
            return JointCommand(c.q, c.dq, c.kp, c.kd, c.tau_ff)
        if c.mode == MODE_DAMP:
            return JointCommand.damping(self.firmware.kd_safe)
        return JointCommand(zeros, zeros, zeros, zeros, zeros)

    def step(self, external_force_world: np.ndarray | None = None, report: bool = True) -> bytes | None:
        """One physics step on the command held; the STATE frame after it (its ``tau_est`` the
        torques the drivers applied in the step), or None with ``report=False`` (a step between
        two reports, when the robot reports at a lower rate than it steps)."""
        command, before = self._joint_command(), self.backend.state
        limit = ActuatorParams().max_torque_Nm
        torques = command.torques(before.q, before.dq)
        torques[~np.isfinite(torques)] = 0.0
        self._applied = np.clip(torques, -limit, limit)
        self._measurement = self.backend.step(command, external_force_world)
        truth = self.backend.truth
        self.trace.append((self.t_s, *truth.p_com_world, *truth.v_com_world, truth.R_world_from_body[2, 2]))
        return self.state_frame() if report else None

    def state_frame(self) -> bytes:
        """The STATE frame of the current state (a new sequence number each call)."""
        m, fw = self._measurement, self.firmware
        quantum = fw.encoder_resolution_rad
        imu = (m.imu_quaternion_wxyz, m.imu_gyro_body, m.imu_specific_force_body)
        temp = np.full(N_JOINTS, fw.temperature_c)
        q, temp, imu, vbus = self.faults.apply(
            self.t_s, np.round(m.q / quantum) * quantum, temp, imu, fw.vbus_v
        )
        self._seq = (self._seq + 1) % (1 << 32)
        session = 0 if self.decoder.session is None else self.decoder.session
        ack = 0 if self.decoder.last_seq is None else self.decoder.last_seq
        frame = StateFrame(
            Header(session, self._seq, time.monotonic_ns()), q, m.dq, self._applied, temp, *imu, vbus, 1.0,
            robot_tick=round(self.t_s / self.backend.physics_dt_s) % (1 << 32), fault_bits=self.fault_bits,
            ack_cmd_seq=ack,
        )  # fmt: skip
        return encode_state(frame)

    def close(self) -> None:
        """Release the simulator."""
        self.backend.close()
