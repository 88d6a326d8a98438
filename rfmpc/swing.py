"""Swing-foot trajectories (paper Sec. IV-D): from lift-off to the foothold of eq. 50.

Each swing is one degree-5 Bezier curve in the swing phase s in [0, 1] (:mod:`rfmpc.bezier`), in the
world frame {S}, with the control points

    x, y:  p0, p0, p0, p1, p1, p1                        (a minimum-jerk step p0 -> p1)
    z:     z0, z0, z0 + c h, z1 + c h, z1, z1 - d         (c = 1.6: apex h above the chord for d = 0)

from the lift-off point p0 to the foothold p1, apex height h and touchdown depth d. The x-y motion
starts and ends at rest with zero acceleration: the foot leaves and meets the ground without
sliding. The z profile is the authors' code's (control points 0, 0, c h, c h, 0, -0.002 there):
the foot lifts off with zero vertical velocity and, for d > 0, arrives moving down at 5 d / T_sw,
ending d below the ground so that contact is made on time. Position, velocity and acceleration are
analytic: with the phase rate s_dot = 1 / T_sw, v = p'(s) s_dot and
a = p''(s) s_dot^2. :func:`swing_foot_point` evaluates one foot on Python floats; :func:`swing_feet`
is the compiled kernel of the four feet of a controller tick, tested against it.
"""

from __future__ import annotations

import math

import numpy as np

from rfmpc.errors import ConfigError, ShapeError
from rfmpc.jit import njit

APEX_FACTOR = 1.6
"""c: the bump 0, 0, c, c, 0, 0 peaks at 0.625 c at s = 1/2, so c = 1.6 puts the apex at h."""


def _checked(liftoff_world, foothold_world, height_m: float, touchdown_depth_m: float):
    p0 = np.asarray(liftoff_world, dtype=float)
    p1 = np.asarray(foothold_world, dtype=float)
    if p0.ndim != 2 or p0.shape[1] != 3 or p1.shape != p0.shape:
        raise ShapeError(f"lift-off and foothold must both be (K, 3), got {p0.shape} and {p1.shape}")
    for name, value in (("height_m", height_m), ("touchdown_depth_m", touchdown_depth_m)):
        if not (math.isfinite(value) and value >= 0.0):
            raise ConfigError(f"{name} must be finite and >= 0, got {value!r}")
    return p0, p1


def swing_control_points(
    liftoff_world: np.ndarray, foothold_world: np.ndarray, height_m: float, touchdown_depth_m: float = 0.0
) -> np.ndarray:
    """(K, 6, 3) Bezier control points of K swings in {S} [m]: the definition of the curve, which
    :func:`swing_foot_state` evaluates in closed form.

    Args:
        liftoff_world: (K, 3) foot positions at lift-off [m].
        foothold_world: (K, 3) footholds (touchdown points) [m].
        height_m: apex of the arc above the lift-off-to-foothold chord [m], >= 0.
        touchdown_depth_m: how far below the foothold the curve ends [m], >= 0.
    """
    p0, p1 = _checked(liftoff_world, foothold_world, height_m, touchdown_depth_m)
    points = np.stack([p0, p0, p0, p1, p1, p1], axis=1)
    bump = APEX_FACTOR * height_m
    points[:, 2, 2] += bump
    points[:, 3, 2] += bump
    points[:, 5, 2] -= touchdown_depth_m
    return points


def swing_foot_point(p0, p1, s: float, rate: float, height_m: float, touchdown_depth_m: float = 0.0):
    """Desired position, velocity and acceleration of one swing foot in {S}, on Python floats (the
    servo loop evaluates it every step for each swing leg).

    The curve of :func:`swing_control_points` in closed form: with m(s) = B3 + B4 + B5 =
    10 s^3 - 15 s^4 + 6 s^5 (the minimum-jerk step) and the bump b(s) = B2 + B3 = 10 s^2 (1 - s)^2,

        p(s) = p0 + (p1 - p0) m(s) + e_z (c h b(s) - d s^5).

    Args:
        p0, p1: lift-off point and foothold, three floats each [m].
        s: swing phase, clipped to [0, 1] (0 at lift-off, 1 at touchdown).
        rate: ds/dt = 1 / T_sw [1/s]; 0 holds the foot still on its curve.
        height_m, touchdown_depth_m: as in :func:`swing_control_points` (not checked here).

    Returns:
        (p [m], v [m/s], a [m/s^2]), three floats each.
    """
    s = min(max(s, 0.0), 1.0)
    s2, r = s * s, 1.0 - s
    s3 = s2 * s
    m = s3 * (10.0 - 15.0 * s + 6.0 * s2)
    dm, ddm = 30.0 * s2 * r * r * rate, 60.0 * s * (1.0 - 3.0 * s + 2.0 * s2) * rate * rate
    bump, depth = APEX_FACTOR * height_m, touchdown_depth_m
    dx, dy, dz = p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]
    z = p0[2] + dz * m + bump * 10.0 * s2 * r * r - depth * s3 * s2
    vz = dz * dm + (bump * 20.0 * s * r * (1.0 - 2.0 * s) - 5.0 * depth * s2 * s2) * rate
    az = dz * ddm + (bump * 20.0 * (1.0 - 6.0 * s + 6.0 * s2) - 20.0 * depth * s3) * rate * rate
    return (p0[0] + dx * m, p0[1] + dy * m, z), (dx * dm, dy * dm, vz), (dx * ddm, dy * ddm, az)


def swing_foot_state(
    liftoff_world: np.ndarray,
    foothold_world: np.ndarray,
    progress: np.ndarray,
    phase_rate_hz: np.ndarray,
    height_m: float,
    touchdown_depth_m: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`swing_foot_point` of K swing feet, checked: (p [m], v [m/s], a [m/s^2]) in {S}, each (K, 3).

    Args:
        liftoff_world, foothold_world, height_m, touchdown_depth_m: as in :func:`swing_control_points`.
        progress: (K,) swing phase s, clipped to [0, 1] (0 at lift-off, 1 at touchdown).
        phase_rate_hz: (K,) ds/dt = 1 / T_sw [1/s]; 0 holds the foot still on its curve.
    """
    p0, p1 = _checked(liftoff_world, foothold_world, height_m, touchdown_depth_m)
    s = np.asarray(progress, dtype=float)
    rate = np.asarray(phase_rate_hz, dtype=float)
    if s.shape != p0.shape[:1] or rate.shape != s.shape:
        raise ShapeError(f"progress, phase_rate_hz must be ({p0.shape[0]},), got {s.shape}, {rate.shape}")
    feet = [
        swing_foot_point(*args, height_m, touchdown_depth_m)
        for args in zip(p0.tolist(), p1.tolist(), s.tolist(), rate.tolist())
    ]
    return tuple(np.array([foot[k] for foot in feet]).reshape(-1, 3) for k in range(3))


_swing_foot_point = njit(swing_foot_point)


@njit
def swing_feet(
    feet, liftoff, footholds, swinging, lowered, progress, rate, heights_m, touchdown_depth_m, late_m
):
    """(3, 4, 3) desired position [m], velocity [m/s] and acceleration [m/s^2] in {S} of four feet:
    the legs in ``swinging`` (4,) bool on their swing curves (:func:`swing_foot_point`) from
    ``liftoff`` to ``footholds`` (4, 3) at ``progress`` and ``rate`` (4,) [1/s] with apex heights
    ``heights_m`` (4,) [m], those also in ``lowered`` ``late_m`` [m] lower; the others at ``feet``
    (4, 3), at rest."""
    out = np.zeros((3, 4, 3))
    for leg in range(4):
        if not swinging[leg]:
            out[0, leg, 0], out[0, leg, 1], out[0, leg, 2] = feet[leg, 0], feet[leg, 1], feet[leg, 2]
            continue
        p, v, a = _swing_foot_point(
            (liftoff[leg, 0], liftoff[leg, 1], liftoff[leg, 2]),
            (footholds[leg, 0], footholds[leg, 1], footholds[leg, 2]),
            progress[leg], rate[leg], heights_m[leg], touchdown_depth_m,
        )  # fmt: skip
        out[0, leg, 0], out[0, leg, 1], out[0, leg, 2] = p[0], p[1], p[2] - late_m if lowered[leg] else p[2]
        out[1, leg, 0], out[1, leg, 1], out[1, leg, 2] = v
        out[2, leg, 0], out[2, leg, 1], out[2, leg, 2] = a
    return out
