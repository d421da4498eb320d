"""An MPC actor for one's own robot (``MPCModel``: an OCP factory and a cost-group table):
its actions stay in the box, its gradients match finite differences, bad input fails
clearly, and the published models built through the same path give the same actor."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marlmpc.envs.base import AgentSpec
from marlmpc.mappo.config import ActorConfig
from marlmpc.mappo.learners import make_actor
from marlmpc.mpc import OCP, quadrotor_ocp, rover_ocp
from marlmpc.policies.mpc_actor import make_mpc_actor
from marlmpc.policies.mpc_cost import DEFAULT_COSTS, CostGroup
from marlmpc.policies.mpc_model import MPCModel, published_model

LOW, HIGH = (-2.0, -1.0), (2.0, 1.0)  # ax, ay in m/s^2
DRAG = 0.5  # 1/s


def point_mass(x, u):
    """2-D double integrator with linear drag: x = [px, py (m), vx, vy (m/s)], u = [ax, ay]."""
    return jnp.concatenate([x[2:], u - DRAG * x[2:]])


def point_mass_ocp(horizon: int, dt: float) -> OCP:
    return OCP(point_mass, nx=4, nu=2, dt=dt, horizon=horizon, u_lower=LOW, u_upper=HIGH)


COSTS = {
    "position": CostGroup((0, 1), (-1.0, 2.0), "absolute", (-2.0,), (2.0,), stages="shared"),
    "velocity": CostGroup((2, 3), (-2.0, 1.0), "absolute", (-1.0,), (1.0,), stages="shared"),
    "controls": CostGroup((4, 5), (-2.0, 1.0), "box", stages="shared"),
}
MODEL = MPCModel("point_mass", point_mass_ocp, COSTS)


def _spread(actor, params, gain=30.0):
    """``params`` with the output layer scaled up, so that cost parameters span their ranges."""
    last = params["net"]["layers"][-1]
    layers = (*params["net"]["layers"][:-1], {**last, "w": last["w"] * gain + 0.01})
    return {**params, "net": {"layers": layers}}


@pytest.fixture(scope="module")
def custom():
    actor = make_mpc_actor(6, MODEL, LOW, HIGH, hidden=(16,), horizon=3, dt=0.1)
    params = _spread(actor, actor.init(jax.random.key(0)))
    obs = jax.random.normal(jax.random.key(1), (32, 6))
    x0 = jax.random.normal(jax.random.key(2), (32, 4)) * jnp.asarray([1.0, 1.0, 0.5, 0.5])
    return actor, params, obs, x0


def test_own_model_builds_an_actor_whose_actions_stay_in_the_box(custom):
    actor, params, obs, x0 = custom
    # One shared set of 6 references and 6 weights; the input box is the action box.
    assert actor.n_params == 12 and actor.act_dim == 2 and actor.ocp.nx == 4
    np.testing.assert_array_equal(actor.ocp.u_lower, LOW)
    np.testing.assert_array_equal(actor.ocp.u_upper, HIGH)
    out = jax.jit(actor.__call__)(params, obs, x0, actor.cold_start(32))
    mean, u = np.asarray(out.mean), np.asarray(out.warm["u"])
    assert bool(out.converged.all()) and mean.shape == (32, 2)
    assert np.abs(mean).max() <= 1.0 and np.abs(mean).max() > 0.5
    assert (u >= np.array(LOW) - 1e-5).all() and (u <= np.array(HIGH) + 1e-5).all()
    # The mean is the MPC's first control mapped from the box onto [-1, 1].
    expected = 2 * (u[:, 0] - np.array(LOW)) / (np.array(HIGH) - np.array(LOW)) - 1
    np.testing.assert_allclose(mean, np.clip(expected, -1, 1), atol=1e-6)


def test_gradients_match_finite_differences():
    """d mean / d raw outputs from the MPC's implicit gradients against central differences
    (float64; raw outputs where the MPC's controls are inside the box)."""
    with jax.enable_x64(True):
        actor = make_mpc_actor(6, MODEL, LOW, HIGH, hidden=(16,), horizon=3, dt=0.1)
        raw = jnp.asarray(np.random.default_rng(0).normal(size=(1, 12)) * 0.5)
        x0 = jnp.asarray([[0.3, -0.2, 0.1, 0.0]])

        def mean(r):
            b = r.shape[0]
            return actor.mean_of(r, jnp.broadcast_to(x0, (b, 4)), actor.cold_start(b))[0]

        jac = jax.jit(jax.jacrev(lambda r: mean(r)[0]))(raw)[:, 0]  # (act_dim, n_params)
        eps = 1e-5
        steps = eps * jnp.eye(12)
        # Both sides of every output in one batched solve: (2 n_params, act_dim).
        both = jax.jit(mean)(jnp.concatenate([raw + steps, raw - steps]))
        fd = np.asarray((both[:12] - both[12:]) / (2 * eps)).T
    # Inside the box (within eps of raw): the gradient is smooth there.
    assert np.abs(np.asarray(both)).max() < 0.95
    assert np.abs(fd).max() > 1e-2  # the cost parameters move the action
    np.testing.assert_allclose(np.asarray(jac), fd, atol=1e-6, rtol=1e-4)


def test_gradients_reach_the_network(custom):
    actor, params, obs, x0 = custom

    def loss(p):
        return jnp.sum(actor(p, obs, x0, actor.cold_start(32)).mean * jnp.asarray([1.0, -2.0]))

    grads = jax.jit(jax.grad(loss))(params)
    for layer in grads["net"]["layers"]:
        assert np.isfinite(np.asarray(layer["w"])).all()
        assert np.abs(np.asarray(layer["w"])).max() > 1e-6


def _with(**changes):
    fields = {"name": "point_mass", "ocp": point_mass_ocp, "costs": COSTS, **changes}
    return MPCModel(**fields)


def build(model, low=LOW, high=HIGH):
    return make_mpc_actor(6, model, low, high, hidden=(4,))


def ocp_of(dynamics):
    return lambda horizon, dt: OCP(dynamics, 4, 2, dt, horizon, LOW, HIGH)


def test_bad_models_fail_clearly():
    too_many = {**COSTS, "controls": CostGroup((4, 5, 6), (-2.0, 1.0), "box")}
    with pytest.raises(ValueError, match=r"'controls' has components \[6\] outside .* 0\.\.5"):
        build(_with(costs=too_many))
    missing = {k: g for k, g in COSTS.items() if k != "velocity"}
    with pytest.raises(ValueError, match="must cover components 0..5 once each"):
        build(_with(costs=missing))
    with pytest.raises(ValueError, match=r"point_mass MPC has 2 controls, action bounds have \(3"):
        build(MODEL, (-1.0,) * 3, (1.0,) * 3)

    def short(x, u):
        return x[:3] + u[0]

    def broken(x, u):
        return x * u  # (4,) times (2,): no broadcast

    with pytest.raises(ValueError, match=r"point_mass dynamics returns \(3,\) .* return \(4,\)"):
        build(_with(ocp=ocp_of(short)))
    with pytest.raises(ValueError, match=r"point_mass dynamics fails on a state \(4,\)"):
        build(_with(ocp=ocp_of(broken)))
    with pytest.raises(TypeError, match="returned dict, not an OCP"):
        build(_with(ocp=lambda n, dt: {}))
    with pytest.raises(TypeError, match=r"cost groups \['position'\] are not CostGroup"):
        _with(costs={**COSTS, "position": {"components": (0, 1)}})
    with pytest.raises(ValueError, match="no MPC cost 'boat'"):
        published_model("boat")


def _spec(model=MODEL, mpc_state_dim=4, **kw):
    return AgentSpec(6, 2, LOW, HIGH, "point_mass", mpc_state_dim, custom_mpc=model, **kw)


def test_learners_build_the_agents_own_model_and_check_override_groups():
    config = ActorConfig(kind="mpc", hidden=(4,), mpc_horizon=3, mpc_dt=0.1)
    actor = make_actor(config, _spec())
    assert actor.ocp.dynamics is point_mass and actor.n_params == 12
    # Overrides of the agent's own groups apply (an initial weight, physical units) ...
    prior = ActorConfig(kind="mpc", hidden=(4,), mpc_cost={"position": {"weight_init": 1.4}})
    s = make_actor(prior, _spec()).layout.init_sigmoid
    assert s[6] == pytest.approx(0.8) and s[8] == pytest.approx(0.5)
    # ... a group no agent's table has is named, a published one too for a custom-only env.
    for group in ("postion", "heading"):
        bad = ActorConfig(kind="mpc", hidden=(4,), mpc_cost={group: {"weight_init": 0.0}})
        with pytest.raises(ValueError, match=rf"unknown groups \['{group}'\]; known: \['controls'"):
            make_actor(bad, _spec())
    # One override mapping serves every agent of an env: a rover beside it knows "heading".
    rover = AgentSpec(6, 3, (-1.0, -1.0, -5.0), (1.0, 1.0, 5.0), "rover", 6)
    heading = ActorConfig(kind="mpc", hidden=(4,), mpc_cost={"heading": {"weight_init": 0.0}})
    assert make_actor(heading, _spec(), (_spec(), rover)).n_params == 12
    with pytest.raises(ValueError, match="MPC state has 6 components .* model 4 states"):
        make_actor(config, _spec(mpc_state_dim=6))
    with pytest.raises(ValueError, match="sets both custom_mpc .* and mpc_cost"):
        make_actor(config, _spec(mpc_cost="rover"))
    # How the exact Hessian is differentiated reaches the agent's OCP, and only known ways:
    # by default each model's own (a custom OCP's default, the published quadrotor by
    # stages, the rover forward over forward), else the one named for every agent.
    assert actor.ocp.hessian == "forward"
    reverse = dataclasses.replace(config, mpc_hessian="reverse")
    assert make_actor(reverse, _spec()).ocp.hessian == "reverse"
    quad = AgentSpec(6, 4, QUAD_LOW, QUAD_HIGH, "quadrotor", 12)
    published = ActorConfig(kind="mpc", hidden=(4,))
    assert make_actor(published, quad).ocp.hessian == "stages"
    assert make_actor(published, rover).ocp.hessian == "forward"
    forward = dataclasses.replace(published, mpc_hessian="forward")
    assert make_actor(forward, quad).ocp.hessian == "forward"
    with pytest.raises(ValueError, match="hessian must be one of"):
        make_actor(dataclasses.replace(config, mpc_hessian="newton"), _spec())


QUAD_LOW, QUAD_HIGH = (-0.2, -0.2, -0.1, 0.2), (0.2, 0.2, 0.1, 0.6)  # rad, rad, rad, N
CASES = {
    "rover": (lambda n, dt: rover_ocp(horizon=n, dt=dt), (-1.0, -1.0, -5.0), (1.0, 1.0, 5.0)),
    "quadrotor": (lambda n, dt: quadrotor_ocp(horizon=n, dt=dt, mass=0.0406), QUAD_LOW, QUAD_HIGH),
}


@pytest.mark.parametrize("cost", sorted(CASES))
def test_published_models_through_the_user_path_give_the_named_actor(cost):
    ocp, low, high = CASES[cost]
    named = make_mpc_actor(9, cost, low, high, hidden=(16,))
    user = make_mpc_actor(9, MPCModel(cost, ocp, DEFAULT_COSTS[cost]), low, high, hidden=(16,))
    for field in ("n_params", "ref_index", "w_index", "ref_index_N", "w_index_N", "relative"):
        np.testing.assert_array_equal(getattr(named.layout, field), getattr(user.layout, field))
    assert user.ocp.dynamics is named.ocp.dynamics and user.ocp.nx == named.ocp.nx
    params = _spread(named, named.init(jax.random.key(0)))
    obs = jax.random.normal(jax.random.key(1), (4, 9))
    x0 = jax.random.normal(jax.random.key(2), (4, named.ocp.nx)) * 0.3

    @jax.jit
    def both(p):
        return [a(p, obs, x0, a.cold_start(4)).mean for a in (named, user)]

    by_name, by_model = both(params)
    np.testing.assert_array_equal(np.asarray(by_name), np.asarray(by_model))
    assert np.isfinite(np.asarray(by_name)).all() and float(jnp.abs(by_name).max()) > 0.05
