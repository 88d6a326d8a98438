"""Tasks: one module each behind the Task protocol; reward weights by term name; a new task."""

from dataclasses import dataclass, field

import gymnasium
import numpy as np
import pytest

import envs  # noqa: F401 - registers the ids
from envs.panther_env import PantherEnv
from envs.rocking import RockingMotion
from envs.tasks import TASKS
from envs.tasks.locomotion import LOCOMOTION_WEIGHTS, locomotion_kernels
from envs.world import World
from rfmpc.fall import LOCOMOTION_FALL, FallLimits
from rfmpc.stack import RampSpec, StackConfig, preset


@dataclass(frozen=True)
class CrawlTask:
    """A task as a user adds one: a slow sideways walk with its own reward weights."""

    name: str = "crawl"
    default_command: tuple[float, float, float] = (0.0, 0.2, 0.0)
    reward_weights: dict[str, float] = field(default_factory=lambda: {**LOCOMOTION_WEIGHTS, "alive": 1.0})
    fall_limits: FallLimits = LOCOMOTION_FALL
    command_names: tuple[str, str, str] = ("vx [m/s]", "vy [m/s]", "yaw rate [rad/s]")
    command_limits: tuple = ((-0.5, 0.5), (-0.5, 0.5), (-1.0, 1.0))

    def world(self, platform_motion: RockingMotion | None) -> World:
        return World()

    def stack_config(self, gains: str, command: np.ndarray) -> StackConfig:
        return preset("walking_trot", gains, reference=RampSpec(*(float(c) for c in command)))

    reward_kernels = staticmethod(locomotion_kernels)


def test_every_registered_task_has_its_id():
    for name in TASKS:
        assert f"Panther/{name.capitalize()}-v0" in gymnasium.registry


def test_a_new_task_is_one_class_and_its_registry_entry(monkeypatch):
    monkeypatch.setitem(TASKS, "crawl", CrawlTask())
    env = PantherEnv(task="crawl", backend="srb")
    env.reset(seed=0)
    for _ in range(50):  # 2 s
        _, reward, terminated, _, info = env.step(np.zeros(17, dtype=np.float32))
        assert not terminated
    assert info["reward_terms"]["alive"] == 1.0 and reward == pytest.approx(
        sum(info["reward_terms"].values())
    )
    assert env.body.p_com_world[1] > 0.2 and abs(env.body.p_com_world[0]) < 0.05  # measured 0.29 m sideways


def test_reward_weights_by_term_name_scale_their_terms():
    default = gymnasium.make("Panther/Trot-v0", backend="srb")
    weighted = gymnasium.make("Panther/Trot-v0", backend="srb", reward_weights={"tilt": -20.0, "alive": 0.0})
    zero = np.zeros(17, dtype=np.float32)
    for env in (default, weighted):
        env.reset(seed=0)
        for _ in range(10):
            terms = env.step(zero)[4]["reward_terms"]
        env.terms = terms
    assert weighted.terms["alive"] == 0.0 and default.terms["alive"] == 0.2
    assert (
        weighted.terms["tilt"] == pytest.approx(10.0 * default.terms["tilt"]) and default.terms["tilt"] < 0.0
    )
    assert weighted.terms["tracking"] == default.terms["tracking"]
    with pytest.raises(ValueError, match="unknown terms"):
        gymnasium.make("Panther/Trot-v0", backend="srb", reward_weights={"style": 1.0})


def test_both_backends_follow_their_protocol():
    from envs.backend import ForceBackend, JointBackend
    from envs.pybullet_backend import PyBulletBackend
    from envs.srb_backend import SRBBackend

    for backend, protocol in ((PyBulletBackend, JointBackend), (SRBBackend, ForceBackend)):
        members = {name for name in dir(protocol) if not name.startswith("_")} - {
            "physics_dt_s",
            "world",
            "sim",
        }
        assert members <= set(dir(backend)), (backend, members - set(dir(backend)))
