"""A stable-baselines3 ``VecEnv`` whose environments live in Ray actors, one per actor.

``RayVecEnv(env_fns, address)`` connects to a Ray cluster (``address="auto"`` an existing one,
``"local"`` a fresh one on this machine, or a ``ray://`` / ``host:port`` address) and builds each
environment inside its own actor (one CPU each), so that the same training command runs its env
workers on a multi-machine cluster. It follows :class:`stable_baselines3.common.vec_env.SubprocVecEnv`
step for step: the actions go out together, the results come back together, a finished episode
leaves its last observation in ``info["terminal_observation"]`` and resets at once, and seeds and
options given through :meth:`seed` / :meth:`set_options` apply at the next :meth:`reset` only. Same
environment functions and seeds give the same observations as ``DummyVecEnv``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import cloudpickle
import gymnasium
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvObs, VecEnvStepReturn

LOCAL = "local"
"""The address that starts a Ray instance on this machine."""


def connect(address: str) -> None:
    """Join the Ray cluster at ``address`` (``"local"``: start one here) unless already joined."""
    import ray

    if ray.is_initialized():
        return
    ray.init(
        address=None if address == LOCAL else address,
        include_dashboard=False,
        log_to_driver=False,
        configure_logging=False,
    )


class _EnvWorker:
    """The actor: one environment, stepped as SubprocVecEnv's worker steps it."""

    def __init__(self, env_fn_bytes: bytes) -> None:
        self.env = cloudpickle.loads(env_fn_bytes)()

    def spaces(self):
        return self.env.observation_space, self.env.action_space, getattr(self.env, "render_mode", None)

    def reset(self, seed: int | None, options: dict | None):
        return self.env.reset(seed=seed, **({"options": options} if options else {}))

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        done = terminated or truncated
        info["TimeLimit.truncated"] = truncated and not terminated
        reset_info: dict = {}
        if done:
            info["terminal_observation"] = observation
            observation, reset_info = self.env.reset()
        return observation, reward, done, info, reset_info

    def get_attr(self, name: str):
        return self.env.get_wrapper_attr(name)

    def has_attr(self, name: str) -> bool:
        try:
            self.env.get_wrapper_attr(name)
        except AttributeError:
            return False
        return True

    def set_attr(self, name: str, value) -> None:
        setattr(self.env, name, value)

    def call(self, name: str, args, kwargs):
        return self.env.get_wrapper_attr(name)(*args, **kwargs)

    def is_wrapped(self, wrapper_class) -> bool:
        from stable_baselines3.common.env_util import is_wrapped

        return is_wrapped(self.env, wrapper_class)

    def render(self):
        return self.env.render()

    def close(self) -> None:
        self.env.close()


class RayVecEnv(VecEnv):
    """``len(env_fns)`` environments, each in a Ray actor (see the module docstring).

    Args:
        env_fns: functions that build one environment each (pickled with cloudpickle).
        address: the Ray cluster: ``"auto"``, ``"local"`` or an address (see :func:`connect`).
        cpus_per_env: CPUs Ray reserves for each actor.
    """

    def __init__(
        self, env_fns: Sequence[Callable[[], gymnasium.Env]], address: str = "auto", cpus_per_env: float = 1.0
    ) -> None:
        import ray

        connect(address)
        worker = ray.remote(num_cpus=cpus_per_env)(_EnvWorker)
        self.actors = [worker.remote(cloudpickle.dumps(fn)) for fn in env_fns]
        observation_space, action_space, self.render_mode = ray.get(self.actors[0].spaces.remote())
        super().__init__(len(env_fns), observation_space, action_space)
        self._pending = None
        self.closed = False

    def _get(self, refs):
        import ray

        return ray.get(refs)

    def reset(self) -> VecEnvObs:
        refs = [actor.reset.remote(self._seeds[i], self._options[i]) for i, actor in enumerate(self.actors)]
        observations, self.reset_infos = zip(*self._get(refs), strict=True)
        self._reset_seeds()
        self._reset_options()
        return np.stack(observations)

    def step_async(self, actions: np.ndarray) -> None:
        self._pending = [
            actor.step.remote(action) for actor, action in zip(self.actors, actions, strict=True)
        ]

    def step_wait(self) -> VecEnvStepReturn:
        results, self._pending = self._get(self._pending), None
        observations, rewards, dones, infos, self.reset_infos = zip(*results, strict=True)
        return np.stack(observations), np.stack(rewards), np.stack(dones), list(infos)

    def close(self) -> None:
        if self.closed:
            return
        import ray

        if self._pending is not None:
            self._get(self._pending)
        self._get([actor.close.remote() for actor in self.actors])
        for actor in self.actors:
            ray.kill(actor)
        self.closed = True

    def _targets(self, indices) -> list:
        return [self.actors[i] for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return self._get([actor.get_attr.remote(attr_name) for actor in self._targets(indices)])

    def has_attr(self, attr_name: str) -> bool:
        return all(self._get([actor.has_attr.remote(attr_name) for actor in self.actors]))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        self._get([actor.set_attr.remote(attr_name, value) for actor in self._targets(indices)])

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        refs = [
            actor.call.remote(method_name, method_args, method_kwargs) for actor in self._targets(indices)
        ]
        return self._get(refs)

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return self._get([actor.is_wrapped.remote(wrapper_class) for actor in self._targets(indices)])

    def get_images(self) -> Sequence[np.ndarray | None]:
        return self._get([actor.render.remote() for actor in self.actors])
