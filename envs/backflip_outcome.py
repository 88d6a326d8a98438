"""What one backflip on the multibody robot did: a per-step log and its outcome (paper Fig. 17).

:class:`FlipLog` records every servo step of a flip (the simulator's truth, joint angles, rates and
torques, which links touch the ground or the stage); :func:`flip_outcome` turns it into the measures
of one trial:

- ``diverged``: the simulation's state stopped being finite (the measures cover the run up to then);
- ``landed``: on its feet, upside down as planned: 0.5 s after the touchdown (the first foot
  contact after all four feet have left the ground) the body attitude is within 0.3 rad of the plan's landing
  attitude, no link other than a foot touched the ground or the stage in the whole trial, and no
  joint went beyond its range (:data:`rfmpc.robot.JOINT_LIMITS_RAD`, 0.02 rad of slack for the
  simulator's limit constraint);
- ``min_kappa_inv``: the smallest kappa^-1(T_Theta) of the Z-Y-X Euler-rate matrix (eq. 43) over the
  two stance phases: below 0.1 the body passed the Euler-singular (upright) pose;
- ``max_eR_stance_rad``, ``max_ep_stance_m``: the largest orientation error |log(R_d^T R)| and CoM
  position error against the plan in the stance phases;
- ``logR_y_monotonic``, ``pitch_monotonic``: whether log(R)^vee_y (unwrapped) and the Euler pitch theta only
  decrease from the start to the planned touchdown (the paper's Fig. 17 (c): log(R)^vee_y does, theta
  turns back at the singular pose);
- ``peak_landing_force_N``: the largest sum of the feet's normal forces after the touchdown;
- ``peak_knee_torque_Nm``, ``peak_torque_Nm``, ``peak_joint_speed_radps``, ``torque_saturation``
  (the fraction of steps with a joint at its torque limit), ``max_joint_excess_rad``;
- ``qp_failures``, ``mean_mpc_solve_ms``.
"""

from __future__ import annotations

import math

import numpy as np

from rfmpc import so3
from rfmpc.backflip import BackflipPlan
from rfmpc.euler import euler_rate_matrix, euler_zyx_from_rotation, inverse_condition_number
from rfmpc.mpc import MPCResult
from rfmpc.robot import JOINT_LIMITS_RAD
from rfmpc.srb import BodyState

LANDING_SETTLE_S = 0.5
"""The landing's attitude is judged this long after the touchdown [s]."""
LANDING_ATTITUDE_TOLERANCE_RAD = 0.3
JOINT_LIMIT_SLACK_RAD = 0.02
MONOTONIC_SLACK_RAD = 1e-3
"""A signal counts as monotonic if it never turns back by more than this [rad]."""
KNEES = [2, 5, 8, 11]
_LOW = np.tile([JOINT_LIMITS_RAD[j][0] for j in ("abad", "hip", "knee")], 4)
_HIGH = np.tile([JOINT_LIMITS_RAD[j][1] for j in ("abad", "hip", "knee")], 4)


def kappa_inverse(rotations: np.ndarray) -> np.ndarray:
    """(K,) kappa^-1(T_Theta) (eq. 43) of each rotation (K, 3, 3)."""
    return np.array(
        [inverse_condition_number(euler_rate_matrix(euler_zyx_from_rotation(r))) for r in rotations]
    )


def unwrapped_log_y(rotations: np.ndarray) -> np.ndarray:
    """(K,) log(R)^vee_y of rotations (K, 3, 3) along a motion, unwrapped past +-pi (a flip about y
    reaches -pi, where the log map jumps to +pi)."""
    return np.unwrap(so3.log_many(rotations)[:, 1])


def monotonic_decreasing(values: np.ndarray) -> bool:
    """True if ``values`` never rise more than :data:`MONOTONIC_SLACK_RAD` above their running minimum."""
    return bool(np.all(values - np.minimum.accumulate(values) <= MONOTONIC_SLACK_RAD))


class FlipLog:
    """Per servo step of one flip: time [s] on the plan's clock (0 at the flip's start), the true
    CoM position [m] and R_world_from_body, joint angles [rad], rates [rad/s] and applied torques
    [N m] (12,), feet touching (4,) and their normal forces [N], another link touching; and per MPC
    tick its result."""

    def __init__(self, foot_links: list[int]) -> None:
        self.foot_links = set(foot_links)
        self._feet_order = list(foot_links)
        self.t, self.p, self.R, self.q, self.dq, self.tau = [], [], [], [], [], []
        self.feet_down, self.foot_forces, self.body_contact = [], [], []
        self.mpc: list[MPCResult] = []

    def record(self, t_s: float, truth: BodyState, q, dq, tau, touching: set[int], foot_forces) -> None:
        """One servo step (``touching``: the robot's links in contact with ground or scenery;
        ``foot_forces``: (4,) normal forces on the feet [N])."""
        self.t.append(t_s)
        self.p.append(truth.p_com_world)
        self.R.append(truth.R_world_from_body)
        self.q.append(q)
        self.dq.append(dq)
        self.tau.append(tau)
        self.feet_down.append([link in touching for link in self._feet_order])
        self.foot_forces.append(foot_forces)
        self.body_contact.append(bool(touching - self.foot_links))

    def arrays(self) -> dict[str, np.ndarray]:
        """The log as arrays, one row per step."""
        return {
            "t": np.array(self.t), "p": np.array(self.p), "R": np.array(self.R), "q": np.array(self.q),
            "dq": np.array(self.dq), "tau": np.array(self.tau), "feet_down": np.array(self.feet_down),
            "foot_forces": np.array(self.foot_forces), "body_contact": np.array(self.body_contact),
        }  # fmt: skip


def _largest(values: np.ndarray) -> float:
    """The largest entry, NaN for none."""
    return float(values.max()) if values.size else math.nan


def flip_outcome(log: FlipLog, plan: BackflipPlan, torque_limit_Nm: float) -> dict:
    """The measures of one flip (see the module docstring) from its log."""
    a = log.arrays()
    finite = np.isfinite(a["p"]).all(axis=1) & np.isfinite(a["R"]).all(axis=(1, 2))
    diverged = not finite.all()
    a = {key: value[finite] for key, value in a.items()}  # a diverged run is judged up to its end
    t = a["t"]
    hind_liftoff, touchdown_plan = float(plan.phase_end_s[1]), float(plan.phase_end_s[2])
    stance = (t >= 0.0) & (t < hind_liftoff)
    flip = (t >= 0.0) & (t <= touchdown_plan)
    planned = plan.sample(t[stance])[0]
    planned_p = np.column_stack([planned[:, 0], np.zeros(len(planned)), planned[:, 1]])
    e_p = np.linalg.norm(a["p"][stance] - planned_p, axis=1)
    e_r = [np.linalg.norm(so3.log(so3.rot_y(theta).T @ r)) for theta, r in zip(planned[:, 2], a["R"][stance])]
    airborne = (t > hind_liftoff) & ~a["feet_down"].any(axis=1)
    touchdown_s = math.nan
    if airborne.any():
        after = (t > t[airborne][0]) & a["feet_down"].any(axis=1)
        touchdown_s = float(t[after][0]) if after.any() else math.nan
    settle_error = math.nan
    if math.isfinite(touchdown_s) and t[-1] >= touchdown_s + LANDING_SETTLE_S - 1e-9:
        k = int(np.searchsorted(t, touchdown_s + LANDING_SETTLE_S - 1e-9))
        landing_R = so3.rot_y(float(plan.states[-1, 2]))
        settle_error = float(np.linalg.norm(so3.log(landing_R.T @ a["R"][k])))
    excess = np.maximum(_LOW - a["q"], a["q"] - _HIGH).max(initial=0.0)
    excess = max(float(excess), 0.0)
    body_contact = bool(a["body_contact"][t >= 0.0].any())
    landing_forces = a["foot_forces"][t >= touchdown_s].sum(axis=1) if math.isfinite(touchdown_s) else []
    landed = (
        not diverged
        and math.isfinite(settle_error)
        and settle_error < LANDING_ATTITUDE_TOLERANCE_RAD
        and not body_contact
        and excess <= JOINT_LIMIT_SLACK_RAD
    )
    log_y = unwrapped_log_y(a["R"][flip])
    pitch = np.array([euler_zyx_from_rotation(r)[1] for r in a["R"][flip]])
    tau = np.abs(a["tau"][t >= 0.0])
    solve_ms = [1e3 * result.total_time_s for result in log.mpc]
    return {
        "landed": bool(landed),
        "touchdown_s": touchdown_s,
        "landing_attitude_error_rad": settle_error,
        "body_contact": body_contact,
        "peak_landing_force_N": float(max(landing_forces, default=0.0)),
        "max_joint_excess_rad": excess,
        "diverged": diverged,
        "min_kappa_inv": -_largest(-kappa_inverse(a["R"][stance])),
        "max_eR_stance_rad": _largest(np.array(e_r)),
        "max_ep_stance_m": _largest(e_p),
        "logR_y_monotonic": monotonic_decreasing(log_y),
        "pitch_monotonic": monotonic_decreasing(pitch),
        "peak_knee_torque_Nm": _largest(tau[:, KNEES]),
        "peak_torque_Nm": _largest(tau),
        "torque_saturation": float((tau >= torque_limit_Nm - 1e-9).any(axis=1).mean())
        if len(tau)
        else math.nan,
        "peak_joint_speed_radps": _largest(np.abs(a["dq"][t >= 0.0])),
        "qp_failures": int(sum(not result.ok for result in log.mpc)),
        "mean_mpc_solve_ms": float(np.mean(solve_ms)) if solve_ms else math.nan,
    }
