"""Evaluate a policy (by default the pure RF-MPC baseline) on a Panther environment.

::

    python -m train.evaluate --env Panther/Trot-v0 --policy baseline --seconds 10 --seed 0 --out DIR
        [--command C1 C2 C3] [--push-N F --push-at T [--push-duration D]] [--friction MU]
        [--mass-scale X] [--backend pybullet|srb] [--video]
        [--state-source ground_truth|estimator] [--contact-detection schedule|observer]
    python -m train.evaluate --env Panther/Backflip-v0 --policy baseline --seed 0 --out DIR
        [--stage-mm H] [--friction MU] [--mass-scale X] [--backend pybullet|srb] [--video]
        [--state-source ground_truth|estimator]

``--policy baseline`` applies the zero action every step, which is exactly the pure RF-MPC baseline;
``--policy PATH`` loads a stable-baselines3 PPO or SAC zip (:func:`train.policy_io.load_policy`: a
policy trained for other spaces or another env is refused), ``--policy pretrained:NAME`` one shipped
in :mod:`policies.pretrained`; the environment takes the policy's own action parameterisation
(from its ``model.meta.json``) and the policy acts deterministically. ``--command`` is
the task's command: (vx [m/s], vy [m/s], yaw rate [rad/s]) for the trot and the bound,
(height offset [m], pitch [rad], yaw [rad]) for the pose and balance tasks; commands beyond the
task's limits are refused. ``--push-N F`` is a **lateral** push, a force of F newtons along world
+y on the body's CoM from ``--push-at`` seconds (episode time, before ``--seconds``) for
``--push-duration`` seconds (default 0.2 s).

Writes to ``--out`` (created; an existing folder's files are replaced): ``metrics.json`` (see
:func:`tracking_metrics` and :func:`task_metrics`; episode return and the per-term reward sums;
non-finite numbers become null), ``trace.npz`` (the per-MPC-tick time series of
:func:`run_episode`), the plots ``velocity.png``, ``orientation.png`` and ``grf.png``, and with
``--video`` ``video.mp4``. A short summary goes to stdout; bad arguments give a one-line error and
exit status 2 before anything is written.

All metrics use the true body state (the simulator's), whatever the controller runs on (on
PyBullet, by default, the state estimator), sampled at every MPC tick (250 Hz on PyBullet, 100 Hz
on the SRB plant).

``Panther/Backflip-v0`` runs one flip (its episode ends itself; ``--seconds`` is not needed) and
writes ``metrics.json`` (the flip's outcome, :mod:`envs.backflip_outcome`, the return and its terms)
and, on PyBullet, ``backflip.png`` (the plots of paper Fig. 17) and ``trace.npz`` (the per-step log);
see :mod:`train.evaluate_flip`.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import gymnasium
import numpy as np

import envs  # noqa: F401 - registers the Panther ids
from envs.disturbance import Push
from policies.pretrained import resolve_policy
from rfmpc import so3
from rfmpc.cli_args import finite_float, non_negative_float, positive_float, seed_int
from rfmpc.errors import ConfigError
from rfmpc.euler import euler_zyx_from_rotation
from rfmpc.robot import LEG_NAMES

DEFAULT_PUSH_DURATION_S = 0.2
SETTLE_S = 1.0
"""Pose metrics skip the first second: the commanded pose is a step at t = 0."""
REQUIRED_KEYS = (
    "survived",
    "mean_vel_error_mps",
    "max_vel_error_mps",
    "max_orient_dev_rad",
    "mean_mpc_solve_ms",
    "qp_failures",
    "sim_seconds_per_wall_second",
    "episode_return",
    "reward_terms",
)
POSE_TASKS = ("pose", "balance")
FLIP_ID = "Panther/Backflip-v0"
FLIP_FOREIGN_OPTIONS = {
    "--command": "command", "--push-N": "push_n", "--push-at": "push_at", "--push-duration": "push_duration",
    "--contact-detection": "contact_detection",
}  # fmt: skip
"""Options of the velocity and pose tasks that the backflip has no use for."""


# --- command line ---------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    """The command-line interface (see the module docstring)."""
    p = argparse.ArgumentParser(prog="python -m train.evaluate", description=__doc__.split("\n\n")[0])
    p.add_argument("--env", required=True, help="a registered Panther/* Gymnasium id")
    p.add_argument(
        "--policy",
        default="baseline",
        help="'baseline' (zero action), pretrained:NAME or a PPO/SAC .zip path",
    )
    p.add_argument(
        "--seconds", type=positive_float, default=None,
        help="simulated seconds to run (required but for Panther/Backflip-v0: one flip, cut short if given)",
    )  # fmt: skip
    p.add_argument("--seed", type=seed_int, default=0, help="seed of env.reset (>= 0)")
    p.add_argument("--out", type=Path, required=True, help="output directory (created)")
    p.add_argument(
        "--command", type=finite_float, nargs=3, metavar=("C1", "C2", "C3"), default=None,
        help="the task's command (trot/bound: vx vy yaw_rate; pose/balance: dz pitch yaw)",
    )  # fmt: skip
    p.add_argument(
        "--push-N", dest="push_n", type=finite_float, default=None, help="lateral (world +y) push [N]"
    )
    p.add_argument("--push-at", type=non_negative_float, default=None, help="push start, episode time [s]")
    p.add_argument("--push-duration", type=positive_float, default=None, help="push length [s] (default 0.2)")
    p.add_argument("--friction", type=positive_float, default=None, help="ground friction coefficient")
    p.add_argument(
        "--mass-scale", type=positive_float, default=None, help="factor on the plant's mass/inertia"
    )
    p.add_argument(
        "--stage-mm", type=positive_float, default=None, help="Panther/Backflip-v0: the stage [mm]"
    )
    p.add_argument("--backend", choices=("pybullet", "srb"), default="pybullet")
    p.add_argument("--video", action="store_true", help="also write video.mp4 (rgb_array frames)")
    p.add_argument(
        "--state-source", choices=("ground_truth", "estimator"), default=None,
        help="what the controller sees (default: the env's: estimator on pybullet, ground truth on srb)",
    )  # fmt: skip
    p.add_argument(
        "--contact-detection", choices=("schedule", "observer"), default=None,
        help="touchdowns from the gait schedule or the momentum observer (default: the env's)",
    )  # fmt: skip
    return p


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """Parse and check the arguments; bad input exits through ``parser.error`` (SystemExit 2)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    panther_ids = sorted(i for i in gymnasium.registry if i.startswith("Panther/"))
    if args.env not in panther_ids:
        parser.error(f"--env must be a registered Panther id {panther_ids}, got {args.env!r}")
    if args.out.exists() and not args.out.is_dir():
        parser.error(f"--out must be a folder, but {str(args.out)!r} is a file")
    args.parser = parser
    args.policy_label = args.policy
    try:
        args.policy = resolve_policy(args.policy)
    except ConfigError as error:
        parser.error(f"--policy {args.policy_label}: {error}")
    if args.env == FLIP_ID:
        given = [flag for flag, name in FLIP_FOREIGN_OPTIONS.items() if getattr(args, name) is not None]
        if given:
            parser.error(f"{FLIP_ID} takes no {', '.join(given)}")
        args.push = None
        return args
    if args.seconds is None:
        parser.error(f"--seconds is required for {args.env}")
    if args.stage_mm is not None:
        parser.error(f"--stage-mm applies only to {FLIP_ID}")
    if args.push_n is None:
        if args.push_at is not None or args.push_duration is not None:
            parser.error("--push-at and --push-duration need --push-N")
        args.push = None
    else:
        if args.push_at is None:
            parser.error("--push-N needs --push-at T (push start, seconds of episode time)")
        if args.push_at >= args.seconds:
            parser.error(
                f"--push-at {args.push_at:g} s is not before the end of the run ({args.seconds:g} s)"
            )
        duration = DEFAULT_PUSH_DURATION_S if args.push_duration is None else args.push_duration
        args.push = Push(force_world=(0.0, args.push_n, 0.0), start_s=args.push_at, duration_s=duration)
    return args


# --- the episode ----------------------------------------------------------------------------------
def make_env(args: argparse.Namespace) -> gymnasium.Env:
    """The environment of ``args``, with a time limit of at least ``args.seconds``.

    Only the options given are passed, so each environment keeps its own defaults.
    """
    kwargs = {"backend": args.backend}
    if args.env != FLIP_ID and args.policy != "baseline":
        from train.policy_io import trained_action  # here: a baseline run needs no torch

        action = trained_action(args.policy)
        if action is not None:
            kwargs["action"] = action  # the policy's own parameterisation
    for name in ("command", "friction", "mass_scale", "push", "state_source", "contact_detection"):
        if getattr(args, name) is not None:
            kwargs[name] = tuple(args.command) if name == "command" else getattr(args, name)
    if args.video:
        kwargs["render_mode"] = "rgb_array"
    probe = gymnasium.make(args.env, disable_env_checker=True, **kwargs)  # cheap: no simulator yet
    period = probe.unwrapped.decision_period_s
    probe.close()
    return gymnasium.make(args.env, max_episode_steps=steps_for(args.seconds, period), **kwargs)


def steps_for(seconds: float, decision_period_s: float) -> int:
    """Decision steps that cover ``seconds`` of simulated time (at least one)."""
    return max(1, math.ceil(seconds / decision_period_s - 1e-9))


def make_policy(spec: str, env: gymnasium.Env):
    """obs -> action: the zero action for "baseline", else the deterministic policy of a PPO zip.

    Raises:
        ValueError: the file is missing or not a policy, or it was trained for other spaces or
            another env (:func:`train.policy_io.load_policy`).
    """
    if spec == "baseline":
        zero = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
        return lambda obs: zero
    from train.policy_io import load_policy

    return load_policy(spec, env)


def _tick_row(sample) -> dict:
    """What one MPC tick leaves in the trace: the true body state, {S} world and {B} body frames."""
    body, reference = sample.truth, sample.reference
    R, R_ref = np.array(body.R_world_from_body), np.array(reference.R_world_from_body[0])
    return {
        "t": float(sample.t_s),
        "p_com_world": np.array(body.p_com_world, dtype=float),
        "v_com_world": np.array(body.v_com_world, dtype=float),
        "p_ref_world": np.array(reference.p_com_world[0], dtype=float),
        "v_ref_world": np.array(reference.v_com_world[0], dtype=float),
        "R_world_from_body": R,
        "R_ref_world_from_body": R_ref,
        "yaw_rate": float((R @ body.omega_body)[2]),
        "yaw_rate_ref": float((R_ref @ reference.omega_body[0])[2]),
        "forces_world": np.array(sample.forces_world, dtype=float),
        "measured_forces_world": np.array(sample.measured_forces_world, dtype=float),
        "stance": np.array(sample.stance, dtype=bool),
        "mpc_solve_ms": float(sample.solve_ms),
        "qp_failures": int(not sample.ok),
    }


def _progress(total: int, label: str):
    """A tqdm bar on a terminal; nothing when stderr is piped."""
    from tqdm import tqdm

    return tqdm(total=total, desc=label, unit="step", leave=False, disable=not sys.stderr.isatty())


def run_episode(env: gymnasium.Env, policy, seconds: float, seed: int, video_path: Path | None = None):
    """Run up to ``seconds`` of simulated time or until termination.

    Returns ``(trace, survived, qp_statuses)``. ``trace`` maps names to per-MPC-tick arrays (K ticks):
    ``t`` [s], ``p_com_world``/``p_ref_world`` (K, 3) [m], ``v_com_world``/``v_ref_world`` (K, 3)
    [m/s], ``R_world_from_body``/``R_ref_world_from_body`` (K, 3, 3), ``yaw_rate``/``yaw_rate_ref``
    (K,) world-z angular rate [rad/s], ``forces_world`` (K, 4, 3) the MPC's ground-reaction forces
    [N], ``measured_forces_world`` (K, 4, 3) the simulator's contact forces on the feet [N],
    ``stance`` (K, 4) the controller's stance legs, ``mpc_solve_ms`` (K,), ``qp_failures`` (K,) 0 or
    1; per decision step (S steps): ``decision_t`` (S,) [s], ``reward`` (S,), ``step_wall_s`` (S,)
    wall seconds inside ``env.step``, and ``reward_terms`` (S, terms) with ``reward_term_names``;
    and the scalars ``p_start_world`` (3,) and ``decision_period_s``.
    """
    unwrapped = env.unwrapped
    n_steps = steps_for(seconds, unwrapped.decision_period_s)
    obs, _ = env.reset(seed=seed)
    ticks = []
    unwrapped.tick_recorder = ticks.append
    p_start = np.asarray(unwrapped.body.p_com_world, dtype=float).copy()
    walls, decision_t, rewards, terms, statuses, terminated = [], [], [], [], set(), False
    writer = None
    if video_path is not None:
        import imageio_ffmpeg

        frame = env.render()
        fps = round(1.0 / unwrapped.decision_period_s)
        writer = imageio_ffmpeg.write_frames(str(video_path), (frame.shape[1], frame.shape[0]), fps=fps)
        writer.send(None)  # start ffmpeg
        writer.send(np.ascontiguousarray(frame))
    try:
        with _progress(n_steps, unwrapped.spec.id if unwrapped.spec else "episode") as bar:
            for _ in range(n_steps):
                action = policy(obs)
                start = time.perf_counter()
                obs, reward, terminated, truncated, info = env.step(action)
                walls.append(time.perf_counter() - start)
                decision_t.append(float(info["t"]))
                rewards.append(float(reward))
                terms.append(info["reward_terms"])
                statuses.update(info.get("qp_status", ()))
                bar.update()
                if writer is not None:
                    writer.send(np.ascontiguousarray(env.render()))
                if terminated or truncated:
                    break
    finally:
        unwrapped.tick_recorder = None
        if writer is not None:
            writer.close()
    rows = [_tick_row(sample) for sample in ticks]
    trace = {key: np.array([row[key] for row in rows]) for key in rows[0]}
    names = list(terms[0])
    trace.update(
        decision_t=np.array(decision_t), reward=np.array(rewards), step_wall_s=np.array(walls),
        reward_terms=np.array([[step[name] for name in names] for step in terms]),
        reward_term_names=np.array(names), p_start_world=p_start,
        decision_period_s=np.float64(unwrapped.decision_period_s),
    )  # fmt: skip
    survived = (not terminated) and len(walls) == n_steps
    return trace, survived, sorted(statuses)


# --- metrics (pure functions of a trace) ----------------------------------------------------------
def orientation_error(R_ref: np.ndarray, R: np.ndarray) -> np.ndarray:
    """(K, 3, 3) reference and actual R_world_from_body -> (K, 3) e = log(R_ref^T R) [rad].

    e is the rotation from the reference to the actual body, in the reference body frame: e_x is
    the roll and e_y the pitch deviation, e_z the yaw deviation. Non-finite samples give NaN.
    """
    out = np.full((len(R), 3), np.nan)
    for k, (ref, actual) in enumerate(zip(R_ref, R)):
        if np.isfinite(ref).all() and np.isfinite(actual).all():
            out[k] = so3.log(ref.T @ actual)
    return out


def roll_pitch_yaw(R: np.ndarray) -> np.ndarray:
    """(K, 3, 3) -> (K, 3) ZYX Euler angles [roll, pitch, yaw] [rad] (NaN where non-finite)."""
    return np.array([euler_zyx_from_rotation(r) if np.isfinite(r).all() else np.full(3, np.nan) for r in R])


def _stat(fn, values: np.ndarray) -> float:
    """``fn`` over the finite entries of ``values``; NaN when there are none."""
    finite = np.asarray(values, dtype=float)
    finite = finite[np.isfinite(finite)]
    return float(fn(finite)) if finite.size else float("nan")


def tracking_metrics(trace: dict) -> dict:
    """Tracking, timing and solver metrics of a trace (the keys of :func:`run_episode`).

    Velocity error: |v_xy - v_ref_xy| in {S} [m/s] per sample. Orientation deviation: max(|e_x|,
    |e_y|) of :func:`orientation_error` [rad] (roll and pitch; yaw excluded). Seconds simulated count
    the decision steps; ``sim_seconds_per_wall_second`` counts only the wall time inside
    ``env.step``. Statistics skip non-finite samples (NaN if none). MPC solve times are per tick [ms].
    """
    vel_error = np.linalg.norm(trace["v_com_world"][:, :2] - trace["v_ref_world"][:, :2], axis=1)
    e = orientation_error(trace["R_ref_world_from_body"], trace["R_world_from_body"])
    rp_dev = np.max(np.abs(e[:, :2]), axis=1)
    yaw_rate_error = np.abs(trace["yaw_rate"] - trace["yaw_rate_ref"])
    yaw = roll_pitch_yaw(trace["R_world_from_body"])[:, 2]
    v = trace["v_com_world"]
    forward = np.cos(yaw) * v[:, 0] + np.sin(yaw) * v[:, 1]  # along the body's heading
    steps = len(trace["step_wall_s"])
    seconds = steps * float(trace["decision_period_s"])
    wall = float(np.sum(trace["step_wall_s"]))
    p = trace["p_com_world"]
    return {
        "mean_vel_error_mps": _stat(np.mean, vel_error),
        "max_vel_error_mps": _stat(np.max, vel_error),
        "max_orient_dev_rad": _stat(np.max, rp_dev),
        "max_roll_dev_rad": _stat(np.max, np.abs(e[:, 0])),
        "max_pitch_dev_rad": _stat(np.max, np.abs(e[:, 1])),
        "mean_yaw_rate_error_radps": _stat(np.mean, yaw_rate_error),
        "max_yaw_rate_error_radps": _stat(np.max, yaw_rate_error),
        "mean_mpc_solve_ms": _stat(np.mean, trace["mpc_solve_ms"]),
        "p99_mpc_solve_ms": _stat(lambda x: np.percentile(x, 99), trace["mpc_solve_ms"]),
        "max_mpc_solve_ms": _stat(np.max, trace["mpc_solve_ms"]),
        "qp_failures": int(np.sum(trace["qp_failures"])),
        "sim_seconds_per_wall_second": seconds / wall if wall > 0.0 else float("nan"),
        "seconds_simulated": seconds,
        "steps": steps,
        "displacement_xy_m": _stat(np.max, np.linalg.norm(p[-1:, :2] - trace["p_start_world"][:2], axis=1)),
        "path_length_xy_m": _stat(np.sum, np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1)),
        "mean_forward_velocity_mps": _stat(np.mean, forward),
        "min_height_m": _stat(np.min, p[:, 2]),
        "mean_height_m": _stat(np.mean, p[:, 2]),
        "nonfinite_samples": int(np.sum(~np.isfinite(vel_error) | ~np.isfinite(rp_dev))),
    }


def task_metrics(trace: dict) -> dict:
    """What a pose or balance run is judged by: the pose error |log(R_cmd^T R)| [rad] and the height
    error [m] after the first :data:`SETTLE_S` (the commanded pose is a step at t = 0), at the end,
    and the body's tilt from the vertical [rad] (the balance task keeps it level on the board)."""
    e = np.linalg.norm(orientation_error(trace["R_ref_world_from_body"], trace["R_world_from_body"]), axis=1)
    dz = np.abs(trace["p_com_world"][:, 2] - trace["p_ref_world"][:, 2])
    tilt = np.arccos(np.clip(trace["R_world_from_body"][:, 2, 2], -1.0, 1.0))
    settled = trace["t"] >= SETTLE_S
    if not settled.any():
        settled = np.ones_like(settled)
    return {
        "max_pose_error_settled_rad": _stat(np.max, e[settled]),
        "final_pose_error_rad": _stat(np.max, e[-1:]),
        "max_height_error_settled_m": _stat(np.max, dz[settled]),
        "final_height_error_m": _stat(np.max, dz[-1:]),
        "max_body_tilt_rad": _stat(np.max, tilt),
    }


def reward_metrics(trace: dict) -> dict:
    """The episode return and each reward term's sum over the episode."""
    sums = trace["reward_terms"].sum(axis=0)
    return {
        "episode_return": float(np.sum(trace["reward"])),
        "reward_terms": {str(name): float(total) for name, total in zip(trace["reward_term_names"], sums)},
    }


def _jsonable(value):
    """Plain JSON types; non-finite floats become None."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value if value is None or isinstance(value, str) else str(value)


# --- outputs --------------------------------------------------------------------------------------
def _title(metrics: dict) -> str:
    command = ", ".join(f"{c:g}" for c in metrics["command"])
    return f"{metrics['env']} [{metrics['backend']}], seed {metrics['seed']}, command ({command})"


def _shade_stance(ax, t: np.ndarray, stance: np.ndarray, label: str | None) -> None:
    """Shade the intervals where ``stance`` (K,) holds."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], stance.astype(int), [0]])))
    step = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    for i, (start, end) in enumerate(zip(edges[::2], edges[1::2])):
        ax.axvspan(t[start], t[end - 1] + step, color="0.85", lw=0, zorder=0, label=label if i == 0 else None)


def write_plots(trace: dict, out: Path, metrics: dict, push: Push | None = None) -> list[Path]:
    """velocity.png, orientation.png and grf.png in ``out``, at the MPC rate; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = trace["t"]
    e = orientation_error(trace["R_ref_world_from_body"], trace["R_world_from_body"])
    rpy, rpy_ref = roll_pitch_yaw(trace["R_world_from_body"]), roll_pitch_yaw(trace["R_ref_world_from_body"])

    def finish(fig, axes, name: str, subtitle: str) -> Path:
        for ax in axes:
            if push is not None:
                ax.axvspan(push.start_s, push.start_s + push.duration_s, color="tab:red", alpha=0.15,
                           label=f"push {push.force_world[1]:g} N (+y)")  # fmt: skip
            ax.grid(True, alpha=0.3)
            ax.legend(loc="upper right", fontsize="x-small")
        axes[-1].set_xlabel("time [s]")
        fig.suptitle(f"{_title(metrics)}\n{subtitle}", fontsize="medium")
        fig.tight_layout()
        path = out / name
        fig.savefig(path, dpi=100)
        plt.close(fig)
        return path

    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for ax, i, label in ((axes[0], 0, "v_x"), (axes[1], 1, "v_y")):
        ax.plot(t, trace["v_com_world"][:, i], label=f"{label} actual")
        ax.plot(t, trace["v_ref_world"][:, i], "--", label=f"{label} reference")
        ax.set_ylabel(f"{label} world [m/s]")
    axes[2].plot(t, trace["yaw_rate"], label="yaw rate actual")
    axes[2].plot(t, trace["yaw_rate_ref"], "--", label="yaw rate reference")
    axes[2].set_ylabel("yaw rate [rad/s]")
    paths = [
        finish(fig, axes, "velocity.png", "CoM velocity and yaw rate (true state) against the reference")
    ]

    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    axes[0].plot(t, e[:, 0], label="roll deviation e_x")
    axes[0].plot(t, e[:, 1], label="pitch deviation e_y")
    axes[0].set_ylabel("log(R_ref^T R) [rad]")
    for i, name in enumerate(("roll", "pitch", "yaw")):
        (line,) = axes[1].plot(t, rpy[:, i], label=name)
        axes[1].plot(t, rpy_ref[:, i], "--", color=line.get_color(), label=f"{name} reference")
    axes[1].set_ylabel("ZYX Euler angles [rad]")
    paths.append(finish(fig, axes, "orientation.png", "orientation against the reference"))

    fig, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True, sharey=True)
    for leg, ax in enumerate(axes):
        _shade_stance(ax, t, trace["stance"][:, leg], "stance (controller)")
        ax.plot(t, trace["measured_forces_world"][:, leg, 2], color="tab:blue", lw=1.0,
                label=f"{LEG_NAMES[leg]} f_z measured (simulator)")  # fmt: skip
        ax.plot(t, trace["forces_world"][:, leg, 2], "--", color="tab:orange", lw=1.0,
                label=f"{LEG_NAMES[leg]} f_z commanded (MPC)")  # fmt: skip
        ax.set_ylabel("f_z [N]")
    paths.append(finish(fig, axes, "grf.png", "vertical ground-reaction forces per leg"))
    return paths


def _summary(metrics: dict, task: str) -> str:
    m = {k: (float("nan") if v is None else v) for k, v in metrics.items()}
    head = (
        f"{m['env']} [{m['backend']}] policy={m['policy']} seed={m['seed']}: "
        f"{'survived' if m['survived'] else 'FELL'} {m['seconds_simulated']:.2f} s, "
        f"return {m['episode_return']:.1f}"
    )
    if task in POSE_TASKS:
        lines = [
            f"  pose error after {SETTLE_S:g} s: max {m['max_pose_error_settled_rad']:.4f} rad, "
            f"final {m['final_pose_error_rad']:.4f} rad; "
            f"height error max {m['max_height_error_settled_m']:.4f} m",
            f"  body tilt max {m['max_body_tilt_rad']:.4f} rad, drift {m['displacement_xy_m']:.3f} m",
        ]
    else:
        lines = [
            f"  velocity error mean {m['mean_vel_error_mps']:.3f} / max {m['max_vel_error_mps']:.3f} m/s, "
            f"mean forward {m['mean_forward_velocity_mps']:.3f} m/s, "
            f"displacement {m['displacement_xy_m']:.2f} m",
            f"  max roll/pitch deviation {m['max_orient_dev_rad']:.4f} rad, "
            f"max yaw-rate error {m['max_yaw_rate_error_radps']:.3f} rad/s",
        ]
    lines.append(
        f"  MPC {m['mean_mpc_solve_ms']:.2f} ms mean / {m['p99_mpc_solve_ms']:.2f} ms p99, "
        f"QP failures {m['qp_failures']}, {m['sim_seconds_per_wall_second']:.2f} sim s per wall s"
    )
    return "\n".join([head, *lines])


def evaluate(argv: list[str] | None = None) -> dict:
    """Run the evaluation of the command line ``argv``; returns the metrics written to metrics.json."""
    args = parse_args(argv)
    if args.env == FLIP_ID:
        from train.evaluate_flip import evaluate_flip

        return evaluate_flip(args)
    try:
        env = make_env(args)
    except ValueError as error:  # the environment's own checks (command limits, mass scale, ...)
        args.parser.error(str(error))
    try:
        try:
            policy = make_policy(args.policy, env)
        except ValueError as error:
            args.parser.error(str(error))
        out = args.out
        out.mkdir(parents=True, exist_ok=True)
        video = out / "video.mp4" if args.video else None
        trace, survived, statuses = run_episode(env, policy, args.seconds, args.seed, video)
        unwrapped = env.unwrapped
        task = unwrapped.task.name
        metrics = {
            "survived": survived,
            **reward_metrics(trace),
            **tracking_metrics(trace),
            **(task_metrics(trace) if task in POSE_TASKS else {}),
            "env": args.env,
            "task": task,
            "backend": args.backend,
            "policy": args.policy_label,
            "seed": args.seed,
            "seconds_requested": args.seconds,
            "decision_period_s": unwrapped.decision_period_s,
            "command": unwrapped.command,
            "push": None
            if args.push is None
            else {"force_world_N": args.push.force_world, "start_s": args.push.start_s,
                  "duration_s": args.push.duration_s},
            "friction": unwrapped.friction,
            "mass_scale": unwrapped.mass_scale,
            "state_source": unwrapped.state_source,
            "contact_detection": unwrapped.contact_detection,
            "qp_statuses": statuses,
        }  # fmt: skip
    finally:
        env.close()
    metrics = _jsonable(metrics)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, allow_nan=False) + "\n")
    trace["orientation_error"] = orientation_error(trace["R_ref_world_from_body"], trace["R_world_from_body"])
    trace["roll_pitch_yaw"] = roll_pitch_yaw(trace["R_world_from_body"])
    np.savez(out / "trace.npz", **trace)
    write_plots(trace, out, metrics, args.push)
    print(_summary(metrics, task))
    print(f"  wrote {out}/metrics.json, trace.npz, velocity.png, orientation.png, grf.png"
          + (", video.mp4" if args.video else ""))  # fmt: skip
    return metrics


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point (``python -m train.evaluate``, ``rfmpc-evaluate``): exit status 0."""
    evaluate(argv)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
