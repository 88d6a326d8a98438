"""The controlled backflip on the multibody Panther in PyBullet (paper V-D, Figs. 16-17).

``python -m experiments backflip --trials 10 --seed 0 --out DIR [--stage-mm H] [--plan-stage-mm P]
[--controller rfmpc|eampc] [--gains pitch|table2] [--mass-scale X] [--state-source estimator|ground_truth]
[--perturbed-stage-mm H2] [--video]``

Each trial stands the robot with its front feet on a stage of ``--stage-mm`` (default 80) and its
hind feet on the ground, holds for 0.5 s, then flips with the stack's backflip preset
(:func:`rfmpc.stack.preset`, ``"backflip"``: Table II's Exp. Backflip gains with the pitch
weighted, :data:`rfmpc.config.EXP_BACKFLIP_PITCH`, or with ``--gains table2`` as published; the plan
of ``--plan-stage-mm``, by default the stage's own) and lands upside down; the run ends 0.8 s after the
planned touchdown. Trials differ by their seeded IMU noise and biases and an initial pose error
(body pitch uniform in +-0.02 rad and CoM x in +-5 mm, the feet kept in place); ``--mass-scale``
scales every link's mass and inertia of the simulated robot (the controller keeps the nominal
model). ``--perturbed-stage-mm`` adds one run from another stage height with the same plan (the
paper's perturbed trial: 130 mm with the 80 mm plan), drawn dashed and reported apart.

Writes ``metrics.json`` (``success_rate``, ``median_min_kappa_inv``, ``trials``: one entry per
trial with the measures of :func:`envs.backflip_outcome.flip_outcome`), ``backflip.png`` (Fig. 17:
CoM height, knee torques of FL and HL, pitch theta against log(R)^vee_y, kappa^-1(T_Theta) with its
0.1 line; the trials' mean and one-standard-deviation tube, phases shaded) and, with ``--video``,
``backflip.mp4`` of the first trial.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from envs.backflip_outcome import FlipLog, flip_outcome, kappa_inverse, unwrapped_log_y
from envs.backflip_scene import PoseError, stage_world, start_pose
from envs.pybullet_backend import PyBulletBackend
from experiments import report
from rfmpc.backflip import CACHED_STAGES_MM, PHASES, BackflipPlan, interpolated_plan
from rfmpc.cli_args import finite_float, int_at_least, seed_int
from rfmpc.config import EXP_BACKFLIP, EXP_BACKFLIP_PITCH
from rfmpc.euler import euler_zyx_from_rotation
from rfmpc.robot import PANTHER
from rfmpc.stack import FlipSpec, LocomotionStack, StackConfig, preset

CONTROLLERS = ("rfmpc", "eampc")
GAINS = {"pitch": EXP_BACKFLIP_PITCH, "table2": EXP_BACKFLIP}
"""The MPC gains ``--gains`` chooses: Exp. Backflip with the pitch weighted (the preset's), or
Table II's column as published (no pitch weight in the stage cost)."""
STATE_SOURCES = ("estimator", "ground_truth")
STAGE_RANGE_MM = (20.0, 200.0)
MASS_SCALE_RANGE = (0.5, 2.0)
AFTER_TOUCHDOWN_S = 0.8
"""Simulated time after the planned touchdown [s] (the landing is judged 0.5 s after touchdown)."""
VIDEO_FPS = 30
PHASE_COLOURS = ("0.75", "0.9")
MAX_TRIALS = 100
PLOT_FROM_S = -0.1
"""The plots start this long before the flip [s] (the hold before it is still)."""


def flip_config(
    plan_stage_mm: float = 80.0,
    controller: str = "rfmpc",
    state_source: str = "estimator",
    gains: str = "pitch",
) -> StackConfig:
    """The stack of one trial: the backflip preset on the jointed robot, with the MPC gains
    ``gains`` (a key of :data:`GAINS`)."""
    return preset(
        "backflip", reference=FlipSpec(plan_stage_mm=plan_stage_mm), mpc_variant=controller,
        state_source=state_source, mpc=GAINS[gains],
    )  # fmt: skip


def run_trial(
    config: StackConfig, stage_m: float, rng: np.random.Generator, mass_scale: float = 1.0,
    frames: list | None = None, pose_error: PoseError | None = None,
) -> tuple[FlipLog, dict]:  # fmt: skip
    """One flip: its log and its outcome. ``frames`` collects rendered frames at
    :data:`VIDEO_FPS` when given."""
    plan = interpolated_plan(config.reference.plan_stage_mm)
    estimator = config.state_source == "estimator"
    backend = PyBulletBackend(
        PANTHER, config.servo_dt_s, mass_scale=mass_scale, world=stage_world(stage_m), imu=estimator,
        actuators=config.actuators,
    )  # fmt: skip
    try:
        measurement = backend.reset(
            rng, PANTHER.nominal_height_m, pose=start_pose(plan, stage_m, rng, pose_error)
        )
        stack = LocomotionStack.from_config(config)
        stack.reset(measurement)
        log = FlipLog(backend.sim.foot_ids)
        start = config.reference.start_s
        end = start + float(plan.phase_end_s[2]) + AFTER_TOUCHDOWN_S
        limit = config.actuators.max_torque_Nm
        frame_every = max(1, round(1.0 / (VIDEO_FPS * config.servo_dt_s)))
        step = 0
        while measurement.t_s < end:
            before = stack.last_command
            command = stack.step(measurement)
            if stack.last_command is not before:
                log.mpc.append(stack.last_command.mpc)
            tau = np.clip(command.torques(measurement.q, measurement.dq), -limit, limit)
            measurement = backend.step(command)
            truth = backend.truth
            log.record(
                measurement.t_s - start, truth, measurement.q, measurement.dq, tau, *backend.contacts()
            )
            if not truth.is_finite():
                break
            if frames is not None and step % frame_every == 0:
                frames.append(backend.camera_image(truth.p_com_world))
            step += 1
        outcome = flip_outcome(log, plan, limit)
        events = stack.controller.events
        outcome["observer_liftoff_delay_s"] = (events.liftoff_s - stack.controller.liftoff_s).tolist()
        outcome["observer_touchdown_s"] = (events.touchdown_s - start).tolist()
        return log, outcome
    finally:
        backend.close()


def _mean_std(values: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    length = min(len(v) for v in values)
    stacked = np.stack([v[:length] for v in values])
    return stacked.mean(axis=0), stacked.std(axis=0)


def _signals(log: FlipLog) -> dict[str, np.ndarray]:
    """The Fig. 17 signals of one trial, every 5 ms."""
    a = log.arrays()
    keep = slice(np.searchsorted(a["t"], PLOT_FROM_S), None, 5)
    rotations = a["R"][keep]
    return {
        "t": a["t"][keep],
        "z": a["p"][keep, 2],
        "knee_FL": a["tau"][keep, 2],
        "knee_HL": a["tau"][keep, 8],
        "pitch": np.array([euler_zyx_from_rotation(r)[1] for r in rotations]),
        "log_y": unwrapped_log_y(rotations),
        "kappa_inv": kappa_inverse(rotations),
    }


def plot(
    logs: list[FlipLog], plan: BackflipPlan, out: Path, title: str, perturbed: FlipLog | None = None
) -> Path:
    """Fig. 17: the trials' mean and one-standard-deviation tube of (a) the CoM height, (b) the knee
    torques of FL and HL, (c) pitch theta and log(R)^vee_y, (d) kappa^-1(T_Theta) with the 0.1 line;
    the stance phases shaded (dark: four legs, light: hind legs), ``perturbed`` dashed."""
    signals = [_signals(log) for log in logs]
    t = signals[0]["t"][: min(len(s["t"]) for s in signals)]
    fig, axes = plt.subplots(2, 2, figsize=(12, 7.5), sharex=True)
    panels = (
        (axes[0, 0], (("z", "CoM height", "tab:blue"),), "CoM height [m]"),
        (axes[0, 1], (("knee_FL", "knee FL", "tab:orange"), ("knee_HL", "knee HL", "tab:green")),
         "knee torque [N m]"),
        (axes[1, 0], (("pitch", "Euler pitch theta", "tab:purple"), ("log_y", "log(R)^vee_y", "tab:blue")),
         "[rad]"),
        (axes[1, 1], (("kappa_inv", "kappa^-1(T_Theta)", "tab:blue"),), "kappa^-1(T_Theta)"),
    )  # fmt: skip
    extra = None if perturbed is None else _signals(perturbed)
    for ax, curves, ylabel in panels:
        for key, label, colour in curves:
            mean, std = _mean_std([s[key] for s in signals])
            ax.plot(t, mean, color=colour, label=f"{label} (mean of {len(logs)})")
            ax.fill_between(t, mean - std, mean + std, color=colour, alpha=0.25, lw=0)
            if extra is not None:
                ax.plot(extra["t"], extra[key], "--", color="k", lw=1.0, label=f"{label} (perturbed)")
        ax.set_ylabel(ylabel)
        start = 0.0
        for end, name, colour in zip(plan.phase_end_s[:2], PHASES, PHASE_COLOURS):
            ax.axvspan(start, end, color=colour, zorder=0, label=name)
            start = end
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="x-small")
    axes[1, 1].axhline(0.1, color="tab:red", ls="--", lw=1.0, label="0.1")
    axes[1, 1].set_yscale("log")
    for ax in axes[1]:
        ax.set_xlabel("time from the flip's start [s]")
    fig.suptitle(title)
    return report.save(fig, out / "backflip.png")


def write_video(frames: list, path: Path, fps: int = VIDEO_FPS) -> Path:
    """The frames (height, width, 3) uint8 as an MP4 at ``fps``."""
    import imageio_ffmpeg

    path.parent.mkdir(parents=True, exist_ok=True)
    writer = imageio_ffmpeg.write_frames(str(path), (frames[0].shape[1], frames[0].shape[0]), fps=fps)
    writer.send(None)
    for frame in frames:
        writer.send(np.ascontiguousarray(frame))
    writer.close()
    return path


def _summary(outcomes: list[dict]) -> dict:
    """The trials' outcomes summed up."""
    keys = ("landing_attitude_error_rad", "max_eR_stance_rad", "max_ep_stance_m", "peak_knee_torque_Nm",
            "peak_joint_speed_radps", "torque_saturation", "mean_mpc_solve_ms")  # fmt: skip
    summary = {f"median_{key}": float(np.nanmedian([o[key] for o in outcomes])) for key in keys}
    summary["qp_failures"] = int(sum(o["qp_failures"] for o in outcomes))
    summary["body_contacts"] = int(sum(o["body_contact"] for o in outcomes))
    return summary


def main(argv: list[str] | None = None) -> dict:
    """``python -m experiments backflip --trials N --seed S --out DIR [options]`` (see the module)."""
    parser = report.study_parser("backflip", __doc__)
    parser.add_argument("--trials", type=int_at_least(1), default=10, help="number of trials")
    parser.add_argument("--seed", type=seed_int, default=0, help="seed of the first trial's draws")
    parser.add_argument(
        "--stage-mm", type=finite_float, default=80.0, help="the stage the robot stands on [mm]"
    )
    parser.add_argument(
        "--plan-stage-mm",
        type=finite_float,
        default=None,
        help=f"the plan's stage [mm] (default: --stage-mm; plans cached for {CACHED_STAGES_MM})",
    )
    parser.add_argument(
        "--controller", choices=CONTROLLERS, default="rfmpc", help="RF-MPC or the Euler-angle MPC"
    )
    parser.add_argument(
        "--gains",
        choices=tuple(GAINS),
        default="pitch",
        help="MPC gains: Exp. Backflip with the pitch weighted (default) or Table II's as published",
    )
    parser.add_argument("--mass-scale", type=finite_float, default=1.0, help="factor on the robot's masses")
    parser.add_argument(
        "--state-source",
        choices=STATE_SOURCES,
        default="estimator",
        help="the robot's estimator (default) or the simulator's ground truth",
    )
    parser.add_argument(
        "--perturbed-stage-mm",
        type=finite_float,
        default=None,
        help="one more run from this stage with the same plan, drawn dashed",
    )
    parser.add_argument("--video", action="store_true", help="also write backflip.mp4 of the first trial")
    args = parser.parse_args(argv)  # fmt: skip
    report.check_range(parser, "--trials", args.trials, 1, MAX_TRIALS)
    report.check_range(parser, "--stage-mm", args.stage_mm, *STAGE_RANGE_MM, unit="mm")
    if args.perturbed_stage_mm is not None:
        report.check_range(
            parser, "--perturbed-stage-mm", args.perturbed_stage_mm, *STAGE_RANGE_MM, unit="mm"
        )
    plan_mm = args.stage_mm if args.plan_stage_mm is None else args.plan_stage_mm
    low, high = CACHED_STAGES_MM[0], CACHED_STAGES_MM[-1]
    if args.plan_stage_mm is None and not low <= plan_mm <= high:
        parser.error(f"--stage-mm {plan_mm:g} has no plan of its own (plans cover {low}-{high} mm): "
                     "give --plan-stage-mm")  # fmt: skip
    report.check_range(
        parser, "--plan-stage-mm", plan_mm, low, high, unit="mm", why="the cached plans' range"
    )
    report.check_range(parser, "--mass-scale", args.mass_scale, *MASS_SCALE_RANGE)
    started = time.perf_counter()
    config = flip_config(plan_mm, args.controller, args.state_source, args.gains)
    plan = interpolated_plan(plan_mm)
    logs, outcomes, frames = [], [], [] if args.video else None
    for trial in report.progress(range(args.trials), total=args.trials, desc="backflip"):
        rng = np.random.default_rng([args.seed, trial])
        log, outcome = run_trial(
            config, args.stage_mm / 1000.0, rng, args.mass_scale, frames if trial == 0 else None
        )
        logs.append(log)
        outcomes.append({"trial": trial, **outcome})
    perturbed = None
    metrics: dict = {
        "success_rate": float(np.mean([o["landed"] for o in outcomes])),
        "median_min_kappa_inv": float(np.median([o["min_kappa_inv"] for o in outcomes])),
        **_summary(outcomes),
        "stage_mm": args.stage_mm, "plan_stage_mm": plan_mm, "controller": args.controller,
        "gains": args.gains,
        "mass_scale": args.mass_scale, "state_source": args.state_source, "seed": args.seed,
        "initial_pose_error": dataclasses.asdict(PoseError()),
        "trials": outcomes,
    }  # fmt: skip
    if args.perturbed_stage_mm is not None:
        rng = np.random.default_rng([args.seed, args.trials])
        perturbed, outcome = run_trial(config, args.perturbed_stage_mm / 1000.0, rng, args.mass_scale)
        metrics["perturbed"] = {"stage_mm": args.perturbed_stage_mm, **outcome}
    metrics["wall_s"] = round(time.perf_counter() - started, 2)
    title = (
        f"backflip in PyBullet: {args.controller} ({args.gains} gains), {args.stage_mm:g} mm stage, "
        f"plan for {plan_mm:g} mm, "
        f"{args.state_source}, mass x{args.mass_scale:g}: {metrics['success_rate']:.0%} landed"
    )
    plot(logs, plan, args.out, title, perturbed)
    if frames:
        write_video(frames, args.out / "backflip.mp4")
    report.write_metrics(args.out, metrics)
    report.print_summary(
        f"backflip ({args.out})", {k: v for k, v in metrics.items() if k not in ("trials", "perturbed")}
    )
    return metrics
