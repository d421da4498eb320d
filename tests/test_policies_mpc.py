"""The MPC actor: bounded cost parameters, normalized u0 as the mean, gradients to the MLP."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marlmpc.mpc import solve
from marlmpc.policies.mpc_actor import make_mpc_actor

ROVER_LOW, ROVER_HIGH = (-1.0, -1.0, -5.0), (1.0, 1.0, 5.0)


@pytest.fixture(scope="module")
def rover():
    actor = make_mpc_actor(15, "rover", ROVER_LOW, ROVER_HIGH, hidden=(32, 32), velocity_prior=None)
    params = actor.init(jax.random.key(0))
    # Spread the network's outputs beyond the near-constant initial policy.
    last = params["net"]["layers"][-1]
    params["net"]["layers"] = (*params["net"]["layers"][:-1], {**last, "w": last["w"] * 30})
    rng = np.random.default_rng(0)
    obs = jnp.asarray(rng.normal(size=(16, 15)), jnp.float32)
    x0 = jnp.asarray(rng.normal(size=(16, 6)) * [1, 1, 1, 0.5, 0.5, 2], jnp.float32)
    return actor, params, obs, x0


def test_cost_parameters_stay_in_their_bounds(rover):
    actor, params, obs, x0 = rover
    raw = jnp.asarray(np.random.default_rng(1).normal(size=(16, actor.n_params)) * 10, jnp.float32)
    cost = actor.cost(raw, x0)
    assert cost.yref.shape == (16, 2, 9) and cost.W.shape == (16, 2, 9)
    assert cost.yref_N.shape == (16, 6) and cost.W_N.shape == (16, 6)
    for w in (cost.W, cost.W_N):
        assert float(w.min()) >= 1e-2 * 0.999 and float(w.max()) <= 1e2 * 1.001
    offset = np.abs(np.asarray(cost.yref[..., :2]) - np.asarray(x0[:, None, :2]))
    assert offset.max() <= 0.25 + 1e-6 and offset.max() > 0.2  # relative, +-0.25 m
    assert np.abs(np.asarray(cost.yref_N[:, :2] - x0[:, :2])).max() <= 0.25 + 1e-6
    u_ref = np.asarray(cost.yref[..., 6:])
    assert (u_ref >= np.array(ROVER_LOW) - 1e-6).all() and (
        u_ref <= np.array(ROVER_HIGH) + 1e-6
    ).all()
    vel = np.asarray(cost.yref[..., 3:5])
    assert np.abs(vel).max() <= 1.0 + 1e-6


def test_mean_is_the_normalized_first_mpc_control(rover):
    actor, params, obs, x0 = rover
    call = jax.jit(actor.__call__)  # one compile serves the cold and the warm call
    out = call(params, obs, x0, actor.cold_start(16))
    from marlmpc.policies.networks import mlp_apply

    cost = actor.cost(mlp_apply(params["net"], obs), x0)
    # A fresh episode starts the solver from the input references, as the actor does.
    u_ref = jnp.clip(cost.yref[..., 6:], jnp.asarray(ROVER_LOW), jnp.asarray(ROVER_HIGH))
    sol = jax.jit(lambda x, c, u: solve(actor.ocp, x, c, init=u, settings=actor.settings))(
        x0, cost, u_ref
    )
    expected = 2 * (np.asarray(sol.u[:, 0]) - ROVER_LOW) / (np.subtract(ROVER_HIGH, ROVER_LOW)) - 1
    np.testing.assert_allclose(np.asarray(out.mean), expected, atol=1e-5)
    assert (
        np.abs(np.asarray(out.mean)).max() <= 1.0
        and float(np.abs(np.asarray(out.mean)).max()) > 0.05
    )
    assert bool(out.converged.all()) and bool(out.warm["ok"].all())
    # Warm-starting from the previous solution gives the same answer.
    again = call(params, obs, x0, out.warm)
    assert bool(again.converged.all())
    np.testing.assert_allclose(np.asarray(again.mean), np.asarray(out.mean), atol=5e-4)


def test_gradients_reach_the_network(rover):
    actor, params, obs, x0 = rover

    def loss(p):
        out = actor(p, obs, x0, actor.cold_start(16))
        return jnp.sum(out.mean * jnp.arange(1.0, 4.0))

    g = jax.jit(jax.grad(loss))(params)
    for layer in g["net"]["layers"]:
        w = np.asarray(layer["w"])
        assert np.isfinite(w).all() and np.abs(w).max() > 1e-6


def test_velocity_prior_sets_the_untrained_weights():
    actor = make_mpc_actor(29, "quadrotor", *_quadrotor_bounds(), hidden=(16,), velocity_prior=0.9)
    params = actor.init(jax.random.key(0))
    x0 = jnp.zeros((4, 12))
    from marlmpc.policies.networks import mlp_apply

    cost = actor.cost(mlp_apply(params["net"], jnp.zeros((4, 29))), x0)
    w = np.asarray(cost.W[0, 0])
    np.testing.assert_allclose(w[6:9], 10 ** (-2 + 0.9 * 4), rtol=1e-3)  # velocities
    np.testing.assert_allclose(w[12:], 10 ** (-2 + 0.1 * 4), rtol=1e-3)  # controls
    np.testing.assert_allclose(w[:6], 1.0, rtol=1e-3)  # the rest at the middle
    np.testing.assert_allclose(np.asarray(cost.W_N[0, 6:9]), 10**1.6, rtol=1e-3)
    np.testing.assert_allclose(np.asarray(cost.yref[0, 0, 6:9]), 0.0, atol=1e-5)


def _quadrotor_bounds():
    from marlmpc.dynamics.quadrotor import action_bounds

    return action_bounds()


def test_bad_model_and_bounds_fail_clearly():
    with pytest.raises(ValueError, match="no MPC model 'boat'"):
        make_mpc_actor(10, "boat", (-1,), (1,))
    with pytest.raises(ValueError, match="rover MPC has 3 controls"):
        make_mpc_actor(10, "rover", (-1, -1), (1, 1))


def test_absolute_position_references_and_position_prior():
    # The untrained actor is exactly the prior: position references at the frame's origin
    # (whatever the state and observation), horizontal position weights at the prior.
    actor = make_mpc_actor(
        29,
        "quadrotor",
        *_quadrotor_bounds(),
        hidden=(16,),
        weight_log10_range=(-3.0, 3.0),
        position_offset=0.5,
        velocity_prior=None,
        position_reference="absolute",
        position_prior=0.6,
    )
    params = actor.init(jax.random.key(0))
    from marlmpc.policies.networks import mlp_apply

    obs = jax.random.normal(jax.random.key(1), (4, 29))
    x0 = jax.random.normal(jax.random.key(2), (4, 12))
    cost = actor.cost(mlp_apply(params["net"], obs), x0)
    np.testing.assert_allclose(np.asarray(cost.yref[:, :, :3]), 0.0, atol=1e-6)
    np.testing.assert_allclose(np.asarray(cost.yref_N[:, :3]), 0.0, atol=1e-6)
    w = np.asarray(cost.W[:, 0])
    np.testing.assert_allclose(w[:, :2], 10 ** (-3 + 0.6 * 6), rtol=1e-3)
    np.testing.assert_allclose(w[:, 2:], 1.0, rtol=1e-3)
    np.testing.assert_allclose(np.asarray(cost.W_N[:, :2]), 10**0.6, rtol=1e-3)
    # References span +-position_offset around the origin.
    full = actor.cost(jnp.full((1, actor.n_params), 20.0), x0[:1])
    np.testing.assert_allclose(np.asarray(full.yref_N[0, :3]), 0.5, rtol=1e-5)
    with pytest.raises(ValueError, match="position_reference"):
        make_mpc_actor(29, "quadrotor", *_quadrotor_bounds(), position_reference="world")


def test_weight_and_reference_priors_set_named_groups_and_reject_unknown_ones():
    prior = {"position_xy": 0.85, "velocity_xy": 0.65, "controls": 0.25}
    actor = make_mpc_actor(
        29,
        "quadrotor",
        *_quadrotor_bounds(),
        hidden=(16,),
        weight_log10_range=(-3.0, 3.0),
        velocity_prior=None,
        weight_prior=prior,
        position_reference="absolute",
        position_offset=0.5,
        reference_prior={"position_z": 0.4},
    )
    params = actor.init(jax.random.key(0))
    from marlmpc.policies.networks import mlp_apply

    obs = jax.random.normal(jax.random.key(1), (3, 29))
    x0 = jax.random.normal(jax.random.key(2), (3, 12))
    cost = actor.cost(mlp_apply(params["net"], obs), x0)
    expected = np.ones(16)
    expected[[0, 1]] = 10 ** (-3 + 0.85 * 6)
    expected[[6, 7]] = 10 ** (-3 + 0.65 * 6)
    expected[12:] = 10 ** (-3 + 0.25 * 6)
    for k in range(actor.ocp.horizon):
        np.testing.assert_allclose(
            np.asarray(cost.W[:, k]), np.broadcast_to(expected, (3, 16)), rtol=1e-3
        )
    np.testing.assert_allclose(np.asarray(cost.W_N[0]), expected[:12], rtol=1e-3)
    # Height reference 0.1 m below the frame's origin, horizontal ones at it.
    np.testing.assert_allclose(np.asarray(cost.yref[:, :, :3]), [[[0, 0, -0.1]] * 2] * 3, atol=1e-6)
    np.testing.assert_allclose(np.asarray(cost.yref_N[:, :3]), [[0, 0, -0.1]] * 3, atol=1e-6)
    with pytest.raises(ValueError, match="unknown quadrotor weight_prior groups \\['wheels'\\]"):
        make_mpc_actor(29, "quadrotor", *_quadrotor_bounds(), weight_prior={"wheels": 0.5})
    with pytest.raises(ValueError, match="must lie in \\(0, 1\\)"):
        make_mpc_actor(29, "quadrotor", *_quadrotor_bounds(), weight_prior={"controls": 1.5})
    with pytest.raises(ValueError, match="unknown rover reference_prior groups \\['position_z'\\]"):
        make_mpc_actor(15, "rover", (-1, -1, -5), (1, 1, 5), reference_prior={"position_z": 0.4})
