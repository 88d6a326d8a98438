"""``python -m train.ppo ...``: the same as ``python -m train ppo ...`` (see :mod:`train.cli`).

The names other code imports from here are the generic ones: :class:`PPOConfig` is
:class:`train.config.TrainConfig` (whose ``algo`` defaults to ``"ppo"``), :func:`build_model` builds
a PPO (:func:`train.algorithms.build_ppo`), and :func:`make_env` / :func:`make_vec_env` are
:mod:`train.environments`'.
"""

from __future__ import annotations

import sys

from train.algorithms import build_ppo as build_model
from train.cli import main as train_main
from train.config import TrainConfig as PPOConfig
from train.environments import make_env, make_vec_env
from train.run import MODEL_NAME, SUMMARY_NAME, train

__all__ = [
    "MODEL_NAME",
    "SUMMARY_NAME",
    "PPOConfig",
    "build_model",
    "main",
    "make_env",
    "make_vec_env",
    "train",
]


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m train.ppo`` (and ``rfmpc-train``): ``python -m train ppo``."""
    return train_main(argv, prog="python -m train.ppo", algo="ppo")


if __name__ == "__main__":
    sys.exit(main())
