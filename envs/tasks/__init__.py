"""The tasks of the Panther environment, by name. Adding a task: one module with an object following
:class:`envs.tasks.base.Task` (often a :class:`envs.tasks.locomotion.VelocityTask` or
:class:`envs.tasks.pose.PoseTask`), and its entry in :data:`TASKS` (``import envs`` registers
``Panther/<Name>-v0`` for every entry)."""

from envs.tasks.balance import BALANCE
from envs.tasks.base import Task
from envs.tasks.bound import BOUND
from envs.tasks.pose import POSE
from envs.tasks.trot import TROT

TASKS: dict[str, Task] = {task.name: task for task in (TROT, BOUND, POSE, BALANCE)}
"""Every task, by name."""
