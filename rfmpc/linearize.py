"""Variation-based linearization of the SRB dynamics, paper eqs. 5-26 (corrected).

The MPC state is x = [p, p_dot, xi, omega] (12,): CoM position and velocity in {S}, the tangent
vector xi with R = R_op (I + hat(xi)) (eq. 5), and the body angular velocity. The input is the
variation du = u - u_op (12,) of the four world-frame ground-reaction forces, legs FL, FR, HL, HR.
The result is the discrete affine model x+ = A x + B du + d of eq. 26, forward Euler with step dt.

Corrections to the paper (derivation and check in docs/theory.md): the omega-xi block uses
hat(R_op^T tau_op) - G hat(omega_op) with G = hat(I omega_op) - hat(omega_op) I; the paper's
hat(tau_op) is in the wrong frame. The xi rows use the closed form of eq. 21,
xi+ = (I - dt/2 hat(omega_op)) xi + dt omega, which equals the Kronecker expression exactly.
"""

from __future__ import annotations

import numpy as np

from rfmpc import so3
from rfmpc.errors import ShapeError
from rfmpc.srb import GRAVITY_WORLD

_I3 = np.eye(3)


class AffineModelWorkspace:
    """Preallocated A, B, d of eq. 26 for one mass, inertia and dt, refilled in place every tick.

    The constant blocks (identity, dt couplings, dt/M force gain) are written once; :meth:`update`
    writes only the blocks that depend on the operating point. The returned arrays are the
    workspace's own and are overwritten by the next call.
    """

    # Entries of hat(r) for r = (x, y, z): (row, column, component, sign).
    _HAT_ROWS = np.array([0, 0, 1, 1, 2, 2])
    _HAT_COLS = np.array([1, 2, 0, 2, 0, 1])
    _HAT_COMPONENT = np.array([2, 1, 2, 0, 1, 0])
    _HAT_SIGN = np.array([-1.0, 1.0, 1.0, -1.0, -1.0, 1.0])

    def __init__(self, mass: float, inertia_body: np.ndarray, dt: float) -> None:
        self.mass = float(mass)
        self.dt = float(dt)
        self.inertia = np.array(inertia_body, dtype=float)
        self.dt_inertia_inv = self.dt * np.linalg.inv(self.inertia)
        self.A = np.eye(12)
        self.A[0:3, 3:6] = self.dt * _I3
        self.A[6:9, 9:12] = self.dt * _I3
        self.B = np.zeros((12, 12))
        self.B[3:6, :] = np.tile((self.dt / self.mass) * _I3, (1, 4))
        self.d = np.zeros(12)
        self._lever_hats = np.zeros((3, 12))
        legs = np.arange(4)
        self._lever_rows = np.repeat(self._HAT_ROWS[None, :], 4, axis=0).reshape(-1)
        self._lever_cols = (3 * legs[:, None] + self._HAT_COLS[None, :]).reshape(-1)
        self._lever_legs = np.repeat(legs, 6)
        self._lever_components = np.tile(self._HAT_COMPONENT, 4)
        self._lever_signs = np.tile(self._HAT_SIGN, 4)
        self.gravity_dt = self.dt * GRAVITY_WORLD

    def update(
        self, R_op: np.ndarray, omega_op: np.ndarray, p_op: np.ndarray, u_op: np.ndarray, p_feet: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A (12, 12), B (12, 12), d (12,) about the operating point; arguments as :func:`discrete_affine`."""
        dt, inertia, dt_inv_inertia = self.dt, self.inertia, self.dt_inertia_inv
        levers = p_feet - p_op
        lever_hats = self._lever_hats
        lever_hats[self._lever_rows, self._lever_cols] = (
            self._lever_signs * levers[self._lever_legs, self._lever_components]
        )
        u_flat = u_op.reshape(-1)
        f_op = u_op.sum(axis=0)
        tau_op = lever_hats @ u_flat  # sum_i r_i x u_i, world frame
        omega_hat = so3.hat(omega_op)
        inertia_omega = inertia @ omega_op
        spin = so3.hat(inertia_omega) - omega_hat @ inertia  # G of eqs. 22-23
        rt = R_op.T
        rt_f_hat = rt @ so3.hat(f_op)  # C_p of eq. 23
        rt_tau = rt @ tau_op

        a = self.A
        a[6:9, 6:9] = _I3 - (0.5 * dt) * omega_hat
        a[9:12, 0:3] = dt_inv_inertia @ rt_f_hat
        a[9:12, 6:9] = dt_inv_inertia @ (so3.hat(rt_tau) - spin @ omega_hat)
        a[9:12, 9:12] = _I3 + dt_inv_inertia @ spin
        self.B[9:12, :] = dt_inv_inertia @ (rt @ lever_hats)
        d = self.d
        d[3:6] = (dt / self.mass) * f_op + self.gravity_dt
        d[9:12] = dt_inv_inertia @ (omega_hat @ inertia_omega + rt_tau - rt_f_hat @ p_op)
        return a, self.B, d


def discrete_affine(
    R_op: np.ndarray,
    omega_op: np.ndarray,
    p_op: np.ndarray,
    u_op: np.ndarray,
    p_feet: np.ndarray,
    mass: float,
    inertia_body: np.ndarray,
    dt: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Discrete affine SRB model about an operating point, eq. 26 (fresh arrays).

    Args:
        R_op: (3, 3) operating-point rotation, body to world.
        omega_op: (3,) operating-point angular velocity in {B} [rad/s].
        p_op: (3,) operating-point CoM position in {S} [m].
        u_op: (4, 3) operating-point ground-reaction forces in {S} [N].
        p_feet: (4, 3) foot positions in {S} [m]; lever arms r_i = p_feet[i] - p_op.
        mass: M [kg].
        inertia_body: (3, 3) I_B in {B}, or its (3,) principal moments [kg m^2].
        dt: prediction step [s].

    Returns:
        A (12, 12), B (12, 12), d (12,) with x+ = A x + B du + d, du = u - u_op.

    Raises:
        ShapeError: an argument has the wrong shape or is not finite.
    """
    inertia = np.asarray(inertia_body, dtype=float)
    if inertia.shape == (3,):
        inertia = np.diag(inertia)
    arrays = {
        "R_op": (np.asarray(R_op, dtype=float), (3, 3)),
        "omega_op": (np.asarray(omega_op, dtype=float), (3,)),
        "p_op": (np.asarray(p_op, dtype=float), (3,)),
        "u_op": (np.asarray(u_op, dtype=float), (4, 3)),
        "p_feet": (np.asarray(p_feet, dtype=float), (4, 3)),
        "inertia_body": (inertia, (3, 3)),
    }
    for name, (value, shape) in arrays.items():
        if value.shape != shape or not np.isfinite(value).all():
            raise ShapeError(f"{name} must be a finite array of shape {shape}, got shape {value.shape}")
    if not (np.isfinite(mass) and mass > 0.0 and np.isfinite(dt) and dt > 0.0):
        raise ShapeError(f"mass and dt must be positive and finite, got {mass!r}, {dt!r}")
    workspace = AffineModelWorkspace(mass, inertia, dt)
    return workspace.update(*(arrays[name][0] for name in ("R_op", "omega_op", "p_op", "u_op", "p_feet")))


def chart_transition(R_from: np.ndarray, R_to: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First-order change of the xi chart from R_from to R_to (used by scheme 1).

    With R = R_from exp(hat(xi)) ~ R_to exp(hat(xi')), to first order xi' = E^T xi + log(E^T),
    E = R_from^T R_to (first-order Baker-Campbell-Hausdorff). Returns (E^T (3, 3), log(E^T) (3,)).
    """
    e_t = R_to.T @ R_from
    return e_t, so3.log(e_t)
