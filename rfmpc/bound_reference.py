"""Impulse-scaled Bézier reference for the bounding gait (paper Sec. III-F3; see docs/theory.md).

This follows the authors' ``fcn_bound_ref_traj.m`` / ``fcn_FSM_bound.m`` (after Park, Wensing and Kim,
IJRR 2017). One bound cycle of period T = T_st + T_sw has four phases, with cycle time tau_c measured
from the start of a front stance:

    front stance  [0, T_st)                  pair 0 (FL, FR) loaded
    flight        [T_st, T_st + T_air)       no contact
    hind stance   [T_st + T_air, 2 T_st + T_air)   pair 1 (HL, HR) loaded
    flight        [2 T_st + T_air, T)        no contact

with T_air = (T_sw - T_st) / 2. During a stance the pair's total vertical force is
F_z(s) = alpha_z Bz(b, s), s = (time into the stance) / T_st, with the force shape b (default
(0, 0.8, 1, 1, 0.8, 0)); alpha_z balances the vertical impulse over a period,
2 alpha_z mean(b) T_st = M g T. The pitch torque is tau_y(s) = -alpha_theta Bz(b, s) in the front
stance and +alpha_theta Bz(b, s) in the hind stance (default alpha_theta = 140 I_yy).

Frames and signs: {S} is the world frame, z up, x forward. The pitch angle theta is the rotation about
+y, body orientation R = rot_y(theta) (:func:`rfmpc.so3.rot_y`), so theta > 0 is nose down;
theta_dot = omega_y and the planar pitch dynamics is I_yy theta_ddot = tau_y, tau_y being the moment
about +y of the ground forces about the CoM. The front stance therefore starts nose down
(theta0 > 0, theta_dot0 > 0) and its negative torque pitches the nose up. All quantities are SI.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rfmpc.bezier import bezier_eval, bezier_integral_coeffs
from rfmpc.errors import ConfigError, ShapeError
from rfmpc.robot import GRAVITY_MPS2, PANTHER, RobotParams

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

DEFAULT_FORCE_SHAPE: tuple[float, ...] = (0.0, 0.8, 1.0, 1.0, 0.8, 0.0)
"""Bézier shape b of the stance force profile (the authors' code)."""

PITCH_TORQUE_GAIN_PER_S2 = 140.0
"""alpha_theta = 140 I_yy [N m] in the authors' code."""

FRONT_PAIR = 0
"""Value of :meth:`BoundingPlan.stance_pair` while the front legs (FL, FR) are loaded."""
HIND_PAIR = 1
"""Value of :meth:`BoundingPlan.stance_pair` while the hind legs (HL, HR) are loaded."""
FLIGHT = -1
"""Value of :meth:`BoundingPlan.stance_pair` in either flight phase."""

_PAIR_LEGS: tuple[tuple[int, tuple[int, int]], ...] = ((FRONT_PAIR, (0, 1)), (HIND_PAIR, (2, 3)))
"""Leg indices (order FL, FR, HL, HR) of each stance pair."""


def _frozen(arr: ArrayLike) -> FloatArray:
    out = np.array(arr, dtype=float)
    out.setflags(write=False)
    return out


def _positive(name: str, value: float) -> float:
    v = float(value)
    if not np.isfinite(v) or v <= 0.0:
        raise ConfigError(f"{name} must be positive and finite, got {value!r}")
    return v


@dataclass(frozen=True, eq=False)
class BoundingPlan:
    """The periodic bounding reference described in the module docstring; build it with :meth:`from_timing`.

    Attributes:
        stance_s: stance duration T_st of each leg pair [s].
        swing_s: swing duration T_sw of each leg pair [s]; the period is T = T_st + T_sw.
        t_air: duration of each of the two flight phases, T_air = (T_sw - T_st) / 2 [s].
        mass_kg: body mass M [kg].
        gravity_mps2: g [m/s^2].
        inertia_yy: pitch moment of inertia I_yy [kg m^2].
        z0: CoM height at each touchdown [m] (the robot's nominal height).
        force_shape: (M_b+1,) Bézier shape b of the stance force, F_z(s) = alpha_z Bz(b, s).
        alpha_z: vertical force scale [N]; F_z is the total of the stance pair.
        alpha_theta: pitch torque scale [N m]; tau_y(s) = -/+ alpha_theta Bz(b, s) (front / hind).
        zdot0: vertical CoM velocity at each touchdown [m/s].
        theta0: pitch at front touchdown [rad]; it is -theta0 at hind touchdown.
        theta_dot0: pitch rate at front touchdown [rad/s]; -theta_dot0 at hind touchdown.
        z_coeffs: (M_b+3,) Bézier coefficients of z(s) over a stance [m] (same for both stances).
        zdot_coeffs: (M_b+2,) Bézier coefficients of zdot(s) over a stance [m/s].
        theta_coeffs: (M_b+3,) Bézier coefficients of theta(s) over the front stance [rad]
            (negated in the hind stance).
        theta_dot_coeffs: (M_b+2,) Bézier coefficients of theta_dot(s) over the front stance [rad/s]
            (negated in the hind stance).

    The arrays are read-only. All evaluation methods take cycle times tau_c [s] (any shape S, wrapped
    modulo T into [0, T)) and return arrays of shape S.
    """

    stance_s: float
    swing_s: float
    t_air: float
    mass_kg: float
    gravity_mps2: float
    inertia_yy: float
    z0: float
    force_shape: FloatArray
    alpha_z: float
    alpha_theta: float
    zdot0: float
    theta0: float
    theta_dot0: float
    z_coeffs: FloatArray
    zdot_coeffs: FloatArray
    theta_coeffs: FloatArray
    theta_dot_coeffs: FloatArray

    @classmethod
    def from_timing(
        cls,
        stance_s: float,
        swing_s: float,
        robot: RobotParams = PANTHER,
        force_shape: ArrayLike = DEFAULT_FORCE_SHAPE,
        alpha_theta_nm: float | None = None,
        gravity_mps2: float = GRAVITY_MPS2,
    ) -> BoundingPlan:
        """Impulse-scale the Bézier force profile into a periodic bound.

        Args:
            stance_s: T_st > 0 [s].
            swing_s: T_sw >= T_st [s] (T_sw = T_st gives a bound without flight phases).
            robot: mass, I_yy = inertia_body[1] and z0 = nominal_height_m are used.
            force_shape: (M_b+1,) Bézier shape b, finite with mean(b) > 0.
            alpha_theta_nm: pitch torque scale [N m], >= 0; default 140 I_yy.
            gravity_mps2: g > 0 [m/s^2].

        Raises:
            ConfigError: for non-positive or non-finite times, T_sw < T_st, a bad shape b, a negative
                alpha_theta or a non-positive g.
        """
        t_st = _positive("stance_s", stance_s)
        t_sw = _positive("swing_s", swing_s)
        if t_sw < t_st:
            raise ConfigError(
                f"bounding needs swing_s >= stance_s (flight time (T_sw - T_st)/2 >= 0), "
                f"got stance_s={stance_s!r}, swing_s={swing_s!r}"
            )
        g = _positive("gravity_mps2", gravity_mps2)
        b = np.asarray(force_shape, dtype=float)
        if b.ndim != 1 or b.size == 0 or not np.all(np.isfinite(b)) or float(np.mean(b)) <= 0.0:
            raise ConfigError(
                f"force_shape must be a finite 1-D sequence with positive mean, got {force_shape!r}"
            )
        mass = robot.mass_kg
        i_yy = float(robot.inertia_body[1])
        z0 = robot.nominal_height_m
        alpha_theta = PITCH_TORQUE_GAIN_PER_S2 * i_yy if alpha_theta_nm is None else float(alpha_theta_nm)
        if not np.isfinite(alpha_theta) or alpha_theta < 0.0:
            raise ConfigError(f"alpha_theta_nm must be finite and non-negative, got {alpha_theta_nm!r}")

        t_air = 0.5 * (t_sw - t_st)
        period = t_st + t_sw
        b_mean = float(np.mean(b))  # = integral of Bz(b, s) over s in [0, 1]
        # Vertical impulse per period: two stances of pair total alpha_z Bz(b, s) carry M g T.
        alpha_z = mass * g * period / (2.0 * b_mean * t_st)

        # Vertical: zdd = F_z / M - g (Bernstein bases sum to one, so -g shifts every coefficient).
        acc = alpha_z * b / mass - g
        zdot_free = bezier_integral_coeffs(acc, t_st, 0.0)
        z_free = bezier_integral_coeffs(zdot_free, t_st, 0.0)
        z_rise, v_rise = float(z_free[-1]), float(zdot_free[-1])
        # z(T_st + T_air) = z0 + zdot0 (T_st + T_air) + Z + V T_air - g T_air^2 / 2 = z0.
        zdot0 = -(z_rise + v_rise * t_air - 0.5 * g * t_air**2) / (t_st + t_air)
        zdot_coeffs = bezier_integral_coeffs(acc, t_st, zdot0)
        z_coeffs = bezier_integral_coeffs(zdot_coeffs, t_st, z0)

        # Pitch in the front stance: I_yy theta_ddot = -alpha_theta Bz(b, s).
        theta_ddot = -alpha_theta * b / i_yy
        theta_dot_free = bezier_integral_coeffs(theta_ddot, t_st, 0.0)
        theta_dot0 = -0.5 * float(theta_dot_free[-1])  # so theta_dot_end = -theta_dot0
        theta_dot_coeffs = bezier_integral_coeffs(theta_ddot, t_st, theta_dot0)
        swept = float(bezier_integral_coeffs(theta_dot_coeffs, t_st, 0.0)[-1])
        # theta0 + swept + theta_dot_end T_air = -theta0. For a palindromic b (the default) swept = 0
        # and this is the authors' theta0 = theta_dot0 T_air / 2.
        theta0 = 0.5 * (theta_dot0 * t_air - swept)
        theta_coeffs = bezier_integral_coeffs(theta_dot_coeffs, t_st, theta0)

        return cls(
            stance_s=t_st,
            swing_s=t_sw,
            t_air=t_air,
            mass_kg=mass,
            gravity_mps2=g,
            inertia_yy=i_yy,
            z0=z0,
            force_shape=_frozen(b),
            alpha_z=alpha_z,
            alpha_theta=alpha_theta,
            zdot0=zdot0,
            theta0=theta0,
            theta_dot0=theta_dot0,
            z_coeffs=_frozen(z_coeffs),
            zdot_coeffs=_frozen(zdot_coeffs),
            theta_coeffs=_frozen(theta_coeffs),
            theta_dot_coeffs=_frozen(theta_dot_coeffs),
        )

    @property
    def period_s(self) -> float:
        """Bound period T = T_st + T_sw = 2 T_st + 2 T_air [s]."""
        return self.stance_s + self.swing_s

    def _phase(self, tau_c: ArrayLike) -> tuple[IntArray, FloatArray, FloatArray, FloatArray]:
        """Split cycle times into (pair, stance phase s, time into flight, pitch sign), each shape S.

        s is meaningful only in stance, the flight time only in flight; the pitch sign is +1 from the
        front touchdown up to the hind touchdown and -1 after it.
        """
        tau_arr = np.asarray(tau_c, dtype=float)
        if not np.all(np.isfinite(tau_arr)):
            raise ShapeError(f"cycle times must be finite, got {tau_c!r}")
        period = self.period_s
        tau = np.mod(tau_arr, period)
        tau = np.where(tau >= period, tau - period, tau)  # mod of tiny negatives can round to T
        t2 = self.stance_s + self.t_air  # hind touchdown
        first_half = tau < t2
        local = np.where(first_half, tau, tau - t2)  # time since the latest touchdown
        in_stance = local < self.stance_s
        pair = np.where(in_stance, np.where(first_half, FRONT_PAIR, HIND_PAIR), FLIGHT).astype(np.int64)
        s = np.clip(local / self.stance_s, 0.0, 1.0)
        t_flight = np.where(in_stance, 0.0, local - self.stance_s)
        sign = np.where(first_half, 1.0, -1.0)
        return pair, s, t_flight, sign

    def stance_pair(self, tau_c: ArrayLike) -> IntArray:
        """Loaded leg pair at cycle times tau_c: 0 = front (FL, FR), 1 = hind (HL, HR), -1 = flight."""
        return self._phase(tau_c)[0]

    def vertical(self, tau_c: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Reference CoM height z [m] and vertical velocity zdot [m/s] in {S}, each of shape S.

        Stance: the Bézier z(s), zdot(s) (identical in both stances); flight: ballistic.
        """
        pair, s, t_fl, _ = self._phase(tau_c)
        g = self.gravity_mps2
        z_end, v_end = self.z_coeffs[-1], self.zdot_coeffs[-1]
        stance = pair != FLIGHT
        z = np.where(stance, bezier_eval(self.z_coeffs, s), z_end + v_end * t_fl - 0.5 * g * t_fl**2)
        zdot = np.where(stance, bezier_eval(self.zdot_coeffs, s), v_end - g * t_fl)
        return z, zdot

    def pitch(self, tau_c: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Reference pitch theta [rad] (R = rot_y(theta)) and pitch rate theta_dot = omega_y [rad/s].

        Front stance: the Bézier theta(s), theta_dot(s); hind stance: their negatives; flight: constant
        rate from the preceding stance. Each output has shape S.
        """
        pair, s, t_fl, sign = self._phase(tau_c)
        th_end, thd_end = self.theta_coeffs[-1], self.theta_dot_coeffs[-1]
        stance = pair != FLIGHT
        theta = sign * np.where(stance, bezier_eval(self.theta_coeffs, s), th_end + thd_end * t_fl)
        theta_dot = sign * np.where(stance, bezier_eval(self.theta_dot_coeffs, s), thd_end)
        return theta, theta_dot

    def body_rotation(self, tau_c: ArrayLike) -> FloatArray:
        """Reference body orientation R_d = rot_y(theta(tau_c)), shape S + (3, 3)."""
        theta, _ = self.pitch(tau_c)
        c, sn = np.cos(theta), np.sin(theta)
        rot = np.zeros((*theta.shape, 3, 3))
        rot[..., 0, 0] = c
        rot[..., 0, 2] = sn
        rot[..., 1, 1] = 1.0
        rot[..., 2, 0] = -sn
        rot[..., 2, 2] = c
        return rot

    def pair_wrench(self, tau_c: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Total vertical force F_z [N] of the loaded pair and pitch torque tau_y [N m] about the CoM.

        F_z = alpha_z Bz(b, s) in either stance; tau_y = -alpha_theta Bz(b, s) in the front stance and
        +alpha_theta Bz(b, s) in the hind stance; both zero in flight. Shapes S.
        """
        pair, s, _, sign = self._phase(tau_c)
        shape = np.where(pair != FLIGHT, bezier_eval(self.force_shape, s), 0.0)
        return self.alpha_z * shape, -sign * self.alpha_theta * shape

    def leg_forces(
        self,
        tau_c: ArrayLike,
        com_x_m: ArrayLike,
        feet_x_m: ArrayLike,
        com_height_m: ArrayLike | None = None,
    ) -> FloatArray:
        """Per-leg reference ground forces U_d at cycle times tau_c, as in the authors' code.

        Args:
            tau_c: cycle times, shape S.
            com_x_m: CoM x in {S} [m], broadcastable to S.
            feet_x_m: (4,) or S + (4,) foot x in {S} [m], legs FL, FR, HL, HR. The stance pair's
                mean foot x is used for dx = p_x(CoM) - p_x(foot).
            com_height_m: CoM height above the stance feet [m], broadcastable to S; default the
                reference z_d(tau_c) (feet on the ground z = 0), as the authors do.

        Returns:
            S + (4, 3) forces in {S} [N]; see :func:`split_pair_wrench`.
        """
        pair = self.stance_pair(tau_c)
        f_z, tau_y = self.pair_wrench(tau_c)
        height = self.vertical(tau_c)[0] if com_height_m is None else np.asarray(com_height_m, dtype=float)
        feet_x = np.broadcast_to(np.asarray(feet_x_m, dtype=float), (*pair.shape, 4))
        front_x = 0.5 * (feet_x[..., 0] + feet_x[..., 1])
        hind_x = 0.5 * (feet_x[..., 2] + feet_x[..., 3])
        foot_x = np.where(pair == HIND_PAIR, hind_x, front_x)
        dx = np.asarray(com_x_m, dtype=float) - foot_x
        return split_pair_wrench(f_z, tau_y, pair, dx, height)


def split_pair_wrench(
    f_z_total: ArrayLike,
    tau_y: ArrayLike,
    stance_pair: ArrayLike,
    dx_m: ArrayLike,
    com_height_m: ArrayLike,
) -> FloatArray:
    """Turn a pair wrench into per-leg forces: each stance leg gets 1/2 [F_x, 0, F_z] (the authors' code).

    F_x = (dx F_z - tau_y) / z_d with dx = p_x(CoM) - p_x(stance feet) and z_d the CoM height above
    the feet. Sign convention (derived): with r = p_foot - p_CoM = (-dx, r_y, -z_d) in {S}, the pair
    total F = (F_x, 0, F_z) has moment (r x F)_y = r_z F_x - r_x F_z = -z_d F_x + dx F_z = tau_y about
    +y, i.e. exactly the requested pitch torque (the lateral moments cancel for feet placed
    symmetrically about the CoM in y). Legs not in the loaded pair, and all legs in flight, get zero.

    Args:
        f_z_total: total vertical force of the pair [N], shape S (all inputs broadcast together).
        tau_y: pitch torque about the CoM about +y [N m].
        stance_pair: 0 = front (FL, FR), 1 = hind (HL, HR), -1 = flight.
        dx_m: p_x(CoM) - p_x(stance foot) [m].
        com_height_m: z_d > 0 [m], needed wherever a pair is loaded.

    Returns:
        S + (4, 3) forces in {S} [N], legs FL, FR, HL, HR.
    """
    f_z, tau, pair, dx, z_d = np.broadcast_arrays(
        np.asarray(f_z_total, dtype=float),
        np.asarray(tau_y, dtype=float),
        np.asarray(stance_pair, dtype=np.int64),
        np.asarray(dx_m, dtype=float),
        np.asarray(com_height_m, dtype=float),
    )
    loaded = pair != FLIGHT
    if not np.all(np.isin(pair, (FRONT_PAIR, HIND_PAIR, FLIGHT))):
        raise ConfigError(f"stance_pair must be 0, 1 or -1, got {np.unique(pair)!r}")
    if np.any(loaded & ~(np.isfinite(z_d) & (z_d > 0.0))):
        raise ConfigError(f"com_height_m must be positive where a pair is loaded, got {com_height_m!r}")
    f_x = np.where(loaded, (dx * f_z - tau) / np.where(loaded, z_d, 1.0), 0.0)
    forces = np.zeros((*pair.shape, 4, 3))
    for pair_id, legs in _PAIR_LEGS:
        on = pair == pair_id
        for leg in legs:
            forces[..., leg, 0] = np.where(on, 0.5 * f_x, 0.0)
            forces[..., leg, 2] = np.where(on, 0.5 * f_z, 0.0)
    return forces
