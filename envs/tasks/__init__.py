"""The tasks of the Panther environment, by name. Adding a task: one module with a class following
:class:`envs.tasks.base.Task`, and its entry in :data:`TASKS` (``import envs`` registers
``Panther/<Name>-v0`` for every entry)."""

from envs.tasks.balance import BalanceTask
from envs.tasks.base import Task
from envs.tasks.bound import BoundTask
from envs.tasks.pose import PoseTask
from envs.tasks.trot import TrotTask

TASKS: dict[str, Task] = {task.name: task for task in (TrotTask(), BoundTask(), PoseTask(), BalanceTask())}
"""Every task, by name."""
