"""The closed loop of every study: a controller at its MPC rate over the SRB plant at 1 kHz (the
environments' loop, :class:`envs.loops.HeldForceLoop`), and a per-tick log."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from envs.loops import Disturbance, HeldForceLoop
from envs.srb_sim import SRBSimulator
from rfmpc import so3
from rfmpc.fall import STUDY_FALL, has_fallen
from rfmpc.locomotion import LocomotionController


@dataclass(frozen=True)
class Rollout:
    """Per-control-tick time series of one run (K ticks).

    Attributes:
        t: (K,) [s]; p, v: (K, 3) CoM position and velocity; R: (K, 3, 3); omega: (K, 3) body.
        p_d, v_d: (K, 3) and R_d: (K, 3, 3), omega_d: (K, 3): the reference at the tick.
        forces: (K, 4, 3) commanded forces; ok: (K,) bool QP solved; solve_ms: (K,) MPC update time.
        predicted_R: (K, N, 3, 3) the MPC's predicted rotations (eq. 5), for the Phi metric (eq. 45).
        external: (K, 3) the disturbance force at the tick [N].
        survived: the run ended without a fall or a non-finite state.
        end_s: simulated time when the run stopped: its duration, or when the fall was detected [s].
    """

    t: np.ndarray
    p: np.ndarray
    v: np.ndarray
    R: np.ndarray
    omega: np.ndarray
    p_d: np.ndarray
    v_d: np.ndarray
    R_d: np.ndarray
    omega_d: np.ndarray
    forces: np.ndarray
    ok: np.ndarray
    solve_ms: np.ndarray
    predicted_R: np.ndarray
    external: np.ndarray
    survived: bool
    end_s: float

    @property
    def fell_at_s(self) -> float | None:
        """When the fall was detected [s], or None for a run that survived."""
        return None if self.survived else self.end_s

    def orientation_error(self) -> np.ndarray:
        """(K, 3) log(R_d^T R)^vee, eq. 44 [rad]."""
        return so3.log_many(np.transpose(self.R_d, (0, 2, 1)) @ self.R)


def fallen(sim: SRBSimulator) -> bool:
    """The body is down against the plant's ground (:data:`rfmpc.fall.STUDY_FALL`)."""
    return has_fallen(sim.state, STUDY_FALL, sim.ground.point_world, sim.ground.normal_world)


def run(
    controller: LocomotionController,
    sim: SRBSimulator,
    duration_s: float,
    control_dt_s: float,
    disturbance: Disturbance | None = None,
    fall_check: Callable[[SRBSimulator], bool] = fallen,
) -> Rollout:
    """Run the loop (:class:`envs.loops.HeldForceLoop`) for ``duration_s``, stopping early (not
    surviving) if ``fall_check`` fires after a control period."""
    substeps = max(1, round(control_dt_s / sim.physics_dt_s))
    ticks = round(duration_s / control_dt_s)
    if ticks < 1:
        raise ValueError(f"a run needs at least one control period ({control_dt_s} s), got {duration_s} s")
    loop = HeldForceLoop(controller, sim, substeps, disturbance)
    names = ("t", "p", "v", "R", "omega", "p_d", "v_d", "R_d", "omega_d", "forces", "ok", "solve_ms")
    log: dict[str, list] = {name: [] for name in (*names, "predicted_R", "external")}
    survived = True
    for _ in range(ticks):
        t, state = loop.t_s, sim.state
        wrench = disturbance(t) if disturbance is not None else None
        (command,) = loop.run(substeps)
        reference = command.reference
        values = (
            t, state.p_com_world, state.v_com_world, state.R_world_from_body, state.omega_body,
            reference.p_com_world[0], reference.v_com_world[0], reference.R_world_from_body[0],
            reference.omega_body[0], command.mpc.forces_world, command.mpc.ok, 1e3 * command.mpc.total_time_s,
        )  # fmt: skip
        for name, value in zip(names, values):
            log[name].append(value)
        log["predicted_R"].append(command.mpc.predicted_rotations())
        log["external"].append(np.zeros(3) if wrench is None else wrench.force_world)
        if fall_check(sim):
            survived = False
            break
    arrays = {name: np.asarray(values) for name, values in log.items()}
    return Rollout(**arrays, survived=survived, end_s=float(loop.t_s))
