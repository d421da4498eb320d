"""Evaluation of trained runs: deterministic episodes, outcome tables, the mass sweep and
inference timing. Everything here reads a run directory (``marlmpc.mappo.run``) and never
changes it."""
