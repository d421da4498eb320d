"""The ``sim`` backend of the control loop: crazyflow, through the policy's own env, as the
plant.

One world of the env the artifact was trained in (the model card's ``env`` and training
config, at its training level, randomization off as in evaluation), for landing optionally
inside the transfer world (``marlmpc.envs.landing.transfer``: latency, motion-capture noise,
the drone's state estimator, mass, thrust and wheel errors). Each tick the plant hands the
loop the observation and MPC state the env itself computes (its own observation functions,
``env.mpc_state``), and steps the env with the loop's physical commands, mapped back to the
env's normalized actions through the env's command box. So a whole episode flies through
the deployment path: exported program, runtime, commands, plant.

Episodes start where the evaluation's do (``marlmpc eval`` with the same seed, episode i its
world i): the env of ``episodes`` worlds is reset with the evaluation's reset key and world
i is cut out of its state. Spawns and the transfer world's per-episode draws (mass, thrust,
latency, wheel errors, the first measurement's noise) are then the evaluation's; later
motion-capture noise is drawn for one world, so transfer episodes differ from the
evaluation's after the first step, nominal ones only by float rounding.

Each tick advances the simulated world by one control period, so a late tick delays the
simulated world with it (in the air it would act on a state 20 ms older); the loop counts
such ticks as deadline misses.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from marlmpc.deploy.loop import Flight, LoopConfig, Reading, run_loop
from marlmpc.envs import drone_world as dw
from marlmpc.envs.landing.env import LandingEnv
from marlmpc.envs.landing.events import CRASH_CAUSES
from marlmpc.envs.landing.transfer import TransferConfig, TransferLanding
from marlmpc.envs.pursuit_evasion.env import PursuitEvasionEnv


def _tuples(x: Any) -> Any:
    """JSON lists back to the tuples the env configs hold."""
    if isinstance(x, list):
        return tuple(_tuples(v) for v in x)
    if isinstance(x, dict):
        return {k: _tuples(v) for k, v in x.items()}
    return x


def card_env(
    card: dict, n_worlds: int = 1, level: int | None = None, transfer: TransferConfig | None = None
) -> Any:
    """The env of an artifact's model card with ``n_worlds`` worlds at ``level`` (default
    its training level), randomization off, as evaluation builds it; landing inside the
    transfer world ``transfer`` when given.

    Raises:
        ValueError: ``transfer`` for an env other than landing, or an env this backend does
            not fly.
    """
    from marlmpc.envs import make

    config = card["training"]["config"]
    kwargs = {k: v for k, v in config.get("env_kwargs", {}).items() if k != "transfer"}
    level = card["training"]["level"] if level is None else level
    env = make(card["env"], **_tuples(kwargs), n_worlds=n_worlds, level=level, randomize=False)
    if not isinstance(env, LandingEnv | PursuitEvasionEnv):
        raise ValueError(
            f"the sim backend flies the landing and pursuit-evasion envs, not {card['env']}"
        )
    if transfer is not None:
        if not isinstance(env, LandingEnv):
            raise ValueError(f"the transfer world is defined for landing, not {card['env']}")
        env = TransferLanding(env, transfer)
    return env


def take_world(tree: Any, shapes: Any, i: int) -> Any:
    """World ``i`` of a pytree of N worlds, shaped as ``shapes`` (the same pytree of one
    world, e.g. ``jax.eval_shape`` of the 1-world env's reset): each leaf is cut along the
    one axis where it has N and ``shapes`` 1; leaves of equal shape (shared) are kept."""

    def pick(x: Any, s: Any) -> Any:
        if tuple(x.shape) == tuple(s.shape):
            return x
        axes = [d for d, (a, b) in enumerate(zip(x.shape, s.shape, strict=False)) if a != b]
        if x.ndim != len(s.shape) or len(axes) != 1 or s.shape[axes[0]] != 1:
            raise ValueError(f"cannot cut one world of shape {s.shape} out of {x.shape}")
        return jax.lax.slice_in_dim(x, i, i + 1, axis=axes[0])

    # Static node data (crazyflow's n_worlds) differs between the two trees: pair the
    # leaves in order and rebuild with the one-world structure.
    leaves, one = jax.tree.leaves(tree), jax.tree.leaves(shapes)
    if len(leaves) != len(one):
        raise ValueError(f"{len(leaves)} leaves to cut from, {len(one)} in the one-world tree")
    return jax.tree.unflatten(
        jax.tree.structure(shapes), [pick(x, s) for x, s in zip(leaves, one, strict=True)]
    )


def _landing_outcome(infos: dict) -> dict[str, Any]:
    ev = infos["events"]
    if ev["landed"][0]:
        result = "landed"
    elif ev["crashed"][0]:
        result = "crashed"
    elif ev["out_of_bounds"][0]:
        result = "out_of_bounds"
    else:
        result = "timeout"
    mask = int(ev["crash_causes"][0])
    causes = [name for b, name in enumerate(CRASH_CAUSES) if mask >> b & 1]
    # Entry 22 of the landing critic state is d_xy (marlmpc.envs.landing.observations).
    d_xy = float(infos["final_global_state"][0][22])
    return {"result": result, "crash_causes": causes, "d_xy_m": d_xy}


def _pursuit_outcome(infos: dict) -> dict[str, Any]:
    if infos["evader_win"][0]:
        result = "evader_win"
    elif infos["pursuer_win"][0]:
        result = "pursuer_win"
    else:
        result = "timeout"
    return {"result": result, "free_win": bool(infos["free_win"][0])}


class SimWorld:
    """One world of an artifact's env and its compiled functions, shared by the episodes
    flown in it.

    Args:
        card: the artifact's model card.
        level: curriculum level (default: the training level).
        transfer: landing only: the transfer world, or None for the nominal env.
    """

    def __init__(
        self, card: dict, level: int | None = None, transfer: TransferConfig | None = None
    ):
        self.card, self.level, self.transfer = card, level, transfer
        self.env = env = card_env(card, 1, level, transfer)
        self.landing = isinstance(getattr(env, "env", env), LandingEnv)
        for agent, entry in card["agents"].items():
            spec = env.specs.get(agent)
            if spec is None:
                raise ValueError(f"the artifact's agent {agent!r} is not an agent of {card['env']}")
            box = (np.asarray(entry["command"]["low"]), np.asarray(entry["command"]["high"]))
            if (
                entry["obs_dim"] != spec.obs_dim
                or not np.allclose(box[0], spec.action_low)
                or not np.allclose(box[1], spec.action_high)
            ):
                raise ValueError(
                    f"{agent}: the artifact's observation size or command box differs from"
                    f" the env's ({card['env']} at level {level or card['training']['level']})"
                )
        self.low = {a: np.asarray(env.specs[a].action_low, np.float32) for a in env.agents}
        self.high = {a: np.asarray(env.specs[a].action_high, np.float32) for a in env.agents}
        outcome = _landing_outcome if self.landing else _pursuit_outcome

        def step(key, state, actions):
            obs, state, _, _, infos = env.step(key, state, actions)
            flags = {
                "done": infos["episode_done"],
                "final_global_state": infos["final_global_state"],
                "length": infos["episode_length"],
            }
            if self.landing:
                flags["events"] = infos["events"]
            else:
                flags.update({k: infos[k] for k in ("evader_win", "pursuer_win", "free_win")})
            return obs, state, env.mpc_state(state), flags

        self._step = jax.jit(step)
        self._mpc_state = jax.jit(env.mpc_state)
        self._outcome = outcome

    def episode_starts(self, episodes: int, seed: int) -> list[tuple[dict, Any, Any]]:
        """(obs, state, episode key) of episodes 0..episodes-1 as ``marlmpc eval`` with this
        seed draws them (world i of its ``episodes`` worlds)."""
        if episodes < 1:
            raise ValueError(f"episodes must be positive, got {episodes}")
        many = card_env(self.card, episodes, self.level, self.transfer)
        # The reset key of marlmpc.eval.episodes.episode_runner: split(key(seed))[0].
        k_reset, k_run = jax.random.split(jax.random.key(seed))
        both = jax.jit(many.reset)(k_reset)
        shapes = jax.eval_shape(self.env.reset, k_reset)
        return [
            (*take_world(both, shapes, i), jax.random.fold_in(k_run, i)) for i in range(episodes)
        ]

    def actions(self, commands: dict[str, np.ndarray]) -> dict[str, jax.Array]:
        """Normalized actions {agent: (1, act_dim)} of physical commands {agent: (act_dim,)}
        (the inverse of the env's command box)."""
        return {
            a: jnp.asarray(
                2.0 * (np.asarray(c, np.float32) - self.low[a]) / (self.high[a] - self.low[a]) - 1.0
            )[None]
            for a, c in commands.items()
        }


class SimPlant:
    """One episode of a :class:`SimWorld` as the loop's plant.

    Args:
        world: the world it flies in.
        start: (obs, state, key) of the episode's first step (``SimWorld.episode_starts``).

    Attributes:
        outcome: None while the episode runs; then {"result", "steps", ...}: landing
            "landed" | "crashed" | "out_of_bounds" | "timeout" with ``crash_causes`` and
            the final horizontal pad distance ``d_xy_m``; pursuit-evasion "evader_win" |
            "pursuer_win" | "timeout" with ``free_win``; "failsafe" with its ``reason``.
    """

    def __init__(self, world: SimWorld, start: tuple[dict, Any, Any]):
        self.world = world
        self._obs, self._state, self._key = start
        self._x0 = world._mpc_state(self._state)
        self._t = 0
        self._true: dict[str, np.ndarray] = {}
        self.outcome: dict[str, Any] | None = None

    def start(self) -> None:
        """Compile the step on this episode's state (the result is discarded)."""
        hover = {
            a: jnp.zeros((1, self.world.env.specs[a].act_dim), jnp.float32)
            for a in self.world.env.agents
        }
        jax.block_until_ready(self.world._step(self._key, self._state, hover))

    def arm(self) -> None:
        pass

    def read(self) -> Reading:
        obs = jax.device_get(self._obs)
        x0 = jax.device_get(self._x0)
        sim = self._state.sim
        self._true = {"drone_pos": np.asarray(dw.position(sim)[0])}
        rover = getattr(self._state, "rover", None)
        if rover is not None:
            self._true["rover_pos"] = np.asarray(rover.pos[0])
        return Reading(
            obs={a: np.asarray(v[0]) for a, v in obs.items()},
            mpc_x0={a: np.asarray(v[0]) for a, v in x0.items()},
        )

    def send(self, commands: dict[str, np.ndarray]) -> None:
        key = jax.random.fold_in(self._key, self._t)
        obs, state, x0, flags = self.world._step(key, self._state, self.world.actions(commands))
        self._t += 1
        flags = jax.device_get(flags)
        if flags["done"][0]:
            self.outcome = {**self.world._outcome(flags), "steps": self._t}
        self._obs, self._state, self._x0 = obs, state, x0

    def finished(self) -> bool:
        return self.outcome is not None

    def stop(self) -> None:
        pass

    def failsafe(self, reason: str) -> None:
        if self.outcome is None:
            self.outcome = {"result": "failsafe", "reason": reason, "steps": self._t}

    def record(self) -> dict[str, np.ndarray]:
        """The true positions (m) the tick's reading was built from: ``drone_pos`` (M, 3)
        (pursuit-evasion: e0, e1, p0, p1), landing ``rover_pos`` (2,)."""
        return self._true


def fly_sim(
    policy: Any,
    episodes: Sequence[int] | int,
    seed: int = 0,
    level: int | None = None,
    transfer: TransferConfig | None = None,
    config: LoopConfig | None = None,
    on_episode: Any = None,
) -> list[tuple[dict[str, Any], Flight]]:
    """Fly ``policy`` (a loaded artifact) through the loop in the sim backend.

    Args:
        policy: ``marlmpc.deploy.runtime.DeployedPolicy``.
        episodes: how many (episodes 0..n-1), or which episode indices, of the evaluation's
            episodes at ``seed``.
        seed: the evaluation seed whose episodes are flown.
        level: curriculum level (default: the training level).
        transfer: landing only: fly in this transfer world.
        config: the loop's settings (default ``LoopConfig()``: real time, 50 Hz).
        on_episode: ``on_episode(index, outcome, flight)`` after each episode (logging).

    Returns:
        [(outcome, flight)] per episode (``SimPlant.outcome``, the loop's record).
    """
    world = SimWorld(policy.card, level, transfer)
    indices = list(range(episodes)) if isinstance(episodes, int) else list(episodes)
    if not indices:
        raise ValueError("no episodes to fly")
    starts = world.episode_starts(max(indices) + 1, seed)
    results = []
    for i in indices:
        plant = SimPlant(world, starts[i])
        flight = run_loop(policy, plant, config or LoopConfig())
        outcome = {"episode": i, **plant.outcome} if plant.outcome else {"episode": i}
        if plant.outcome is None:
            outcome["result"] = flight.ended_by
        if on_episode is not None:
            on_episode(i, outcome, flight)
        results.append((outcome, flight))
    return results
