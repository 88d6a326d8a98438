"""System identification of the paper's Section IV-G: friction compensation, the CoM from hanging
poses, the inertia from a bifilar pendulum.

* :func:`friction_torque` (eqs. 53-54): tau_friction = c1 sat(w) + c2 tau_motor sat(w), with sat a
  linear ramp of slope 1 / w_thr between -w_thr and w_thr (a relaxed sign); :class:`FrictionModel`
  holds one calibration of it (the runtime adds it to the feed-forward torques).
* :func:`com_from_hanging` (eq. 55): the robot hangs still from a string at several known attachment
  points; at rest the string's line passes through the attachment point and the CoM, along the
  specific force the IMU reads (straight up, in {B}). The CoM is the point nearest to all these
  lines in the least-squares sense.
* :func:`bifilar_inertia`: the body hangs from two parallel vertical wires of length L, each at
  distance b from the vertical axis through the CoM; small twists about that axis swing with
  period T = 2 pi sqrt(I L / (m g b^2)), so I = m g b^2 T^2 / (4 pi^2 L).
  :func:`oscillation_period` takes T from a recorded signal (the IMU rate about the axis).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from rfmpc.robot import GRAVITY_MPS2


class CalibrationError(ValueError):
    """Data that cannot give the quantity asked for."""


def friction_torque(
    omega_radps, tau_motor_nm, c1: float, c2: float, omega_threshold_radps: float
) -> np.ndarray:
    """Eq. 53's friction compensation [N m], elementwise.

    Args:
        omega_radps: output angular velocities [rad/s].
        tau_motor_nm: commanded motor torques through the gear ratio [N m].
        c1, c2: the motor's constants [N m] and [-].
        omega_threshold_radps: w_thr of eq. 54, > 0.

    Raises:
        CalibrationError: a threshold that is not positive and finite.
    """
    if not (math.isfinite(omega_threshold_radps) and omega_threshold_radps > 0.0):
        raise CalibrationError(f"omega_threshold_radps must be > 0, got {omega_threshold_radps!r}")
    sat = np.clip(np.asarray(omega_radps, dtype=float) / omega_threshold_radps, -1.0, 1.0)
    return c1 * sat + c2 * np.asarray(tau_motor_nm, dtype=float) * sat


@dataclass(frozen=True)
class FrictionModel:
    """One calibration of eqs. 53-54 for all joints.

    Attributes:
        c1_nm: Coulomb friction [N m], >= 0.
        c2: load-dependent friction [-], in [0, 1).
        omega_threshold_radps: w_thr of eq. 54 [rad/s], > 0.
    """

    c1_nm: float
    c2: float
    omega_threshold_radps: float

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise CalibrationError(f"FrictionModel.{f.name} must be a finite number, got {value!r}")
        if self.c1_nm < 0.0 or not 0.0 <= self.c2 < 1.0 or self.omega_threshold_radps <= 0.0:
            raise CalibrationError(
                f"FrictionModel needs c1_nm >= 0, 0 <= c2 < 1 and omega_threshold_radps > 0, got {self}"
            )

    @classmethod
    def from_mapping(cls, mapping) -> FrictionModel:
        """From a loaded JSON table with exactly the three fields."""
        names = {f.name for f in fields(cls)}
        if not isinstance(mapping, dict) or set(mapping) != names:
            raise CalibrationError(
                f"a friction calibration has exactly the keys {sorted(names)}, got {mapping!r}"
            )
        return cls(**mapping)

    def torque(self, omega_radps, tau_motor_nm) -> np.ndarray:
        """(12,) compensation torques [N m] at the joint rates ``omega_radps`` for the commanded
        torques ``tau_motor_nm`` (:func:`friction_torque`)."""
        return friction_torque(omega_radps, tau_motor_nm, self.c1_nm, self.c2, self.omega_threshold_radps)


def com_from_hanging(attachments_body_m, specific_forces_body) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 55: the CoM in {B} [m] nearest to the hanging lines, and each line's distance to it [m].

    Args:
        attachments_body_m: (K, 3) the string's attachment points in {B} [m] (from the CAD model).
        specific_forces_body: (K, 3) the accelerometer's mean reading while hanging still at each
            (any positive scale: only the direction is used).

    Raises:
        CalibrationError: shapes that do not match, fewer than two poses, a zero or non-finite
            reading, or lines too close to parallel to fix a point (condition number above 1e8).
    """
    a = np.asarray(attachments_body_m, dtype=float)
    f = np.asarray(specific_forces_body, dtype=float)
    if a.ndim != 2 or a.shape[1:] != (3,) or f.shape != a.shape or len(a) < 2:
        raise CalibrationError(
            f"need (K, 3) attachments and readings with K >= 2, got {a.shape} and {f.shape}"
        )
    norms = np.linalg.norm(f, axis=1)
    if not (np.isfinite(a).all() and np.isfinite(f).all() and (norms > 0.0).all()):
        raise CalibrationError("attachments and readings must be finite, and every reading non-zero")
    d = f / norms[:, None]
    projectors = np.eye(3)[None] - d[:, :, None] * d[:, None, :]  # onto each line's normal plane
    lhs = projectors.sum(axis=0)
    if np.linalg.cond(lhs) > 1e8:
        raise CalibrationError("the hanging lines are (nearly) parallel: hang the robot from points "
                               "that are not on one line along the readings")  # fmt: skip
    com = np.linalg.solve(lhs, np.einsum("kij,kj->i", projectors, a))
    distances = np.linalg.norm(np.einsum("kij,kj->ki", projectors, com[None] - a), axis=1)
    return com, distances


def oscillation_period(t_s, signal) -> float:
    """The period [s] of an oscillating record: twice the mean spacing of its zero crossings
    (linearly interpolated) about its mean.

    Raises:
        CalibrationError: fewer than three crossings, or non-finite or unordered data.
    """
    t = np.asarray(t_s, dtype=float)
    x = np.asarray(signal, dtype=float)
    if t.ndim != 1 or x.shape != t.shape or not (np.isfinite(t).all() and np.isfinite(x).all()):
        raise CalibrationError("t_s and signal must be finite 1-d records of one length")
    if (np.diff(t) <= 0.0).any():
        raise CalibrationError("t_s must increase")
    x = x - x.mean()
    k = np.flatnonzero(np.signbit(x[:-1]) != np.signbit(x[1:]))
    if len(k) < 3:
        raise CalibrationError(f"the record crosses its mean {len(k)} times; at least 3 needed")
    crossings = t[k] - x[k] * (t[k + 1] - t[k]) / (x[k + 1] - x[k])
    return 2.0 * float(np.mean(np.diff(crossings)))


def bifilar_inertia(mass_kg: float, half_separation_m: float, wire_length_m: float, period_s: float) -> float:
    """The moment of inertia [kg m^2] about the vertical axis through the CoM from a bifilar pendulum:
    I = m g b^2 T^2 / (4 pi^2 L), ``b`` each wire's distance from the axis, ``L`` their length.

    Raises:
        CalibrationError: a value that is not positive and finite.
    """
    for name, value in (("mass_kg", mass_kg), ("half_separation_m", half_separation_m),
                        ("wire_length_m", wire_length_m), ("period_s", period_s)):  # fmt: skip
        if not (math.isfinite(value) and value > 0.0):
            raise CalibrationError(f"{name} must be > 0, got {value!r}")
    return mass_kg * GRAVITY_MPS2 * half_separation_m**2 * period_s**2 / (4.0 * math.pi**2 * wire_length_m)
