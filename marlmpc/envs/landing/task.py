"""Registers ``landing``: the env (nominal, or trained in a perturbed world) and its
outcomes, with the transfer trials' world (``marlmpc.envs.registry``)."""

from __future__ import annotations

from marlmpc.envs.landing import outcomes
from marlmpc.envs.landing.transfer import TransferConfig, TransferLanding, landing_env
from marlmpc.envs.registry import TaskOutcomes, register


def transfer_world(env, world: bool | TransferConfig = True) -> TransferLanding:
    """``env`` in the transfer trials' perturbed world: ``TransferConfig()`` for True, or
    the given errors."""
    world = TransferConfig() if world is True else world
    if not isinstance(world, TransferConfig):
        raise TypeError(f"transfer must be a bool or a TransferConfig, got {world!r}")
    return TransferLanding(env, world)


OUTCOMES = TaskOutcomes(
    success_label="landing rate",
    summary=outcomes.landing_summary,
    table=outcomes.landing_table,
    format_table=outcomes.format_landing_table,
    positions=outcomes.positions,
    poses=outcomes.poses,
    bodies=("drone", "rover"),
    body_names=("drone", "rover"),
    figure="trials",
    transfer=transfer_world,
    episodes=outcomes.landing_episodes,
)

register("landing", OUTCOMES)(landing_env)
