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
    actor = make_mpc_actor(15, "rover", ROVER_LOW, ROVER_HIGH, hidden=(32, 32))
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
    # The published rover cost is shared by all stages: 6 + 3 references and weights.
    assert actor.n_params == 18
    assert cost.yref.shape == (16, 2, 9) and cost.W.shape == (16, 2, 9)
    assert cost.yref_N.shape == (16, 6) and cost.W_N.shape == (16, 6)
    np.testing.assert_array_equal(np.asarray(cost.yref[:, 0]), np.asarray(cost.yref[:, 1]))
    np.testing.assert_array_equal(np.asarray(cost.W[:, 0, :6]), np.asarray(cost.W_N))
    w = np.asarray(cost.W)
    assert w[..., :2].min() >= 1e-2 * 0.999 and w[..., :2].max() <= 1e2 * 1.001
    assert w[..., 2:].min() >= 1e-2 * 0.999 and w[..., 2:].max() <= 1e1 * 1.001
    assert w[..., 2:].max() > 5.0 and w[..., :2].max() > 50.0
    offset = np.abs(np.asarray(cost.yref[..., :2]) - np.asarray(x0[:, None, :2]))
    assert offset.max() <= 0.25 + 1e-6 and offset.max() > 0.2  # relative, +-0.25 m
    assert np.abs(np.asarray(cost.yref_N[:, :2] - x0[:, :2])).max() <= 0.25 + 1e-6
    u_ref = np.asarray(cost.yref[..., 6:])
    assert (u_ref >= np.array(ROVER_LOW) - 1e-6).all() and (
        u_ref <= np.array(ROVER_HIGH) + 1e-6
    ).all()
    vel = np.asarray(cost.yref[..., 3:5])
    assert np.abs(vel).max() <= 1.0 + 1e-6
    heading = np.asarray(cost.yref[..., 2])
    assert np.abs(heading).max() <= np.pi + 1e-5 and np.abs(heading).max() > 2.5  # absolute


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


def _quadrotor_bounds():
    from marlmpc.dynamics.quadrotor import NOMINAL_MASS_KG

    w = NOMINAL_MASS_KG * 9.81
    return (-0.2, -0.2, -0.1, 0.5 * w), (0.2, 0.2, 0.1, 1.5 * w)


def test_published_quadrotor_cost_is_stagewise_within_the_published_ranges():
    actor = make_mpc_actor(52, "quadrotor", *_quadrotor_bounds(), hidden=(16,))
    n, nx, nu = 2, 12, 4
    # N stage sets of references and weights of [x, u], one terminal set of x: 88 outputs.
    assert actor.n_params == 2 * (n * (nx + nu) + nx) == 88
    low, high = np.asarray(_quadrotor_bounds()[0]), np.asarray(_quadrotor_bounds()[1])
    x0 = jnp.asarray(np.random.default_rng(0).normal(size=(2, 12)), jnp.float32)
    for value in (-30.0, 30.0):
        cost = actor.cost(jnp.full((2, actor.n_params), value), x0)
        s = 0.0 if value < 0 else 1.0
        log_w = np.log10(np.asarray(cost.W[0, 0]))
        lo = np.array([-1] * 3 + [-2] * 3 + [-1] * 3 + [-1] * 3 + [-1] * 4, float)
        hi = np.array([2] * 3 + [1] * 3 + [2] * 3 + [1] * 3 + [1] * 4, float)
        np.testing.assert_allclose(log_w, lo + s * (hi - lo), atol=1e-4)
        ref = np.asarray(cost.yref[0, 0])
        np.testing.assert_allclose(ref[:3] - np.asarray(x0[0, :3]), 0.25 * (2 * s - 1), atol=1e-5)
        np.testing.assert_allclose(ref[3:6], (2 * s - 1) * np.array([0.2, 0.2, 0.1]), atol=1e-6)
        np.testing.assert_allclose(ref[6:9], (2 * s - 1) * 5.0, atol=1e-5)
        np.testing.assert_allclose(ref[9:12], (2 * s - 1) * 10.0, atol=1e-5)
        np.testing.assert_allclose(ref[12:], low if s == 0 else high, rtol=1e-5)
    # Untrained (default) actor: stage outputs differ across stages (stage-wise).
    params = actor.init(jax.random.key(0))
    from marlmpc.policies.networks import mlp_apply

    obs = jax.random.normal(jax.random.key(1), (3, 52))
    cost = actor.cost(mlp_apply(params["net"], obs), jnp.zeros((3, 12)))
    assert float(jnp.abs(cost.W[:, 0] - cost.W[:, 1]).max()) > 1e-3


def test_shared_quadrotor_cost_is_one_set_for_every_stage():
    actor = make_mpc_actor(29, "quadrotor_shared", *_quadrotor_bounds(), hidden=(16,))
    assert actor.n_params == 2 * 16
    raw = jax.random.normal(jax.random.key(0), (5, actor.n_params)) * 3
    cost = actor.cost(raw, jnp.zeros((5, 12)))
    np.testing.assert_array_equal(np.asarray(cost.W[:, 0]), np.asarray(cost.W[:, 1]))
    np.testing.assert_array_equal(np.asarray(cost.W[:, 0, :12]), np.asarray(cost.W_N))
    np.testing.assert_array_equal(np.asarray(cost.yref[:, 1, :12]), np.asarray(cost.yref_N))
    full = actor.cost(jnp.full((1, actor.n_params), 30.0), jnp.zeros((1, 12)))
    np.testing.assert_allclose(np.asarray(full.yref[0, 0, 3:6]), [np.pi, np.pi / 2, np.pi], 1e-5)


def test_bad_model_and_bounds_fail_clearly():
    with pytest.raises(ValueError, match="no MPC cost 'boat'"):
        make_mpc_actor(10, "boat", (-1,), (1,))
    with pytest.raises(ValueError, match="rover MPC has 3 controls"):
        make_mpc_actor(10, "rover", (-1, -1), (1, 1))


def test_cost_overrides_set_initial_values_exactly_in_physical_units():
    # The untrained actor is exactly the prior (whatever it observes): absolute position
    # references around the frame's origin, weights and heights at their initial values.
    overrides = {
        "position_xy": {
            "reference": "absolute",
            "reference_low": [-0.5],
            "reference_high": [0.5],
            "weight_log10": [-3.0, 3.0],
            "weight_init": [2.1],
        },
        "position_z": {
            "reference": "absolute",
            "reference_low": [-0.5],
            "reference_high": [0.5],
            "reference_init": [-0.1],
        },
        "controls": {"weight_init": [0.25]},
    }
    actor = make_mpc_actor(
        29, "quadrotor", *_quadrotor_bounds(), hidden=(16,), cost_overrides=overrides
    )
    params = actor.init(jax.random.key(0))
    from marlmpc.policies.networks import mlp_apply

    obs = jax.random.normal(jax.random.key(1), (4, 29))
    x0 = jax.random.normal(jax.random.key(2), (4, 12))
    cost = actor.cost(mlp_apply(params["net"], obs), x0)
    np.testing.assert_allclose(np.asarray(cost.yref[:, :, :3]), [[[0, 0, -0.1]] * 2] * 4, atol=1e-5)
    np.testing.assert_allclose(np.asarray(cost.yref_N[:, :3]), [[0, 0, -0.1]] * 4, atol=1e-5)
    w = np.asarray(cost.W[:, 0])
    np.testing.assert_allclose(w[:, :2], 10**2.1, rtol=1e-3)
    np.testing.assert_allclose(w[:, 2], 10**0.5, rtol=1e-3)  # middle of [-1, 2]
    np.testing.assert_allclose(w[:, 12:], 10**0.25, rtol=1e-3)
    np.testing.assert_allclose(np.asarray(cost.W_N[:, :2]), 10**2.1, rtol=1e-3)
    # References span +-0.5 m around the origin.
    full = actor.cost(jnp.full((1, actor.n_params), 20.0), x0[:1])
    np.testing.assert_allclose(np.asarray(full.yref_N[0, :3]), 0.5, rtol=1e-5)


def test_bad_cost_overrides_are_named():
    bounds = _quadrotor_bounds()
    with pytest.raises(KeyError, match="unknown fields \\['weights'\\]"):
        make_mpc_actor(29, "quadrotor", *bounds, cost_overrides={"controls": {"weights": 1}})
    with pytest.raises(ValueError, match="weight_init .* must lie inside"):
        make_mpc_actor(29, "quadrotor", *bounds, cost_overrides={"controls": {"weight_init": 3}})
    with pytest.raises(ValueError, match="reference must be"):
        make_mpc_actor(29, "quadrotor", *bounds, cost_overrides={"attitude": {"reference": "x"}})
    with pytest.raises(ValueError, match="outside its group's range"):
        make_mpc_actor(
            29, "quadrotor", *bounds, cost_overrides={"position_z": {"reference_init": [1.0]}}
        )
