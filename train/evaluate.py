"""Evaluate a policy (by default the pure RF-MPC baseline) on a Panther environment.

::

    python -m train.evaluate --env Panther/Trot-v0 --policy baseline --seconds 10 --seed 0 --out DIR
        [--command VX VY YAW_RATE] [--push-N F --push-at T [--push-duration D]] [--friction MU]
        [--mass-scale X] [--backend pybullet|srb] [--video]
        [--state-source ground_truth|estimator] [--contact-detection schedule|observer]

``--policy baseline`` applies the zero action every step, which is exactly the pure RF-MPC baseline;
``--policy PATH`` loads a stable-baselines3 PPO zip and acts deterministically. ``--command`` is
passed to the environment as is: (vx [m/s], vy [m/s], yaw rate [rad/s]) for the locomotion tasks,
(height offset [m], pitch [rad], yaw [rad]) for the pose task. ``--push-N F`` is a **lateral** push,
a force of F newtons along world +y on the body's CoM from ``--push-at`` seconds (episode time) for
``--push-duration`` seconds (default 0.2 s).

Writes to ``--out``: ``metrics.json`` (see :func:`tracking_metrics`; non-finite numbers become null),
``trace.npz`` (the per-step time series of :func:`run_episode` plus derived angles), the plots
``velocity.png``, ``orientation.png`` and ``grf.png``, and with ``--video`` ``video.mp4``. A short
summary goes to stdout.

All metrics use the true body state (``env.unwrapped.body``, the simulator's), whatever the
controller runs on (on PyBullet, by default, the state estimator), sampled once after every env step.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path

import gymnasium
import numpy as np

import envs  # noqa: F401 - registers the Panther ids
from envs.disturbance import Push
from rfmpc import so3
from rfmpc.euler import euler_zyx_from_rotation
from rfmpc.robot import LEG_NAMES

DEFAULT_PUSH_DURATION_S = 0.2
REQUIRED_KEYS = (
    "survived",
    "mean_vel_error_mps",
    "max_vel_error_mps",
    "max_orient_dev_rad",
    "mean_mpc_solve_ms",
    "qp_failures",
    "sim_seconds_per_wall_second",
)


# --- command line ---------------------------------------------------------------------------------
def _positive(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def _non_negative(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text}")
    return value


def _finite(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text}")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The command-line interface (see the module docstring)."""
    p = argparse.ArgumentParser(prog="python -m train.evaluate", description=__doc__.split("\n\n")[0])
    p.add_argument("--env", required=True, help="a registered Panther/* Gymnasium id")
    p.add_argument("--policy", default="baseline", help="'baseline' (zero action) or a PPO .zip path")
    p.add_argument("--seconds", type=_positive, required=True, help="simulated seconds to run")
    p.add_argument("--seed", type=int, default=0, help="seed of env.reset")
    p.add_argument("--out", type=Path, required=True, help="output directory (created)")
    p.add_argument("--command", type=_finite, nargs=3, metavar=("VX", "VY", "YAW_RATE"), default=None)
    p.add_argument("--push-N", dest="push_n", type=_finite, default=None, help="lateral (world +y) push [N]")
    p.add_argument("--push-at", type=_non_negative, default=None, help="push start, episode time [s]")
    p.add_argument("--push-duration", type=_positive, default=None, help="push length [s] (default 0.2)")
    p.add_argument("--friction", type=_positive, default=None, help="ground friction coefficient")
    p.add_argument("--mass-scale", type=_positive, default=None, help="factor on the plant's mass/inertia")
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
    if args.push_n is None:
        if args.push_at is not None or args.push_duration is not None:
            parser.error("--push-at and --push-duration need --push-N")
        args.push = None
    else:
        if args.push_at is None:
            parser.error("--push-N needs --push-at T (push start, seconds of episode time)")
        duration = DEFAULT_PUSH_DURATION_S if args.push_duration is None else args.push_duration
        args.push = Push(force_world=(0.0, args.push_n, 0.0), start_s=args.push_at, duration_s=duration)
    if args.policy != "baseline" and not (
        os.path.isfile(args.policy) or os.path.isfile(f"{args.policy}.zip")
    ):
        parser.error(f"--policy must be 'baseline' or an existing stable-baselines3 zip, got {args.policy!r}")
    args.parser = parser
    return args


# --- the episode ----------------------------------------------------------------------------------
def make_env(args: argparse.Namespace) -> gymnasium.Env:
    """The environment of ``args``, with a time limit of at least ``args.seconds``.

    Only the options given are passed, so each environment keeps its own defaults.
    """
    kwargs = {"backend": args.backend}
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
    """obs -> action: the zero action for "baseline", else a deterministic SB3 PPO policy."""
    if spec == "baseline":
        zero = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
        return lambda obs: zero
    from stable_baselines3 import PPO

    model = PPO.load(spec, device="cpu")
    return lambda obs: model.predict(obs, deterministic=True)[0]


def _sample(unwrapped, info: dict) -> dict:
    """What one step leaves in the trace: the true body state, {S} world and {B} body frames."""
    body, reference = unwrapped.body, unwrapped.reference_now
    R, R_ref = np.array(body.R_world_from_body), np.array(reference.R_world_from_body[0])
    return {
        "t": float(info.get("t", np.nan)),
        "p_com_world": np.array(body.p_com_world, dtype=float),
        "v_com_world": np.array(body.v_com_world, dtype=float),
        "v_ref_world": np.array(reference.v_com_world[0], dtype=float),
        "R_world_from_body": R,
        "R_ref_world_from_body": R_ref,
        "yaw_rate": float((R @ body.omega_body)[2]),
        "yaw_rate_ref": float((R_ref @ reference.omega_body[0])[2]),
        "forces_world": np.array(unwrapped.mpc_forces_world, dtype=float),
        "mpc_solve_ms": float(unwrapped.last_mpc_solve_ms),
        "qp_failures": int(info.get("qp_failures", 0)),
    }


def run_episode(env: gymnasium.Env, policy, seconds: float, seed: int, video_path: Path | None = None):
    """Run up to ``seconds`` of simulated time or until termination.

    Returns ``(trace, survived, qp_statuses)``. ``trace`` maps names to per-step arrays (K samples,
    one after each env step): ``t`` [s], ``p_com_world``/``v_com_world``/``v_ref_world`` (K, 3) [m],
    [m/s], ``R_world_from_body``/``R_ref_world_from_body`` (K, 3, 3), ``yaw_rate``/``yaw_rate_ref``
    (K,) world-z angular rate [rad/s], ``forces_world`` (K, 4, 3) MPC ground-reaction forces [N],
    ``mpc_solve_ms`` (K,) mean MPC solve time of the step, ``qp_failures`` (K,), ``step_wall_s`` (K,)
    wall seconds inside ``env.step``; and the scalars ``p_start_world`` (3,) and ``decision_period_s``.
    """
    unwrapped = env.unwrapped
    n_steps = steps_for(seconds, unwrapped.decision_period_s)
    obs, _ = env.reset(seed=seed)
    p_start = np.asarray(unwrapped.body.p_com_world, dtype=float).copy()
    rows, walls, statuses, terminated = [], [], set(), False
    writer = None
    if video_path is not None:
        import imageio_ffmpeg

        frame = env.render()
        fps = round(1.0 / unwrapped.decision_period_s)
        writer = imageio_ffmpeg.write_frames(str(video_path), (frame.shape[1], frame.shape[0]), fps=fps)
        writer.send(None)  # start ffmpeg
        writer.send(np.ascontiguousarray(frame))
    try:
        for _ in range(n_steps):
            action = policy(obs)
            start = time.perf_counter()
            obs, _, terminated, truncated, info = env.step(action)
            walls.append(time.perf_counter() - start)
            rows.append(_sample(unwrapped, info))
            statuses.update(info.get("qp_status", ()))
            if writer is not None:
                writer.send(np.ascontiguousarray(env.render()))
            if terminated or truncated:
                break
    finally:
        if writer is not None:
            writer.close()
    trace = {key: np.array([row[key] for row in rows]) for key in rows[0]}
    trace["step_wall_s"] = np.array(walls)
    trace["p_start_world"] = p_start
    trace["decision_period_s"] = np.float64(unwrapped.decision_period_s)
    survived = (not terminated) and len(rows) == n_steps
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

    Velocity error: |v_xy - v_ref_xy| in {S} [m/s] per step. Orientation deviation: max(|e_x|, |e_y|)
    of :func:`orientation_error` [rad] (roll and pitch; yaw excluded). ``sim_seconds_per_wall_second``
    counts only the wall time inside ``env.step``. Statistics skip non-finite samples (NaN if none).
    MPC solve times are per-step means of the MPC ticks in that step [ms].
    """
    vel_error = np.linalg.norm(trace["v_com_world"][:, :2] - trace["v_ref_world"][:, :2], axis=1)
    e = orientation_error(trace["R_ref_world_from_body"], trace["R_world_from_body"])
    rp_dev = np.max(np.abs(e[:, :2]), axis=1)
    yaw_rate_error = np.abs(trace["yaw_rate"] - trace["yaw_rate_ref"])
    yaw = roll_pitch_yaw(trace["R_world_from_body"])[:, 2]
    v = trace["v_com_world"]
    forward = np.cos(yaw) * v[:, 0] + np.sin(yaw) * v[:, 1]  # along the body's heading
    seconds = len(trace["t"]) * float(trace["decision_period_s"])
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
        "steps": len(trace["t"]),
        "displacement_xy_m": _stat(np.max, np.linalg.norm(p[-1:, :2] - trace["p_start_world"][:2], axis=1)),
        "path_length_xy_m": _stat(np.sum, np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1)),
        "mean_forward_velocity_mps": _stat(np.mean, forward),
        "min_height_m": _stat(np.min, p[:, 2]),
        "mean_height_m": _stat(np.mean, p[:, 2]),
        "nonfinite_samples": int(np.sum(~np.isfinite(vel_error) | ~np.isfinite(rp_dev))),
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
def write_plots(trace: dict, out: Path, push: Push | None = None) -> list[Path]:
    """velocity.png, orientation.png and grf.png in ``out``; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = trace["t"]
    e = orientation_error(trace["R_ref_world_from_body"], trace["R_world_from_body"])
    rpy, rpy_ref = roll_pitch_yaw(trace["R_world_from_body"]), roll_pitch_yaw(trace["R_ref_world_from_body"])

    def finish(fig, axes, name: str) -> Path:
        for ax in axes:
            if push is not None:
                ax.axvspan(push.start_s, push.start_s + push.duration_s, color="tab:red", alpha=0.15)
            ax.grid(True, alpha=0.3)
            ax.legend(loc="upper right", fontsize="small")
        axes[-1].set_xlabel("time [s]" + ("  (shaded: push)" if push is not None else ""))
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
    paths = [finish(fig, axes, "velocity.png")]

    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    axes[0].plot(t, e[:, 0], label="roll deviation e_x")
    axes[0].plot(t, e[:, 1], label="pitch deviation e_y")
    axes[0].set_ylabel("log(R_ref^T R) [rad]")
    for i, name in enumerate(("roll", "pitch", "yaw")):
        (line,) = axes[1].plot(t, rpy[:, i], label=name)
        axes[1].plot(t, rpy_ref[:, i], "--", color=line.get_color(), label=f"{name} reference")
    axes[1].set_ylabel("ZYX Euler angles [rad]")
    paths.append(finish(fig, axes, "orientation.png"))

    fig, axes = plt.subplots(4, 1, figsize=(8, 8), sharex=True, sharey=True)
    for leg, ax in enumerate(axes):
        ax.plot(t, trace["forces_world"][:, leg, 2], label=f"{LEG_NAMES[leg]} f_z")
        ax.set_ylabel("f_z [N]")
    axes[0].set_title("MPC vertical ground-reaction forces")
    paths.append(finish(fig, axes, "grf.png"))
    return paths


def _summary(metrics: dict) -> str:
    m = {k: (float("nan") if v is None else v) for k, v in metrics.items()}
    return (
        f"{m['env']} [{m['backend']}] policy={m['policy']} seed={m['seed']}: "
        f"{'survived' if m['survived'] else 'FELL'} {m['seconds_simulated']:.2f} s\n"
        f"  velocity error mean {m['mean_vel_error_mps']:.3f} / max {m['max_vel_error_mps']:.3f} m/s, "
        f"mean forward {m['mean_forward_velocity_mps']:.3f} m/s, "
        f"displacement {m['displacement_xy_m']:.2f} m\n"
        f"  max roll/pitch deviation {m['max_orient_dev_rad']:.4f} rad, "
        f"max yaw-rate error {m['max_yaw_rate_error_radps']:.3f} rad/s\n"
        f"  MPC {m['mean_mpc_solve_ms']:.2f} ms mean / {m['p99_mpc_solve_ms']:.2f} ms p99, "
        f"QP failures {m['qp_failures']}, {m['sim_seconds_per_wall_second']:.2f} sim s per wall s"
    )


def main(argv: list[str] | None = None) -> dict:
    """Run the evaluation of the command line ``argv``; returns the metrics written to metrics.json."""
    args = parse_args(argv)
    try:
        env = make_env(args)
    except ValueError as error:  # the environment's own checks (e.g. mass scale above 3)
        args.parser.error(str(error))
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    try:
        policy = make_policy(args.policy, env)
        video = out / "video.mp4" if args.video else None
        trace, survived, statuses = run_episode(env, policy, args.seconds, args.seed, video)
        unwrapped = env.unwrapped
        metrics = {
            "survived": survived,
            **tracking_metrics(trace),
            "env": args.env,
            "backend": args.backend,
            "policy": args.policy,
            "seed": args.seed,
            "seconds_requested": args.seconds,
            "decision_period_s": unwrapped.decision_period_s,
            "command": getattr(unwrapped, "command", args.command),
            "push": None
            if args.push is None
            else {"force_world_N": args.push.force_world, "start_s": args.push.start_s,
                  "duration_s": args.push.duration_s},
            "friction": getattr(unwrapped, "friction", args.friction),
            "mass_scale": getattr(unwrapped, "mass_scale", args.mass_scale),
            "state_source": getattr(unwrapped, "state_source", None),
            "contact_detection": getattr(unwrapped, "contact_detection", None),
            "qp_statuses": statuses,
        }  # fmt: skip
    finally:
        env.close()
    metrics = _jsonable(metrics)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, allow_nan=False) + "\n")
    trace["orientation_error"] = orientation_error(trace["R_ref_world_from_body"], trace["R_world_from_body"])
    trace["roll_pitch_yaw"] = roll_pitch_yaw(trace["R_world_from_body"])
    np.savez(out / "trace.npz", **trace)
    write_plots(trace, out, args.push)
    print(_summary(metrics))
    print(f"  wrote {out}/metrics.json, trace.npz, velocity.png, orientation.png, grf.png"
          + (", video.mp4" if args.video else ""))  # fmt: skip
    return metrics


if __name__ == "__main__":
    main()
