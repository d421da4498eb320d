"""Running an exported policy (``marlmpc export``) with JAX alone.

An artifact directory holds ``model_card.json`` and one serialized ``jax.export`` program per
policy group (``<group>.jaxexport``). Each program maps one agent's

    obs (1, obs_dim) float32, mpc_x0 (1, nx) float32, memory

to ``(action (1, act_dim) in [-1, 1], command (1, act_dim) in physical units, memory)``:
the input normalization, the actor network, for an MPC actor its solve (warm-started from
``memory``) and delay compensation are inside. ``memory`` starts as zeros (a fresh
episode: the MPC starts cold) and is carried from call to call, one per agent.

This module imports only the standard library, numpy and JAX.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import jax
import numpy as np

CARD = "model_card.json"
FORMAT = "marlmpc-policy/1"


class ArtifactError(ValueError):
    """An artifact directory that cannot be loaded: the message says what is wrong."""


class DeployedPolicy:
    """The exported policies of every agent of one run.

    Attributes:
        card: the model card (dict).
        agents: agent names, in the env's order.
    """

    def __init__(self, directory: str | Path):
        directory = Path(directory)
        path = directory / CARD
        if not path.is_file():
            raise ArtifactError(f"{directory} is not an exported policy: no {CARD}")
        try:
            card = json.loads(path.read_text())
        except json.JSONDecodeError as err:
            raise ArtifactError(f"{path} is not valid JSON: {err}") from None
        if card.get("format") != FORMAT:
            raise ArtifactError(f"{path}: format {card.get('format')!r}, expected {FORMAT!r}")
        self.card = card
        self.agents = tuple(card["agents"])
        self._programs: dict[str, Any] = {}
        self._calls: dict[str, Any] = {}
        for group, entry in card["groups"].items():
            blob = directory / entry["program"]
            if not blob.is_file():
                raise ArtifactError(f"{directory}: program {entry['program']} is missing")
            try:
                exported = jax.export.deserialize(bytearray(blob.read_bytes()))
            except Exception as err:  # a truncated or foreign file
                raise ArtifactError(
                    f"{blob} is not a serialized jax.export program: {err}"
                ) from None
            self._programs[group] = exported
            self._calls[group] = jax.jit(exported.call)

    def group_of(self, agent: str) -> str:
        if agent not in self.card["agents"]:
            raise KeyError(f"no agent {agent!r}; agents: {', '.join(self.agents)}")
        return self.card["agents"][agent]["group"]

    def initial_memory(self, agent: str) -> Any:
        """The memory of a fresh episode for ``agent`` (zeros of the program's shapes)."""
        exported = self._programs[self.group_of(agent)]
        zeros = [np.zeros(a.shape, a.dtype) for a in exported.in_avals]
        (_, _, memory), _ = jax.tree.unflatten(exported.in_tree, zeros)
        return memory

    def act(self, agent: str, obs, mpc_x0, memory):
        """(action (1, act_dim), command (1, act_dim), memory) of ``agent`` at one step.

        ``obs`` (obs_dim,) or (1, obs_dim) and ``mpc_x0`` (nx,) or (1, nx) as laid out in the
        model card (``mpc_x0`` is ignored by MLP actors but must have its shape).
        """
        group = self.group_of(agent)
        entry = self.card["agents"][agent]
        obs = np.asarray(obs, np.float32).reshape(1, -1)
        x0 = np.asarray(mpc_x0, np.float32).reshape(1, -1)
        if obs.shape[1] != entry["obs_dim"] or x0.shape[1] != entry["mpc_state_dim"]:
            raise ValueError(
                f"{agent}: obs has {obs.shape[1]} values and mpc_x0 {x0.shape[1]}; the model"
                f" card says {entry['obs_dim']} and {entry['mpc_state_dim']}"
            )
        return self._calls[group](obs, x0, memory)


def load(directory: str | Path) -> DeployedPolicy:
    """The exported policy in ``directory`` (raises :class:`ArtifactError` naming the
    problem when it is not one)."""
    return DeployedPolicy(directory)
