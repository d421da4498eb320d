"""The library's front door: build an env, act with a trained policy, train, evaluate.

Example:
    ```python
    import jax
    import marlmpc

    print(marlmpc.list_policies()[0]["name"])            # the shipped policies
    env = marlmpc.make("landing", n_worlds=4, level=6)
    policy = marlmpc.load_policy("landing_mlp_256x2")    # a shipped policy, or a run dir
    obs, state = env.reset(jax.random.key(0))
    memory = policy.init_memory(env.n_worlds)
    actions, memory = policy.act(obs, env.mpc_state(state), memory)
    obs, state, rewards, dones, infos = env.step(jax.random.key(1), state, actions)
    report = marlmpc.evaluate("landing_mlp_256x2", episodes=2, level=6)
    ```

``marlmpc.train("landing_mlp", name="mine", max_minutes=5)`` trains into ``runs/mine``
(``resume=True`` continues it, ``force=True`` starts it again). A bad argument raises a
``marlmpc.errors.MarlmpcError`` whose one-line message names the keyword to change.

Everything here imports its heavy modules when called, so ``import marlmpc`` stays cheap.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from marlmpc import errors


def resolve_policy(path_or_name: str | Path, name: str = "path_or_name") -> Path:
    """A run directory: ``path_or_name`` itself, or the shipped policy of that name.

    Raises:
        InvalidArgument: not a str or Path.
        NotFound: neither a run directory nor a shipped policy (the message lists those).
    """
    from marlmpc.resources import resolve_run

    if not isinstance(path_or_name, str | Path):
        raise errors.InvalidArgument(
            f"{name} must be a run directory or a shipped policy's name (str or Path),"
            f" got {path_or_name!r}"
        )
    try:
        return resolve_run(path_or_name)
    except FileNotFoundError as err:
        raise errors.NotFound(str(err)) from None


def list_policies() -> list[dict[str, Any]]:
    """The shipped policies, one dict each: ``name``, ``task``, ``actors``, ``level``,
    ``world_steps``, ``quoted`` ({rate name: deterministic rate}), ``quoted_episodes`` and
    ``card`` (its model card in the documentation)."""
    import yaml

    from marlmpc.resources import pretrained_dir, shipped_policies

    found = []
    for name in shipped_policies():
        card = pretrained_dir() / name / "card.yaml"
        data = yaml.safe_load(card.read_text()) if card.is_file() else {}
        found.append({"name": name, **data})
    return found


def make(env: str, **overrides: Any):
    """A registered environment (``marlmpc.envs.make``): ``env`` its name, ``overrides``
    fields of its config (``n_worlds``, ``level``, ...).

    Raises:
        InvalidArgument: an unknown env or field, or a value of the wrong type or range.
    """
    from marlmpc.envs import make as make_env

    if not isinstance(env, str):
        raise errors.InvalidArgument(f"env must be an environment's name (str), got {env!r}")
    for key in ("n_worlds", "level"):
        if key in overrides:
            errors.integer(overrides[key], key, minimum=1)
    try:
        return make_env(env, **overrides)
    except errors.MarlmpcError:
        raise
    except (KeyError, TypeError, ValueError) as err:
        message = err.args[0] if err.args else str(err)
        kind = errors.UnknownName if isinstance(err, KeyError) else errors.InvalidArgument
        raise kind(f"make({env!r}): {message}") from None


@dataclass(frozen=True, eq=False)
class Policy:
    """A trained run's actors, ready to act (``load_policy``).

    Attributes:
        run: the loaded run (config, learners, parameters, level).
        agents: agent names of the env, in order.
    """

    run: Any
    agents: tuple[str, ...]
    _act: Any = field(default=None, init=False, repr=False, compare=False)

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
    """The trained policy of a run directory or a shipped policy (``pretrained/<name>``;
    ``list_policies()`` names them).

    Raises:
        NotFound: no such run or policy, or a run without its config or checkpoint.
        marlmpc.mappo.checkpoint.CheckpointError: a checkpoint that is corrupt, not a
            marlmpc checkpoint, or of another config.
    """
    from marlmpc.eval.runs import load_run

    run = load_run(_run_dir(path_or_name))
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
    ``report["table"]`` holds the rates); writes nothing.

    Raises:
        InvalidArgument: ``episodes`` below 1, ``level`` out of the task's range, a negative
            ``seed`` or a ``transfer`` that is not a bool (the message names the keyword).
        NotFound: no such run or policy.
    """
    from marlmpc.eval.evaluate import evaluate_run

    errors.integer(episodes, "episodes", minimum=1)
    if level is not None:
        errors.integer(level, "level", minimum=1)
    errors.integer(seed, "seed", minimum=0)
    errors.flag(transfer, "transfer")
    run_dir = _run_dir(path_or_name)
    try:
        report, _ = evaluate_run(run_dir, episodes, level, seed, transfer=transfer)
    except errors.MarlmpcError:
        raise
    except ValueError as err:
        raise errors.InvalidArgument(str(err)) from None
    return report


def _run_dir(path_or_name: Any) -> Path:
    """``resolve_policy``, and a folder that holds a config and a checkpoint (NotFound)."""
    from marlmpc.eval.runs import require_checkpoint

    run_dir = resolve_policy(path_or_name)
    try:
        require_checkpoint(run_dir)
    except FileNotFoundError as err:
        raise errors.NotFound(str(err)) from None
    return run_dir


def train(
    preset_or_config: Any,
    runs: str | Path = "runs",
    force: bool = False,
    resume: bool | str | Path = False,
    **overrides: Any,
):
    """Train a preset (its name, e.g. ``"landing_mlp"``) or a ``TrainConfig`` with nested
    field ``overrides`` (``name="mine", ppo={"lr": 1e-4}, max_minutes=5``) into
    ``runs/<name>/``; returns the ``marlmpc.mappo.run.RunResult``.

    Args:
        force: start ``runs/<name>/`` again if it exists.
        resume: True continues ``runs/<name>/`` from its checkpoint, with the settings it
            was started with (``overrides`` may change only ``max_minutes``,
            ``stop_level`` and ``stop_world_steps``); a path continues that run directory.

    Raises:
        InvalidArgument: an unknown preset or field, or a value out of range (the message
            names the keyword), ``force`` together with ``resume``.
        RunExists: ``runs/<name>/`` exists and neither ``force`` nor ``resume`` is set.
        NotFound: ``resume`` names a run without a checkpoint.
    """
    from marlmpc.mappo import checkpoint
    from marlmpc.mappo.config import TrainConfig, override, problems
    from marlmpc.mappo.presets import load_preset
    from marlmpc.mappo.run import load_run_config, prepare_run_dir, run_training

    errors.flag(force, "force")
    if not isinstance(resume, bool | str | Path):
        raise errors.InvalidArgument(
            f"resume must be True, False or a run directory, got {resume!r}"
        )
    if force and resume is not False:
        raise errors.InvalidArgument("force=True and resume= exclude each other: pick one")
    if not isinstance(runs, str | Path):
        raise errors.InvalidArgument(f"runs must be a folder (str or Path), got {runs!r}")
    if isinstance(preset_or_config, TrainConfig):
        config = preset_or_config
        try:
            config = override(config, overrides) if overrides else config
        except (KeyError, TypeError, ValueError) as err:
            raise _config_error(err) from None
    elif isinstance(preset_or_config, str):
        try:
            config = load_preset(preset_or_config, overrides or None)
        except (KeyError, TypeError, ValueError) as err:
            raise _config_error(err) from None
    else:
        raise errors.InvalidArgument(
            "preset_or_config must be a preset's name or a TrainConfig,"
            f" got {type(preset_or_config).__name__}"
        )
    if resume is False:
        _check_config(config, problems)
        try:
            run_dir = prepare_run_dir(config, Path(runs), force)
        except FileExistsError:
            where = Path(runs) / config.name
            raise errors.RunExists(
                f"run directory {where} already exists: pass force=True to start it again"
                " or resume=True to continue it"
            ) from None
        return run_training(config, run_dir)
    run_dir = Path(runs) / config.name if resume is True else Path(resume)
    if not checkpoint.exists(run_dir):
        raise errors.NotFound(f"cannot resume {run_dir}: it holds no checkpoint")
    saved = load_run_config(run_dir)
    stops = ("max_minutes", "stop_level", "stop_world_steps")
    changed = {k: v for k, v in overrides.items() if k in stops}
    other = sorted(k for k in overrides if k not in (*stops, "name"))
    if other:
        raise errors.InvalidArgument(
            f"resume continues {run_dir} with its own settings; only {', '.join(stops)} may"
            f" change, not {', '.join(other)}"
        )
    config = override(saved, changed) if changed else saved
    _check_config(config, problems)
    return run_training(config, run_dir, resume=True)


def _check_config(config: Any, problems: Any) -> None:
    """InvalidArgument naming the first setting of ``config`` out of range."""
    found = problems(config)
    if found:
        path, what = found[0]
        raise errors.InvalidArgument(f"{_keyword(path)} {what}")


def _keyword(path: str) -> str:
    """A config field path as a ``train`` keyword: ``ppo.lr`` -> ``ppo={'lr': ...}``."""
    head, _, rest = path.partition(".")
    return f"{head}={{{rest!r}: ...}}" if rest else path


def _config_error(err: Exception) -> errors.InvalidArgument:
    """A config error as ours: an unknown preset or field an UnknownName (a KeyError)."""
    kind = errors.UnknownName if isinstance(err, KeyError) else errors.InvalidArgument
    return kind(_keyword_message(err))


def _keyword_message(err: Exception) -> str:
    """A config error's message in keyword terms (``override.ppo: ...`` -> ``ppo: ...``)."""
    message = err.args[0] if err.args else str(err)
    for prefix in ("override.", "override: ", "config."):
        message = message.replace(prefix, "")
    return message
