"""Reference trajectories over the MPC horizon: the data the QP tracks (paper Sec. III-F).

:class:`HorizonReference` samples the desired state at t + k T_pred, k = 0..N (k = 0 is "now",
used by scheme 1 as its first linearization chart; k >= 1 are the costed states x_1..x_N), and the
desired forces and contacts at k = 0..N-1 (the force u_k acts over [t_k, t_k+1)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rfmpc import jit
from rfmpc.errors import ConfigError
from rfmpc.robot import GRAVITY_MPS2, RobotParams


@dataclass(frozen=True)
class HorizonReference:
    """Desired trajectory over one MPC horizon of N steps.

    Attributes:
        p_com_world: (N+1, 3) desired CoM positions in {S} [m].
        v_com_world: (N+1, 3) desired CoM velocities in {S} [m/s].
        R_world_from_body: (N+1, 3, 3) desired orientations.
        omega_body: (N+1, 3) desired body angular velocities [rad/s].
        forces_world: (N, 4, 3) desired ground-reaction forces u_d in {S} [N].
        contact: (N, 4) bool, legs in stance at each step (the contact schedule).
    """

    p_com_world: np.ndarray
    v_com_world: np.ndarray
    R_world_from_body: np.ndarray
    omega_body: np.ndarray
    forces_world: np.ndarray
    contact: np.ndarray

    @property
    def horizon(self) -> int:
        """Number of prediction steps N."""
        return self.forces_world.shape[0]


def weight_sharing_forces(contact: np.ndarray, mass_kg: float) -> np.ndarray:
    """Eq. 46: each stance leg carries M g / (number of stance legs); (N, 4) bool -> (N, 4, 3) [N]."""
    n_stance = contact.sum(axis=1, keepdims=True)
    forces = np.zeros((*contact.shape, 3))
    forces[..., 2] = np.where(contact, mass_kg * GRAVITY_MPS2 / np.maximum(n_stance, 1), 0.0)
    return forces


def pose_reference(
    p_com_world: np.ndarray, R_world_from_body: np.ndarray, contact: np.ndarray, robot: RobotParams
) -> HorizonReference:
    """A constant pose held still (paper III-A, Fig. 3): (3,) position, (3, 3) rotation, (N, 4) contacts."""
    n = contact.shape[0]
    return HorizonReference(
        p_com_world=np.tile(np.asarray(p_com_world, dtype=float), (n + 1, 1)),
        v_com_world=np.zeros((n + 1, 3)),
        R_world_from_body=np.tile(np.asarray(R_world_from_body, dtype=float), (n + 1, 1, 1)),
        omega_body=np.zeros((n + 1, 3)),
        forces_world=weight_sharing_forces(contact, robot.mass_kg),
        contact=np.asarray(contact, dtype=bool),
    )


@dataclass(frozen=True)
class PlanarCommand:
    """Commanded planar motion: velocity in the heading (yaw) frame [m/s] and yaw rate [rad/s]."""

    vx: float = 0.0
    vy: float = 0.0
    yaw_rate: float = 0.0

    def __post_init__(self) -> None:
        if not np.isfinite([self.vx, self.vy, self.yaw_rate]).all():
            raise ConfigError(f"PlanarCommand must be finite, got {self!r}")


_SUBSTEP_S = 1e-3


@jit.njit
def _straight_horizon(start, accel, duration, height, contact, weight):
    """The straight ramp's horizon in one compiled call, the arithmetic of
    :meth:`VelocityRampReference._straight` and :func:`weight_sharing_forces`.

    Args:
        start: :meth:`VelocityRampReference._straight_start` (nine floats).
        accel: the ramp's acceleration [m/s^2].
        duration: N T_pred [s], sampled at duration k / N, k = 0..N.
        height: the CoM height [m].
        contact: (N, 4) bool contact schedule.
        weight: M g [N].

    Returns:
        p (N+1, 3) [m] and v (N+1, 3) [m/s] in {S}, the eq. 46 forces (N, 4, 3) [N].
    """
    x0, y0, vx0, vy0, ex, ey, reach_s, cos_yaw, sin_yaw = start
    n, legs = contact.shape
    p, v = np.empty((n + 1, 3)), np.empty((n + 1, 3))
    for k in range(n + 1):
        tau = duration * k / n
        c = min(tau, reach_s)
        gained, travelled = accel * c, accel * c * (tau - 0.5 * c)
        vx, vy = vx0 + ex * gained, vy0 + ey * gained
        dx, dy = vx0 * tau + ex * travelled, vy0 * tau + ey * travelled
        p[k, 0], p[k, 1], p[k, 2] = x0 + cos_yaw * dx - sin_yaw * dy, y0 + sin_yaw * dx + cos_yaw * dy, height
        v[k, 0], v[k, 1], v[k, 2] = cos_yaw * vx - sin_yaw * vy, sin_yaw * vx + cos_yaw * vy, 0.0
    forces = np.zeros((n, legs, 3))
    for k in range(n):
        count = 0
        for leg in range(legs):
            count += contact[k, leg]
        share = weight / max(count, 1)
        for leg in range(legs):
            if contact[k, leg]:
                forces[k, leg, 2] = share
    return p, v, forces


class VelocityRampReference:
    """Constant-acceleration ramp to a commanded planar velocity and yaw rate (paper III-F1).

    The desired heading-frame velocity moves toward the command at ``accel_mps2`` (as a vector;
    the authors' code ramps v_d = acc t) and the yaw rate toward its command at ``yaw_accel_radps2``.
    Position and yaw are their integrals from the start pose, so the reference is an absolute
    trajectory as in the code; height is constant, roll and pitch zero, omega_d = [0, 0, yaw rate].
    Stateful only in time: :meth:`horizon` must be called with non-decreasing ``t``. Without
    turning, the horizon is one compiled call (:func:`_straight_horizon`) when the compiled kernels
    are in force at construction (:mod:`rfmpc.jit`), else the numpy code it is tested against.
    """

    def __init__(
        self,
        robot: RobotParams,
        command: PlanarCommand,
        t0_s: float = 0.0,
        p0_world: np.ndarray | None = None,
        yaw0_rad: float = 0.0,
        accel_mps2: float = 0.5,
        yaw_accel_radps2: float = 1.0,
        height_m: float | None = None,
    ) -> None:
        if accel_mps2 <= 0.0 or yaw_accel_radps2 <= 0.0:
            raise ConfigError(f"ramp accelerations must be positive, got {accel_mps2}, {yaw_accel_radps2}")
        self._robot = robot
        self._accel = float(accel_mps2)
        self._yaw_accel = float(yaw_accel_radps2)
        self._height = robot.nominal_height_m if height_m is None else float(height_m)
        self._t = float(t0_s)
        p0 = np.zeros(3) if p0_world is None else np.asarray(p0_world, dtype=float)
        # now: x-y position [m], yaw [rad], heading-frame velocity [m/s] and yaw rate [rad/s], floats
        self._xy = (float(p0[0]), float(p0[1]))
        self._yaw = float(yaw0_rad)
        self._v_heading = (0.0, 0.0)
        self._yaw_rate = 0.0
        self.command = command
        self._rotation_key, self._rotations = None, None  # the latest _heading_rotations
        self._compiled = jit.compiled()

    def _profile(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Heading-frame velocity (len(tau), 2) and yaw rate (len(tau),) tau seconds after now."""
        target = np.array([self.command.vx, self.command.vy])
        gap = target - self._v_heading
        gap_norm = float(np.linalg.norm(gap))
        reach = np.minimum(tau, gap_norm / self._accel)[:, None]
        direction = gap / gap_norm if gap_norm > 0.0 else np.zeros(2)
        velocity = self._v_heading + self._accel * reach * direction
        yaw_gap = self.command.yaw_rate - self._yaw_rate
        yaw_rate = self._yaw_rate + np.sign(yaw_gap) * self._yaw_accel * np.minimum(
            tau, abs(yaw_gap) / self._yaw_accel
        )
        return velocity, yaw_rate

    def _straight(self, taus) -> list[tuple[float, float, float, float, float, float]]:
        """(x, y, v_x, v_y in {S}, v_x, v_y in the heading frame) at each time in ``taus`` [s] after
        now, without turning: in closed form, on floats.

        The heading-frame velocity moves along the gap to the command at the ramp's acceleration a
        until it is reached (after T = |gap| / a), so with c = min(tau, T) the velocity is
        v0 + a c e and the distance travelled v0 tau + a c (tau - c / 2) e (e = gap / |gap|).
        """
        x0, y0, vx0, vy0, ex, ey, reach_s, cos_yaw, sin_yaw = self._straight_start()
        rows = []
        for tau in taus:
            c = min(tau, reach_s)
            gained, travelled = self._accel * c, self._accel * c * (tau - 0.5 * c)
            vx, vy = vx0 + ex * gained, vy0 + ey * gained
            dx, dy = vx0 * tau + ex * travelled, vy0 * tau + ey * travelled
            rows.append(
                (
                    x0 + cos_yaw * dx - sin_yaw * dy, y0 + sin_yaw * dx + cos_yaw * dy,
                    cos_yaw * vx - sin_yaw * vy, sin_yaw * vx + cos_yaw * vy, vx, vy,
                )
            )  # fmt: skip
        return rows

    def _straight_start(self) -> tuple[float, ...]:
        """What :meth:`_straight` starts from: position x0, y0 [m] and heading-frame velocity vx0,
        vy0 [m/s] now, the unit gap to the command ex, ey, the time it takes T [s], and the cosine
        and sine of the yaw."""
        (vx0, vy0), (x0, y0) = self._v_heading, self._xy
        gx, gy = self.command.vx - vx0, self.command.vy - vy0
        gap = math.hypot(gx, gy)
        ex, ey = (gx / gap, gy / gap) if gap > 0.0 else (0.0, 0.0)
        return x0, y0, vx0, vy0, ex, ey, gap / self._accel, math.cos(self._yaw), math.sin(self._yaw)

    def _turning(self) -> bool:
        """Whether the yaw rate is, or is going to be, non-zero."""
        return not (self._yaw_rate == 0.0 and self.command.yaw_rate == 0.0)

    def _integrate(self, duration: float, intervals: int):
        """(xy, yaw, v_world, yaw_rate, v_heading) at the ``intervals`` + 1 equally spaced times of
        [0, duration] while turning: the trapezoidal rule on a <= 1 ms grid."""
        per_interval = max(1, int(np.ceil(duration / (intervals * _SUBSTEP_S) - 1e-9)))
        grid = np.linspace(0.0, duration, intervals * per_interval + 1)
        velocity, yaw_rate = self._profile(grid)
        step = np.diff(grid)
        yaw = self._yaw + np.concatenate(([0.0], np.cumsum(0.5 * step * (yaw_rate[1:] + yaw_rate[:-1]))))
        c, s = np.cos(yaw), np.sin(yaw)
        v_world = np.stack(
            [c * velocity[:, 0] - s * velocity[:, 1], s * velocity[:, 0] + c * velocity[:, 1]], 1
        )
        xy = self._xy + np.concatenate(
            (np.zeros((1, 2)), np.cumsum(0.5 * step[:, None] * (v_world[1:] + v_world[:-1]), axis=0))
        )
        samples = slice(None, None, per_interval)
        return xy[samples], yaw[samples], v_world[samples], yaw_rate[samples], velocity[samples]

    def advance(self, t_s: float) -> None:
        """Move the ramp's internal "now" to ``t_s`` (non-decreasing) [s]."""
        if t_s < self._t - 1e-12:
            raise ConfigError(f"VelocityRampReference time went backwards: {t_s} < {self._t}")
        duration = t_s - self._t
        if duration <= 0.0:
            return
        if not self._turning():
            ((x, y, _, _, vx, vy),) = self._straight((duration,))
            self._xy, self._v_heading, self._t = (x, y), (vx, vy), float(t_s)
            return
        xy, yaw, _, yaw_rate, v_heading = self._integrate(duration, 1)
        self._xy, self._yaw = tuple(xy[-1].tolist()), float(yaw[-1])
        self._v_heading, self._yaw_rate = tuple(v_heading[-1].tolist()), float(yaw_rate[-1])
        self._t = float(t_s)

    def horizon(self, t_s: float, contact: np.ndarray, dt_pred_s: float) -> HorizonReference:
        """Reference for an MPC update at ``t_s`` with an (N, 4) contact schedule, step ``dt_pred_s``."""
        self.advance(t_s)
        n = contact.shape[0]
        contact = np.asarray(contact, dtype=bool)
        if self._turning():
            return self._turning_horizon(contact, dt_pred_s * n)
        duration, height = dt_pred_s * n, self._height
        if self._compiled:
            weight = self._robot.mass_kg * GRAVITY_MPS2
            p, v, forces = _straight_horizon(
                self._straight_start(), self._accel, duration, height, contact, weight
            )
        else:
            rows = self._straight([duration * k / n for k in range(n + 1)])
            p = np.array([(x, y, height) for x, y, _, _, _, _ in rows])
            v = np.array([(vx, vy, 0.0) for _, _, vx, vy, _, _ in rows])
            forces = weight_sharing_forces(contact, self._robot.mass_kg)
        return HorizonReference(p, v, self._heading_rotations(n + 1), np.zeros((n + 1, 3)), forces, contact)

    def _turning_horizon(self, contact: np.ndarray, duration: float) -> HorizonReference:
        """:meth:`horizon` while turning, over ``duration`` = N T_pred [s] (numpy)."""
        n = contact.shape[0]
        xy, yaw, v_world, yaw_rate, _ = self._integrate(duration, n)
        p = np.empty((n + 1, 3))
        p[:, :2] = xy
        p[:, 2] = self._height
        v = np.zeros((n + 1, 3))
        v[:, :2] = v_world
        rotations = np.zeros((n + 1, 3, 3))
        c, s = np.cos(yaw), np.sin(yaw)
        rotations[:, 0, 0], rotations[:, 0, 1], rotations[:, 1, 0], rotations[:, 1, 1] = c, -s, s, c
        rotations[:, 2, 2] = 1.0  # Rz(yaw)
        omega = np.zeros((n + 1, 3))
        omega[:, 2] = yaw_rate
        forces = weight_sharing_forces(contact, self._robot.mass_kg)
        return HorizonReference(p, v, rotations, omega, forces, contact)

    def _heading_rotations(self, count: int) -> np.ndarray:
        """(count, 3, 3) copies of Rz(yaw) at the current yaw (held while not turning)."""
        if self._rotation_key != (self._yaw, count):
            c, s = np.cos(np.full(count, self._yaw)), np.sin(np.full(count, self._yaw))
            rotations = np.zeros((count, 3, 3))
            rotations[:, 0, 0], rotations[:, 0, 1], rotations[:, 1, 0], rotations[:, 1, 1] = c, -s, s, c
            rotations[:, 2, 2] = 1.0
            self._rotation_key, self._rotations = (self._yaw, count), rotations
        return self._rotations.copy()
