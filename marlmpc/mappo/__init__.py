"""MAPPO for the env contract of ``marlmpc.envs.base``, with MLP or MPC actors.

Modules (import the one you need; this package itself imports nothing heavy):
``config`` (frozen run settings), ``presets`` (configs/*.yaml), ``learners`` (policy groups,
actors, critics), ``rollout``, ``gae``, ``losses``, ``update``, ``trainer`` (``MAPPO``: the
jitted iteration), ``evaluate``, ``checkpoint`` and ``run`` (run directories, metrics,
resume). What ``marlmpc train`` / ``quickstart`` add at the console is ``marlmpc.cli``'s.
"""
