"""Exporting a trained run's deterministic policies: one serialized ``jax.export`` program per
policy group and a JSON model card (``marlmpc.deploy.runtime`` loads and runs them).

Each program is the deterministic policy of one agent at batch 1 with everything that acts
inside: input normalization (the run's statistics, as constants), the actor network, the
MPC solve warm-started from the carried memory, delay compensation, the clip to [-1, 1] and
the map onto the physical command box. The model card says what goes in and comes out:
observation layout, MPC state, command box and units, actor and MPC settings, the training
level and budget, the versions it was exported with.
"""

from __future__ import annotations

import csv
import dataclasses
import datetime
import inspect
import json
import shutil
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from marlmpc import __version__
from marlmpc.deploy.runtime import CARD, FORMAT
from marlmpc.eval.runs import LoadedRun, eval_env, load_run
from marlmpc.mappo.config import to_dict
from marlmpc.policies import distributions

# What the MPC models' states and commands are (the layout of ``env.mpc_state`` per agent
# and of its action box), by the model an AgentSpec names.
MPC_STATE_NAMES = {
    "quadrotor": (
        "x [m]", "y [m]", "z [m]", "roll [rad]", "pitch [rad]", "yaw [rad]",
        "vx [m/s]", "vy [m/s]", "vz [m/s]",
        "roll rate [rad/s]", "pitch rate [rad/s]", "yaw rate [rad/s]",
    ),
    "rover": (
        "x [m]", "y [m]", "heading [rad]", "vx body [m/s]", "vy body [m/s]", "yaw rate [rad/s]",
    ),
}  # fmt: skip
COMMAND_NAMES = {
    "quadrotor": ("roll [rad]", "pitch [rad]", "yaw [rad]", "collective thrust [N]"),
    "rover": ("vx body [m/s]", "vy body [m/s]", "yaw rate [rad/s]"),
}


def policy_function(run: LoadedRun, group: str, spec: Any):
    """``f(obs (1, obs_dim), mpc_x0 (1, nx), memory) -> (action, command, memory)`` of the
    run's deterministic policy for one agent of ``group`` (its AgentSpec ``spec``;
    parameters as constants)."""
    actor = run.learners.actors[group]
    params = run.params[group]
    lo = jnp.asarray(spec.action_low, jnp.float32)
    hi = jnp.asarray(spec.action_high, jnp.float32)
    if spec.discrete:
        raise ValueError(f"{group}: discrete actions are not exported (no command box)")

    def f(obs, mpc_x0, memory):
        x = params["obs_norm"].standardize(obs) if "obs_norm" in params else obs
        context = {"context": obs} if getattr(actor, "constraints", None) is not None else {}
        out = actor(params["actor"], x, mpc_x0, memory, **context)
        action = jnp.clip(distributions.sample(out, None, True), -1.0, 1.0)
        command = lo + 0.5 * (action + 1.0) * (hi - lo)
        return action, command, actor.record(out.warm, action)

    return f


def _training_hours(run_dir: Path) -> float | None:
    path = run_dir / "metrics.csv"
    if not path.exists():
        return None
    with path.open() as f:
        return sum(float(r["iteration_s"]) for r in csv.DictReader(f)) / 3600.0


def _actor_card(actor: Any) -> dict[str, Any]:
    if hasattr(actor, "ocp"):
        ocp = actor.ocp
        return {
            "kind": "mpc",
            "hidden": list(actor.hidden),
            "mpc": {
                "horizon": ocp.horizon,
                "dt_s": ocp.dt,
                "nx": actor.state_dim,
                "nu": ocp.nu,
                "input_box": [list(map(float, ocp.u_lower)), list(map(float, ocp.u_upper))],
                "delay_steps": actor.delay_steps,
                "thrust_adaptation_s": 0.0 if actor.adaptation is None else actor.adaptation.tau_s,
                "solver": dataclasses.asdict(actor.settings),
                "cost_parameters": actor.n_params,
            },
        }
    return {
        "kind": "mlp",
        "hidden": list(actor.hidden),
        "tanh_mean": actor.tanh_mean,
        "action_history": actor.action_history,
    }


def export_run(
    run: LoadedRun | Path, out: Path, force: bool = False, platforms: tuple[str, ...] = ("cpu",)
) -> Path:
    """Write the artifact of ``run`` (a run directory or a loaded run) to ``out``.

    Raises:
        FileExistsError: ``out`` exists and is not empty (without ``force``).
    """
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        if not force:
            raise FileExistsError(f"{out} already exists; pass --force to overwrite it")
        shutil.rmtree(out)
    if not isinstance(run, LoadedRun):
        run = load_run(Path(run))
    env = eval_env(run.config, 1, run.level)
    learners = run.learners
    groups, agents = {}, {}
    out.mkdir(parents=True, exist_ok=True)
    layout = getattr(env, "observation_layout", None)
    for name, group in zip(learners.names, learners.groups, strict=True):
        actor = learners.actors[name]
        spec = env.specs[group[0]]
        args = (
            jax.ShapeDtypeStruct((1, spec.obs_dim), jnp.float32),
            jax.ShapeDtypeStruct((1, spec.mpc_state_dim), jnp.float32),
            jax.tree.map(lambda a: jax.ShapeDtypeStruct(a.shape, a.dtype), actor.cold_start(1)),
        )
        exported = jax.export.export(
            jax.jit(policy_function(run, name, spec)), platforms=platforms
        )(*args)
        program = f"{name}.jaxexport"
        (out / program).write_bytes(exported.serialize())
        groups[name] = {"program": program, "agents": list(group), "actor": _actor_card(actor)}
        for agent in group:
            agents[agent] = {
                "group": name,
                "obs_dim": spec.obs_dim,
                "mpc_state_dim": spec.mpc_state_dim,
                "act_dim": spec.act_dim,
                "observation_layout": None if layout is None else layout(agent),
                "observation_normalized_inside": "obs_norm" in run.params[name],
                "mpc_state": {
                    "names": list(MPC_STATE_NAMES.get(spec.mpc_model, ())),
                    "frame": inspect.getdoc(env.mpc_state),
                },
                "command": {
                    "names": list(COMMAND_NAMES.get(spec.mpc_model, ())),
                    "low": list(spec.action_low),
                    "high": list(spec.action_high),
                    "from_action": "command = low + (action + 1) / 2 * (high - low)",
                },
            }
    cfg = env.cfg
    card: dict[str, Any] = {
        "format": FORMAT,
        "marlmpc_version": __version__,
        "jax_version": jax.__version__,
        "platforms": list(platforms),
        "exported_at": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "source": str(run.run_dir),
        "env": run.config.env,
        "control_period_s": 1.0 / cfg.control_freq,
        "training": {
            "run": run.config.name,
            "level": run.level,
            "world_steps": run.meta.get("world_steps"),
            "hours_logged": _training_hours(Path(run.run_dir)),
            "config": to_dict(run.config),
        },
        "call": "(action, command, memory) = program(obs (1, obs_dim) f32, mpc_x0 (1, nx) f32,"
        " memory); memory starts as zeros (a fresh episode) and is carried per agent",
        "groups": groups,
        "agents": agents,
    }
    (out / CARD).write_text(json.dumps(card, indent=2, default=_plain) + "\n")
    return out


def _plain(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"not JSON serializable: {type(x).__name__}")
