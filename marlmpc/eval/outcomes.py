"""Looking up what an evaluation episode of a task is summarized by (its registered
``TaskOutcomes``; the tables themselves live in each task's package, e.g.
``marlmpc.envs.landing.outcomes``)."""

from __future__ import annotations

from marlmpc.envs.registry import TaskOutcomes, registered, task


class NoEvaluation(LookupError):
    """The env has no outcome table (its task registered no ``TaskOutcomes``)."""


def outcomes_for(env_name: str) -> TaskOutcomes:
    """The registered outcomes of ``env_name``; raises NoEvaluation naming the tasks that
    have them."""
    found = task(env_name).outcomes
    if found is None:
        known = ", ".join(n for n in registered() if task(n).outcomes is not None)
        raise NoEvaluation(f"no evaluation of env {env_name!r} (its outcomes); known: {known}")
    return found


def summary_for(env_name: str):
    """The step summary of a registered env; raises NoEvaluation naming the supported ones."""
    return outcomes_for(env_name).summary
