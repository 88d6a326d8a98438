"""The configuration of a training run: :class:`TrainConfig`, its fields' parsers, and config files.

One frozen dataclass covers every algorithm of :data:`train.algorithms.ALGORITHMS`: the run (env,
budget, seeds, output, vectorisation, checkpoints, held-out evaluation), the hyperparameters both
algorithms take, and each algorithm's own. A field whose default depends on the algorithm defaults to
None, and :class:`TrainConfig` fills it in from the algorithm's ``defaults``; a field that the chosen
algorithm does not take stays None, and setting it is an error. A ``TrainConfig`` is therefore always
*resolved*: ``dataclasses.asdict`` of it is the run's ``config.json``.

Every field has a parser (:func:`parse_field`) that the command line (``--learning-rate 1e-3``), a
config file (``learning_rate = 1e-3``) and the constructor share, so a bad value reads the same
wherever it comes from. Config files (:func:`load_config_file`) are JSON objects or TOML tables of
field names; ``null`` (JSON) means the default.
"""

from __future__ import annotations

import argparse
import ast
import difflib
import inspect
import itertools
import json
import math
import os
import textwrap
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import MISSING, dataclass, field, fields
from functools import cache
from typing import Any

from rfmpc.cli_args import MAX_SEED, float_in, int_at_least, seed_int
from rfmpc.errors import ConfigError

DEFAULT_ENV_ID = "Panther/Trot-v0"
BENCHMARK_TASKS = ("speed-sweep", "disturbances", "backflip")
"""The tasks of ``train.benchmark`` a run may train on (``conditions``)."""
BACKENDS = ("srb", "pybullet")
VEC_ENVS = ("dummy", "subproc", "ray")
LOG_STD_RANGE = (-10.0, 2.0)
"""Accepted ``log_std_init``: a standard deviation of 4.5e-5 .. 7.4 (the actions live in [-1, 1])."""
EVAL_FRACTION = 10
"""``eval_every`` by default: a tenth of ``total_timesteps``."""
MAX_EVAL_EPISODES = 10_000
"""At most this many held-out episodes per evaluation (their seeds stay clear of the training seeds)."""


# --- parsers: text or a config file's value -> the field's value (argparse.ArgumentTypeError) -----
def choice(*options: str) -> Callable[[str], str]:
    """One of ``options``."""

    def parse(text: str) -> str:
        if text not in options:
            raise argparse.ArgumentTypeError(f"must be one of {', '.join(options)}, got {text!r}")
        return text

    parse.__name__ = "{" + ",".join(options) + "}"
    return parse


def boolean(text: str) -> bool:
    """``true`` or ``false`` (any case; also what ``str`` makes of a JSON or TOML boolean)."""
    if text.lower() not in ("true", "false"):
        raise argparse.ArgumentTypeError(f"must be true or false, got {text!r}")
    return text.lower() == "true"


def layer_sizes(text: str) -> tuple[int, ...]:
    """Hidden layer sizes, separated by commas or x (``64,64``, ``64x64``), each >= 1."""
    try:
        sizes = tuple(int(part) for part in text.strip("[]() ").replace("x", ",").split(","))
    except ValueError:
        sizes = ()
    if not sizes or min(sizes) < 1:
        raise argparse.ArgumentTypeError(f"must be layer sizes >= 1 such as 64,64, got {text!r}")
    return sizes


def json_object(text: str) -> dict[str, Any]:
    """A JSON object (``{"command": [0.3, 0, 0]}``)."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError:
        value = None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"must be a JSON object, got {text!r}")
    return value


def entropy_coefficient(text: str) -> float | str:
    """A number >= 0, or SAC's learned coefficient: ``auto`` or ``auto_<initial value > 0>``."""
    if text.startswith("auto"):
        initial = text[len("auto_") :] if text.startswith("auto_") else "1"
        if text in ("auto", f"auto_{initial}") and _positive_number(initial):
            return text
        raise argparse.ArgumentTypeError(f"must be a number >= 0, auto or auto_<number > 0>, got {text!r}")
    return float_in(0.0)(text)


def _positive_number(text: str) -> bool:
    try:
        return math.isfinite(float(text)) and float(text) > 0
    except ValueError:
        return False


def _text(value: Any) -> str:
    """A config file's (or the constructor's) value as the command line would spell it."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list | tuple):
        return ",".join(str(v) for v in value)
    if isinstance(value, dict):
        return json.dumps(value)
    return str(value)


def _option(
    name: str | None = None,
    parse: Callable[[str], Any] | None = None,
    hyper: bool = False,
    shown_default: str | None = None,
):
    """Field metadata: the command-line option (default ``--<name with dashes>``), the parser
    (None: any text), whether a sweep may grid over the field, and how docs show a default that
    the field computes."""
    return {"option": name, "parse": parse, "hyper": hyper, "shown_default": shown_default}


# --- the config -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class TrainConfig:
    """A training run (``python -m train ALGO``): the run itself, then the hyperparameters.

    A field documented "per algorithm" defaults to None and takes the algorithm's default
    (:data:`train.algorithms.ALGORITHMS`); a PPO-only or SAC-only field stays None for the other
    algorithm.

    **Why the PPO defaults**: see :mod:`train.algorithms` (64x64 tanh nets; rollouts of about four
    250-decision episodes; ``log_std_init=-1``: the zero action is the RF-MPC baseline, and std 1
    costs 60-130 of its return of about 400; reward normalisation only).

    **Why the SAC defaults**: the same small 64x64 nets (ReLU) for the actor and both critics; the
    actor starts at the baseline (mean head scaled to ~0, its log-std head a constant
    ``log_std_init=-1``: pre-tanh std 0.37, as PPO's exploration) instead of SB3's std ~1; a learned
    entropy coefficient starting low (``auto_0.1``, target entropy -17) so that the entropy bonus does
    not drown the reward of ~1.6 per decision; raw rewards (SAC's entropy scale is relative to
    them); a replay buffer of 100 000 decisions (400 episodes, 63 MB in memory and per saved
    copy); ``learning_starts=1000`` (four episodes' worth of near-baseline data); one gradient step
    of 256 samples per decision; no gSDE by default (``use_sde`` is exported the same way).
    """

    algo: str = field(default="ppo", metadata=_option(parse=None))
    """The algorithm, a key of ``train.algorithms.ALGORITHMS`` ("ppo", "sac")."""
    env_id: str = field(default=DEFAULT_ENV_ID, metadata=_option("--env"))
    """A registered Panther Gymnasium id (``import envs`` registers them)."""
    backend: str = field(default="srb", metadata=_option(parse=choice(*BACKENDS)))
    """The plant: "srb" (the fast single rigid body, for training) or "pybullet"."""
    total_timesteps: int = field(default=50_000, metadata=_option("--timesteps", int_at_least(1)))
    """Environment steps (decisions of 0.04 s) in total, summed over ``n_envs``; with ``resume``, the
    total to reach."""
    seed: int = field(default=0, metadata=_option(parse=seed_int))
    """Seeds Python, NumPy, torch and the spaces; env copy i first resets with ``seed + i``."""
    out_dir: str = field(default="runs/train", metadata=_option("--out"))
    """The run folder (model, checkpoints, logs, evaluation curves, summaries)."""
    n_envs: int = field(default=1, metadata=_option(parse=int_at_least(1), hyper=True))
    """Environment copies stepped in lockstep."""
    vec_env: str = field(default="dummy", metadata=_option(parse=choice(*VEC_ENVS)))
    """Where the copies run: "dummy" (this process), "subproc" (a process each), "ray" (a Ray actor each)."""
    ray_address: str = field(default="auto", metadata=_option("--ray"))
    """The Ray cluster of ``vec_env="ray"``: "auto" (the running one), "local" (a new one) or an address."""
    checkpoint_every: int = field(default=10_000, metadata=_option(parse=int_at_least(0)))
    """Environment steps between checkpoints (summed over envs); 0: none."""
    resume: str | None = field(default=None, metadata=_option())
    """A saved model (``.zip``) to continue from, with its own hyperparameters (and SAC's replay buffer)."""
    env_kwargs: dict[str, Any] = field(default_factory=dict, metadata=_option(parse=json_object))
    """Extra keyword arguments of ``gymnasium.make`` (e.g. ``{"command": [0.3, 0, 0]}``)."""
    conditions: str | None = field(default=None, metadata=_option(parse=choice(*BENCHMARK_TASKS)))
    """Train on a benchmark's distribution (``train.benchmark`` TASK): every episode draws its command,
    friction, mass scale, pushes or stage height (:class:`train.benchmark_env.BenchmarkTrainingEnv`,
    seeds disjoint from the benchmark's); ``env_id`` must be the task's and ``env_kwargs`` may set
    only ``action``."""
    eval_every: int | None = field(
        default=None, metadata=_option(parse=int_at_least(0), shown_default="total_timesteps / 10")
    )
    """Environment steps between held-out evaluations; default a tenth of ``total_timesteps``; 0:
    only the final model is evaluated."""
    eval_episodes: int = field(
        default=5, metadata=_option(parse=lambda text: _at_most(int_at_least(1)(text), MAX_EVAL_EPISODES))
    )
    """Deterministic episodes per held-out evaluation, reset with seeds ``seed + 10**6 + k``."""
    verbose: int = field(default=0, metadata=_option(parse=lambda text: int(choice("0", "1")(text))))
    """1 also prints SB3's log table on stdout."""
    learning_rate: float = field(
        default=3e-4, metadata=_option(parse=float_in(0.0, 1.0, low_open=True), hyper=True)
    )
    """Adam's step size, constant, in (0, 1]."""
    gamma: float = field(default=0.99, metadata=_option(parse=float_in(0.0, 1.0, low_open=True), hyper=True))
    """Discount factor per decision (0.99: a horizon of about 100 decisions, 4 s)."""
    net_arch: tuple[int, ...] = field(default=(64, 64), metadata=_option(parse=layer_sizes, hyper=True))
    """Hidden layer sizes of the actor and, separately, of each critic."""
    log_std_init: float = field(default=-1.0, metadata=_option(parse=float_in(*LOG_STD_RANGE), hyper=True))
    """Initial log std of the Gaussian (state-independent for PPO; SAC: before the tanh, every state)."""
    normalize_obs: bool = field(default=False, metadata=_option(parse=boolean, hyper=True))
    """Normalise observations with running statistics (VecNormalize; exported policies include them)."""
    normalize_reward: bool | None = field(default=None, metadata=_option(parse=boolean, hyper=True))
    """Scale rewards by the running std of the discounted return (per algorithm)."""
    batch_size: int | None = field(default=None, metadata=_option(parse=int_at_least(2), hyper=True))
    """Minibatch size (per algorithm; PPO's must divide n_steps x n_envs)."""
    ent_coef: float | str | None = field(
        default=None, metadata=_option(parse=entropy_coefficient, hyper=True)
    )
    """Entropy coefficient (per algorithm): a number, or SAC's learned ``auto`` / ``auto_<initial value>``."""
    n_steps: int | None = field(default=None, metadata=_option(parse=int_at_least(2), hyper=True))
    """PPO: rollout length per env copy (the default holds about four episodes)."""
    n_epochs: int | None = field(default=None, metadata=_option(parse=int_at_least(1), hyper=True))
    """PPO: passes over each rollout per update."""
    gae_lambda: float | None = field(default=None, metadata=_option(parse=float_in(0.0, 1.0), hyper=True))
    """PPO: the lambda of generalised advantage estimation."""
    clip_range: float | None = field(
        default=None, metadata=_option(parse=float_in(0.0, 1.0, low_open=True), hyper=True)
    )
    """PPO: the clip of the policy's probability ratio."""
    vf_coef: float | None = field(default=None, metadata=_option(parse=float_in(0.0), hyper=True))
    """PPO: the weight of the value loss."""
    max_grad_norm: float | None = field(
        default=None, metadata=_option(parse=float_in(0.0, low_open=True), hyper=True)
    )
    """PPO: the clip of the gradient norm."""
    target_kl: float | None = field(
        default=None, metadata=_option(parse=float_in(0.0, low_open=True), hyper=True)
    )
    """PPO: stop an update's epochs early above this KL divergence (None: no limit)."""
    ortho_init: bool | None = field(default=None, metadata=_option(parse=boolean, hyper=True))
    """PPO: SB3's orthogonal initialisation (the action head's gain 0.01 puts the initial mean at ~0)."""
    buffer_size: int | None = field(default=None, metadata=_option(parse=int_at_least(1), hyper=True))
    """SAC: replay buffer capacity in decisions (626 bytes each, in memory and per saved copy)."""
    learning_starts: int | None = field(default=None, metadata=_option(parse=int_at_least(0), hyper=True))
    """SAC: decisions collected before the first gradient step."""
    tau: float | None = field(
        default=None, metadata=_option(parse=float_in(0.0, 1.0, low_open=True), hyper=True)
    )
    """SAC: the Polyak averaging coefficient of the target critics."""
    train_freq: int | None = field(default=None, metadata=_option(parse=int_at_least(1), hyper=True))
    """SAC: decisions per env copy between updates."""
    gradient_steps: int | None = field(default=None, metadata=_option(parse=int_at_least(1), hyper=True))
    """SAC: gradient steps per update."""
    use_sde: bool | None = field(default=None, metadata=_option(parse=boolean, hyper=True))
    """SAC: generalised state-dependent exploration (gSDE)."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if value is not None and f.metadata["parse"] is not None:
                object.__setattr__(self, f.name, parse_field(f.name, value))
        self._resolve_per_algorithm()
        if self.eval_every is None:
            object.__setattr__(self, "eval_every", max(self.total_timesteps // EVAL_FRACTION, 1))
        if self.conditions is not None:
            self._check_conditions()
        if self.seed > MAX_SEED - (self.n_envs - 1):
            raise ConfigError(
                f"seed {self.seed} + n_envs {self.n_envs} - 1 exceeds {MAX_SEED} "
                "(env copy i resets with seed + i)"
            )

    def _check_conditions(self) -> None:
        from train.benchmark import BENCHMARKS
        from train.benchmark_env import HELD_OUT_SEEDS

        task = BENCHMARKS[self.conditions]
        if self.env_id != task.env_id:
            raise ConfigError(f"conditions {self.conditions} runs on {task.env_id}, not env {self.env_id}")
        if set(self.env_kwargs) - {"action"}:
            raise ConfigError(
                f"with conditions, env_kwargs may set only action (the draw sets the rest), got "
                f"{sorted(self.env_kwargs)}"
            )
        training = range(self.seed, self.seed + self.n_envs)
        evaluation = range(self.seed + 10**6, self.seed + 10**6 + self.eval_episodes)
        for held in HELD_OUT_SEEDS:
            if held in training or held in evaluation:
                raise ConfigError(
                    f"seed {self.seed}: its training or evaluation seeds include benchmark seed {held}"
                )

    def _resolve_per_algorithm(self) -> None:
        from train.algorithms import ALGORITHMS, per_algorithm_fields  # they build on this module

        if self.algo not in ALGORITHMS:
            raise ConfigError(f"algo must be one of {', '.join(ALGORITHMS)}, got {self.algo!r}")
        algorithm = ALGORITHMS[self.algo]
        for name, users in per_algorithm_fields().items():
            if name in algorithm.defaults:
                if getattr(self, name) is None:
                    object.__setattr__(self, name, algorithm.defaults[name])
            elif getattr(self, name) is not None:
                raise ConfigError(f"{name} is a hyperparameter of {' and '.join(users)}, not of {self.algo}")
        algorithm.validate(self)

    @property
    def rollout_steps(self) -> int:
        """Environment steps SB3 collects between two updates (summed over ``n_envs``): the run's
        budget comes in whole multiples of it."""
        from train.algorithms import ALGORITHMS

        return int(getattr(self, ALGORITHMS[self.algo].rollout_field)) * self.n_envs


def _at_most(value: int, maximum: int) -> int:
    if value > maximum:
        raise argparse.ArgumentTypeError(f"must be an integer <= {maximum}, got {value}")
    return value


FIELDS = {f.name: f for f in fields(TrainConfig)}
"""The :class:`TrainConfig` fields by name."""
HYPERPARAMETERS = tuple(name for name, f in FIELDS.items() if f.metadata["hyper"])
"""The fields a sweep may grid over (an algorithm's own only for that algorithm)."""


def default_text(name: str) -> str:
    """A field's default as the docs and ``--help`` show it: the dataclass default, or each
    algorithm's (``-`` where it does not take the field)."""
    from train.algorithms import ALGORITHMS

    f = FIELDS[name]
    if f.metadata["shown_default"] is not None:
        return f.metadata["shown_default"]
    if f.default is None and any(name in a.defaults for a in ALGORITHMS.values()):
        return ", ".join(f"{a.name} {_shown(a.defaults.get(name, '-'))}" for a in ALGORITHMS.values())
    return _shown(f.default_factory() if f.default is MISSING else f.default)


def _shown(value: Any) -> str:
    return "none" if value is None else _text(value)


def option_of(name: str) -> str:
    """The command-line option of a field: ``total_timesteps`` -> ``--timesteps``."""
    return FIELDS[name].metadata["option"] or "--" + name.replace("_", "-")


def parse_field(name: str, value: Any) -> Any:
    """``value`` (command-line text, a config file's value or a Python value) as field ``name`` takes it.

    Raises:
        ConfigError: ``name: must be ..., got ...`` (one line).
    """
    parse = FIELDS[name].metadata["parse"]
    if parse is None:
        if not isinstance(value, str):
            raise ConfigError(f"{name}: must be a string, got {value!r}")
        return value
    try:
        return parse(_text(value))
    except argparse.ArgumentTypeError as error:
        raise ConfigError(f"{name}: {error}") from None


@cache
def field_docs() -> dict[str, str]:
    """Each field's docstring (the string under it in the class body), folded to one line."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(TrainConfig)))
    body = tree.body[0].body
    docs = {}
    for statement, following in itertools.pairwise(body):
        if (
            isinstance(statement, ast.AnnAssign)
            and isinstance(following, ast.Expr)
            and isinstance(following.value, ast.Constant)
        ):
            docs[statement.target.id] = " ".join(str(following.value.value).split())
    return docs


# --- config files ---------------------------------------------------------------------------------
def load_config_file(path: str | os.PathLike, option: str = "--config") -> dict[str, Any]:
    """The fields a JSON (``.json``) or TOML (``.toml``) config file sets, parsed; ``null`` entries
    (the default) are left out.

    Raises:
        ConfigError: the file is missing or unreadable, not an object of :class:`TrainConfig` field
            names, or a value is bad; one line naming ``option``, the file and the key.
    """
    shown = f"{option} {os.fspath(path)}"
    suffix = os.fspath(path).rsplit(".", 1)[-1].lower()
    if suffix not in ("json", "toml"):
        raise ConfigError(f"{shown}: a config file ends in .json or .toml")
    try:
        text = open(path, encoding="utf-8").read()
    except FileNotFoundError:
        raise ConfigError(f"{shown} does not exist") from None
    except (OSError, UnicodeDecodeError) as error:
        raise ConfigError(f"{shown} is not readable ({type(error).__name__})") from None
    try:
        content = json.loads(text) if suffix == "json" else tomllib.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as error:
        raise ConfigError(f"{shown} is not valid {suffix.upper()} ({error})") from None
    if not isinstance(content, dict):
        raise ConfigError(f"{shown} must hold an object of TrainConfig fields, not {type(content).__name__}")
    return config_values(content, shown)


def config_values(content: Mapping[str, Any], source: str) -> dict[str, Any]:
    """``content``'s fields, parsed; None values are left out.

    Raises:
        ConfigError: an unknown key (with the nearest field name) or a bad value, naming ``source``.
    """
    values = {}
    for key, value in content.items():
        if key not in FIELDS:
            near = difflib.get_close_matches(str(key), list(FIELDS), n=1)
            hint = f"; did you mean {near[0]!r}?" if near else " (see docs/training.md)"
            raise ConfigError(f"{source}: unknown key {key!r}, not a TrainConfig field{hint}")
        if value is not None:
            try:
                values[key] = parse_field(key, value)
            except ConfigError as error:
                raise ConfigError(f"{source}: {error}") from None
    return values
