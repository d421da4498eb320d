"""The registry of tasks: ``make(name, **overrides)`` builds an environment, ``task(name)``
says how to evaluate and draw it.

A task registers its factory (a class or function taking its config's fields as keywords)
and, optionally, ``TaskOutcomes``: what an evaluation episode is summarized by, its result
table and what the figures and videos draw. Evaluation, figures and the command line look a
task up here instead of switching on its name; a task without outcomes trains, and its
evaluation says so.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

from marlmpc.envs.base import MultiAgentEnv

Array = Any


@dataclass(frozen=True)
class TaskOutcomes:
    """How a task's evaluation episodes are summarized, tabulated and drawn.

    Attributes:
        success_label: what the env's ``success`` flag is called in tables and figures
            ("landing rate"); ``table`` reports that rate under ``success_key``.
        summary: ``summary(env, infos) -> (sums, finals)`` per step, {name: (W,)} arrays:
            ``sums`` are added over a world's first episode, ``finals`` kept from its last
            step (``marlmpc.eval.episodes``).
        table: ``table(sums, finals) -> dict``: the JSON-ready result table of evaluated
            episodes (numpy arrays of shape (W,)).
        format_table: ``format_table(title, table, max_rows) -> str``: that table as
            Markdown.
        positions: ``positions(state) -> (W, K, 3)`` world positions [m] of the K bodies
            the trajectory figures draw.
        poses: ``poses(state) -> (W, K, 7)`` [position m, quaternion x y z w] of those
            bodies for videos (ground robots on the floor, z = 0).
        bodies: the K bodies' kinds: "drone" or "rover" (what a video draws).
        body_names: the K bodies' names in figure legends.
        figure: "episode" (one episode's position curves over time above its 3D paths)
            or "trials" (several episodes' 3D paths; the first body solid, the others
            dashed, an end marker per episode by its success).
        transfer: ``transfer(env, world) -> env``: the env in the task's perturbed
            transfer world (``world`` True for the default errors, or a config of them);
            None: the task defines none.
        mass_sweep: the env has the evader-mass sweep (``marlmpc.eval.sweep``).
        episodes: ``episodes(sums, finals) -> list[dict]``: one JSON-ready row per evaluated
            episode (numpy (W,) inputs), with at least ``episode`` (1-based), ``outcome``,
            ``length`` (steps) and ``description`` (the outcome in words, for figure
            titles); None: the evaluation keeps only the table.
    """

    success_label: str
    summary: Callable[[Any, dict], tuple[dict, dict]]
    table: Callable[[dict, dict], dict]
    format_table: Callable[[str, dict, int], str]
    positions: Callable[[Any], Array]
    poses: Callable[[Any], Array]
    bodies: tuple[str, ...]
    body_names: tuple[str, ...]
    figure: Literal["episode", "trials"]
    transfer: Callable[[Any, Any], Any] | None = None
    mass_sweep: bool = False
    episodes: Callable[[dict, dict], list[dict]] | None = None

    @property
    def success_key(self) -> str:
        """The key of the success rate in ``table``'s result: the label's words joined by
        underscores ("landing rate" -> "landing_rate")."""
        return self.success_label.replace(" ", "_")

    def __post_init__(self) -> None:
        if len(self.bodies) != len(self.body_names):
            raise ValueError(f"{len(self.bodies)} bodies but {len(self.body_names)} names")
        unknown = set(self.bodies) - {"drone", "rover"}
        if unknown:
            raise ValueError(f"unknown body kinds {sorted(unknown)}; known: drone, rover")
        if self.figure not in ("episode", "trials"):
            raise ValueError(f"figure must be 'episode' or 'trials', got {self.figure!r}")


@dataclass(frozen=True)
class Task:
    """A registered task: its name, env factory and (optionally) outcomes."""

    name: str
    factory: Callable[..., MultiAgentEnv]
    outcomes: TaskOutcomes | None = None


_TASKS: dict[str, Task] = {}

JAXMARL_PREFIX = "jaxmarl:"


def register(
    name: str, outcomes: TaskOutcomes | None = None
) -> Callable[[Callable[..., MultiAgentEnv]], Callable[..., MultiAgentEnv]]:
    """Class or factory decorator that makes ``make(name, ...)`` build it.

    Raises:
        ValueError: ``name`` is taken or starts with ``jaxmarl:``.
    """
    if name in _TASKS:
        raise ValueError(f"environment {name!r} is registered twice")
    if name.startswith(JAXMARL_PREFIX):
        raise ValueError(f"names starting with {JAXMARL_PREFIX!r} are JaxMARL's")

    def deco(factory: Callable[..., MultiAgentEnv]) -> Callable[..., MultiAgentEnv]:
        if name in _TASKS:
            raise ValueError(f"environment {name!r} is registered twice")
        _TASKS[name] = Task(name, factory, outcomes)
        return factory

    return deco


def registered() -> tuple[str, ...]:
    """Names ``make`` accepts, sorted."""
    return tuple(sorted(_TASKS))


def task(name: str) -> Task:
    """The registered task ``name`` (``jaxmarl:<name>``: a JaxMARL env, without outcomes).

    Raises:
        KeyError: ``name`` is not registered (the message lists the known names).
    """
    if name.startswith(JAXMARL_PREFIX):
        from marlmpc.envs.jaxmarl_bridge import from_jaxmarl

        return Task(name, lambda **kw: from_jaxmarl(name[len(JAXMARL_PREFIX) :], **kw))
    if name not in _TASKS:
        known = ", ".join(registered())
        raise KeyError(f"unknown environment {name!r}; known: {known}, or jaxmarl:<name>")
    return _TASKS[name]


def make(name: str, **overrides: Any) -> MultiAgentEnv:
    """Build a registered environment; ``overrides`` are keyword fields of its config.

    ``"jaxmarl:<name>"`` builds the JaxMARL environment ``<name>`` under this contract
    (``marlmpc.envs.jaxmarl_bridge``; needs the ``jaxmarl`` extra).

    Raises:
        KeyError: ``name`` is not registered (the message lists the known names).
    """
    return task(name).factory(**overrides)
