"""The algorithms ``python -m train`` runs: :data:`ALGORITHMS`, name -> :class:`Algorithm`.

An :class:`Algorithm` builds a new SB3-style model for a :class:`train.config.TrainConfig` and a
vectorised env, loads a saved one to resume, reads a model's hyperparameters back as config fields,
and declares its per-algorithm defaults (the :class:`~train.config.TrainConfig` fields that default
to None). Adding an algorithm is one entry here (``ALGORITHMS["es"] = Algorithm(...)``) plus its own
hyperparameter fields in :class:`~train.config.TrainConfig` (default None); the run code
(:func:`train.run.train`), the command line, the config files and the sweep pick it up. The model it
builds must offer SB3's ``BaseAlgorithm`` interface (``learn`` with callbacks, ``save``,
``num_timesteps``, ``predict``, ``set_logger``, ``get_vec_normalize_env``).

**Why these PPO defaults** (measured on ``Panther/Trot-v0``, srb, 2-core CPU).

* *Residual around the baseline.* The zero action is the pure RF-MPC baseline, which already trots
  (return about 391-401 of at most 425, depending on the env version). SB3's orthogonal
  initialisation gives the action head a gain of 0.01, so the initial mean action is ~1e-3, and
  ``log_std_init`` sets the exploration. With the gait start-up working as intended (measured on a
  patched copy of the env that holds the gait timing during the start-up stance), zero-mean
  Gaussian actions cost per episode: std 1 (SB3's default log_std 0) about 60-130 of the return
  and some falls, std 0.37 (log_std -1) about 20, std 0.135 about 6. PPO at log_std 0 for 3072
  steps degraded the deterministic policy from 399.8 / 397.8 to 377.0 / 391.5 (seeds 0 / 1); at -1
  it stayed at 399.2 / 399.0. Hence the default -1. **But** on the environment as it is now, any
  nonzero gait-timing action in the first decisions collapses the trot's diagonal phase offsets
  (``GaitSchedule.retimed`` inside the lengthened start-up stance), so *every* policy with a
  continuous action, the untrained one included, falls within 0.5-1 s until it learns to
  compensate with the phase-shift actions; there larger exploration learns faster (deterministic
  return after 3072 steps: log_std 0: 330-352, never falls; -1: 38-237; -2: 38-39; seeds 0-2).
* *Small networks.* 64x64 tanh for the actor and, separately, the critic: 68 inputs, 17 outputs, a
  few thousand parameters; larger nets only cost time on a 2-core machine.
* *Rollouts of whole episodes.* An episode is 250 decisions (10 s); ``n_steps=1024`` per environment
  holds about four, ``batch_size=64`` gives 16 minibatches per epoch, 10 epochs. ``gamma=0.99`` (a
  horizon of about 100 decisions = 4 s, several gait cycles) and ``gae_lambda=0.95``.
* *Reward normalisation only.* Returns are O(100) (about 1.6 per step); VecNormalize scales the
  reward by the running std of the discounted return (training-time only, not part of the policy),
  which keeps the value loss O(1) (raw rewards: 40-150 in the smoke run) next to the policy loss
  under SB3's single gradient-norm clip of 0.5. The actor's progress in the smoke run was similar
  either way (3 seeds). The observations are already O(1) by construction (see
  ``envs.panther_env``), so they are not normalised by default: ``model.zip`` is then
  self-contained. ``normalize_obs=True`` is available; :mod:`policies.export` then bakes the
  statistics into the exported module.

**SAC** (:class:`stable_baselines3.SAC`): the defaults and their reasons are in
:class:`train.config.TrainConfig`'s docstring. Its actor starts at the baseline: SB3's actor has a
state-dependent log-std head and default-initialised layers (pre-tanh std ~1, mean ~0.5), so the
mean head is scaled by 0.01 and, without gSDE, the log-std head is made the constant
``log_std_init``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm

from rfmpc.errors import ConfigError
from train.config import TrainConfig

INITIAL_MEAN_SCALE = 0.01
"""SAC's mean head is scaled by this at the start (as PPO's orthogonal gain 0.01): the initial
deterministic action is ~0, the RF-MPC baseline."""


@dataclass(frozen=True)
class Algorithm:
    """One trainable algorithm.

    Attributes:
        name: the registry key and the checkpoints' prefix (``<name>_<N>_steps.zip``).
        model_class: what it builds and loads (``PPO``, ``SAC``).
        defaults: its per-algorithm :class:`~train.config.TrainConfig` fields and their defaults.
        rollout_field: the field whose value times ``n_envs`` is the step granularity of a budget.
        build: ``(config, venv) -> model``, a new model on the vectorised env, on the CPU.
        hyperparameters: ``model -> {field: value}``, a model's own hyperparameters as config fields
            (what a resumed run trains with).
        validate: ``config -> None``, raising ConfigError for combinations the algorithm refuses.
        replay_buffer: whether checkpoints and the final model also save the replay buffer.
    """

    name: str
    model_class: type[BaseAlgorithm]
    defaults: Mapping[str, Any]
    rollout_field: str
    build: Callable[[TrainConfig, Any], BaseAlgorithm]
    hyperparameters: Callable[[BaseAlgorithm], dict[str, Any]]
    validate: Callable[[TrainConfig], None]
    replay_buffer: bool = False

    def load(self, path: str, venv, seed: int) -> BaseAlgorithm:
        """The model saved at ``path``, on ``venv`` (CPU), reseeded with ``seed``; its next ``learn``
        resets ``venv`` (SB3 would otherwise go on from the last observation saved in the zip, which
        the new env copies are not at)."""
        model = self.model_class.load(path, env=venv, device="cpu", seed=seed)
        model._last_obs = None  # SB3's own test of "start afresh" in _setup_learn
        return model


# --- PPO ------------------------------------------------------------------------------------------
PPO_ARGUMENTS = (
    "learning_rate", "n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "clip_range",
    "ent_coef", "vf_coef", "max_grad_norm", "target_kl",
)  # fmt: skip
"""The :class:`~train.config.TrainConfig` fields that are arguments of SB3's ``PPO`` of that name."""


def build_ppo(config: TrainConfig, venv) -> PPO:
    """A new SB3 PPO (MlpPolicy) on ``venv`` with ``config``'s hyperparameters (CPU)."""
    policy_kwargs = {
        "net_arch": {"pi": list(config.net_arch), "vf": list(config.net_arch)},
        "log_std_init": config.log_std_init,
        "ortho_init": config.ortho_init,
    }
    arguments = _fields(config, PPO_ARGUMENTS)
    return PPO("MlpPolicy", venv, **arguments, policy_kwargs=policy_kwargs, seed=config.seed, device="cpu")


def ppo_hyperparameters(model: PPO) -> dict[str, Any]:
    """A PPO's hyperparameters as :class:`~train.config.TrainConfig` fields."""
    return _fields(model, PPO_ARGUMENTS) | {
        "learning_rate": model.lr_schedule(1.0),
        "clip_range": model.clip_range(1.0),
        "net_arch": _actor_layers(model.policy.net_arch),
        "log_std_init": model.policy.log_std_init,
        "ortho_init": model.policy.ortho_init,
    }


def validate_ppo(config: TrainConfig) -> None:
    """Whole minibatches and a numeric entropy coefficient."""
    rollout = config.n_steps * config.n_envs
    if rollout % config.batch_size:
        raise ConfigError(
            f"batch_size {config.batch_size} must divide n_steps x n_envs = "
            f"{config.n_steps} x {config.n_envs} = {rollout} (no truncated minibatches)"
        )
    if isinstance(config.ent_coef, str):
        raise ConfigError(f"ent_coef {config.ent_coef!r} is SAC's learned coefficient; ppo takes a number")


# --- SAC ------------------------------------------------------------------------------------------
SAC_ARGUMENTS = (
    "learning_rate", "buffer_size", "learning_starts", "batch_size", "tau", "gamma", "train_freq",
    "gradient_steps", "ent_coef", "use_sde",
)  # fmt: skip
"""The :class:`~train.config.TrainConfig` fields that are arguments of SB3's ``SAC`` of that name."""


def build_sac(config: TrainConfig, venv) -> SAC:
    """A new SB3 SAC (MlpPolicy) on ``venv`` with ``config``'s hyperparameters (CPU), its actor
    starting at the baseline (see the module docstring)."""
    policy_kwargs = {"net_arch": list(config.net_arch), "log_std_init": config.log_std_init}
    arguments = _fields(config, SAC_ARGUMENTS)
    model = SAC("MlpPolicy", venv, **arguments, policy_kwargs=policy_kwargs, seed=config.seed, device="cpu")
    _start_at_the_baseline(model.actor, config.log_std_init)
    return model


def _start_at_the_baseline(actor, log_std_init: float) -> None:
    """Scale the mean head to ~0 and, without gSDE, make the log std the constant ``log_std_init``."""
    mean_head = actor.mu[0] if isinstance(actor.mu, torch.nn.Sequential) else actor.mu  # gSDE: + Hardtanh
    with torch.no_grad():
        mean_head.weight.mul_(INITIAL_MEAN_SCALE)
        mean_head.bias.zero_()
        if not actor.use_sde:  # gSDE's log std is already the parameter log_std_init
            actor.log_std.weight.zero_()
            actor.log_std.bias.fill_(log_std_init)


def sac_hyperparameters(model: SAC) -> dict[str, Any]:
    """A SAC's hyperparameters as :class:`~train.config.TrainConfig` fields."""
    return _fields(model, SAC_ARGUMENTS) | {
        "learning_rate": model.lr_schedule(1.0),
        "train_freq": model.train_freq.frequency,
        "net_arch": _actor_layers(model.policy.net_arch),
        "log_std_init": model.actor.log_std_init,
    }


def validate_sac(config: TrainConfig) -> None:
    """A replay buffer that holds a minibatch."""
    if config.batch_size > config.buffer_size:
        raise ConfigError(f"batch_size {config.batch_size} exceeds buffer_size {config.buffer_size}")


def _fields(source, names: tuple[str, ...]) -> dict[str, Any]:
    """``{name: source.name}``: a config's fields as SB3 arguments, or a model's attributes back."""
    return {name: getattr(source, name) for name in names}


def _actor_layers(net_arch) -> tuple[int, ...]:
    """The actor's hidden sizes of SB3's ``net_arch`` (a list, or a dict with ``pi``)."""
    return tuple(int(n) for n in (net_arch["pi"] if isinstance(net_arch, dict) else net_arch))


# --- the registry ---------------------------------------------------------------------------------
ALGORITHMS: dict[str, Algorithm] = {
    "ppo": Algorithm(
        name="ppo",
        model_class=PPO,
        defaults={
            "normalize_reward": True,
            "batch_size": 64,
            "ent_coef": 0.0,
            "n_steps": 1024,
            "n_epochs": 10,
            "gae_lambda": 0.95,
            "clip_range": 0.2,
            "vf_coef": 0.5,
            "max_grad_norm": 0.5,
            "target_kl": None,
            "ortho_init": True,
        },
        rollout_field="n_steps",
        build=build_ppo,
        hyperparameters=ppo_hyperparameters,
        validate=validate_ppo,
    ),
    "sac": Algorithm(
        name="sac",
        model_class=SAC,
        defaults={
            "normalize_reward": False,
            "batch_size": 256,
            "ent_coef": "auto_0.1",
            "buffer_size": 100_000,
            "learning_starts": 1000,
            "tau": 0.005,
            "train_freq": 1,
            "gradient_steps": 1,
            "use_sde": False,
        },
        rollout_field="train_freq",
        build=build_sac,
        hyperparameters=sac_hyperparameters,
        validate=validate_sac,
        replay_buffer=True,
    ),
}
"""Name -> :class:`Algorithm`; the command line's ``ALGO`` choices."""


def per_algorithm_fields() -> dict[str, tuple[str, ...]]:
    """Each per-algorithm field (a key of some algorithm's ``defaults``) and the algorithms that take it."""
    users: dict[str, list[str]] = {}
    for algorithm in ALGORITHMS.values():
        for name in algorithm.defaults:
            users.setdefault(name, []).append(algorithm.name)
    return {name: tuple(names) for name, names in users.items()}


def algorithm_of(model) -> str | None:
    """The registry name of a loaded model's algorithm, or None."""
    return next((a.name for a in ALGORITHMS.values() if isinstance(model, a.model_class)), None)
