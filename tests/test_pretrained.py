"""The shipped policies under ``pretrained/`` load on a fresh clone and still win (land) as
often as the results pages quote.

Each policy's quoted figure is its deterministic rate on the results page's seeded
episodes (seed 1: 500 pursuit-evasion episodes, 200 landing trials); here 64 other seeded
episodes (seed 0) must reach that figure minus 3 binomial standard deviations of a
64-episode rate, sqrt(p (1 - p) / 64): a fresh draw of episodes, not the same ones, so only
a policy that got worse fails. A quoted rate of 100 % takes its standard deviation at the
rule-of-three bound instead, 1 - 3 / n for n quoted episodes, so one lost episode in 64 is
not read as a regression. The robust landing policies are held to their transfer-world
rate too (``marlmpc eval --transfer``; the constrained landing only to that one), the
constrained evaders to their share of self-inflicted deaths.

The default tier evaluates each policy once: the robust landing policies in the transfer
world they were trained for; their nominal evaluation is in the slow tier (``pytest -m
slow``), run before a policy ships.
"""

import math

import pytest

from marlmpc.eval.evaluate import evaluate_run
from marlmpc.resources import pretrained_dir

QUOTED_TRANSFER = {
    "landing_mlp_robust": 0.545,
    "landing_mpc_robust": 0.975,
    "landing_mpc_safe": 0.98,
}
"""Transfer-world landing rates quoted on docs/results/landing.md ("Robust landing") and
docs/results/constraints.md."""

PRETRAINED = pretrained_dir()
EPISODES = 64
QUOTED_EPISODES = {"evader_win_rate": 500, "landing_rate": 200}
"""Episodes behind each quoted rate, by the env's success key."""

# name: (env's success key in the outcome table, level, quoted rate)
SHIPPED = {
    "pe_mpc_256x2": ("evader_win_rate", 10, 0.866),
    "pe_mpc_safe_256x2": ("evader_win_rate", 10, 0.866),
    "pe_mlp_512x2": ("evader_win_rate", 10, 1.0),
    "landing_mpc": ("landing_rate", 6, 0.805),
    "landing_mlp_256x2": ("landing_rate", 6, 0.985),
    "landing_mpc_robust": ("landing_rate", 6, 0.99),
    "landing_mlp_robust": ("landing_rate", 6, 0.72),
    "landing_mpc_safe": ("landing_rate", 6, 0.995),
}


def test_every_shipped_policy_is_tested():
    assert sorted(p.name for p in PRETRAINED.iterdir() if p.is_dir()) == sorted(SHIPPED)


# Compiled with XLA's optimizations on: the pursuit-evasion evaluations, whose running
# dominates. The landing ones took longer that way (cold, one loaded core: MPC 124 s on,
# 87 s off; MLP 24 s, 22 s).
OPTIMIZED = {"pe_mpc_256x2", "pe_mpc_safe_256x2", "pe_mlp_512x2"}

SELF_INFLICTED = {"pe_mpc_safe_256x2": 0.01}
"""Largest share of evaders lost to teammate collisions or the boundary, for the evaders
with state constraints (issue 31's target; quoted: 0 of 1,000, docs/results/constraints.md)."""


TRANSFER_ONLY = {"landing_mpc_safe"}
"""Held to its transfer-world rate only: the parameters of the robust landing's first stage
(run ``land_mpc_robust``) with the drone's state constraints and thrust adaptation on
(their nominal rate, 199 of 200, is on docs/results/constraints.md). The transfer world is
where both act; a second evaluation of the constrained solver would add about 3 minutes
to CI."""


@pytest.mark.parametrize(
    "name",
    [
        pytest.param(
            n,
            marks=[pytest.mark.optimized] * (n in OPTIMIZED)
            + [pytest.mark.slow] * (n in QUOTED_TRANSFER),
        )
        for n in sorted(set(SHIPPED) - TRANSFER_ONLY)
    ],
)
def test_shipped_policy_reaches_its_quoted_rate(name):
    key, level, quoted = SHIPPED[name]
    report, _ = evaluate_run(PRETRAINED / name, episodes=EPISODES, level=level, seed=0)
    assert report["level"] == level
    _assert_reaches(report["table"][key], quoted, QUOTED_EPISODES[key])
    if name in SELF_INFLICTED:
        table, evaders, target = report["table"], 2 * EPISODES, SELF_INFLICTED[name]
        share = (table["evader_collisions"] + table["boundary"]) / evaders
        assert share <= target + 3 * math.sqrt(target * (1 - target) / evaders), table


@pytest.mark.parametrize("name", sorted(QUOTED_TRANSFER))
def test_robust_policy_reaches_its_quoted_transfer_rate(name):
    key, level, _ = SHIPPED[name]
    report, _ = evaluate_run(
        PRETRAINED / name, episodes=EPISODES, level=level, seed=0, transfer=True
    )
    _assert_reaches(report["table"][key], QUOTED_TRANSFER[name], QUOTED_EPISODES[key])


def _assert_reaches(rate: float, quoted: float, quoted_episodes: int) -> None:
    p = 1 - 3 / quoted_episodes if quoted == 1.0 else quoted
    margin = 3 * math.sqrt(p * (1 - p) / EPISODES)
    assert rate >= quoted - margin, (rate, quoted, margin)
