"""Registers ``pursuit_evasion``: the env and its outcomes (``marlmpc.envs.registry``)."""

from marlmpc.envs.pursuit_evasion import outcomes
from marlmpc.envs.pursuit_evasion.env import PursuitEvasionEnv
from marlmpc.envs.registry import TaskOutcomes, register

OUTCOMES = TaskOutcomes(
    success_label="evader win rate",
    summary=outcomes.pursuit_summary,
    table=outcomes.pursuit_table,
    format_table=outcomes.format_pursuit_table,
    positions=outcomes.positions,
    poses=outcomes.poses,
    bodies=("drone",) * 4,
    body_names=("evader 0", "evader 1", "pursuer 0", "pursuer 1"),
    figure="episode",
    mass_sweep=True,
    episodes=outcomes.pursuit_episodes,
)

register("pursuit_evasion", OUTCOMES)(PursuitEvasionEnv)
