"""``python -m train ALGO``: train PPO or SAC (stable-baselines3) on a Panther environment.

::

    python -m train ALGO --env ID --timesteps T --n-envs K --seed S --out DIR [--config FILE]
        [--resume CKPT] [--backend srb|pybullet] [--vec-env dummy|subproc|ray] [--ray auto|local|ADDRESS]
        [--eval-every N] [--eval-episodes M] [--checkpoint-every N] [--<any TrainConfig field> VALUE]

``ALGO`` is a key of :data:`train.algorithms.ALGORITHMS` (``ppo``, ``sac``); ``python -m train es``
runs the evolution strategy of :mod:`train.es` instead, with its own options. Every
:class:`train.config.TrainConfig` field has an option (``learning_rate`` is ``--learning-rate``,
booleans take ``--x`` / ``--no-x``; the table is in ``docs/training.md``). ``--config FILE`` reads
fields from a JSON or TOML file; the options given on the command line override it, and the
dataclass defaults (per algorithm where they differ) fill in the rest. ``--ray ADDRESS`` runs the
copies as Ray actors (it implies ``--vec-env ray``). The run folder's layout is in :mod:`train.run`.

``--timesteps`` is the *total* number of environment steps (decisions, summed over the ``--n-envs``
copies); with ``--resume`` training continues from the checkpoint's step count up to that total,
with the checkpoint's hyperparameters (an option that says otherwise is named in a warning) and,
for SAC, its replay buffer. SB3 trains whole rollouts (PPO: ``n_steps x n_envs`` steps, SAC:
``train_freq x n_envs``): a budget below one rollout is refused, and one that is not a multiple is
rounded up to the next whole rollout, with a warning on stderr; ``train_summary.json`` records both
(``timesteps_requested``, ``timesteps``).

**Command line.** Bad input (an unknown ``--env``, a budget below one rollout, a negative
``--seed``, a missing, foreign or other-algorithm ``--resume`` file, an ``--out`` that is a file, a
config file's unknown key or bad value, an option out of its range, hyperparameters of the other
algorithm) exits with status 2 and one line on stderr, before anything is created. A progress bar
(tqdm, on stderr) is shown only when stderr is a terminal. On success the last line on stdout is a
JSON summary (steps, speed, the final held-out evaluation).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import gymnasium

from policies.export import OneLineArgumentParser, PolicyFileError, check_creatable_parent, resolve_model_path
from rfmpc.errors import ConfigError
from train.algorithms import ALGORITHMS, algorithm_of
from train.callbacks import replay_buffer_path_for
from train.config import (
    FIELDS,
    HYPERPARAMETERS,
    TrainConfig,
    boolean,
    default_text,
    field_docs,
    load_config_file,
    option_of,
)
from train.environments import panther_env_ids
from train.policy_io import check_policy_matches, load_model, read_metadata
from train.run import SUMMARY_NAME, planned_timesteps, resumed_config, train

PROG = "python -m train"
REQUIRED = ("total_timesteps", "out_dir")
"""Fields the command line or the config file must give."""


# --- the parser -----------------------------------------------------------------------------------
def add_field_options(parser: argparse.ArgumentParser, exclude: tuple[str, ...] = ()) -> None:
    """One option per :class:`~train.config.TrainConfig` field (but ``algo`` and ``exclude``), its
    help the field's docstring, its default None (= not given: the config file or the default)."""
    docs = field_docs()
    for name, f in FIELDS.items():
        if name == "algo" or name in exclude:
            continue
        shown = f"{docs[name]} Default: {default_text(name)}."
        kwargs: dict[str, Any] = {"dest": name, "default": None, "help": shown.replace("%", "%%")}
        parse = f.metadata["parse"]
        if parse is boolean:
            kwargs["action"] = argparse.BooleanOptionalAction
        elif parse is not None:
            kwargs["type"] = parse
            if parse.__name__.startswith("{"):
                kwargs["metavar"] = parse.__name__
        parser.add_argument(option_of(name), **kwargs)


def build_parser(prog: str = PROG, algo: str | None = None) -> OneLineArgumentParser:
    """The command-line interface (see the module docstring); its errors are one line, exit 2.

    Args:
        prog: the program name in messages.
        algo: a fixed algorithm (``python -m train.ppo``), or None for the ``ALGO`` argument.
    """
    p = OneLineArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    if algo is None:
        p.add_argument("algo", metavar="ALGO", choices=sorted(ALGORITHMS), help="one of %(choices)s")
    else:
        p.set_defaults(algo=algo)
    p.add_argument(
        "--config", metavar="FILE", help="a JSON or TOML file of TrainConfig fields (the options override it)"
    )
    add_field_options(p)
    return p


# --- checks ---------------------------------------------------------------------------------------
def given_values(args: argparse.Namespace) -> dict[str, Any]:
    """The fields the config file and the command line give (the command line winning), ``algo``
    included.

    Raises:
        ConfigError: a bad config file, or ``--ray`` with another ``--vec-env``.
    """
    values = load_config_file(args.config) if args.config is not None else {}
    given = {name: getattr(args, name) for name in FIELDS if getattr(args, name, None) is not None}
    if "ray_address" in given:
        if given.get("vec_env", "ray") != "ray":
            raise ConfigError(
                f"--ray runs the copies as Ray actors: it does not go with --vec-env {given['vec_env']}"
            )
        given["vec_env"] = "ray"
    return values | given


def check_environment(config: TrainConfig) -> None:
    """The env id is a registered Panther id, and it builds with this backend and ``env_kwargs``
    (without starting a simulator).

    Raises:
        ConfigError: one line naming the options.
    """
    ids = panther_env_ids()
    if config.env_id not in ids:
        raise ConfigError(f"--env must be one of {', '.join(ids)}, got {config.env_id!r}")
    probe = make_probe(config)
    probe.close()


def make_probe(config: TrainConfig) -> gymnasium.Env:
    """The config's environment, not reset (no simulator yet), for its spaces and metadata."""
    try:
        return gymnasium.make(
            config.env_id, backend=config.backend, disable_env_checker=True, **config.env_kwargs
        )
    except (ValueError, TypeError) as error:
        raise ConfigError(f"--env {config.env_id} --backend {config.backend}: {error}") from None


def check_output_dir(path: str) -> Path:
    """``--out`` as a directory to create or reuse: not empty, not a file, under a writable folder.

    Raises:
        ConfigError: with a one-line message.
    """
    if not path.strip():
        raise ConfigError("--out must not be empty")
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {path} is an existing file, not a directory")
    if out.is_dir():
        if not os.access(out, os.W_OK | os.X_OK):
            raise ConfigError(f"--out {path} is not writable")
        return out
    check_creatable_parent(out, "--out")
    return out


def check_resume(config: TrainConfig, given: dict[str, Any]) -> tuple[TrainConfig, int, list[str]]:
    """The config with ``--resume``'s model (resolved path, its hyperparameters), the steps it has
    trained, and warnings (options its hyperparameters override; a missing replay buffer).

    Raises:
        PolicyFileError, PolicyMismatchError, ConfigError: one line naming ``--resume``.
    """
    shown = f"--resume {config.resume}"
    try:
        model = load_model(config.resume)
    except PolicyFileError as error:
        raise PolicyFileError(f"--resume {error}") from None
    path = resolve_model_path(config.resume)
    found = algorithm_of(model)
    if found != config.algo:
        raise ConfigError(f"{shown} holds a {found or type(model).__name__} model, not a {config.algo} one")
    probe = make_probe(config)
    try:
        check_policy_matches(model, read_metadata(model, path), probe, shown)
    finally:
        probe.close()
    try:
        resumed = resumed_config(replace(config, resume=os.fspath(path)), model)
    except ConfigError as error:
        raise ConfigError(f"with the hyperparameters of {shown}: {error}") from None
    notes = [
        f"{shown} trains with its own hyperparameters: {option_of(name)} {given[name]} is ignored "
        f"(the model's: {getattr(resumed, name)})"
        for name in HYPERPARAMETERS
        if name in given and given[name] != getattr(resumed, name)
    ]
    buffer = replay_buffer_path_for(path)
    if ALGORITHMS[config.algo].replay_buffer and not buffer.exists():
        notes.append(
            f"{shown}: no replay buffer {buffer} beside it; {config.algo} continues with an empty one"
        )
    return resumed, int(model.num_timesteps), notes


def budget_notes(config: TrainConfig, start: int = 0) -> list[str]:
    """Warnings about the budget (rounded up to whole rollouts; no gradient step before
    ``learning_starts``).

    Raises:
        ConfigError: the budget is not above ``start`` (resuming) or below one rollout.
    """
    total, rollout, n_envs = config.total_timesteps, config.rollout_steps, config.n_envs
    field = ALGORITHMS[config.algo].rollout_field
    value = getattr(config, field)
    source = f"{field} {value} of --resume" if start else f"{option_of(field)} {value}"
    remaining = total - start
    if config.resume is not None and remaining < 1:
        raise ConfigError(
            f"--timesteps {total} is not above the {start} steps --resume {config.resume} has already trained"
        )
    budget = f"--timesteps {total}" + (f" (minus the {start} steps of --resume)" if start else "")
    if remaining < rollout:
        advice = (
            "raise --timesteps"
            if config.resume is not None
            else f"lower {option_of(field)} or raise --timesteps"
        )
        raise ConfigError(
            f"{budget} is less than one {config.algo.upper()} rollout of {rollout} steps "
            f"({source} x --n-envs {n_envs}); {advice}"
        )
    notes = []
    planned = planned_timesteps(total, start, rollout)
    if planned != remaining:
        notes.append(
            f"{budget} is not a multiple of the {rollout}-step rollout ({source} x --n-envs {n_envs}): "
            f"{planned} steps will be trained" + (f" (to {start + planned} in total)" if start else "")
        )
    learning_starts = getattr(config, "learning_starts", None)
    if learning_starts is not None and learning_starts >= start + planned:
        notes.append(
            f"learning_starts {learning_starts} is not below the {start + planned} steps trained: "
            "no gradient step will be taken"
        )
    return notes


def check_args(args: argparse.Namespace) -> tuple[TrainConfig, list[str]]:
    """Check the parsed arguments (and the config file) against each other, the registry and the
    file system, creating nothing. Returns the config (``resume`` resolved to the zip's path, with
    its hyperparameters) and warning lines.

    Raises:
        ConfigError: one-line message naming the options or keys at fault (PolicyFileError and
            PolicyMismatchError for ``--resume``).
    """
    given = given_values(args)
    for name in REQUIRED:
        if name not in given:
            raise ConfigError(f"{option_of(name)} is required (on the command line, or {name} in --config)")
    config = TrainConfig(**given)
    check_environment(config)
    check_output_dir(config.out_dir)
    notes: list[str] = []
    start = 0
    if config.resume is not None:
        config, start, notes = check_resume(config, given)
    return config, notes + budget_notes(config, start)


def main(argv: list[str] | None = None, prog: str = PROG, algo: str | None = None) -> int:
    """Entry point of ``python -m train``; returns the exit status (bad input: SystemExit 2).

    Args:
        argv: the arguments (default ``sys.argv[1:]``).
        prog: the program name in messages and ``run_info.json``.
        algo: a fixed algorithm (the ``python -m train.ppo`` alias), or None for the ``ALGO`` argument.
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(prog, algo)
    args = parser.parse_args(argv)
    try:
        config, notes = check_args(args)
    except ValueError as error:  # ConfigError, PolicyFileError, PolicyMismatchError
        parser.error(str(error))
    for note in notes:
        print(f"{parser.prog}: warning: {note}", file=sys.stderr)
    model = train(config, progress_bar=sys.stderr.isatty(), command=[*prog.split(), *argv])
    model.get_env().close()  # the training copies and their Monitor files
    summary = json.loads((Path(config.out_dir) / SUMMARY_NAME).read_text())
    keys = ("timesteps", "wall_time_s", "steps_per_s", "rollout_steps_per_s", "episodes", "mean_return_last")
    final = summary["eval"]["final"]
    line = {k: summary[k] for k in keys} | {
        "eval_mean_return": final["mean_return"],
        "eval_fall_fraction": final["fall_fraction"],
    }
    print(json.dumps(line))
    return 0
