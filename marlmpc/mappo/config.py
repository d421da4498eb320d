"""MAPPO run settings as frozen dataclasses; defaults are the paper's (Section "Results").

Importing this module is cheap (no JAX), so the command line can build its options from it.
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass, field
from typing import Annotated, Any, Literal

import tyro


@dataclass(frozen=True)
class PPOConfig:
    """Rollout and update settings of MAPPO."""

    n_worlds: int = 128
    """Parallel simulated worlds (environments)."""
    rollout_length: int = 256
    """Steps collected per world before each update."""
    epochs: int = 4
    """Passes over the rollout per update."""
    minibatches: int = 4
    """Minibatches per epoch; the rollout's n_worlds * rollout_length samples are split evenly."""
    gamma: float = 0.99
    """Reward discount factor gamma_GAE."""
    gae_lambda: float = 0.95
    """GAE smoothing factor lambda_GAE."""
    clip_eps: float = 0.2
    """PPO ratio clipping epsilon_a."""
    value_clip_eps: float = 0.2
    """Critic clipping epsilon_c (in normalized value units when normalize_values)."""
    entropy_coef: float = 0.01
    """lambda_entropy, weight of the entropy loss."""
    entropy_reduction: Literal["mean", "sum"] = "mean"
    """How the entropy loss combines a Gaussian actor's action dimensions: 'mean' averages
    the per-dimension entropies (skrl up to 2.0, which trained the authors' runs: the
    bonus is lambda_entropy / act_dim times the joint entropy), 'sum' takes the joint
    entropy (act_dim times the 'mean' bonus; kept so that runs trained with it resume as
    they trained). A categorical actor's entropy is one
    number per sample either way. The logged ``entropy`` is the joint entropy."""
    value_coef: float = 1.0
    """lambda_critic, weight of the critic loss."""
    max_grad_norm: float = 0.5
    """lambda_grad, global gradient-norm clip over all actors and critics."""
    lr: float = 3e-4
    """Adam learning rate (start value when lr_end is set)."""
    lr_end: float | None = None
    """If set, the learning rate decays linearly to this value over the run (paper: 1e-5)."""
    normalize_advantages: bool = True
    """Standardize each agent's advantages over its valid rollout samples (as skrl does)."""
    normalize_values: bool = True
    """Critic predicts returns standardized by running statistics (skrl's value scaler)."""
    mpc_update: Literal["resolve", "linearized"] = "resolve"
    """How the update evaluates MPC actors: 'resolve' solves every sample's MPC again in
    every minibatch (exact); 'linearized' uses the first-order model mean_old + J (raw -
    raw_old) from the sensitivity J stored at rollout time (exact at the rollout's
    parameters, no MPC solve in the update). Each iteration re-solves a fixed subsample at
    the updated parameters and logs the linearization error (``lin_err_*`` metrics)."""
    normalize_inputs: bool = True
    """Standardize actor observations and the critic's state by running mean/std, clipped to
    +-5 (skrl's RunningStandardScaler, as in the authors' runs); the statistics are saved in
    checkpoints and frozen in evaluation."""


@dataclass(frozen=True)
class ActorConfig:
    """Which actor drives the learning agents, and its settings."""

    kind: Literal["mlp", "mpc"] = "mlp"
    """'mlp' (MA-AC-MLP) or 'mpc' (MA-AC-MPC: MLP -> MPC cost parameters -> MPC)."""
    hidden: tuple[int, ...] = (256, 256)
    """Hidden layer widths of the actor's MLP (ReLU)."""
    mlp_mean: Literal["linear", "tanh"] = "linear"
    """MLP actors only: the Gaussian mean is the last layer's output ('linear'; the env clips
    the sampled action to the box) or its tanh ('tanh', bounded to (-1, 1), as the authors'
    MLP policies on both tasks)."""
    mlp_action_history: int = 0
    """MLP actors only: the network also sees the last this many commands the agent sent,
    oldest first, in normalized action units (zeros before the episode's first), as
    learned flight policies are given their recent actions to act through a command
    latency (``MLPActor.action_history``; 0, the published setting: the observation
    alone)."""
    log_std_init: float | tuple[float, ...] | None = None
    """Initial learned state-independent log-std of the Gaussian: one value for every action,
    one per action, or None for the env's published per-agent values (``AgentSpec``)."""
    mpc_horizon: int = 2
    """MPC prediction horizon N."""
    mpc_dt: float = 0.02
    """MPC discretization step in s."""
    drone_mass: float = 0.0406
    """Mass of the quadrotor MPC model in kg (the nominal mass; never randomized)."""
    mpc_iterations: int | None = None
    """Interior-point iterations of the MPC solver (None: the solver's default)."""
    mpc_hessian: Literal["model", "forward", "reverse", "stages"] = "model"
    """MPC actors only: how the solver differentiates the exact Lagrangian Hessian of its
    sensitivities and constrained steps (``OCP.hessian``). The same matrix either way;
    "model": each agent's model's own choice (the published quadrotor by stages, the rover
    forward over forward: the fastest for each, ``benchmarks/mpc_hessian.py``);
    "forward", "reverse" or "stages" for every agent."""
    mpc_delay_steps: int = 0
    """MPC actors only: compensate a command latency of this many control steps by starting
    the MPC from the observed state propagated through the commands already sent
    (``marlmpc.policies.mpc_actor``; 0, the published setting: no compensation)."""
    mpc_thrust_adaptation_s: float = 0.0
    """MPC actors only: time constant in s of an online estimate of the drone's thrust gain
    (true over modelled specific thrust, from the one-step prediction error of its vertical
    velocity), which the quadrotor MPC then plans with (``marlmpc.policies.mpc_adaptation``;
    agents of other models carry none). 0, the published setting: the nominal model."""
    mpc_constraints: str | None = None
    """MPC actors only: a named set of soft state constraints the env offers its agents
    (``AgentSpec.mpc_constraints``; pursuit-evasion: 'safe' for the evaders; landing:
    'safe' for the drone, none for the rover), whose parameters
    the MPC reads off each agent's observation (``marlmpc.policies.mpc_constraints``).
    None, the published setting: input bounds alone."""
    mpc_constraint_penalty: float | None = None
    """MPC actors with ``mpc_constraints`` only: the soft constraints' exact-penalty slope
    per unit of slack (``StateConstraints.penalty``; None: the constraint set's own). The
    penalty holds a row only while it exceeds the row's multiplier, which the learned cost
    weights set; too large a penalty stalls the interior point."""
    mpc_cost: Annotated[dict[str, dict[str, Any]] | None, tyro.conf.Suppress] = None
    """Changes to the MPC actors' published cost parameterization, set in a preset (YAML),
    not on the command line (``marlmpc.policies.mpc_cost.DEFAULT_COSTS``):
    {group: {field: value}} with the fields of ``CostGroup`` (weight_log10, reference,
    reference_low, reference_high, stages, weight_init, reference_init). Groups: quadrotor
    position_xy, position_z, attitude, velocity_xy, velocity_z, body_rates, controls; rover
    position_xy, heading, velocity, controls. A group an agent's model lacks is skipped for
    that agent."""


@dataclass(frozen=True)
class CriticConfig:
    """Centralized critic (one per policy group) on the env's global state."""

    hidden: tuple[int, ...] = (256, 256)
    """Hidden layer widths (ReLU)."""


@dataclass(frozen=True)
class TrainConfig:
    """One training run: environment, actor, algorithm and bookkeeping."""

    name: str = "run"
    """Run name: output goes to runs/<name>/."""
    env: str = "landing"
    """Registered environment name (marlmpc.envs.registered())."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Extra keyword overrides of the environment's config."""
    level: int = 1
    """Curriculum level to start at (1-based)."""
    curriculum: bool = True
    """Advance the curriculum from the success rate of completed episodes."""
    curriculum_block_world_steps: int = 640_000
    """World-steps per curriculum block: the success rate over the episodes that ended in a
    block decides, once the block is complete (checked at the end of each iteration), then
    the counters reset (the authors: 5000 vectorized steps of 128 worlds)."""
    curriculum_regress: float | None = None
    """Success rate at or below which the level goes back one at a block's end (None: never,
    as in the published runs)."""
    total_world_steps: int = 256_000_000
    """Training length in world-steps (steps x worlds); paper, pursuit-evasion: 2M x 128."""
    max_minutes: float | None = None
    """Stop (and checkpoint) after this much wall time, if set."""
    stop_level: int | None = None
    """Stop (and checkpoint) once the curriculum has advanced to this level, if set; the
    learning-rate schedule still spans ``total_world_steps`` (resume to go on)."""
    stop_world_steps: int | None = None
    """Stop (and checkpoint) at this many world-steps, if set; unlike a smaller
    ``total_world_steps`` it leaves the learning-rate schedule as it is."""
    init_from: str | None = None
    """Start a new run from the trained parameters of this run directory or shipped policy
    (actors, critics, input and value statistics); optimizer, worlds and curriculum start
    fresh at ``level``. Fine-tuning in another world (e.g. the robust landing presets)."""
    seed: int = 0
    """Seed of every random draw of the run."""
    checkpoint_every: int = 10
    """Iterations (rollout + update) between checkpoints."""
    ppo: PPOConfig = PPOConfig()
    actor: ActorConfig = ActorConfig()
    critic: CriticConfig = CriticConfig()

    @property
    def world_steps_per_iteration(self) -> int:
        return self.ppo.n_worlds * self.ppo.rollout_length

    @property
    def iterations(self) -> int:
        return max(1, self.total_world_steps // self.world_steps_per_iteration)


def override(config: Any, changes: dict[str, Any], where: str = "config") -> Any:
    """``config`` with nested ``changes`` applied; unknown field names raise, naming them.

    Lists become tuples; nested dataclass fields take nested dicts.
    """
    if not isinstance(changes, dict):
        raise TypeError(f"{where}: expected a mapping of field names, got {type(changes).__name__}")
    fields = {f.name: f for f in dataclasses.fields(config)}
    updates = {}
    for name, value in changes.items():
        if name not in fields:
            known = ", ".join(fields)
            raise KeyError(f"{where}: unknown field {name!r}; known fields: {known}")
        current = getattr(config, name)
        if dataclasses.is_dataclass(current):
            value = override(current, value, f"{where}.{name}")
        else:
            value = _coerce(value, current, f"{where}.{name}")
            _check_choice(type(config), name, value, f"{where}.{name}")
        updates[name] = value
    return dataclasses.replace(config, **updates)


def _check_choice(cls: type, name: str, value: Any, where: str) -> None:
    """Raise naming the choices where field ``name`` of ``cls`` is a Literal not holding it."""
    hint = typing.get_type_hints(cls).get(name)
    if typing.get_origin(hint) is Literal and value not in typing.get_args(hint):
        choices = ", ".join(repr(c) for c in typing.get_args(hint))
        raise ValueError(f"{where}: {value!r} is not one of {choices}")


def _coerce(value: Any, current: Any, where: str) -> Any:
    """``value`` in the type of the field's current value; raises naming the field."""
    if isinstance(value, list):
        value = tuple(value)
    if current is None or value is None or isinstance(current, dict):
        return value
    try:
        if isinstance(current, bool):
            if not isinstance(value, bool):
                raise TypeError
        elif isinstance(current, int):
            if isinstance(value, bool) or int(value) != value:
                raise TypeError
            value = int(value)
        elif isinstance(current, float):
            value = float(value)
        elif isinstance(current, tuple):
            value = tuple(type(current[0])(v) for v in value) if current else tuple(value)
        elif isinstance(current, str) and not isinstance(value, str):
            raise TypeError
    except (TypeError, ValueError):
        kind = type(current).__name__
        raise TypeError(f"{where}: expected {kind} like {current!r}, got {value!r}") from None
    return value


def to_dict(config: Any) -> dict[str, Any]:
    """Nested plain-Python dict of a config (tuples as lists), e.g. for YAML."""

    def plain(x: Any) -> Any:
        if isinstance(x, tuple | list):
            return [plain(v) for v in x]
        if isinstance(x, dict):
            return {k: plain(v) for k, v in x.items()}
        return x

    return plain(dataclasses.asdict(config))


# Ranges of the numeric settings, checked before anything compiles (``problems``):
# field path -> (kind, lower bound, whether the bound itself is allowed).
_RANGES: dict[str, tuple[str, float, bool]] = {
    "level": ("int", 1, True),
    "curriculum_block_world_steps": ("int", 1, True),
    "total_world_steps": ("int", 1, True),
    "max_minutes": ("float", 0, False),
    "stop_level": ("int", 1, True),
    "stop_world_steps": ("int", 1, True),
    "checkpoint_every": ("int", 1, True),
    "ppo.n_worlds": ("int", 1, True),
    "ppo.rollout_length": ("int", 1, True),
    "ppo.epochs": ("int", 1, True),
    "ppo.minibatches": ("int", 1, True),
    "ppo.gamma": ("float", 0, False),
    "ppo.gae_lambda": ("float", 0, True),
    "ppo.clip_eps": ("float", 0, False),
    "ppo.value_clip_eps": ("float", 0, False),
    "ppo.entropy_coef": ("float", 0, True),
    "ppo.value_coef": ("float", 0, True),
    "ppo.max_grad_norm": ("float", 0, False),
    "ppo.lr": ("float", 0, False),
    "ppo.lr_end": ("float", 0, True),
    "actor.mlp_action_history": ("int", 0, True),
    "actor.mpc_horizon": ("int", 1, True),
    "actor.mpc_dt": ("float", 0, False),
    "actor.drone_mass": ("float", 0, False),
    "actor.mpc_iterations": ("int", 1, True),
    "actor.mpc_delay_steps": ("int", 0, True),
    "actor.mpc_thrust_adaptation_s": ("float", 0, True),
    "actor.mpc_constraint_penalty": ("float", 0, False),
}
_AT_MOST_ONE = ("ppo.gamma", "ppo.gae_lambda")


def problems(config: TrainConfig) -> list[tuple[str, str]]:
    """What is wrong with ``config``'s settings: (field path such as ``ppo.n_worlds``, what
    is wrong, e.g. ``must be at least 1, got 0``), empty when it can be trained. Checks
    ranges and types, layer widths and that the budget holds at least one iteration."""
    found = []
    for path, (kind, bound, inclusive) in _RANGES.items():
        value = config
        for part in path.split("."):
            value = getattr(value, part)
        if value is None:
            continue
        if isinstance(value, bool) or not isinstance(value, int | float):
            found.append((path, f"must be a number, got {value!r}"))
        elif kind == "int" and int(value) != value:
            found.append((path, f"must be an integer, got {value!r}"))
        elif value < bound or (value == bound and not inclusive):
            word = "at least" if inclusive else "greater than"
            found.append((path, f"must be {word} {bound:g}, got {value:g}"))
        elif path in _AT_MOST_ONE and value > 1:
            found.append((path, f"must be at most 1, got {value:g}"))
    for path, widths in (
        ("actor.hidden", config.actor.hidden),
        ("critic.hidden", config.critic.hidden),
    ):
        if not widths or any(
            isinstance(w, bool) or not isinstance(w, int) or w < 1 for w in widths
        ):
            found.append((path, f"must be one or more positive layer widths, got {list(widths)}"))
    if not found:
        per = config.world_steps_per_iteration
        if config.total_world_steps < per:
            found.append(
                (
                    "total_world_steps",
                    f"must hold at least one iteration (ppo.n_worlds x ppo.rollout_length = {per}),"
                    f" got {config.total_world_steps}",
                )
            )
        if (per // config.ppo.minibatches) * config.ppo.minibatches != per:
            found.append(
                (
                    "ppo.minibatches",
                    f"must divide the rollout's {per} samples (ppo.n_worlds x ppo.rollout_length),"
                    f" got {config.ppo.minibatches}",
                )
            )
    if not config.name or "/" in config.name or config.name in (".", ".."):
        found.append(("name", f"must be a folder name without '/', got {config.name!r}"))
    return found
