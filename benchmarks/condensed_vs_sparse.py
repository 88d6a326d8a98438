"""Why the QP is condensed: the sparse form (eq. 38) on proxsuite's sparse backend, for comparison.

``python benchmarks/condensed_vs_sparse.py`` replays the walking-trot operating points of
``rfmpc.bench`` through the authors' sparse 24N-variable QP (all legs kept, swing legs boxed at
0 <= fz <= 0), built with scipy.sparse and solved by one persistent, warm-started proxsuite sparse
solver, and prints its build and solve times and its first-step force error against RF-MPC's
condensed solution. The condensed pipeline's own timings are those of ``python -m rfmpc.bench``.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import proxsuite
import scipy.sparse as sp

from rfmpc.bench import trot_operating_points
from rfmpc.config import SIM_TROT_WALK
from rfmpc.mpc import RFMPC
from rfmpc.qp_sparse import first_step_forces, sparse_qp_at_operating_point
from rfmpc.robot import PANTHER


def main(ticks: int = 200) -> None:
    """Print one row per horizon."""
    print(f"{'':4} {'build p50':>10} {'solve p50':>10} {'solve p99':>10} {'max |dF| vs condensed':>22}")
    for horizon in (6, 10):
        config = replace(SIM_TROT_WALK, horizon=horizon)
        condensed = RFMPC(config)
        solver = None
        build_s, solve_s, errors = [], [], []
        for point in trot_operating_points(config, ticks):
            state, reference = point.state, point.reference
            start = time.perf_counter()
            problem = sparse_qp_at_operating_point(
                config, PANTHER, state, point.p_feet_world, reference, point.u_op
            )
            u_op = point.u_op.reshape(-1)
            hessian, eq, ineq = sp.csc_matrix(problem.P), sp.csc_matrix(problem.A), sp.csc_matrix(problem.G)
            lower = np.full(ineq.shape[0], -1e20)
            middle = time.perf_counter()
            if solver is None:
                solver = proxsuite.proxqp.sparse.QP(hessian.shape[0], eq.shape[0], ineq.shape[0])
                solver.settings.eps_abs = 1e-8
                solver.settings.eps_rel = 0.0
                solver.init(hessian, problem.q, eq, problem.b, ineq, lower, problem.h)
                solver.solve()
                solver.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            else:
                solver.update(H=hessian, g=problem.q, A=eq, b=problem.b, C=ineq, l=lower, u=problem.h)
                solver.solve()
            end = time.perf_counter()
            build_s.append(middle - start)
            solve_s.append(end - middle)
            condensed.reset(point.u_op)
            forces = condensed.update(state, point.p_feet_world, reference).forces_world
            errors.append(np.abs(first_step_forces(solver.results.x, u_op) - forces).max())
        print(
            f"N{horizon:<3} {np.median(build_s) * 1e6:>8.0f}us {np.median(solve_s) * 1e6:>8.0f}us "
            f"{np.percentile(solve_s, 99) * 1e6:>8.0f}us {max(errors):>21.2g}N"
        )


if __name__ == "__main__":
    main()
