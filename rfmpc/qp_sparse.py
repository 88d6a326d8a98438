"""The MPC QP in the authors' sparse form (eq. 38; ``fcn_get_QP_form_eta.m``), built from scratch.

Decision variable z = [du_0; x_1; du_1; x_2; ...; du_{N-1}; x_N] (24N,), all four legs kept, the
dynamics as 12N equalities and 6 inequality rows per leg and step (friction pyramid and
fz_min <= u_z <= fz_max, so a swing leg gets the box 0 <= u_z <= 0). This is the formulation of the
paper's MATLAB code; the package solves the condensed form of :mod:`rfmpc.qp`. It is kept as the
independent oracle of the tests and as the "naive pipeline" of ``python -m rfmpc.bench``.
"""

from __future__ import annotations

import numpy as np
import qpsolvers
import scipy.sparse as sp

from rfmpc import so3
from rfmpc.config import MPCConfig
from rfmpc.linearize import discrete_affine
from rfmpc.reference import HorizonReference
from rfmpc.robot import RobotParams
from rfmpc.srb import BodyState


def build_sparse_qp(
    config: MPCConfig,
    A: np.ndarray,
    B: np.ndarray,
    d: np.ndarray,
    x0: np.ndarray,
    x_ref: np.ndarray,
    u_ref: np.ndarray,
    u_op: np.ndarray,
    fz_max: np.ndarray,
) -> qpsolvers.Problem:
    """The sparse QP of one scheme-2 MPC update (pyramid constraints).

    Args:
        config: horizon, weights, decay, mu, fz_min_N.
        A, B, d: (12, 12), (12, 12), (12,) model x+ = A x + B du + d, du = u - u_op.
        x0: (12,) initial MPC state; x_ref: (N, 12) state targets for x_1..x_N.
        u_ref: (N, 12) desired forces; u_op: (12,) operating-point forces [N].
        fz_max: (N, 4) upper normal-force bound per leg and step (0 on swing legs) [N].
    """
    n = config.horizon
    decay = config.decay ** np.arange(n)
    q_stage = np.tile(config.q_array, (n, 1))
    q_stage[-1] = config.q_terminal_array
    r_stage = np.tile(config.r_array, 4)
    hessian_diag = np.concatenate([np.concatenate([g * r_stage, g * q]) for g, q in zip(decay, q_stage)])
    gradient = np.concatenate(
        [
            np.concatenate([g * r_stage * (u_op - u_ref[k]), -g * q_stage[k] * x_ref[k]])
            for k, g in enumerate(decay)
        ]
    )
    eye = sp.identity(12, format="csc")
    blocks = [[None] * (2 * n) for _ in range(n)]
    for k in range(n):
        blocks[k][2 * k] = sp.csc_matrix(-B)
        blocks[k][2 * k + 1] = eye
        if k > 0:
            blocks[k][2 * k - 1] = sp.csc_matrix(-A)
    a_eq = sp.bmat(blocks, format="csc")
    b_eq = np.tile(d, n)
    b_eq[:12] += A @ x0

    mu = config.mu
    leg_rows = np.array(
        [[1, 0, -mu], [-1, 0, -mu], [0, 1, -mu], [0, -1, -mu], [0, 0, 1], [0, 0, -1]], dtype=float
    )
    per_step = sp.hstack([sp.kron(sp.identity(4), leg_rows), sp.csc_matrix((24, 12))])
    g_ineq = sp.block_diag([per_step] * n, format="csc")
    ux, uy, uz = u_op[0::3], u_op[1::3], u_op[2::3]
    # Leg-steps with a zero normal-force bound are held at zero (the condensed form drops them).
    inactive = fz_max <= 1e-9
    fz_upper = np.where(inactive, 0.0, fz_max)
    fz_lower = np.where(inactive, 0.0, config.fz_min_N)
    h_ineq = np.concatenate(
        [
            np.column_stack(
                [
                    mu * uz - ux,
                    mu * uz + ux,
                    mu * uz - uy,
                    mu * uz + uy,
                    fz_upper[k] - uz,
                    uz - fz_lower[k],
                ]
            ).reshape(-1)
            for k in range(n)
        ]
    )
    return qpsolvers.Problem(sp.diags(hessian_diag, format="csc"), gradient, g_ineq, h_ineq, a_eq, b_eq)


def first_step_forces(solution: np.ndarray, u_op: np.ndarray) -> np.ndarray:
    """(24N,) sparse-QP solution -> (4, 3) first-step forces u_op + du_0 [N]."""
    return (u_op + solution[:12]).reshape(4, 3)


def sparse_qp_at_operating_point(
    config: MPCConfig,
    robot: RobotParams,
    state: BodyState,
    p_feet_world: np.ndarray,
    reference: HorizonReference,
    u_op: np.ndarray,
) -> qpsolvers.Problem:
    """The whole scheme-2 update in the authors' form: linearize at (state, u_op (4, 3)), build sparse."""
    r_op = state.R_world_from_body
    a, b, d = discrete_affine(
        r_op, state.omega_body, state.p_com_world, u_op, p_feet_world,
        robot.mass_kg, robot.inertia_matrix, config.dt_pred_s,
    )  # fmt: skip
    x0 = np.concatenate([state.p_com_world, state.v_com_world, np.zeros(3), state.omega_body])
    xi_target = -np.stack([so3.log(rd.T @ r_op) for rd in reference.R_world_from_body[1:]])
    x_ref = np.concatenate(
        [reference.p_com_world[1:], reference.v_com_world[1:], xi_target, reference.omega_body[1:]], axis=1
    )
    fz_max = config.fz_max_factor * reference.forces_world[:, :, 2]
    forces_ref = reference.forces_world.reshape(-1, 12)
    return build_sparse_qp(config, a, b, d, x0, x_ref, forces_ref, np.asarray(u_op).reshape(-1), fz_max)
