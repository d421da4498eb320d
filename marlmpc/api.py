"""The library's front door: build an env, act with a trained policy, train, evaluate.

    import marlmpc
    env = marlmpc.make("landing", n_worlds=4, level=6)
    policy = marlmpc.load_policy("landing_mpc")          # a shipped policy, or a run dir
    obs, state = env.reset(jax.random.key(0))
    memory = policy.init_memory(env.n_worlds)
    actions, memory = policy.act(obs, env.mpc_state(state), memory)
    report = marlmpc.evaluate("landing_mpc", episodes=100, level=6)
    result = marlmpc.train("landing_mlp", name="mine", max_minutes=5)

Everything here imports its heavy modules when called, so ``import marlmpc`` stays cheap.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


def resolve_policy(path_or_name: str | Path) -> Path:
    """A run directory: ``path_or_name`` itself, or the shipped policy of that name."""
    from marlmpc.resources import resolve_run

    return resolve_run(path_or_name)


def make(env: str, **overrides: Any):
    """A registered environment (``marlmpc.envs.make``): ``env`` its name, ``overrides``
    fields of its config (``n_worlds``, ``level``, ...)."""
    from marlmpc.envs import make as make_env

    return make_env(env, **overrides)


@dataclass(frozen=True, eq=False)
class Policy:
    """A trained run's actors, ready to act (``load_policy``).

    Attributes:
        run: the loaded run (config, learners, parameters, level).
        agents: agent names of the env, in order.
    """

    run: Any
    agents: tuple[str, ...]
    _act: Any = field(default=None, repr=False)

    def __post_init__(self):
        object.__setattr__(self, "_act", _act_fn(self.run, self.agents))

    @property
    def env_name(self) -> str:
        return self.run.config.env

    @property
    def level(self) -> int:
        """Curriculum level the policy was trained to."""
        return self.run.level

    def make_env(self, n_worlds: int = 1, level: int | None = None, **overrides: Any):
        """The policy's environment (nominal world) with ``n_worlds`` worlds at ``level``
        (default: the policy's)."""
        from marlmpc.eval.runs import eval_env

        return eval_env(
            self.run.config, n_worlds, self.level if level is None else level, **overrides
        )

    def init_memory(self, n_worlds: int = 1) -> dict:
        """What the actors carry between steps for ``n_worlds`` fresh episodes (MPC warm
        starts and sent commands; nothing for MLP actors)."""
        learners = self.run.learners
        return {a: learners.actors[g].cold_start(n_worlds) for g, _, a in learners.members()}

    def act(
        self,
        obs: dict,
        mpc_x0: dict | None = None,
        memory: dict | None = None,
        key: Any = None,
    ) -> tuple[dict, dict]:
        """(actions {agent: (W, act_dim) in [-1, 1]}, memory) for observations {agent:
        (W, obs_dim)} (or (obs_dim,) for one world) and MPC initial states {agent: (W, nx)}
        (``env.mpc_state(state)``; needed by MPC actors). Deterministic (the Gaussian means)
        unless ``key`` is given, then sampled. Input normalization, the MPC solve and its
        warm start are handled; pass the returned memory back at the next step and reset it
        (``init_memory``) for a new episode.
        """
        import jax.numpy as jnp

        single = next(iter(obs.values())).ndim == 1
        add = (lambda d: {a: jnp.asarray(v)[None] for a, v in d.items()}) if single else dict
        obs = add(obs)
        n = next(iter(obs.values())).shape[0]
        missing = [a for a in self.agents if a not in obs]
        if missing:
            raise KeyError(f"obs lacks agents {missing}; the policy acts for {self.agents}")
        if mpc_x0 is None:
            if any(hasattr(self.run.learners.actors[g], "ocp") for g in self.run.learners.names):
                raise ValueError("MPC actors need mpc_x0 (env.mpc_state(state))")
            spec = self.make_env(1).specs
            mpc_x0 = {a: jnp.zeros((n, spec[a].mpc_state_dim)) for a in self.agents}
        else:
            mpc_x0 = add(mpc_x0)
        memory = self.init_memory(n) if memory is None else memory
        actions, memory = self._act(self.run.params, obs, mpc_x0, memory, key)
        if single:
            actions = {a: v[0] for a, v in actions.items()}
        return actions, memory


def _act_fn(run: Any, agents: tuple[str, ...]):
    """The jitted act of ``run``'s learners (compiled once per input shape)."""
    import jax
    import jax.numpy as jnp

    from marlmpc.policies import distributions

    learners = run.learners

    def act(params, obs, mpc_x0, memory, key):
        keys = {}
        if key is not None:
            keys = dict(zip(agents, jax.random.split(key, len(agents)), strict=True))
        actions, new = {}, {}
        for name in learners.names:
            actor = learners.actors[name]
            for agent, out in learners.act(params, name, obs, mpc_x0, memory).items():
                a = distributions.sample(out, keys.get(agent), key is None)
                actions[agent] = jnp.clip(a, -1.0, 1.0)
                new[agent] = actor.record(out.warm, actions[agent])
        return actions, new

    return jax.jit(act)


def load_policy(path_or_name: str | Path) -> Policy:
    """The trained policy of a run directory or a shipped policy (``pretrained/<name>``)."""
    from marlmpc.eval.runs import load_run

    run = load_run(resolve_policy(path_or_name))
    agents = tuple(a for g in run.learners.groups for a in g)
    return Policy(run, agents)


def evaluate(
    path_or_name: str | Path,
    episodes: int = 100,
    level: int | None = None,
    seed: int = 0,
    transfer: bool = False,
) -> dict[str, Any]:
    """The deterministic evaluation report of a run or shipped policy (as ``marlmpc eval``;
    ``report["table"]`` holds the rates); writes nothing."""
    from marlmpc.eval.evaluate import evaluate_run

    report, _ = evaluate_run(resolve_policy(path_or_name), episodes, level, seed, transfer=transfer)
    return report


def train(preset_or_config: Any, runs: str | Path = "runs", force: bool = False, **overrides: Any):
    """Train a preset (its name, e.g. ``"landing_mlp"``) or a ``TrainConfig`` with nested
    field ``overrides`` (``name="mine", ppo={"lr": 1e-4}, max_minutes=5``) into
    ``runs/<name>/``; returns the ``marlmpc.mappo.run.RunResult``."""
    from marlmpc.mappo.config import TrainConfig, override
    from marlmpc.mappo.presets import load_preset
    from marlmpc.mappo.run import prepare_run_dir, run_training

    if isinstance(preset_or_config, TrainConfig):
        config = override(preset_or_config, overrides) if overrides else preset_or_config
    else:
        config = load_preset(str(preset_or_config), overrides or None)
    run_dir = prepare_run_dir(config, Path(runs), force)
    return run_training(config, run_dir)
