"""An evader flying at its teammate, closed loop on the MPC's own model: the plain MPC
against the one with the evaders' soft state constraints (``actor.mpc_constraints: safe``).

    python studies/constraints_closed_loop.py [--json PATH] [--figure PATH]

Four evaders at 1 m height start 1.2 m from a hovering teammate at 1, 2, 3 and 1.5 m/s (the
last 0.15 m off the line), the MPC's position reference always 1 m further along x, for 75
control steps of 20 ms (RK4 on the MPC model, no simulator). Reports each one's closest
approach (m), the largest slack and the share of converged solves; ``--figure`` draws
the distance to the teammate over time, plain against constrained.
"""

from __future__ import annotations

import argparse
import json

import jax
import jax.numpy as jnp
import numpy as np

from marlmpc.envs import make
from marlmpc.mpc import LSCost, solve
from marlmpc.mpc.condense import rk4_step
from marlmpc.policies.mpc_actor import make_mpc_actor

SPEEDS = (1.0, 2.0, 3.0, 1.5)
STEPS = 75


def fly(actor, mate, hp) -> dict:
    n = len(SPEEDS)
    x0 = jnp.zeros((n, 12)).at[:, 2].set(1.0).at[:, 6].set(jnp.asarray(SPEEDS))
    hover = 0.0406 * 9.81
    yref = jnp.zeros((n, 16)).at[:, 2].set(1.0).at[:, 6].set(2.0).at[:, 15].set(hover)
    W = jnp.full((n, 16), 1e-2).at[:, :3].set(10.0).at[:, 6:9].set(1.0)

    @jax.jit
    def step(x, init):
        ref = yref.at[:, 0].set(x[:, 0] + 1.0)
        cost = LSCost(ref, W, ref[:, :12], W[:, :12])
        sol = solve(actor.ocp, x, cost, init=init, settings=actor.settings, constraint_params=hp)
        return jax.vmap(lambda a, b: rk4_step(actor.ocp, a, b))(x, sol.u[:, 0]), sol

    x, init = x0, None
    closest, slack, converged, gaps = np.full(n, np.inf), np.zeros(n), [], []
    for _ in range(STEPS):
        x, init = step(x, init)
        gap = np.linalg.norm(np.asarray(x[:, :3] - mate[:, :3]), axis=1)
        gaps.append(gap)
        closest = np.minimum(closest, gap)
        slack = np.maximum(slack, np.asarray(init.soft_violation))
        converged.append(np.asarray(init.converged))
    return {
        "closest_m": closest.round(4).tolist(),
        "largest_slack": slack.round(4).tolist(),
        "converged": float(np.mean(converged)),
        "gap_m": np.asarray(gaps).round(4).tolist(),
    }


def main() -> dict:
    env = make("pursuit_evasion", n_worlds=2)
    spec = env.specs["evader_0"]
    cons = spec.mpc_constraints["safe"]
    box = (spec.obs_dim, "quadrotor", spec.action_low, spec.action_high)
    mate = jnp.zeros((len(SPEEDS), 7)).at[:, 0].set(1.2).at[:, 2].set(1.0).at[:, 6].set(1.0)
    mate = mate.at[3, 1].set(0.15)
    return {
        "speeds_m_s": list(SPEEDS),
        "plain": fly(make_mpc_actor(*box), mate, None),
        "safe": fly(make_mpc_actor(*box, constraints=cons), mate, mate),
    }


def figure(result: dict, path: str) -> None:
    """Distance to the teammate (m) against time (s), one panel per approach speed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = 0.02 * (1 + np.arange(STEPS))
    fig, axes = plt.subplots(1, len(SPEEDS), figsize=(12, 3), sharey=True)
    for i, (ax, speed) in enumerate(zip(axes, SPEEDS, strict=True)):
        for side, style in (("plain", "--"), ("safe", "-")):
            ax.plot(t, np.asarray(result[side]["gap_m"])[:, i], style, label=side)
        ax.axhspan(0.0, 0.3, color="0.9")
        ax.set_title(f"{speed} m/s" + (", 0.15 m off the line" if i == 3 else ""))
        ax.set_xlabel("time [s]")
    axes[0].set_ylabel("distance to teammate [m]")
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", default=None)
    parser.add_argument("--figure", default=None)
    args = parser.parse_args()
    result = main()
    if args.figure:
        figure(result, args.figure)
    for side in ("plain", "safe"):
        result[side].pop("gap_m")
    print(json.dumps(result, indent=2))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)
