"""Why do the MPC evaders lose where the MLP's don't? Five measurements on the shipped
level-10 pursuit-evasion policies, on the same seeded deterministic episodes, no training.

    python studies/pe_diagnosis.py [--episodes 500] [--seed 1] [--level 10] [--out diag.json]
        [--figures DIR] [--mpc pe_mpc_256x2] [--mlp pe_mlp_512x2] [--scales 0.95 1.0 1.05]

Each actor plays ``--episodes`` nominal first episodes (the spawns of ``marlmpc eval RUN
--episodes N --level L --seed S``), every step recorded. An agent-step counts while its
world's first episode runs and the evader is alive before the step. An evader's fate is
what killed it (captured, teammate collision, boundary: ground or geofence) or survived;
won / lost is its episode's outcome; "final" steps are the last 25 (0.5 s) it flew. JSON
keys (``--out``), one figure each (``--figures``, ``fN_*.png``):

1. ``head_bounds``: per MPC cost-head output (``group.ref|w.component.stage``, weights in
   log10) the share of agent-steps whose sigmoid lies within 1 % of an end of its range
   ("low" s <= 0.01, "high" s >= 0.99); per group their mean share and the share of steps
   with any of its outputs there; per action, both actors, the share within 0.01 of -1, +1.
2. ``envelope``: per actor (``mpc``, ``mlp``) its command box (the MPC's input box; the
   MLP's [-1, 1] through the env's map), the mean horizontal and vertical acceleration
   (m/s^2) over 0.1 s from hover at full tilt and most thrust (``roll``, ``roll_pitch``)
   and at most and least thrust, level (``climb``, ``drop``), in the simulator (``_sim``;
   ``_end``: over the last 0.02 s; the tilt reached) and the MPC's RK4 model (``_model``);
   the commands flown (``flown_*``); the MPC's reference box and log10 weight range per
   cost group (``ref_*``, ``w_log10_*``) and the u0 its head reaches from 512 random
   corners of its outputs at hover (``reach_*``). ``table``: both side by side.
3. ``prediction``: |planned - flown| position (m) and velocity (m/s) one and two control
   steps ahead (the MPC solution's x[1], x[2] against the simulator), per group (won, lost,
   each fate) and window (all, final); ``vel_bias``: the mean signed velocity error.
4. ``solver``: interior-point iterations (share per count 0..max) and the non-converged
   share of the MPC's solves, same groups.
5. ``pursuer_mass``: win rate and losses per setting, each actor: the pursuers' simulated
   mass scaled (their law keeps the nominal), the level's pursuer-mass draws alone (evaders
   nominal), its full randomization; ``points_lost`` against scale 1.

``MPCActor.__call__`` returns no Solution, so the MPC's step (head, warm start, solve) is
re-run here: ``replication_max_abs_diff`` compares it with the actor on the first step,
``traced_wins_match_scale_1`` the traced wins with the untraced run. ``timings_s``: wall
seconds (``_cpu``: this process's CPU seconds) of each phase, of the traced runs' first
chunk of 50 steps (compiling) and per step after it.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from marlmpc.envs import drone_world as dw
from marlmpc.envs.curriculum import level_params
from marlmpc.envs.pursuit_evasion.rules import apply_death_rules
from marlmpc.eval.episodes import episode_runner, learned_controller
from marlmpc.eval.evaluate import episode_steps, outcome_table, run_episodes
from marlmpc.eval.outcomes import summary_for
from marlmpc.eval.runs import eval_env, load_run
from marlmpc.mpc.condense import rk4_step
from marlmpc.mpc.solve import solve
from marlmpc.policies.mpc_actor import COST_GROUPS
from marlmpc.resources import resolve_run

TOL = 0.01
WINDOW = 25
COMPONENTS = "px py pz roll pitch yaw vx vy vz droll dpitch dyaw u_roll u_pitch u_yaw u_thrust"
COMPONENTS = tuple(COMPONENTS.split())
ACTIONS = ("roll", "pitch", "yaw", "thrust")
FATES = ("survived", "captured", "teammate", "boundary")


# ------------------------------------------------------------------ pure analysis
def output_names(layout, groups: dict[str, tuple[int, ...]]) -> list[str]:
    """``group.ref|w.component.stage`` of each of the layout's P outputs (stage ``kK``, ``N``
    terminal, ``shared`` for one output serving every stage)."""
    group_of = {c: g for g, comps in groups.items() for c in comps}
    seen: dict[int, list[str]] = {}
    for kind, stage, term in (
        ("ref", layout.ref_index, layout.ref_index_N),
        ("w", layout.w_index, layout.w_index_N),
    ):
        cells = [(f"k{k}", c, p) for k in range(len(stage)) for c, p in enumerate(stage[k])]
        for label, c, p in cells + [("N", c, p) for c, p in enumerate(term)]:
            seen.setdefault(int(p), []).append(f"{group_of[c]}.{kind}.{COMPONENTS[c]}.{label}")
    names = [seen[p] for p in range(layout.n_params)]
    return [n[0] if len(n) == 1 else n[0].rsplit(".", 1)[0] + ".shared" for n in names]


def bound_shares(s: np.ndarray, active: np.ndarray, names: list[str], tol: float = TOL) -> dict:
    """Share of active agent-steps with each output's sigmoid s (T, W, A, P) within ``tol``
    of 0 ("low") or 1 ("high"), per output and per ``group.kind`` ("mean" over its outputs,
    "any": some output of the group at a bound)."""
    v = np.asarray(s[active.astype(bool)], np.float32)
    low, high = v <= tol, v >= 1 - tol
    pairs = zip(names, low.mean(0), high.mean(0), strict=True)
    outputs = {n: {"low": float(lo), "high": float(hi)} for n, lo, hi in pairs}
    keys = np.array([".".join(n.split(".")[:2]) for n in names])
    groups = {}
    for key in dict.fromkeys(keys):
        edge = (low | high)[:, keys == key]
        groups[key] = {"mean": float(edge.mean()), "any": float(edge.any(1).mean())}
    return {"agent_steps": len(v), "outputs": outputs, "groups": groups}


def edge_shares(mean: np.ndarray, active: np.ndarray, tol: float = TOL) -> dict:
    """Share of active agent-steps with each action (T, W, A, 4) within ``tol`` of -1, +1."""
    v = mean[active.astype(bool)]
    low, high = (v <= -1 + tol).mean(0), (v >= 1 - tol).mean(0)
    return {a: {"low": float(low[i]), "high": float(high[i])} for i, a in enumerate(ACTIONS)}


def mean_accelerations(vel: np.ndarray, seconds: float) -> dict:
    """Horizontal and vertical acceleration (m/s^2) of velocities (K + 1, 3) sampled evenly
    over ``seconds``: the mean over all of it, and over its last interval (``_end``)."""
    dv, end = (vel[-1] - vel[0]) / seconds, (vel[-1] - vel[-2]) * (len(vel) - 1) / seconds
    xy = lambda d: float(np.linalg.norm(d[:2]))  # noqa: E731
    return {"a_xy": xy(dv), "a_z": float(dv[2]), "a_xy_end": xy(end), "a_z_end": float(end[2])}


def evader_fates(live, alive, death) -> tuple[np.ndarray, np.ndarray]:
    """(fate (W, A) index into ``FATES``, end (W, A) the evader's last active step, -1 if
    none) of live (T, W) first-episode steps, alive (T, W, A) before each step and death
    (T, W, A, 3) [captured, teammate, boundary] flags of each step."""
    active = live[..., None] & alive
    died = active & death.any(-1)
    cause = np.take_along_axis(death, died.argmax(0)[None, ..., None], 0)[0].argmax(-1) + 1
    end = active.shape[0] - 1 - active[::-1].argmax(0)
    return np.where(died.any(0), cause, 0), np.where(active.any(0), end, -1)


def episode_outcomes(live, done, win, lost) -> np.ndarray:
    """(W,) "won", "lost" or "timeout" of each world's first episode (inputs (T, W))."""
    t, w = (live & done).argmax(0), np.arange(live.shape[1])
    return np.where(win[t, w], "won", np.where(lost[t, w], "lost", "timeout"))


def groups_of(outcome: np.ndarray, fate: np.ndarray) -> dict[str, np.ndarray]:
    """{group: (W, A) bool}: the episode's outcome (won, lost), the evader's fate."""
    out = {o: np.broadcast_to((outcome == o)[:, None], fate.shape) for o in ("won", "lost")}
    return {**out, **{f: fate == i for i, f in enumerate(FATES)}}


def _masks(active, end, groups, window):
    """{group.window: (T, W, A) mask} with windows "all" and "final" (last ``window``)."""
    final = active & (end[None] - np.arange(active.shape[0])[:, None, None] < window)
    return {
        f"{g}.{k}": m & members[None]
        for g, members in groups.items()
        for k, m in (("all", active), ("final", final))
    }


def _stats(x: np.ndarray) -> dict:
    stats = {"mean": np.mean, "p95": lambda v: np.percentile(v, 95), "max": np.max}
    return {"n": len(x), **({k: float(f(x)) for k, f in stats.items()} if len(x) else {})}


def prediction_errors(pred, flown, active, end, groups, window: int = WINDOW) -> dict:
    """{ahead_k: {group.window: {pos, vel: {n, mean, p95, max}, vel_bias}}} of the planned
    [p, v] pred (T, W, A, K, 6) k = 1..K steps after step t against flown (T, W, A, 6),
    [p, v] after each step; active (T, W, A), end (W, A), groups {name: (W, A) bool}."""
    T, out = pred.shape[0], {}
    for k in range(pred.shape[3]):
        diff = pred[: T - k, :, :, k] - flown[k:]
        pos, vel = np.linalg.norm(diff[..., :3], axis=-1), np.linalg.norm(diff[..., 3:], axis=-1)
        res = out[f"ahead_{k + 1}"] = {}
        for key, m in _masks(active[: T - k] & active[k:], end, groups, window).items():
            res[key] = {"pos": _stats(pos[m]), "vel": _stats(vel[m])}
            res[key]["vel_bias"] = diff[..., 3:][m].mean(0).tolist() if m.any() else None
    return out


def solver_stats(iterations, converged, active, end, groups, max_iter, window=WINDOW) -> dict:
    """{group.window: n, mean_iterations, nonconverged share, histogram (share per count
    0..max_iter)} of the solves (arrays (T, W, A))."""
    out = {}
    for key, m in _masks(active, end, groups, window).items():
        it, n = iterations[m].astype(int), int(m.sum())
        out[key] = {
            "n": n,
            "mean_iterations": float(it.mean()) if n else None,
            "nonconverged": float((~converged[m]).mean()) if n else None,
            "histogram": (np.bincount(it, minlength=max_iter + 1) / max(n, 1)).round(5).tolist(),
        }
    return out


def win_table(tables: dict[str, dict[str, dict]]) -> dict:
    """{actor: {setting: win_rate, points_lost (against "scale_1"), losses by cause}} of
    outcome tables {actor: {setting: table}}."""
    keep = ("evader_win_rate", "captures", "evader_collisions", "boundary", "timeout", "seconds")
    out = {}
    for actor, rows in tables.items():
        base = rows.get("scale_1", {}).get("evader_win_rate")
        out[actor] = {s: {k: t.get(k) for k in keep} for s, t in rows.items()}
        for row in out[actor].values():
            row["points_lost"] = None if base is None else 100 * (base - row["evader_win_rate"])
    return out


def side_by_side(a: dict, b: dict) -> list[tuple[str, str, str]]:
    """(quantity, a's value, b's value or "-") rows over the keys of ``a`` then ``b``."""
    show = lambda v: "-" if v is None else f"{v:.3f}" if isinstance(v, float) else str(v)  # noqa: E731
    return [(k, show(a.get(k)), show(b.get(k))) for k in dict.fromkeys([*a, *b])]


# ------------------------------------------------------------------ measurements
def mpc_solve(actor, raw, x0, warm):
    """``MPCActor.mean_of`` (no delay, adaptation or constraints) of raw head outputs (B, P)
    at states x0 (B, nx), keeping the Solution: (mean, next warm, solution)."""
    x0 = x0.astype(raw.dtype)
    cost, ocp = actor.cost(raw, x0), actor.ocp
    u_ref = jnp.clip(cost.yref[..., ocp.nx :], ocp.u_lower, ocp.u_upper)
    init = jnp.where(warm["ok"][:, None, None], warm["u"].astype(x0.dtype), u_ref)
    sol = solve(ocp, x0, cost, init=init, settings=actor.settings)
    lo, hi = jnp.asarray(actor.action_low, x0.dtype), jnp.asarray(actor.action_high, x0.dtype)
    mean = jnp.clip(2.0 * (sol.u[:, 0] - lo) / (hi - lo) - 1.0, -1.0, 1.0)
    return mean, {**warm, "u": sol.u, "ok": jnp.ones_like(warm["ok"])}, sol


def rollout(run, episodes: int, seed: int, level: int, chunk: int = 50) -> dict:
    """Records {name: (T, W, ...) numpy} of every step of the first episodes (nominal world),
    T a multiple of ``chunk`` reaching past the last first episode's end."""
    env = eval_env(run.config, episodes, level)
    learners, params = run.learners, run.params
    (name,), (agents,) = learners.names, learners.groups
    actor, p, W, A = learners.actors[name], params[name], episodes, len(agents)
    is_mpc = hasattr(actor, "ocp")
    if is_mpc and (actor.delay_steps or actor.adaptation or actor.constraints):
        raise ValueError("mpc_solve replicates the plain MPC actor only")
    row = level_params(env.levels, level)
    stack = lambda d: jnp.concatenate([d[a] for a in agents])  # noqa: E731
    per_agent = lambda v: jnp.swapaxes(v.reshape((A, W) + v.shape[1:]), 0, 1)  # noqa: E731

    def act(obs, x0, warm):
        if not is_mpc:
            outs = learners.act(params, name, obs, x0, warm)
            return jnp.stack([outs[a].mean for a in agents], 1), warm, {}
        x = p["obs_norm"].standardize(stack(obs)) if "obs_norm" in p else stack(obs)
        raw = actor.outputs(p["actor"], x)
        mean, warm, sol = mpc_solve(actor, raw, stack(x0), warm)
        pred = jnp.concatenate([sol.x[:, 1:, 0:3], sol.x[:, 1:, 6:9]], -1)
        rec = dict(s=jax.nn.sigmoid(raw).astype(jnp.float16), pred=pred)
        rec.update(iterations=sol.iterations, converged=sol.converged)
        return per_agent(mean), warm, {k: per_agent(v) for k, v in rec.items()}

    def step(carry, k):
        obs, state, warm, seen = carry
        mean, warm, rec = act(obs, env.mpc_state(state), warm)
        actions = {a: jnp.clip(mean[:, i], -1.0, 1.0) for i, a in enumerate(agents)}
        obs, new, _, _, infos = env.step(k, state, actions)
        g = infos["final_global_state"][:, :76].reshape(W, 4, 19)  # before any reset
        dist = (row.pursuer_collision, row.evader_collision)
        d = apply_death_rules(env.cfg, g[..., :3], state.alive, *dist)
        rec.update(live=~seen, alive=state.alive[:, :2], mean=mean, done=infos["episode_done"])
        rec.update(win=infos["evader_win"], lost=infos["pursuer_win"])
        rec["flown"] = jnp.concatenate([g[:, :2, :3], g[:, :2, 3:6]], -1)
        rec["death"] = jnp.stack([d.captured, d.evader_collision, d.ground | d.geofence], -1)
        return (obs, new, warm, seen | infos["episode_done"]), rec

    k_reset, k_run = jax.random.split(jax.random.key(seed))
    obs, state = env.reset(k_reset, level)
    warm, check = {a: actor.cold_start(W) for a in agents}, 0.0
    if is_mpc:
        x0, cold = env.mpc_state(state), warm
        ref = jax.jit(lambda o, x: learners.act(params, name, o, x, cold))(obs, x0)
        warm = actor.cold_start(A * W)
        mine = jax.jit(lambda o, x: act(o, x, warm)[0])(obs, x0)
        check = max(float(jnp.abs(mine[:, i] - ref[a].mean).max()) for i, a in enumerate(agents))
    run_chunk = jax.jit(lambda c, ks: jax.lax.scan(step, c, ks))
    # Committed like the chunks' outputs, so that the second chunk does not compile again.
    carry = jax.device_put((obs, state, warm, jnp.zeros((W,), bool)), jax.devices()[0])
    recs, seconds = [], []
    for i in range(-(-episode_steps(env) // chunk)):
        t, cpu = time.perf_counter(), time.process_time()
        carry, rec = run_chunk(carry, jax.random.split(jax.random.fold_in(k_run, i), chunk))
        recs.append(jax.device_get(rec))
        seconds.append((time.perf_counter() - t, time.process_time() - cpu))
        if bool(carry[3].all()):
            break
    out = {k: np.concatenate([r[k] for r in recs]) for k in recs[0]}
    # Wall and CPU seconds of the first chunk (compiling) and per step after it.
    later = np.mean(seconds[1:], axis=0) / chunk if len(seconds) > 1 else [None, None]
    timing = {"first_chunk": seconds[0], "step": tuple(later)}
    return {**out, "replication_max_abs_diff": check, "timing": timing}


def set_pursuer_mass(env, obs, state, scale):
    """Fresh state with both pursuers' simulated mass at ``scale`` x nominal (rotors at
    their hover rpm); the pursuit law still assumes the nominal mass."""
    sim = state.sim
    mass = dw.mass(sim).at[:, 2:].set(env.cfg.nominal_mass * scale)
    inertia = jnp.diagonal(sim.params.J, axis1=-2, axis2=-1)
    sim = env.world.reset(sim, jnp.ones((env.n_worlds,), bool), dw.position(sim), mass, inertia)
    return obs, state.replace(sim=sim)


def mass_settings(run, episodes: int, seed: int, level: int, scales) -> dict[str, dict]:
    """Outcome tables {setting: table + seconds} of finding 5's untraced evaluations."""
    env_name, tables = run.config.env, {}
    env = eval_env(run.config, episodes, level)
    prepare = lambda o, s, scale: set_pursuer_mass(env, o, s, scale)  # noqa: E731
    ctrl, steps = learned_controller(env, run.learners), episode_steps(env)
    runner = episode_runner(env, ctrl, summary_for(env_name), steps, prepare, level=level)
    nominal = env.cfg.nominal_mass
    draws = {"draws": ("mass",), "evader_mass": (nominal, nominal)}
    settings = [(f"scale_{s:g}", s) for s in scales] + [("pursuer_mass_draws", draws)]
    for setting, what in settings + [("randomized", {})]:
        t = time.perf_counter()
        if isinstance(what, dict):
            drawn = eval_env(run.config, episodes, level, randomize=True, **what)
            ctrl = learned_controller(drawn, run.learners)
            res = run_episodes(drawn, env_name, ctrl, run.params, seed, level=level)
        else:
            res = jax.device_get(runner(run.params, jax.random.key(seed), jnp.float32(what)))
        tables[setting] = {**outcome_table(env_name, res), "seconds": time.perf_counter() - t}
    return tables


def envelope(actor, mlp_run, recs: dict, level: int) -> dict:
    """Finding 2 of the MPC ``actor`` and the MLP run (module docstring)."""
    env = eval_env(mlp_run.config, 4, level)
    mg, lo, hi = env.cfg.nominal_mass * dw.GRAVITY, actor.action_low, actor.action_high
    cases = ("roll", "roll_pitch", "climb", "drop")  # full tilt at most thrust; level
    cmds = jnp.asarray(
        [[hi[0], 0, 0, hi[3]], [hi[0], hi[1], 0, hi[3]], [0, 0, 0, hi[3]], [0, 0, 0, lo[3]]],
        jnp.float32,
    )
    world = dw.DroneWorld(4, 1, nominal_mass=env.cfg.nominal_mass)
    data = world.reset(world.init_data(), jnp.ones(4, bool), jnp.full((4, 1, 3), 1.0))
    sim_step = jax.jit(lambda d: world.step(d, cmds[:, None]))
    model_step = jax.jit(jax.vmap(lambda x, u: rk4_step(actor.ocp, x, u)))
    vel, xs = [dw.velocity(data)[:, 0]], [jnp.zeros((4, 12))]
    for _ in range(5):  # 5 control steps of 0.02 s
        data = sim_step(data)
        vel.append(dw.velocity(data)[:, 0])
        xs.append(model_step(xs[-1], cmds))
    sim_v, model_x = np.asarray(jnp.stack(vel)), np.asarray(jnp.stack(xs))
    tilt = np.arccos(np.clip(np.asarray(dw.rotation_matrix(data))[:, 0, 2, 2], -1, 1))
    sim, model = {}, {}
    for i, c in enumerate(cases):
        sim.update({f"{c}_{k}_sim": v for k, v in mean_accelerations(sim_v[:, i], 0.1).items()})
        acc = mean_accelerations(model_x[:, i, 6:9], 0.1)
        model.update({f"{c}_{k}_model": v for k, v in acc.items()})
        sim[f"{c}_tilt_reached_sim"] = float(tilt[i])
        model[f"{c}_tilt_reached_model"] = float(np.hypot(*model_x[-1, i, 3:5]))
    # The u0 the head reaches: random corners of its sigmoid cube, cold-started at hover.
    corner = jax.random.bernoulli(jax.random.key(0), 0.5, (512, actor.n_params))
    x0 = jnp.zeros((512, 12)).at[:, 2].set(1.0)
    sol = mpc_solve(actor, jnp.where(corner, 10.0, -10.0), x0, actor.cold_start(512))[2]
    u0, L = np.asarray(sol.u[:, 0]), actor.layout
    out = {}
    for label, (low, high) in (
        ("mpc", (lo, hi)),
        ("mlp", [np.asarray(env.evader_command(jnp.full(4, v))) for v in (-1.0, 1.0)]),
    ):
        r = recs[label]
        u = np.asarray(env.evader_command(r["mean"][r["live"][..., None] & r["alive"]]))
        tilt_cmd = np.hypot(u[:, 0], u[:, 1])
        out[label] = {
            "tilt_max": float(high[0]),
            "yaw_max": float(high[2]),
            "thrust_min_mg": float(low[3] / mg),
            "thrust_max_mg": float(high[3] / mg),
            **sim,
            "flown_tilt_p99": float(np.percentile(tilt_cmd, 99)),
            "flown_tilt_at_corner": float(np.mean(tilt_cmd >= np.hypot(high[0], high[1]) * 0.99)),
            "flown_thrust_p1_mg": float(np.percentile(u[:, 3], 1) / mg),
            "flown_thrust_p99_mg": float(np.percentile(u[:, 3], 99) / mg),
        }
    out["mpc"].update(model)
    for group, (c, *_) in COST_GROUPS["quadrotor"].items():
        rel = " offset" if L.relative[c] else ""
        box = "action box" if c >= 12 else f"[{L.ref_low[c]:g}, {L.ref_high[c]:g}]{rel}"
        out["mpc"][f"ref_{group}"] = box
        out["mpc"][f"w_log10_{group}"] = f"[{L.w_low[c]:g}, {L.w_high[c]:g}]"
    for i, a in enumerate(ACTIONS):
        out["mpc"][f"reach_{a}"] = f"[{u0[:, i].min():.3f}, {u0[:, i].max():.3f}]"
    return {**out, "hover_thrust_N": mg, "table": side_by_side(out["mpc"], out["mlp"])}


# ------------------------------------------------------------------ figures
def _bars(ax, labels, series: dict, horizontal: bool = False, **axis) -> None:
    """Grouped bars of {name: values over ``labels``} on ``ax``; ``axis``: ``ax.set``'s."""
    width, x = 0.8 / len(series), np.arange(len(labels))
    for j, (name, values) in enumerate(series.items()):
        (ax.barh if horizontal else ax.bar)(x + j * width, values, width, label=name)
    (ax.set_yticks if horizontal else ax.set_xticks)(x + 0.4 - width / 2, labels, fontsize=7)
    ax.set(**axis)
    ax.legend(fontsize=7)


def figures(out: dict, folder: Path) -> list[Path]:
    """One figure per finding in ``folder``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    names = ("f1_head_bounds", "f2_envelope", "f3_prediction", "f4_solver", "f5_pursuer_mass")
    axes = {}
    for name in names:
        axes[name] = plt.subplots(1, 2, figsize=(12, 4.5))[1]
    g, acts = out["head_bounds"]["mpc_head"]["groups"], out["head_bounds"]
    series = {k: [v[k] for v in g.values()] for k in ("any", "mean")}
    _bars(axes[names[0]][0], list(g), series, True, xlabel="MPC head: share within 1 % of an end")
    series = {
        k: [acts[f"{k}_actions"][a]["low"] + acts[f"{k}_actions"][a]["high"] for a in ACTIONS]
        for k in ("mpc", "mlp")
    }
    _bars(axes[names[0]][1], ACTIONS, series, ylabel="share with |action| >= 0.99")
    env = out["envelope"]
    for ax, q in zip(axes[names[1]], ("a_xy", "a_z"), strict=True):
        keys = [k[: -len("_sim")] for k in env["mlp"] if k.endswith(f"_{q}_sim")]
        series = {
            "simulator (either actor's command)": [env["mlp"][f"{k}_sim"] for k in keys],
            "the MPC's model": [env["mpc"][f"{k}_model"] for k in keys],
        }
        _bars(ax, keys, series, ylabel="mean over 0.1 s from hover [m/s²]")
    pred = out["prediction"]["ahead_1"]
    keys = [k for k, v in pred.items() if v["pos"]["n"]]
    for ax, q in zip(axes[names[2]], ("pos", "vel"), strict=True):
        series = {s: [pred[k][q][s] for k in keys] for s in ("mean", "p95")}
        _bars(ax, keys, series, True, xlabel=f"|planned - flown| {q}, one step ahead (m, m/s)")
    s = out["solver"]
    for ax, window in zip(axes[names[3]], ("all", "final"), strict=True):
        for k in (k for k in s if k.endswith(window) and s[k]["n"]):
            label = f"{k} (not converged {s[k]['nonconverged']:.2%})"
            ax.step(range(len(s[k]["histogram"])), s[k]["histogram"], where="mid", label=label)
        ax.set(xlabel=f"interior-point iterations ({window} steps)", ylabel="share of solves")
        ax.legend(fontsize=7)
    rows = out["pursuer_mass"]
    settings = list(rows["mpc"])
    lost = lambda r: r["captures"] + r["evader_collisions"] + r["boundary"]  # noqa: E731
    wins = {k: [r[s]["evader_win_rate"] for s in settings] for k, r in rows.items()}
    _bars(axes[names[4]][0], settings, wins, ylabel="evader win rate")
    deaths = {k: [lost(r[s]) for s in settings] for k, r in rows.items()}
    _bars(axes[names[4]][1], settings, deaths, ylabel="evaders captured or self-inflicted")
    paths = [folder / f"{name}.png" for name in names]
    for name, path in zip(names, paths, strict=True):
        fig = axes[name][0].figure
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return paths


# ------------------------------------------------------------------ main
def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--level", type=int, default=10)
    parser.add_argument("--mpc", default="pe_mpc_256x2")
    parser.add_argument("--mlp", default="pe_mlp_512x2")
    parser.add_argument("--scales", type=float, nargs="+", default=[0.95, 1.0, 1.05])
    parser.add_argument("--out", type=Path, default=Path("pe_diagnosis.json"))
    parser.add_argument("--figures", type=Path, default=None)
    args = parser.parse_args()
    timings, clock = {}, [time.perf_counter()]

    def lap(name: str) -> None:
        timings[name], clock[0] = time.perf_counter() - clock[0], time.perf_counter()

    runs = {"mpc": load_run(resolve_run(args.mpc)), "mlp": load_run(resolve_run(args.mlp))}
    mpc_actor = runs["mpc"].learners.actors[runs["mpc"].learners.names[0]]
    lap("load")
    recs, groups, active, ends, traced = {}, {}, {}, {}, {}
    for label, run in runs.items():
        r = recs[label] = rollout(run, args.episodes, args.seed, args.level)
        lap(f"trace_{label}")
        for k, (wall, cpu) in r["timing"].items():
            timings[f"trace_{label}_{k}"], timings[f"trace_{label}_{k}_cpu"] = wall, cpu
        active[label] = r["live"][..., None] & r["alive"]
        fate, ends[label] = evader_fates(r["live"], r["alive"], r["death"])
        outcome = episode_outcomes(r["live"], r["done"], r["win"], r["lost"])
        groups[label] = groups_of(outcome, fate)
        traced[label] = {"steps": len(r["live"]), "wins": int((outcome == "won").sum())}
        traced[label].update({f: int((fate == i).sum()) for i, f in enumerate(FATES)})
    m, a, e, g = recs["mpc"], active["mpc"], ends["mpc"], groups["mpc"]
    names = output_names(mpc_actor.layout, COST_GROUPS["quadrotor"])
    actions = {f"{k}_actions": edge_shares(r["mean"], active[k]) for k, r in recs.items()}
    out = {"args": {k: str(v) for k, v in vars(args).items()}, "traced": traced}
    out["replication_max_abs_diff"] = m["replication_max_abs_diff"]
    out["head_bounds"] = {"mpc_head": bound_shares(m["s"], a, names), **actions}
    out["envelope"] = envelope(mpc_actor, runs["mlp"], recs, args.level)
    out["prediction"] = prediction_errors(m["pred"], m["flown"], a, e, g)
    max_iter = mpc_actor.settings.iterations
    out["solver"] = solver_stats(m["iterations"], m["converged"], a, e, g, max_iter)
    lap("analysis_and_envelope")
    tables = {}
    for label, run in runs.items():
        tables[label] = mass_settings(run, args.episodes, args.seed, args.level, args.scales)
        lap(f"pursuer_mass_{label}")
    out["pursuer_mass"] = win_table(tables)
    base = {k: tables[k].get("scale_1", {}).get("evader_win") for k in runs}
    out["traced_wins_match_scale_1"] = {k: traced[k]["wins"] == base[k] for k in runs}
    out["timings_s"] = {k: None if v is None else round(v, 3) for k, v in timings.items()}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1))
    print_summary(out, figures(out, args.figures) if args.figures else [])


def _short(obj, digits: int = 4) -> str:
    """``obj`` as one line of JSON, floats rounded."""
    if isinstance(obj, dict):
        return "{" + ", ".join(f"{k}: {_short(v, digits)}" for k, v in obj.items()) + "}"
    if isinstance(obj, list | tuple):
        return "(" + ", ".join(_short(v, digits) for v in obj) + ")"
    return f"{obj:.{digits}g}" if isinstance(obj, float) else str(obj)


def print_summary(out: dict, paths) -> None:
    head, pred, solver = out["head_bounds"], out["prediction"]["ahead_1"], out["solver"]
    print("episodes", out["args"]["episodes"], "traced", _short(out["traced"]))
    print(
        "replication diff",
        out["replication_max_abs_diff"],
        "| traced wins = untraced",
        out["traced_wins_match_scale_1"],
    )
    groups = {k: (v["mean"], v["any"]) for k, v in head["mpc_head"]["groups"].items()}
    print("1. MPC head groups at a bound (mean, any):", _short(groups, 3))
    for k in ("mpc", "mlp"):
        print(f"   {k} actions at (-1, +1):", _short(head[f"{k}_actions"], 3))
    print("2. | quantity | MPC | MLP |\n   |---|---|---|")
    print("\n".join("   | " + " | ".join(row) + " |" for row in out["envelope"]["table"]))
    errors = {
        k: (v["pos"]["mean"], v["pos"]["max"], v["vel"]["mean"], v["vel"]["max"], v["pos"]["n"])
        for k, v in pred.items()
        if v["pos"]["n"]
    }
    print("3. |planned - flown| one step ahead (pos mean, max [m], vel mean, max [m/s], n):")
    print("  ", _short(errors, 3))
    solves = {
        k: (v["mean_iterations"], v["nonconverged"], v["n"]) for k, v in solver.items() if v["n"]
    }
    print("4. solver (mean iterations, non-converged share, n):", _short(solves, 3))
    for k, rows in out["pursuer_mass"].items():
        print(
            f"5. {k} (win rate, points lost):",
            _short({s: (v["evader_win_rate"], v["points_lost"]) for s, v in rows.items()}, 3),
        )
    print("timings [s]:", _short(out["timings_s"], 3))
    print("\n".join(f"figure: {p}" for p in paths))


if __name__ == "__main__":
    main()
