"""Multi-agent environments on crazyflow; ``make(name, **overrides)`` builds one.

Importing this package imports every environment module so that each registers itself.
"""

import importlib

from marlmpc.envs.base import AgentSpec, MultiAgentEnv, make, register, registered

# Modules that register an environment; each one appends its own name here.
_ENV_MODULES: tuple[str, ...] = ("pursuit_evasion.env", "landing.transfer")

for _module in _ENV_MODULES:
    importlib.import_module(f"marlmpc.envs.{_module}")

__all__ = ["AgentSpec", "MultiAgentEnv", "make", "register", "registered"]
