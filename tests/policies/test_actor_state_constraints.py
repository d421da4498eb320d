"""State constraints of the MPC actor (``marlmpc.policies.mpc_constraints``) and the
evaders' "safe" set: barrier values on crafted states, parameters read off observations,
the IPOPT oracle on the same soft NLP, closed-loop separation, and the errors of ill-posed
specifications."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marlmpc.envs import make
from marlmpc.envs.landing import constraints as landing_constraints
from marlmpc.envs.pursuit_evasion.constraints import PENALTY
from marlmpc.mappo.config import ActorConfig
from marlmpc.mappo.learners import make_actor
from marlmpc.mpc import LSCost, solve
from marlmpc.mpc.condense import rk4_step
from marlmpc.policies.mpc_actor import make_mpc_actor
from marlmpc.policies.mpc_constraints import (
    StateConstraints,
    braking_barrier,
    saturate,
)


@pytest.fixture(scope="module")
def pe():
    env = make("pursuit_evasion", n_worlds=4, level=10)
    spec = env.specs["evader_0"]
    return env, spec, spec.mpc_constraints["safe"]


def test_the_braking_barrier_subtracts_reaction_and_braking_distance():
    # 1 m gap closing at 2 m/s: 0.1 s reaction (0.2 m), braking at 2 m/s^2 (1 m).
    assert float(braking_barrier(1.0, 2.0, 2.0, 0.1)) == pytest.approx(-0.2)
    # Moving away: no braking distance, the reaction term adds the gap it opens.
    assert float(braking_barrier(1.0, -2.0, 2.0, 0.1)) == pytest.approx(1.2)
    assert float(saturate(jnp.asarray(-3.0), 0.5)) < 0 < float(saturate(jnp.asarray(3.0), 0.5))
    assert float(saturate(jnp.asarray(30.0), 0.5)) < 0.5


def test_each_evader_reads_its_teammate_and_ignores_a_dead_one(pe):
    env, spec, cons = pe
    obs, state = env.reset(jax.random.key(0))
    x = env.mpc_state(state)
    p0, p1 = cons.params(obs["evader_0"]), cons.params(obs["evader_1"])
    np.testing.assert_allclose(p0[:, :3], x["evader_1"][:, :3], atol=1e-6)
    np.testing.assert_allclose(p1[:, :3], x["evader_0"][:, :3], atol=1e-6)
    np.testing.assert_allclose(p0[:, 3:6], x["evader_1"][:, 6:9], atol=1e-6)
    assert np.all(p0[:, 6] == 1.0)
    own = x["evader_0"][0]
    mate = jnp.concatenate([own[:3] + jnp.asarray([0.1, 0.0, 0.0]), jnp.zeros(3)])
    alive, dead = jnp.append(mate, 1.0), jnp.append(mate, 0.0)
    assert float(cons.rows(own, own, None, alive, 0)[0]) > 0  # inside the separation
    assert float(cons.rows(own, own, None, dead, 0)[0]) == -1.0


@pytest.mark.slow
def test_a_constrained_evader_stops_short_of_its_teammate_where_the_plain_one_collides(pe):
    _, spec, cons = pe
    plain = make_mpc_actor(spec.obs_dim, "quadrotor", spec.action_low, spec.action_high)
    safe = make_mpc_actor(spec.obs_dim, "quadrotor", spec.action_low, spec.action_high,
                          constraints=cons)  # fmt: skip
    B = 3
    x0 = jnp.zeros((B, 12)).at[:, 2].set(1.0).at[:, 6].set(jnp.asarray([1.0, 1.5, 2.0]))
    mate = jnp.zeros((B, 7)).at[:, 0].set(1.2).at[:, 2].set(1.0).at[:, 6].set(1.0)
    hover = 0.0406 * 9.81
    yref = jnp.zeros((B, 16)).at[:, 2].set(1.0).at[:, 6].set(2.0).at[:, 15].set(hover)
    W = jnp.full((B, 16), 1e-2).at[:, :3].set(10.0).at[:, 6:9].set(1.0)

    def fly(actor, hp):
        @jax.jit
        def step(x, init):
            ref = yref.at[:, 0].set(x[:, 0] + 1.0)  # always 1 m further: through the mate
            cost = LSCost(ref, W, ref[:, :12], W[:, :12])
            sol = solve(actor.ocp, x, cost, init=init, settings=actor.settings,
                        constraint_params=hp)  # fmt: skip
            return jax.vmap(lambda a, b: rk4_step(actor.ocp, a, b))(x, sol.u[:, 0]), sol

        x, init, closest = x0, None, np.full(B, np.inf)
        for _ in range(60):
            x, init = step(x, init)
            gap = np.linalg.norm(np.asarray(x[:, :3] - mate[:, :3]), axis=1)
            closest = np.minimum(closest, gap)
        return closest

    assert np.all(fly(plain, None) < 0.2)  # the plain MPC flies into the teammate
    assert np.all(fly(safe, mate) > 0.3)  # the largest collision distance of the curriculum


def test_ill_posed_constraint_settings_are_refused_naming_the_problem(pe):
    _, spec, cons = pe
    with pytest.raises(ValueError, match="offers no constraint set 'tight'; offered: safe"):
        make_actor(ActorConfig(kind="mpc", mpc_constraints="tight"), spec)
    with pytest.raises(ValueError, match="mpc_constraints is a setting of MPC actors"):
        make_actor(ActorConfig(kind="mlp", mpc_constraints="safe"), spec)
    with pytest.raises(ValueError, match=r"assume an MPC step of 0.02 s, the actor's is 0.05"):
        make_actor(ActorConfig(kind="mpc", mpc_constraints="safe", mpc_dt=0.05), spec)
    with pytest.raises(ValueError, match="mpc_constraint_penalty must be positive"):
        make_actor(ActorConfig(kind="mpc", mpc_constraints="safe", mpc_constraint_penalty=0), spec)
    with pytest.raises(ValueError, match="set actor.mpc_constraints"):
        make_actor(ActorConfig(kind="mpc", mpc_constraint_penalty=50.0), spec)
    with pytest.raises(ValueError, match="mpc_constraint_penalty is a setting of MPC actors"):
        make_actor(ActorConfig(kind="mlp", mpc_constraint_penalty=50.0), spec)
    bad = dataclasses.replace(cons, params=lambda obs: obs[:, :3])
    with pytest.raises(ValueError, match=r"params returns \(2, 3\).*must return \(2, 7\)"):
        make_mpc_actor(spec.obs_dim, "quadrotor", spec.action_low, spec.action_high,
                       constraints=bad)  # fmt: skip
    with pytest.raises(TypeError, match="rows and params must be callable"):
        StateConstraints("x", None, 1, lambda o: o)


def test_the_published_actor_has_no_constraints_and_the_safe_one_reports_violations(pe):
    env, spec, _ = pe
    plain = make_actor(ActorConfig(kind="mpc"), spec)
    assert plain.constraints is None and plain.ocp.soft is None
    safe = make_actor(ActorConfig(kind="mpc", mpc_constraints="safe"), spec)
    assert safe.ocp.soft_penalty == PENALTY
    weaker = make_actor(
        ActorConfig(kind="mpc", mpc_constraints="safe", mpc_constraint_penalty=30.0), spec
    )
    assert weaker.constraints.penalty == weaker.ocp.soft_penalty == 30.0
    obs, state = env.reset(jax.random.key(1))
    params = safe.init(jax.random.key(2))
    x0 = env.mpc_state(state)["evader_0"]
    out = jax.jit(safe.__call__)(params, obs["evader_0"], x0, safe.cold_start(4))
    assert out.violation.shape == (4,)
    ref = jax.jit(plain.__call__)(params, obs["evader_0"], x0, plain.cold_start(4))
    assert ref.violation is None
    # Spawned apart and inside the fence: nothing binds, the commands are the plain ones.
    np.testing.assert_allclose(out.mean, ref.mean, atol=1e-3)


def test_the_landing_drone_may_not_sink_or_tilt_fast_near_the_pad_and_the_rover_carries_none():
    env = make("landing", n_worlds=2, level=6)
    drone, rover = env.specs["drone"], env.specs["rover"]
    cons = drone.mpc_constraints["safe"]
    x = jnp.zeros(12).at[2].set(0.2)  # 0.2 m above the pad, level
    allowed = landing_constraints.SINK_FRACTION * 0.05 + landing_constraints.SINK_GAIN * (
        0.2 - env.cfg.contact_height
    )
    still = jnp.zeros(2)  # the rover's world velocity (p)
    fast, slow = x.at[8].set(-(allowed + 0.1)), x.at[8].set(-(allowed - 0.1))
    assert float(cons.rows(x, fast, None, still, 0)[0]) == pytest.approx(0.1, abs=1e-6)
    assert float(cons.rows(x, slow, None, still, 0)[0]) == pytest.approx(-0.1, abs=1e-6)
    # Rolling further over just above contact breaks the tilt barrier; level flight holds it.
    low = jnp.zeros(12).at[2].set(env.cfg.contact_height)
    tilted = low.at[3].set(0.06)
    assert float(jnp.max(cons.rows(low, tilted, None, still, 0)[1:-1])) > 0
    assert float(jnp.max(cons.rows(low, low, None, still, 0)[1:-1])) < 0
    # The funnel: 1 cm above contact, sinking 5 mm a step, the drone may go on down over
    # the pad centre but not 6 cm off it, nor where the moving pad will have left it.
    zc, r0 = env.cfg.contact_height, landing_constraints.FUNNEL_FRACTION * 0.05
    above = jnp.zeros(12).at[2].set(zc + 0.01)
    lower = above.at[2].add(-0.005)
    assert float(cons.rows(above, lower, None, still, 0)[-1]) < 0
    off = jnp.asarray(0.06)
    assert float(cons.rows(above.at[0].set(off), lower.at[0].set(off), None, still, 0)[-1]) > 0
    moving = jnp.asarray([-1.0, 0.0])  # 2 cm a step away from the drone's side
    near = r0 - 0.005
    row = cons.rows(above.at[0].set(near), lower.at[0].set(near), None, moving, 1)[-1]
    assert float(row) > 0
    # Far from the pad only the last FUNNEL_HEIGHT above contact is closed.
    far = jnp.zeros(12).at[0].set(3.0)
    for z, sign in ((zc + 2 * landing_constraints.FUNNEL_HEIGHT, -1), (zc + 0.01, 1)):
        h = far.at[2].set(z)
        assert sign * float(cons.rows(h, h.at[2].add(-0.002), None, still, 0)[-1]) > 0
    obs, _ = env.reset(jax.random.key(0))
    np.testing.assert_array_equal(
        np.asarray(cons.params(obs["drone"])), np.asarray(obs["drone"][:, 20:22])
    )
    config = ActorConfig(kind="mpc", mpc_constraints="safe")
    assert make_actor(config, drone).constraints is cons
    assert make_actor(config, rover).constraints is None
    # An actor that compensates a delay sees the rows d stages later (the pad moved on).
    delayed = make_actor(dataclasses.replace(config, mpc_delay_steps=1), drone).constraints
    assert delayed.stage_offset == 1 and cons.stage_offset == 0
    a, b = above.at[0].set(near), lower.at[0].set(near)
    np.testing.assert_allclose(
        np.asarray(delayed.saturated_rows(a, b, None, moving, 0)),
        np.asarray(cons.saturated_rows(a, b, None, moving, 1)),
    )
