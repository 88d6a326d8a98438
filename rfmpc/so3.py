"""SO(3) and so(3) helpers: hat, vee, exponential and logarithm maps, and the matrix N of eq. 14.

Conventions (paper Sec. II-A, authors' ``hatMap.m`` / ``veeMap.m``): ``hat(v) @ w == cross(v, w)``;
``vec`` stacks columns (column-major), so ``vec(hat(v)) == N @ v``. Quaternions, where a sensor or
a wire frame carries one, are (w, x, y, z) and converted to rotation matrices at that edge.
"""

from __future__ import annotations

import math

import numpy as np

SMALL_ANGLE_RAD = 1e-8
"""Below this angle [rad] the logarithm is the skew part's first-order series."""
AXIS_FROM_SKEW_MIN_SIN = 1e-3
"""With cos < 0 and sin at or below this, the logarithm takes its axis from the symmetric part."""

N_HAT = np.array(
    [
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, -1.0],
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [-1.0, 0.0, 0.0],
        [0.0, 0.0, 0.0],
    ]
)
"""(9, 3) constant N with vec(hat(v)) = N v, vec column-major (eq. 14)."""

N_HAT_PINV = 0.5 * N_HAT.T
"""(3, 9) left pseudo-inverse N^+ of N (N^+ N = I), used in eq. 21."""


def hat(v: np.ndarray) -> np.ndarray:
    """(3,) vector -> (3, 3) skew-symmetric matrix with hat(v) @ w = v x w."""
    x, y, z = v.tolist() if isinstance(v, np.ndarray) else v  # floats: numpy scalars are slow here
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis of (..., 3) arrays (broadcast), without np.cross's overhead (several
    times slower on small inputs)."""
    a, b = np.asarray(a), np.asarray(b)
    if a.ndim == 1 and b.ndim == 1:
        return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])
    if a.ndim == 1 and b.ndim == 2:  # one vector times many: the rows b_i hat(a)^T
        return b @ hat(a).T
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def vee(m: np.ndarray) -> np.ndarray:
    """(3, 3) skew-symmetric matrix -> (3,) vector; inverse of :func:`hat`."""
    return np.array([m[2, 1], m[0, 2], m[1, 0]])


def vec(m: np.ndarray) -> np.ndarray:
    """(3, 3) -> (9,) column-major vectorisation, as MATLAB's ``m(:)``."""
    return np.asarray(m).reshape(-1, order="F")


def exp(v: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) [rad] -> rotation matrix (3, 3), Rodrigues' formula.

    R = cos(t) I + (sin(t)/t) hat(v) + ((1 - cos(t))/t^2) v v^T, t = |v|, written out element by
    element (this runs four times per integration step), with Taylor series below t = 1e-4.
    """
    x, y, z = float(v[0]), float(v[1]), float(v[2])
    t2 = x * x + y * y + z * z
    if t2 < 1e-8:
        a, b, c = (
            1.0 - t2 / 6.0 + t2 * t2 / 120.0,
            0.5 - t2 / 24.0 + t2 * t2 / 720.0,
            1.0 - t2 / 2.0 + t2 * t2 / 24.0,
        )
    else:
        t = np.sqrt(t2)
        c = float(np.cos(t))
        a, b = float(np.sin(t)) / t, (1.0 - c) / t2
    bx, by, bz = b * x, b * y, b * z
    return np.array(
        [
            [c + bx * x, bx * y - a * z, bx * z + a * y],
            [bx * y + a * z, c + by * y, by * z - a * x],
            [bx * z - a * y, by * z + a * x, c + bz * z],
        ]
    )


def log(rotation: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) -> rotation vector (3,) with norm in [0, pi] [rad].

    Robust near the identity (series) and near pi (axis from the symmetric part), where the
    textbook formula ``theta / (2 sin theta) * vee(R - R^T)`` loses all precision.
    """
    r = np.asarray(rotation, dtype=float)
    cos_angle = 0.5 * (r[0, 0] + r[1, 1] + r[2, 2] - 1.0)
    skew = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    sin_angle = 0.5 * float(np.sqrt(skew @ skew))
    # atan2 keeps full precision at every angle, unlike arccos near 0 and pi.
    angle = float(np.arctan2(sin_angle, cos_angle))
    if angle < SMALL_ANGLE_RAD:
        return 0.5 * skew
    if cos_angle > 0.0 or sin_angle > AXIS_FROM_SKEW_MIN_SIN:
        return (angle / (2.0 * sin_angle)) * skew
    # Near pi the skew part vanishes: R + R^T = 2 cos I + 2 (1 - cos) a a^T, so the axis is the
    # best-conditioned column of the symmetric part; the skew part still fixes its sign.
    sym = 0.5 * (r + r.T) - cos_angle * np.eye(3)
    column = int(np.argmax(np.diag(sym)))
    axis = sym[:, column] / np.linalg.norm(sym[:, column])
    if axis @ skew < 0.0:
        axis = -axis
    return angle * axis


def project_to_so3(m: np.ndarray) -> np.ndarray:
    """Nearest rotation matrix (Frobenius norm) to a (3, 3) matrix, via the SVD."""
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))
    return u @ np.diag([1.0, 1.0, d]) @ vt


def rot_x(angle: float) -> np.ndarray:
    """Rotation about x by ``angle`` [rad]."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> np.ndarray:
    """Rotation about y by ``angle`` [rad]."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle: float) -> np.ndarray:
    """Rotation about z by ``angle`` [rad]."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


_SKEW_PLUS = np.array([7, 2, 3])
_SKEW_MINUS = np.array([5, 6, 1])


def log_many(rotations: np.ndarray) -> np.ndarray:
    """(K, 3, 3) rotation matrices -> (K, 3) rotation vectors, vectorised :func:`log`.

    Rotations within the near-pi band (cos < 0 and sin <= 1e-3), where the axis must come from
    the symmetric part, fall back to :func:`log` one by one.
    """
    r = np.asarray(rotations, dtype=float)
    flat = r.reshape(-1, 9)
    cos_angle = 0.5 * (flat[:, 0] + flat[:, 4] + flat[:, 8] - 1.0)
    skew = flat[:, _SKEW_PLUS] - flat[:, _SKEW_MINUS]  # (R32 - R23, R13 - R31, R21 - R12)
    sin_angle = 0.5 * np.sqrt((skew * skew).sum(axis=1))
    angle = np.arctan2(sin_angle, cos_angle)
    scale = np.where(angle < SMALL_ANGLE_RAD, 0.5, angle / (2.0 * np.maximum(sin_angle, 1e-300)))
    out = scale[:, None] * skew
    near_pi = (cos_angle <= 0.0) & (sin_angle <= AXIS_FROM_SKEW_MIN_SIN)
    for index in np.flatnonzero(near_pi):
        out[index] = log(r[index])
    return out


def rotation_from_quaternion(quaternion_wxyz) -> np.ndarray:
    """(3, 3) rotation of a unit quaternion (w, x, y, z) (Hamilton convention, body to world).

    The quaternion is normalised first (a sensor's is unit only to its float precision). Runs on
    Python floats: it is called once per IMU sample.
    """
    w, x, y, z = (float(c) for c in quaternion_wxyz)
    scale = 2.0 / (w * w + x * x + y * y + z * z)
    xx, yy, zz = scale * x * x, scale * y * y, scale * z * z
    xy, xz, yz = scale * x * y, scale * x * z, scale * y * z
    wx, wy, wz = scale * w * x, scale * w * y, scale * w * z
    return np.array(
        [
            [1.0 - yy - zz, xy - wz, xz + wy],
            [xy + wz, 1.0 - xx - zz, yz - wx],
            [xz - wy, yz + wx, 1.0 - xx - yy],
        ]
    )


def quaternion_multiply(a, b) -> tuple[float, float, float, float]:
    """Hamilton product a b of two quaternions (w, x, y, z): the rotation b, then a."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def quaternion_from_rotation_vector(v) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z) of exp(hat(v)), v (3,) [rad]."""
    vx, vy, vz = (float(c) for c in v)
    angle = math.sqrt(vx * vx + vy * vy + vz * vz)
    if angle < SMALL_ANGLE_RAD:
        return 1.0, 0.5 * vx, 0.5 * vy, 0.5 * vz
    s = math.sin(0.5 * angle) / angle
    return math.cos(0.5 * angle), s * vx, s * vy, s * vz
