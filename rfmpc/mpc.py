"""RF-MPC: the representation-free MPC of Ding et al. (T-RO 2021), one update per control tick.

Per tick: linearize the SRB dynamics (eq. 26) about the operating point (scheme 2, default) or
about the reference (scheme 1), condense the QP of eqs. 27-39, solve it with a persistent solver,
and return the first-step forces. The operating-point force u_op becomes the applied force only
after a successful solve; a failed or infeasible solve never raises and never touches u_op.
Fallback on failure (documented contract): hold u_op on legs in stance now (legs that had no held
force get their reference force u_d), zero on swing legs. With a time budget, a solution found
after it is discarded the same way (status LATE): a real-time loop acts on no stale plan.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from rfmpc import jit, qp_dual, qp_kernels, so3
from rfmpc.config import ForceConstraint, Linearization, MPCConfig
from rfmpc.errors import ShapeError
from rfmpc.euler import rotation_from_euler_zyx
from rfmpc.linearize import AffineModelWorkspace, chart_transition
from rfmpc.qp import CondensedQP, CondensedQPBuilder
from rfmpc.reference import HorizonReference
from rfmpc.robot import GRAVITY_MPS2, PANTHER, RobotParams
from rfmpc.solvers import (
    DEFAULT_SOLVER,
    DUAL_ACTIVE_SET_STATUS,
    DualActiveSetSolver,
    QPSolver,
    QPStatus,
    make_solver,
)
from rfmpc.srb import BodyState


@dataclass(frozen=True)
class MPCResult:
    """One MPC update.

    Attributes:
        status: solver outcome; ``ok`` is True only for a solved problem.
        forces_world: (4, 3) forces to apply now in {S} [N] (the fallback when not ok); finite.
        planned_forces_world: (N, 4, 3) the optimal force plan (the fallback repeated when not ok).
        predicted_states: (N, 12) predicted x_1..x_N in the MPC coordinates (NaN-free; zeros when
            not ok), with xi relative to ``chart_rotations``.
        chart_rotations: (N, 3, 3) the rotation each predicted xi_k is expressed about; None for
            the Euler-angle baseline, whose states hold Z-Y-X angles instead of xi.
        iterations: solver iterations (-1 where the backend does not say).
        solve_time_s: time in the QP solver [s] (where the update runs as one compiled call, that
            call's time, build included); total_time_s: linearize + build + solve [s].
    """

    status: QPStatus
    forces_world: np.ndarray
    planned_forces_world: np.ndarray
    predicted_states: np.ndarray
    chart_rotations: np.ndarray | None
    iterations: int
    solve_time_s: float
    total_time_s: float

    @property
    def ok(self) -> bool:
        """True when the QP was solved and the forces are its optimum."""
        return self.status is QPStatus.SOLVED

    def predicted_rotations(self) -> np.ndarray:
        """(N, 3, 3) predicted orientations.

        RF-MPC: R_k = R_chart,k (I + hat(xi_k)) (eq. 5), not exactly on SO(3). EA-MPC
        (``chart_rotations`` None): the rotations of the predicted Z-Y-X Euler angles.
        """
        if self.chart_rotations is None:
            return np.stack([rotation_from_euler_zyx(angles) for angles in self.predicted_states[:, 6:9]])
        xi = self.predicted_states[:, 6:9]
        return np.stack([r @ (np.eye(3) + so3.hat(x)) for r, x in zip(self.chart_rotations, xi)])


def _check_array(name: str, value: np.ndarray, shape: tuple[int, ...]) -> None:
    if value.shape != shape:
        raise ShapeError(f"{name} must have shape {shape}, got {value.shape}")


class ConvexMPC:
    """What every force-planning MPC of this package shares: u_op, QP builder, solver, fallback.

    Subclasses provide :meth:`_build`, the model and targets of one update; this class checks the
    inputs, solves, updates u_op only on success and otherwise returns the documented fallback.

    Args:
        config: horizon, weights and constraints (e.g. :data:`rfmpc.config.SIM_TROT_WALK`).
        robot: mass and inertia of the SRB model.
        solver: a name of :func:`rfmpc.solvers.make_solver` (default: the compiled dual active-set
            method, exact and deterministic; "proxsuite", "daqp", "quadprog" or any qpsolvers name),
            or a solver object.

    Attributes:
        time_budget_s: None (default: no budget), or the longest an update may take [s], wall
            time from its start; a solution found later is discarded: the update returns the
            fallback with status LATE and u_op unchanged. Wall time makes results depend on the
            computer's load: simulations leave it None.
    """

    def __init__(
        self, config: MPCConfig, robot: RobotParams = PANTHER, solver: str | QPSolver = DEFAULT_SOLVER
    ):
        self.time_budget_s: float | None = None
        self.config = config
        self.robot = robot
        self.solver = make_solver(solver) if isinstance(solver, str) else solver
        self._builder = CondensedQPBuilder(config)
        self._compiled = jit.compiled()
        n = config.horizon
        references = ((n, 4, 3), (n, 4), (n + 1, 3, 3), *[(n + 1, 3)] * 3)
        self._input_shapes = ((4, 3), *references, (3, 3), *[(3,)] * 3)
        self._u_op = np.zeros((4, 3))
        self.reset()

    @property
    def u_op(self) -> np.ndarray:
        """(4, 3) operating-point forces in {S} [N] (a copy)."""
        return self._u_op.copy()

    def reset(self, u_op: np.ndarray | None = None) -> None:
        """Set u_op (default: the weight shared by four legs, M g / 4 each, vertical)."""
        if u_op is None:
            self._u_op[:] = 0.0
            self._u_op[:, 2] = 0.25 * self.robot.mass_kg * GRAVITY_MPS2
        else:
            u_op = np.asarray(u_op, dtype=float)
            _check_array("u_op", u_op, (4, 3))
            if not np.isfinite(u_op).all():
                raise ShapeError("u_op must be finite")
            self._u_op[:] = u_op

    def _check_inputs(self, state: BodyState, p_feet_world: np.ndarray, reference: HorizonReference) -> None:
        n = self.config.horizon
        shapes = (
            p_feet_world.shape, reference.forces_world.shape, reference.contact.shape,
            reference.R_world_from_body.shape, reference.p_com_world.shape, reference.v_com_world.shape,
            reference.omega_body.shape, state.R_world_from_body.shape, state.p_com_world.shape,
            state.v_com_world.shape, state.omega_body.shape,
        )  # fmt: skip
        if shapes == self._input_shapes:
            return
        _check_array("p_feet_world", p_feet_world, (4, 3))
        _check_array("reference.forces_world", reference.forces_world, (n, 4, 3))
        _check_array("reference.contact", reference.contact, (n, 4))
        _check_array("reference.R_world_from_body", reference.R_world_from_body, (n + 1, 3, 3))
        for name in ("p_com_world", "v_com_world", "omega_body"):
            _check_array(f"reference.{name}", getattr(reference, name), (n + 1, 3))
        _check_array("state.R_world_from_body", state.R_world_from_body, (3, 3))
        for name in ("p_com_world", "v_com_world", "omega_body"):
            _check_array(f"state.{name}", getattr(state, name), (3,))

    def _inputs_finite(self, state: BodyState, p_feet_world: np.ndarray, reference: HorizonReference) -> bool:
        if self._compiled:
            return qp_kernels.all_finite(
                state.p_com_world, state.v_com_world, state.R_world_from_body, state.omega_body,
                p_feet_world, reference.p_com_world, reference.v_com_world, reference.R_world_from_body,
                reference.omega_body, reference.forces_world,
            )  # fmt: skip
        arrays = (
            state.p_com_world, state.v_com_world, state.R_world_from_body, state.omega_body, p_feet_world,
            reference.p_com_world, reference.v_com_world, reference.R_world_from_body, reference.omega_body,
            reference.forces_world,
        )  # fmt: skip
        return bool(np.isfinite(np.concatenate([a.ravel() for a in arrays])).all())

    def update(self, state: BodyState, p_feet_world: np.ndarray, reference: HorizonReference) -> MPCResult:
        """One MPC tick. Shapes are checked (ShapeError); non-finite values give INVALID_INPUT.

        Before the solve, H must be finite (else FAILED), positive definite (else FAILED) and have
        an estimated condition number of at most :data:`rfmpc.qp_dual.CONDITION_LIMIT` (else
        ILL_CONDITIONED); the dual active-set solver makes the same check on its own
        factorisation, the others pay one extra Cholesky factorisation for it.
        """
        start = time.perf_counter()
        self._check_inputs(state, p_feet_world, reference)
        if not self._inputs_finite(state, p_feet_world, reference):
            return self._fallback(reference, QPStatus.INVALID_INPUT, 0.0, -1, start)
        qp, charts = self._build(state, p_feet_world, reference)
        if not np.isfinite(qp.H).all():  # a problem that overflowed: refused before the solve
            return self._fallback(reference, QPStatus.FAILED, 0.0, -1, start)
        if not isinstance(self.solver, DualActiveSetSolver):  # that one checks H itself
            verdict = DUAL_ACTIVE_SET_STATUS[qp_dual.hessian_check(qp.H)]
            if verdict is not QPStatus.SOLVED:
                return self._fallback(reference, verdict, 0.0, -1, start)
        output = self.solver.solve(qp)
        if output.x is None:
            return self._fallback(reference, output.status, output.solve_time_s, output.iterations, start)
        if self._late(time.perf_counter() - start):
            return self._fallback(reference, QPStatus.LATE, output.solve_time_s, output.iterations, start)
        plan = qp.plan(output.x, self.config.horizon)
        self._u_op[:] = plan[0]
        return MPCResult(
            status=QPStatus.SOLVED,
            forces_world=plan[0].copy(),
            planned_forces_world=plan,
            predicted_states=qp.predicted_states(output.x),
            chart_rotations=charts,
            iterations=output.iterations,
            solve_time_s=output.solve_time_s,
            total_time_s=time.perf_counter() - start,
        )

    def _late(self, elapsed_s: float) -> bool:
        """Whether an update ``elapsed_s`` [s] long overran :attr:`time_budget_s`."""
        return self.time_budget_s is not None and elapsed_s > self.time_budget_s

    def _build(
        self, state: BodyState, p_feet_world: np.ndarray, reference: HorizonReference
    ) -> tuple[CondensedQP, np.ndarray | None]:
        """The QP of this update and the chart rotations of its predicted xi (None: Euler angles)."""
        raise NotImplementedError

    def _targets(self, reference: HorizonReference, xi_target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = self.config.horizon
        x_ref = np.empty((n, 12))
        x_ref[:, 0:3] = reference.p_com_world[1:]
        x_ref[:, 3:6] = reference.v_com_world[1:]
        x_ref[:, 6:9] = xi_target
        x_ref[:, 9:12] = reference.omega_body[1:]
        fz_max = self.config.fz_max_factor * reference.forces_world[:, :, 2]
        return x_ref, fz_max

    def _fallback(
        self, reference: HorizonReference, status: QPStatus, solve_time: float, iterations: int, start: float
    ) -> MPCResult:
        """The documented fallback: hold u_op on stance legs, u_d where nothing is held, zero in swing."""
        n = self.config.horizon
        contact_now = reference.contact[0]
        desired = np.nan_to_num(reference.forces_world[0], nan=0.0, posinf=0.0, neginf=0.0)
        holds_force = np.abs(self._u_op).sum(axis=1) > 0.0
        forces = np.where(holds_force[:, None], self._u_op, desired)
        forces = np.where(contact_now[:, None], forces, 0.0)
        return MPCResult(
            status=status,
            forces_world=forces,
            planned_forces_world=np.broadcast_to(forces, (n, 4, 3)).copy(),
            predicted_states=np.zeros((n, 12)),
            chart_rotations=np.broadcast_to(np.eye(3), (n, 3, 3)),
            iterations=iterations,
            solve_time_s=solve_time,
            total_time_s=time.perf_counter() - start,
        )


_FUSED_STATUS = {**DUAL_ACTIVE_SET_STATUS, qp_kernels.UPDATE_INVALID_INPUT: QPStatus.INVALID_INPUT}
"""QPStatus of each code of :func:`rfmpc.qp_kernels.operating_point_update` (others: FAILED)."""


class RFMPC(ConvexMPC):
    """The RF-MPC controller of the paper: rotation-matrix SRB model, variation-based linearization.

    ``config.linearization`` picks scheme 2 (about the operating point, default) or scheme 1
    (about the reference); see :class:`ConvexMPC` for the arguments. With the compiled kernels in
    force at construction (:mod:`rfmpc.jit`), scheme 2 builds its QP in one compiled call
    (:func:`rfmpc.qp_kernels.operating_point_qp`), and with the default solver the whole update
    (checks, build, solve, plan) is one call (:func:`rfmpc.qp_kernels.operating_point_update`);
    the numpy code runs otherwise. Scheme 1 always runs in numpy.
    """

    def __init__(
        self, config: MPCConfig, robot: RobotParams = PANTHER, solver: str | QPSolver = DEFAULT_SOLVER
    ):
        super().__init__(config, robot, solver)
        self._model = AffineModelWorkspace(robot.mass_kg, robot.inertia_matrix, config.dt_pred_s)
        self._fused = (
            self._compiled
            and config.linearization is Linearization.OPERATING_POINT
            and isinstance(self.solver, DualActiveSetSolver)
        )
        self._leg_step_rows = self._builder.leg_step_rows

    @property
    def fused(self) -> bool:
        """Whether :meth:`update` is one compiled call (the compiled kernels, scheme 2, the dual
        active-set solver)."""
        return self._fused

    def update(self, state: BodyState, p_feet_world: np.ndarray, reference: HorizonReference) -> MPCResult:
        """One MPC tick (see :meth:`ConvexMPC.update`), as one compiled call where it can be."""
        if not self._fused:
            return super().update(state, p_feet_world, reference)
        start = time.perf_counter()
        self._check_inputs(state, p_feet_world, reference)
        code, steps, plan, predicted = qp_kernels.operating_point_update(
            state.R_world_from_body, state.omega_body, state.p_com_world, state.v_com_world, self._u_op,
            p_feet_world, *self.fused_arguments(reference),
        )  # fmt: skip
        elapsed = time.perf_counter() - start
        return self.fused_result(code, steps, plan, predicted, state, reference, start, elapsed)

    def fused_arguments(self, reference: HorizonReference) -> tuple:
        """The arguments of :func:`rfmpc.qp_kernels.operating_point_update` after the feet."""
        config, model = self.config, self._model
        q_diag, r_diag = self._builder.stage_weights
        return (
            reference.R_world_from_body, reference.p_com_world, reference.v_com_world, reference.omega_body,
            reference.forces_world.reshape(-1), reference.contact, model.mass, model.inertia,
            model.dt_inertia_inv, model.dt, model.gravity_dt, config.fz_max_factor,
            config.force_constraint is ForceConstraint.PYRAMID, q_diag, r_diag, self._leg_step_rows,
            self.solver.max_iter, model.A, model.B, model.d,
        )  # fmt: skip

    def fused_result(
        self, code: int, steps: int, plan: np.ndarray, predicted: np.ndarray, state: BodyState,
        reference: HorizonReference, start: float, elapsed: float,
    ) -> MPCResult:  # fmt: skip
        """The result of a compiled update that returned ``code``, ``steps`` and the (N*12,) plan and
        predicted states, begun at ``start`` (``time.perf_counter``) and ``elapsed`` [s] long; a
        solved one within the time budget becomes the next operating point's forces, the others
        the fallback."""
        if code != qp_kernels.UPDATE_SOLVED:
            return self._fallback(reference, _FUSED_STATUS.get(code, QPStatus.FAILED), elapsed, steps, start)
        if self._late(elapsed):
            return self._fallback(reference, QPStatus.LATE, elapsed, steps, start)
        n = self.config.horizon
        plan = plan.reshape(n, 4, 3)
        self._u_op[:] = plan[0]
        charts = np.empty((n, 3, 3))
        charts[:] = state.R_world_from_body
        return MPCResult(
            status=QPStatus.SOLVED,
            forces_world=plan[0].copy(),
            planned_forces_world=plan,
            predicted_states=predicted.reshape(n, 12),
            chart_rotations=charts,
            iterations=steps,
            solve_time_s=elapsed,
            total_time_s=time.perf_counter() - start,
        )

    def _build(
        self, state: BodyState, p_feet_world: np.ndarray, reference: HorizonReference
    ) -> tuple[CondensedQP, np.ndarray]:
        if self.config.linearization is Linearization.OPERATING_POINT:
            return self._build_operating_point(state, p_feet_world, reference)
        return self._build_reference(state, p_feet_world, reference)

    def _build_operating_point(
        self, state: BodyState, p_feet_world: np.ndarray, reference: HorizonReference
    ) -> tuple[CondensedQP, np.ndarray]:
        """Scheme 2: one model about (R, omega, p, u_op); cost error log(R_d^T R_op) + xi (eq. 32)."""
        config = self.config
        r_op = state.R_world_from_body
        if self._compiled:
            return self._build_operating_point_compiled(state, p_feet_world, reference)
        a, b, d = self._model.update(r_op, state.omega_body, state.p_com_world, self._u_op, p_feet_world)
        c = d - b @ self._u_op.reshape(-1)
        x0 = np.concatenate([state.p_com_world, state.v_com_world, np.zeros(3), state.omega_body])
        xi_target = -so3.log_many(reference.R_world_from_body[1:].transpose(0, 2, 1) @ r_op)
        x_ref, fz_max = self._targets(reference, xi_target)
        active = self._builder.active_legs(reference.contact, fz_max)
        u_ref = reference.forces_world.reshape(config.horizon, 12)
        qp = self._builder.build(a, b, c, x0, x_ref, u_ref, active, fz_max)
        return qp, np.repeat(r_op[None], config.horizon, axis=0)

    def _build_operating_point_compiled(
        self, state: BodyState, p_feet_world: np.ndarray, reference: HorizonReference
    ) -> tuple[CondensedQP, np.ndarray]:
        """Scheme 2 as :meth:`_build_operating_point`, linearization and condensing in one kernel."""
        config, model, builder = self.config, self._model, self._builder
        q_diag, r_diag = builder.stage_weights
        hessian, gradient, prediction, free, force_index, fz_upper = qp_kernels.operating_point_qp(
            state.R_world_from_body, state.omega_body, state.p_com_world, state.v_com_world, self._u_op,
            p_feet_world, reference.R_world_from_body, reference.p_com_world, reference.v_com_world,
            reference.omega_body, reference.forces_world.reshape(-1), model.mass, model.inertia,
            model.dt_inertia_inv, model.dt, model.gravity_dt, reference.contact, config.fz_max_factor,
            config.force_constraint is ForceConstraint.PYRAMID, q_diag, r_diag, model.A, model.B, model.d,
        )  # fmt: skip
        qp = builder.assemble(force_index, hessian, gradient, prediction, free, fz_upper)
        charts = np.empty((config.horizon, 3, 3))
        charts[:] = state.R_world_from_body
        return qp, charts

    def _build_reference(
        self, state: BodyState, p_feet_world: np.ndarray, reference: HorizonReference
    ) -> tuple[CondensedQP, np.ndarray]:
        """Scheme 1: step k linearized about (R_d,k, omega_d,k, p_d,k, u_d,k), xi in the chart of R_d,k."""
        config = self.config
        n = config.horizon
        a_seq = np.empty((n, 12, 12))
        b_seq = np.empty((n, 12, 12))
        c_seq = np.empty((n, 12))
        rotations = reference.R_world_from_body
        for k in range(n):
            u_lin = reference.forces_world[k]
            a, b, d = self._model.update(
                rotations[k], reference.omega_body[k], reference.p_com_world[k], u_lin, p_feet_world
            )
            e_t, offset = chart_transition(rotations[k], rotations[k + 1])
            a_seq[k], b_seq[k] = a, b
            a_seq[k, 6:9] = e_t @ a[6:9]
            b_seq[k, 6:9] = e_t @ b[6:9]
            c_seq[k] = d - b @ u_lin.reshape(-1)
            c_seq[k, 6:9] = e_t @ d[6:9] + offset - b_seq[k, 6:9] @ u_lin.reshape(-1)
        xi0 = so3.log(rotations[0].T @ state.R_world_from_body)
        x0 = np.concatenate([state.p_com_world, state.v_com_world, xi0, state.omega_body])
        x_ref, fz_max = self._targets(reference, np.zeros((n, 3)))
        active = self._builder.active_legs(reference.contact, fz_max)
        u_ref = reference.forces_world.reshape(n, 12)
        qp = self._builder.build(a_seq, b_seq, c_seq, x0, x_ref, u_ref, active, fz_max)
        return qp, rotations[1:]
