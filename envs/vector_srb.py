"""Many Panther robots on the single-rigid-body plant in one process, behind ``gymnasium.vector.VectorEnv``.

``SRBVectorEnv("Panther/Trot-v0", 16)`` (or ``gymnasium.make_vec("Panther/Trot-v0", num_envs=16)``,
whose default for the Panther ids is this class) holds ``num_envs`` unwrapped SRB-backend robots
of one registered id, all built with the same keyword arguments, and steps them one after the
other on the calling thread: one core per process, for training with several such processes.

**Batching.** Observations, rewards, terminations and truncations go into arrays allocated once,
(num_envs, obs size) float32 and (num_envs,) float64 / bool, and the episode clock and time limit
are one array for all robots; each robot's own ``step`` runs without gymnasium's per-env wrappers
(time limit, order enforcing, passive checker), and the infos are batched in one pass per key.
Each robot still runs its own RF-MPC and solves its own QPs: measured on this project's 2-core
machine with 16 trotting robots under random actions, the condensed QPs of one tick came in a
median of 3 sizes (36-60 variables, 60-100 constraints). A solve's fixed cost per call, what
batching could save, is small: about 14 us (a 3-variable QP) of about 110 us per solve with the
environments' compiled dual active-set solver, 33 of 200 us with quadprog; and no batch form
pays on one core: one block-diagonal QP per tick took 50 times longer per robot (the
factorisation is cubic in the size), and proxsuite's ``BatchQP`` on one thread was no faster than
its dense solvers one by one (both slower than quadprog, and not bit-reproducible).

**Autoreset** is gymnasium's next-step mode (``metadata["autoreset_mode"]``, as ``SyncVectorEnv``
by default): the step after robot i's episode ended (terminated, or ``max_episode_steps``
decisions) resets robot i alone, without a seed (it continues its own random stream) and with the
make-time options, and returns its first observation, reward 0, terminated and truncated False and
the reset's info; that step's action for robot i is ignored.

**Seeding**: ``reset(seed=s)`` resets robot i with ``s + i``; a list gives each robot its own seed;
None leaves every robot to its own entropy. Robot i then behaves bit for bit as one
``gymnasium.make(task_id, backend="srb", **env_kwargs)`` reset with ``s + i`` and fed the same
actions.

**Infos** are batched as gymnasium's vector envs batch them: for every key of the robots' infos an
array over robots, and ``"_<key>"`` (num_envs,) bool saying which robots reported it (nested dicts,
such as ``reward_terms``, the same way one level down).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from rfmpc.errors import ActionError

VECTOR_BACKEND = "srb"
_REGISTERED = object()
"""``max_episode_steps`` not given: the registration's."""


def batch_infos(infos: Sequence[dict[str, Any]], num_envs: int) -> dict[str, Any]:
    """The robots' infos, one dict per robot, batched by gymnasium's vector rules in one pass per key.

    Each key maps to an array over the ``num_envs`` robots with the type of the first robot that
    reported it (bool, int, float or numpy scalars: (num_envs,) of that dtype, zero where absent;
    an array: (num_envs, *shape); anything else: an object array, None where absent); a dict is
    batched the same way one level down; ``"_<key>"`` is the (num_envs,) bool mask of the robots
    that reported the key.
    """
    batched: dict[str, Any] = {}
    for key in dict.fromkeys(key for info in infos for key in info):
        rows = [i for i, info in enumerate(infos) if key in info]
        first = infos[rows[0]][key]
        if isinstance(first, dict):
            array = batch_infos([info.get(key, {}) for info in infos], num_envs)
        elif type(first) in (bool, int, float) or isinstance(first, np.number):
            array = np.zeros(num_envs, dtype=type(first))
            array[rows] = [infos[i][key] for i in rows]
        elif isinstance(first, np.ndarray):
            array = np.zeros((num_envs, *first.shape), dtype=first.dtype)
            array[rows] = [infos[i][key] for i in rows]
        else:
            array = np.full(num_envs, None, dtype=object)
            for i in rows:
                array[i] = infos[i][key]
        mask = np.zeros(num_envs, dtype=bool)
        mask[rows] = True
        batched[key], batched[f"_{key}"] = array, mask
    return batched


def _checked_count(name: str, value, allow_none: bool = False) -> int | None:
    if allow_none and value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1{' or None' if allow_none else ''}, got {value!r}")
    return int(value)


class SRBVectorEnv(VectorEnv):
    """``num_envs`` SRB-backend robots of ``task_id``; see the module docstring for batching,
    autoreset and seeding.

    Args:
        task_id: a registered id whose environment takes ``backend="srb"`` (``"Panther/Trot-v0"``,
            ``"Panther/Bound-v0"``, ``"Panther/Pose-v0"``, ``"Panther/Balance-v0"``,
            ``"Panther/Backflip-v0"``).
        num_envs: number of robots, >= 1.
        max_episode_steps: decisions per episode before truncation; default the registration's
            (250 decisions, 10 s, for the locomotion tasks); None for no limit.
        **env_kwargs: keyword arguments of every robot's environment (e.g. ``command``, ``action``,
            ``push``); ``backend`` may only be "srb".

    Attributes:
        envs: the robots, unwrapped environments, in index order (robot i is row i of every batch).

    Raises:
        ValueError: ``num_envs`` or ``max_episode_steps`` is not an integer >= 1, or ``backend`` is
            not "srb" (PyBullet robots: ``gymnasium.make_vec(..., vectorization_mode="sync")`` or
            ``"async"``).
    """

    def __init__(
        self,
        task_id: str = "Panther/Trot-v0",
        num_envs: int = 1,
        *,
        max_episode_steps: int | object | None = _REGISTERED,
        **env_kwargs: Any,
    ) -> None:
        self.num_envs = _checked_count("num_envs", num_envs)
        backend = env_kwargs.pop("backend", VECTOR_BACKEND)
        if backend != VECTOR_BACKEND:
            raise ValueError(
                f"SRBVectorEnv runs the {VECTOR_BACKEND!r} backend only, got backend={backend!r}; for "
                f"{backend!r} robots use gymnasium.make_vec({task_id!r}, num_envs, "
                f"vectorization_mode='sync' or 'async', backend={backend!r})"
            )
        if max_episode_steps is _REGISTERED:
            max_episode_steps = gymnasium.spec(task_id).max_episode_steps
        self.max_episode_steps = _checked_count("max_episode_steps", max_episode_steps, allow_none=True)
        self.envs = tuple(
            gymnasium.make(task_id, backend=VECTOR_BACKEND, disable_env_checker=True, **env_kwargs).unwrapped
            for _ in range(self.num_envs)
        )
        first = self.envs[0]
        self.metadata = {**first.metadata, "autoreset_mode": AutoresetMode.NEXT_STEP}
        self.render_mode = first.render_mode
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        n = self.num_envs
        self._observations = np.zeros(self.observation_space.shape, dtype=self.observation_space.dtype)
        self._rewards = np.zeros(n)
        self._terminations = np.zeros(n, dtype=bool)
        self._truncations = np.zeros(n, dtype=bool)
        self._elapsed = np.zeros(n, dtype=np.int64)
        """Decisions of each robot's current episode."""
        self._autoreset = np.zeros(n, dtype=bool)
        """Robots whose episode ended at the last step: reset at the next."""

    def _seeds(self, seed: int | Sequence[int | None] | None) -> list[int | None]:
        if seed is None:
            return [None] * self.num_envs
        if isinstance(seed, int | np.integer):
            return [int(seed) + i for i in range(self.num_envs)]
        seeds = list(seed)
        if len(seeds) != self.num_envs:
            raise ValueError(f"a list of seeds must have num_envs={self.num_envs} entries, got {len(seeds)}")
        return seeds

    def reset(
        self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the robots: all, or those of ``options["reset_mask"]`` ((num_envs,) bool).

        ``seed``: robot i gets ``seed + i`` (an int), ``seed[i]`` (a list), or none. The other
        ``options`` go to every reset robot's ``reset`` (its options: ``command``, ``push``,
        ``friction``). Returns the (num_envs, obs size) observations (rows of robots not reset
        unchanged) and the batched infos of the reset robots.
        """
        seeds = self._seeds(seed)
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(self.num_envs, dtype=bool)
        elif not (isinstance(mask, np.ndarray) and mask.dtype == np.bool_ and mask.shape == (self.num_envs,)):
            raise ValueError(
                f"options['reset_mask'] must be a ({self.num_envs},) bool numpy array, got {mask!r}"
            )
        infos = [{}] * self.num_envs
        for i in np.flatnonzero(mask):
            self._observations[i], infos[i] = self.envs[i].reset(seed=seeds[i], options=options or None)
        self._elapsed[mask] = 0
        self._terminations[mask] = self._truncations[mask] = self._autoreset[mask] = False
        return self._observations.copy(), batch_infos(infos, self.num_envs)

    def step(self, actions) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One decision of every robot: ``actions`` (num_envs, action size), row i for robot i.

        Returns (observations (num_envs, obs size) float32, rewards (num_envs,) float64,
        terminations, truncations (num_envs,) bool, batched infos); robots whose episode ended at
        the previous step are reset instead (next-step autoreset).

        Raises:
            ActionError: ``actions`` is not numbers of the batched shape, or has non-finite
                entries (checked before any robot steps).
        """
        try:
            actions = np.asarray(actions, dtype=float)
        except (TypeError, ValueError):
            raise ActionError(f"actions must be numbers of shape {self.action_space.shape}") from None
        if actions.shape != self.action_space.shape:
            raise ActionError(f"actions must have shape {self.action_space.shape}, got {actions.shape}")
        finite = np.isfinite(actions).all(axis=1)
        if not finite.all():
            raise ActionError(f"actions must be finite; rows {np.flatnonzero(~finite).tolist()} are not")
        observations, rewards, terminations, truncations = (
            self._observations, self._rewards, self._terminations, self._truncations
        )  # fmt: skip
        infos = [{}] * self.num_envs
        for i, env in enumerate(self.envs):
            if self._autoreset[i]:
                observations[i], infos[i] = env.reset()
                rewards[i], terminations[i], truncations[i] = 0.0, False, False
            else:
                observations[i], rewards[i], terminations[i], truncations[i], infos[i] = env.step(actions[i])
        self._elapsed = np.where(self._autoreset, 0, self._elapsed + 1)
        if self.max_episode_steps is not None:
            truncations |= self._elapsed >= self.max_episode_steps
        self._autoreset = terminations | truncations
        infos = batch_infos(infos, self.num_envs)
        return observations.copy(), rewards.copy(), terminations.copy(), truncations.copy(), infos

    def render(self) -> tuple[Any, ...] | None:
        """Every robot's frame (``render_mode`` "rgb_array": (240, 320, 3) uint8 each), or None
        without a render mode."""
        if self.render_mode is None:
            return None
        return tuple(env.render() for env in self.envs)

    def close_extras(self, **kwargs: Any) -> None:
        """Close every robot."""
        for env in self.envs:
            env.close()
