"""``python -m train.evaluate --env Panther/Backflip-v0``: one flip of a policy (by default the pure
RF-MPC backflip, the zero action), its outcome and, on PyBullet, the plots of paper Fig. 17.

The episode is one flip, about 2 s on PyBullet; ``--seconds`` cuts it short (then ``completed`` is
false and the outcome is missing). Writes to ``--out``: ``metrics.json`` (``completed``, the outcome
of :func:`envs.backflip_outcome.flip_outcome`, ``episode_return`` and ``reward_terms`` summed over
the episode, and the run's settings), on
PyBullet ``backflip.png`` (:func:`experiments.backflip.plot`) and ``trace.npz`` (the per-step log
of :class:`envs.backflip_outcome.FlipLog`), with ``--video`` ``video.mp4``.
"""

from __future__ import annotations

import argparse
import json

import gymnasium
import numpy as np

from train.evaluate import _jsonable, make_policy


def evaluate_flip(args: argparse.Namespace) -> dict:
    """Run the flip of the parsed command line ``args``; returns the metrics written."""
    kwargs = {"backend": args.backend}
    for name in ("stage_mm", "friction", "mass_scale", "state_source"):
        if getattr(args, name) is not None:
            kwargs[name] = getattr(args, name)
    if args.video:
        kwargs["render_mode"] = "rgb_array"
    try:
        env = gymnasium.make(args.env, **kwargs)
    except ValueError as error:  # the environment's own checks (stage height, mass scale, ...)
        args.parser.error(str(error))
    try:
        try:
            policy = make_policy(args.policy, env)
        except ValueError as error:
            args.parser.error(str(error))
        args.out.mkdir(parents=True, exist_ok=True)
        frames, episode_return, terms = [], 0.0, {}
        obs, info = env.reset(seed=args.seed)
        if args.video:
            frames.append(env.render())
        outcome: dict = {}
        steps = 0
        while True:
            obs, reward, terminated, truncated, info = env.step(policy(obs))
            steps += 1
            episode_return += float(reward)
            for name, value in info["reward_terms"].items():
                terms[name] = terms.get(name, 0.0) + float(value)
            if args.video:
                frames.append(env.render())
            if terminated or truncated or (args.seconds is not None and info["t"] >= args.seconds):
                outcome = {"completed": "outcome" in info, **info.get("outcome", {})}
                break
        unwrapped = env.unwrapped
        metrics = {
            **outcome, "episode_return": episode_return, "reward_terms": terms, "decisions": steps,
            "seconds_simulated": info["t"], "env": args.env, "backend": args.backend, "policy": args.policy,
            "seed": args.seed, "stage_mm": unwrapped.stage_mm, "mass_scale": unwrapped.mass_scale,
            "friction": unwrapped.friction, "state_source": unwrapped.state_source,
        }  # fmt: skip
        metrics = _jsonable(metrics)
        (args.out / "metrics.json").write_text(json.dumps(metrics, indent=2, allow_nan=False) + "\n")
        written = ["metrics.json"]
        if unwrapped.flip_log is not None:
            from experiments.backflip import plot

            log, plan = unwrapped.flip_log, unwrapped.stack.controller.plan
            verdict = "landed" if outcome.get("landed") else "did not land"
            title = (f"{args.env} [{args.backend}] policy={args.policy} seed={args.seed}, "
                     f"{unwrapped.stage_mm:g} mm stage: {verdict}")  # fmt: skip
            plot([log], plan, args.out, title)
            np.savez(args.out / "trace.npz", **log.arrays())
            written += ["backflip.png", "trace.npz"]
        if frames:
            from experiments.backflip import write_video

            write_video(frames, args.out / "video.mp4", fps=round(1.0 / unwrapped.decision_period_s))
            written.append("video.mp4")
    finally:
        env.close()
    landed = metrics.get("landed")
    print(f"{args.env} [{args.backend}] policy={args.policy} seed={args.seed}: "
          f"{'landed' if landed else 'did not land'}, return {episode_return:.2f}, "
          f"landing attitude error {metrics.get('landing_attitude_error_rad')} rad")  # fmt: skip
    print(f"  wrote {args.out}/" + ", ".join(written))
    return metrics
