"""Multi-agent environments on crazyflow; ``make(name, **overrides)`` builds one.

``base`` holds the env contract (``AgentSpec``, ``MultiAgentEnv``), ``registry`` the tasks
(``make``, ``register``, ``task``). Importing this package imports each built-in task's
``task`` module, which registers it.
"""

import importlib

from marlmpc.envs.base import AgentSpec, MultiAgentEnv
from marlmpc.envs.registry import Task, TaskOutcomes, make, register, registered, task

# The built-in tasks' registering modules.
_TASK_MODULES: tuple[str, ...] = ("pursuit_evasion.task", "landing.task")

for _module in _TASK_MODULES:
    importlib.import_module(f"marlmpc.envs.{_module}")

__all__ = [
    "AgentSpec",
    "MultiAgentEnv",
    "Task",
    "TaskOutcomes",
    "make",
    "register",
    "registered",
    "task",
]
